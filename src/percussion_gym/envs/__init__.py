"""Gymnasium environments (need the ``env`` extra: gymnasium and MuJoCo).

Registered on ``import percussion_gym`` (string entry points, nothing imported yet), one
id of each family per entry of :data:`percussion_gym.envs.versions.VERSIONS`:

* ``PercussionGym/CaxixiRefine-vN``: window mode, one step per window of the piece;
* ``PercussionGym/CaxixiRefineFull-vN``: full mode, one step perturbs everything;
* ``PercussionGym/CaxixiSuite-vK``: the window env of version K + 5 over a pool of
  performances of the suite (:mod:`percussion_gym.envs.suite_env`), one drawn at every reset
  (``versions.SUITE_VERSIONS``).

An id's kwargs are its version's changes from the newest (``gymnasium.spec(id).kwargs``).
The newest ids are :data:`WINDOW_ID`, :data:`FULL_ID` and :data:`SUITE_ID`; an older one is
``versioned_id(family, version)``. Older versions stay registered so that results and
policies trained on them stay reproducible.
"""

from __future__ import annotations

from percussion_gym.envs.versions import LATEST, SUITE_VERSIONS, VERSIONS

WINDOW, FULL, SUITE = "CaxixiRefine", "CaxixiRefineFull", "CaxixiSuite"  # the families
ENTRY_POINT = "percussion_gym.envs.caxixi_refine:CaxixiRefineEnv"
SUITE_ENTRY_POINT = "percussion_gym.envs.suite_env:make_suite_env"
MAX_WINDOWS = 600  # max_episode_steps of the window ids: a 10-minute piece at 1 s windows


def versioned_id(name: str, version: int) -> str:
    """The registered id of env family ``name`` ("CaxixiRefine", "CaxixiRefineFull",
    "CaxixiSuite") at ``version``."""
    return f"PercussionGym/{name}-v{int(version)}"


WINDOW_ID = versioned_id(WINDOW, LATEST)
FULL_ID = versioned_id(FULL, LATEST)
SUITE_ID = versioned_id(SUITE, max(SUITE_VERSIONS))


def register_envs() -> None:
    """Register the env ids with Gymnasium (idempotent; silent without gymnasium)."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:
        return
    # full mode: one step is the whole episode, which the env ends itself (terminated);
    # a TimeLimit of 1 would also mark it truncated
    for version, config in VERSIONS.items():
        changes = config.changes_from(VERSIONS[LATEST])
        for name, mode, max_steps in ((WINDOW, "window", MAX_WINDOWS), (FULL, "full", None)):
            env_id = versioned_id(name, version)
            if env_id not in registry:
                register(id=env_id, entry_point=ENTRY_POINT, max_episode_steps=max_steps, kwargs={"mode": mode, **changes})
    for suite_version, version in SUITE_VERSIONS.items():  # a window env version over a pool of suite performances
        env_id = versioned_id(SUITE, suite_version)
        if env_id not in registry:
            register(id=env_id, entry_point=SUITE_ENTRY_POINT, max_episode_steps=MAX_WINDOWS,
                     kwargs=VERSIONS[version].changes_from(VERSIONS[LATEST]))


def id_version(env_id: str, name: str) -> int | None:
    """The version of ``env_id`` (with or without a ``module:`` prefix) if it is an id of
    family ``name``, else None."""
    prefix = versioned_id(name, 0)[:-1]
    bare = str(env_id).split(":")[-1]
    suffix = bare[len(prefix):]
    return int(suffix) if bare.startswith(prefix) and suffix.isdigit() else None


def is_suite_id(env_id: str) -> bool:
    """Whether ``env_id`` (with or without a ``module:`` prefix) is a CaxixiSuite id."""
    return id_version(env_id, SUITE) is not None
