"""Gymnasium environments (need the ``env`` extra: gymnasium and MuJoCo).

Registered on ``import percussion_gym`` (string entry points, nothing imported yet):

* ``PercussionGym/CaxixiRefine-v9``: window mode, one step per window of the piece;
* ``PercussionGym/CaxixiRefineFull-v9``: full mode, one step perturbs everything;
* ``PercussionGym/CaxixiSuite-v4``: the v9 window env over a pool of performances of
  the suite (:mod:`percussion_gym.envs.suite`), one drawn at every reset
  (``CaxixiSuite-v3``: the same over v8, ``-v2`` over v7, ``-v1`` over v6, ``-v0`` over v5);
* the ``-v8``, ``-v7``, ``-v6``, ``-v5``, ``-v4``, ``-v3``, ``-v2``, ``-v1`` and ``-v0`` ids: earlier versions (their settings in
  :mod:`percussion_gym.envs.versions`, why they changed in the Version History of
  :class:`~percussion_gym.envs.caxixi_refine.CaxixiRefineEnv`), kept so that results
  and policies trained on them stay reproducible.
"""

from __future__ import annotations

WINDOW_ID = "PercussionGym/CaxixiRefine-v9"
FULL_ID = "PercussionGym/CaxixiRefineFull-v9"
WINDOW_ID_V8 = "PercussionGym/CaxixiRefine-v8"
FULL_ID_V8 = "PercussionGym/CaxixiRefineFull-v8"
WINDOW_ID_V7 = "PercussionGym/CaxixiRefine-v7"
FULL_ID_V7 = "PercussionGym/CaxixiRefineFull-v7"
WINDOW_ID_V6 = "PercussionGym/CaxixiRefine-v6"
FULL_ID_V6 = "PercussionGym/CaxixiRefineFull-v6"
WINDOW_ID_V5 = "PercussionGym/CaxixiRefine-v5"
FULL_ID_V5 = "PercussionGym/CaxixiRefineFull-v5"
WINDOW_ID_V4 = "PercussionGym/CaxixiRefine-v4"
FULL_ID_V4 = "PercussionGym/CaxixiRefineFull-v4"
WINDOW_ID_V3 = "PercussionGym/CaxixiRefine-v3"
FULL_ID_V3 = "PercussionGym/CaxixiRefineFull-v3"
WINDOW_ID_V2 = "PercussionGym/CaxixiRefine-v2"
FULL_ID_V2 = "PercussionGym/CaxixiRefineFull-v2"
WINDOW_ID_V1 = "PercussionGym/CaxixiRefine-v1"
FULL_ID_V1 = "PercussionGym/CaxixiRefineFull-v1"
WINDOW_ID_V0 = "PercussionGym/CaxixiRefine-v0"
FULL_ID_V0 = "PercussionGym/CaxixiRefineFull-v0"
ENTRY_POINT = "percussion_gym.envs.caxixi_refine:CaxixiRefineEnv"
SUITE_ID = "PercussionGym/CaxixiSuite-v4"
SUITE_ID_V3 = "PercussionGym/CaxixiSuite-v3"
SUITE_ID_V2 = "PercussionGym/CaxixiSuite-v2"
SUITE_ID_V1 = "PercussionGym/CaxixiSuite-v1"
SUITE_ID_V0 = "PercussionGym/CaxixiSuite-v0"
# suite id version -> the window env version it draws performances for
SUITE_VERSIONS = {0: 5, 1: 6, 2: 7, 3: 8, 4: 9}
SUITE_ENTRY_POINT = "percussion_gym.envs.suite:make_suite_env"
MAX_WINDOWS = 600  # max_episode_steps of the window ids: a 10-minute piece at 1 s windows


def register_envs() -> None:
    """Register the env ids with Gymnasium (idempotent; silent without gymnasium)."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:
        return
    from percussion_gym.envs.versions import LATEST, VERSIONS

    # full mode: one step is the whole episode, which the env ends itself (terminated);
    # a TimeLimit of 1 would also mark it truncated
    for version, config in VERSIONS.items():
        changes = config.changes_from(VERSIONS[LATEST])
        for name, mode, max_steps in (("CaxixiRefine", "window", MAX_WINDOWS), ("CaxixiRefineFull", "full", None)):
            env_id = versioned_id(name, version)
            if env_id not in registry:
                register(id=env_id, entry_point=ENTRY_POINT, max_episode_steps=max_steps, kwargs={"mode": mode, **changes})
    for suite_version, version in SUITE_VERSIONS.items():  # a window env version over a pool of suite performances
        env_id = versioned_id("CaxixiSuite", suite_version)
        if env_id not in registry:
            register(id=env_id, entry_point=SUITE_ENTRY_POINT, max_episode_steps=MAX_WINDOWS,
                     kwargs=VERSIONS[version].changes_from(VERSIONS[LATEST]))


def versioned_id(name: str, version: int) -> str:
    """The registered id of env family ``name`` ("CaxixiRefine", "CaxixiRefineFull",
    "CaxixiSuite") at ``version``."""
    return f"PercussionGym/{name}-v{int(version)}"


def id_version(env_id: str, name: str) -> int | None:
    """The version of ``env_id`` (with or without a ``module:`` prefix) if it is an id of
    family ``name``, else None."""
    prefix = versioned_id(name, 0)[:-1]
    bare = str(env_id).split(":")[-1]
    suffix = bare[len(prefix):]
    return int(suffix) if bare.startswith(prefix) and suffix.isdigit() else None


def is_suite_id(env_id: str) -> bool:
    """Whether ``env_id`` (with or without a ``module:`` prefix) is a CaxixiSuite id."""
    return id_version(env_id, "CaxixiSuite") is not None
