"""The reproduction chain, one implementation for every client.

prediction (the GP's poses) → retarget → IK → bridging of unreachable samples → joint
limits. :mod:`~percussion_gym.reproduction.chain` holds the stages;
:mod:`~percussion_gym.reproduction.reproduce` runs them on a whole piece (``percussion-gym
reproduce``, ``listen``, ``demo``), and the refinement env plays them window by window
(:class:`percussion_gym.envs.performance.Performance`), so that a program exported from the
env's inducing values is what the env played.
"""

from percussion_gym.reproduction.config import LIMIT_METHODS, SOUND_BASELINE, ReproductionConfig
from percussion_gym.reproduction.reproduce import Reproduction, export_reproduction, reproduce, track_reproduction

__all__ = [
    "LIMIT_METHODS",
    "SOUND_BASELINE",
    "Reproduction",
    "ReproductionConfig",
    "export_reproduction",
    "reproduce",
    "track_reproduction",
]
