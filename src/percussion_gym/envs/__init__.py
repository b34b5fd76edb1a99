"""Gymnasium environments (need the ``env`` extra: gymnasium and MuJoCo).

Registered on ``import percussion_gym`` (string entry points, nothing imported yet):

* ``PercussionGym/CaxixiRefine-v5``: window mode, one step per window of the piece;
* ``PercussionGym/CaxixiRefineFull-v5``: full mode, one step perturbs everything;
* the ``-v4``, ``-v3``, ``-v2``, ``-v1`` and ``-v0`` ids: earlier versions (see the Version History in
  :class:`~percussion_gym.envs.caxixi_refine.CaxixiRefineEnv`), kept so that results
  and policies trained on them stay reproducible.
"""

from __future__ import annotations

WINDOW_ID = "PercussionGym/CaxixiRefine-v5"
FULL_ID = "PercussionGym/CaxixiRefineFull-v5"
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
MAX_WINDOWS = 600  # max_episode_steps of the window ids: a 10-minute piece at 1 s windows
# v4: seed states from a pool of n_seed_states (8) train states; the zero action's
# error in the observation (and info's baseline) from the episode's own state; the
# target one render of the human's motion (v5: the mean of 8)
V4_KWARGS = {"seed_states": "pool", "baseline": "state", "n_target_renders": 1}
# v3: the limit stage at the playing acceleration limits themselves (v4: 1.5x)
V3_KWARGS = {**V4_KWARGS, "accel_limit_scale": 1.0}
# v2: each window's rhythm term searched lags within +-50 ms
V2_KWARGS = {**V3_KWARGS, "window_rhythm_lag_s": 0.05}
# v1: the robot's GP every 0.05 s, the target's motion from the SE fit at 1/30 s, 2 mm actions
V1_KWARGS = {**V2_KWARGS, "inducing_dt_s": 0.05, "target_kernel": "se", "target_inducing_dt_s": 1.0 / 30.0,
             "action_scale": (0.002, 0.01)}
V0_KWARGS = {**V1_KWARGS, "lead_in_s": 0.0, "observe_errors": False, "action_scale": (0.01, 0.05)}


def register_envs() -> None:
    """Register the env ids with Gymnasium (idempotent; silent without gymnasium)."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:
        return
    ids = (
        (WINDOW_ID, MAX_WINDOWS, {"mode": "window"}),
        (FULL_ID, None, {"mode": "full"}),
        (WINDOW_ID_V4, MAX_WINDOWS, {"mode": "window", **V4_KWARGS}),
        (FULL_ID_V4, None, {"mode": "full", **V4_KWARGS}),
        (WINDOW_ID_V3, MAX_WINDOWS, {"mode": "window", **V3_KWARGS}),
        (FULL_ID_V3, None, {"mode": "full", **V3_KWARGS}),
        (WINDOW_ID_V2, MAX_WINDOWS, {"mode": "window", **V2_KWARGS}),
        (FULL_ID_V2, None, {"mode": "full", **V2_KWARGS}),
        (WINDOW_ID_V1, MAX_WINDOWS, {"mode": "window", **V1_KWARGS}),
        (FULL_ID_V1, None, {"mode": "full", **V1_KWARGS}),
        (WINDOW_ID_V0, MAX_WINDOWS, {"mode": "window", **V0_KWARGS}),
        (FULL_ID_V0, None, {"mode": "full", **V0_KWARGS}),
    )
    # full mode: one step is the whole episode, which the env ends itself (terminated);
    # a TimeLimit of 1 would also mark it truncated
    for env_id, max_steps, kwargs in ids:
        if env_id not in registry:
            register(id=env_id, entry_point=ENTRY_POINT, max_episode_steps=max_steps, kwargs=kwargs)
