"""Gymnasium environments (need the ``env`` extra: gymnasium and MuJoCo).

Registered on ``import percussion_gym`` (string entry points, nothing imported yet):

* ``PercussionGym/CaxixiRefine-v0``: window mode, one step per window of the piece;
* ``PercussionGym/CaxixiRefineFull-v0``: full mode, one step perturbs everything.
"""

from __future__ import annotations

WINDOW_ID = "PercussionGym/CaxixiRefine-v0"
FULL_ID = "PercussionGym/CaxixiRefineFull-v0"
ENTRY_POINT = "percussion_gym.envs.caxixi_refine:CaxixiRefineEnv"
MAX_WINDOWS = 600  # max_episode_steps of the window id: a 10-minute piece at 1 s windows


def register_envs() -> None:
    """Register the env ids with Gymnasium (idempotent; silent without gymnasium)."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:
        return
    if WINDOW_ID not in registry:
        register(id=WINDOW_ID, entry_point=ENTRY_POINT, max_episode_steps=MAX_WINDOWS, kwargs={"mode": "window"})
    if FULL_ID not in registry:
        register(id=FULL_ID, entry_point=ENTRY_POINT, max_episode_steps=1, kwargs={"mode": "full"})
