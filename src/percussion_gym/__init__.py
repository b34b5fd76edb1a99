"""percussion_gym: teach a robot arm to play a shaker by ear.

Importing the package is cheap: submodules (demo, trajectory, robot, sim, audio,
envs) load on first use.
"""

from __future__ import annotations

from percussion_gym.errors import (
    DemonstrationError,
    PercussionGymError,
    SyncError,
    TrajectoryError,
    UnreachablePoseError,
)

__version__ = "0.1.0"

from percussion_gym.envs import register_envs  # noqa: E402  (cheap: string entry points)

register_envs()

__all__ = [
    "DemonstrationError",
    "PercussionGymError",
    "SyncError",
    "TrajectoryError",
    "UnreachablePoseError",
    "__version__",
]
