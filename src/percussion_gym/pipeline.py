"""Moved to :mod:`percussion_gym.reproduction` (the one reproduction chain); kept so
that ``from percussion_gym.pipeline import reproduce`` goes on working."""

from percussion_gym.reproduction import (  # noqa: F401
    LIMIT_METHODS,
    SOUND_BASELINE,
    Reproduction,
    ReproductionConfig,
    export_reproduction,
    reproduce,
    track_reproduction,
)
from percussion_gym.reproduction.chain import apply_limits, bridge_unreachable  # noqa: F401
