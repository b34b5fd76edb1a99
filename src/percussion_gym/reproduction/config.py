"""Settings of the reproduction chain, and the sound baseline's."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from percussion_gym.errors import PercussionGymError
from percussion_gym.robot import ur3
from percussion_gym.robot.retarget import Placement
from percussion_gym.trajectory.gp import DEFAULT_PRIOR_WEIGHT, GAP_PRIOR_WEIGHT

LIMIT_METHODS = ("qp", "paper", "timescale")
# samples (50 ms at 300 Hz): the widest window that keeps the instrument within 1 mm
# (the mocap noise) of the IK solution on builtin:samba (docs/results/limits.md)
DEFAULT_MOVING_AVERAGE_WINDOW = 15


@dataclass(frozen=True)
class ReproductionConfig:
    """Settings of :func:`~percussion_gym.reproduction.reproduce`; defaults work for the built-ins."""

    limits: str = "qp"
    placement: Placement | None = None  # None: the default placement; see auto_place and placement_search
    auto_place: bool = False
    # "optimised": the performer's frame placed, and the caxixi mounted, by what the limit
    # stage would cut (reproduction.placement); "default": ``placement`` as given
    placement_search: str = "default"
    moving_average_window: int = DEFAULT_MOVING_AVERAGE_WINDOW  # paper method, samples
    accel_limit_rad_s2: float | tuple[float, ...] | None = None  # None: ur3.PLAYING_ACCEL_LIMIT_RAD_S2
    inducing_dt_s: float = 0.1
    lengthscale_s: float | None = None
    kernel: str = "se"  # the paper's; SOUND_BASELINE uses "matern52"
    prior_weight: float = DEFAULT_PRIOR_WEIGHT  # the GP's prior ridge (SOUND_BASELINE: across occlusion gaps)
    allow_partial: bool = False  # unreachable samples dropped (and reported) instead of an error

    def __post_init__(self) -> None:
        if self.limits not in LIMIT_METHODS:
            raise PercussionGymError(f"limits must be one of {LIMIT_METHODS}, got {self.limits!r}")
        if self.placement_search not in ("default", "optimised"):
            raise PercussionGymError(f"placement_search must be 'default' or 'optimised', got {self.placement_search!r}")
        if self.placement_search == "optimised" and (self.placement is not None or self.auto_place):
            raise PercussionGymError("placement_search='optimised' chooses the placement: give no placement or auto_place")

    @property
    def accel_limits(self) -> np.ndarray:
        """Per-joint acceleration limits (6,), rad/s²."""
        if self.accel_limit_rad_s2 is None:
            return np.array(ur3.PLAYING_ACCEL_LIMIT_RAD_S2)
        return np.broadcast_to(np.asarray(self.accel_limit_rad_s2, dtype=np.float64), (6,)).copy()


# The baseline whose sound is compared with the human's (listen, the refinement env):
# inducing values every 0.05 s (401 for 20 s, 6.7 % of the poses) with a Matérn 5/2
# kernel, instead of the paper's 0.1 s with SE. Measured on the whole built-ins
# (docs/results/sound_baselines.md): at 0.1 s the smooth reversals no longer throw the
# seeds (eighths: 4-5 impacts/s against the human's 64) and the robot scores below or
# near a random shake of the same size; at 0.05 s it is well above (eighths 0.77, samba
# 0.64, tilt 0.48 against 0.17-0.27 for a random shake), leaving the refinement a gap. Matérn
# 5/2 is local (an inducing value weighs 2e-4 on poses 1 s away, SE 0.1), so that an
# action on one window stays in that window. Its prior ridge bridges occlusion gaps
# (trajectory.gp.GAP_PRIOR_WEIGHT; the env's early versions used the default 1e-6).
SOUND_BASELINE = ReproductionConfig(kernel="matern52", inducing_dt_s=0.05, prior_weight=GAP_PRIOR_WEIGHT)
