"""Reproduction stages that act on a timed joint trajectory, and their metrics, one
module per job: ``paper`` (the paper's filter and waypoint removal), ``qp`` (our limit
QP), ``time_scaling``, ``metrics``; ``arrays`` checks inputs and takes differences.

Every function takes plain arrays: times ``t_s`` (N,) in seconds, strictly increasing,
and joint angles ``q`` (N, J) in radians (J = 6 for the UR3; any J works). Limits
``v_max`` (rad/s) and ``a_max`` (rad/s²) are a scalar or one value per joint; the
defaults are the UR3's (:mod:`percussion_gym.robot.ur3`). Everything is float64.

The percussion paper's reproduction, in order:

* :func:`moving_average` — the paper's filter: a centred moving average per joint.
* :func:`remove_velocity_violations` — the paper's last step: drop waypoints that
  violate the joint speed limit. It keeps the kept waypoints' original times, so the
  timing between them changes, and it guarantees neither the velocity limit of the
  motion the robot actually executes between waypoints nor any acceleration limit.

Two alternatives (ours):

* :func:`enforce_limits_qp` — keeps the timing (same ``t``) and guarantees
  ``|Δq_k| ≤ v_max·dt`` and ``|Δ²q_k| ≤ a_max·dt²`` per joint while staying as close as
  possible (least squares) to the reference: one banded QP per joint, solved by an
  interior-point method finished by an exact active-set solve.
* :func:`time_scale` — uniform time stretching by the smallest factor that meets both
  limits: the path is kept, the rhythm is slowed.

Metrics for comparing them: :func:`limit_ratios`, :func:`joint_rms_deviation`,
:func:`timing_distortion` (how far the stroke reversals, where the seeds hit, move),
and :func:`resample_trajectory` to put a trajectory on another clock.

Finite differences, as used throughout (``h_k = t_{k+1} − t_k``):

* segment speed ``|q_{k+1} − q_k| / h_k`` (what the QP and the waypoint removal bound);
* central velocity ``q̇_k`` — ``(q_{k+1} − q_{k−1}) / 2dt`` on a uniform grid,
  :func:`numpy.gradient` (second order) on a non-uniform one; one-sided at the two
  ends. Either is a convex combination of the two adjacent segment speeds, so it
  never exceeds the larger of them;
* acceleration ``q̈_k = 2·[(q_{k+1} − q_k)/h_k − (q_k − q_{k−1})/h_{k−1}] / (h_k + h_{k−1})``
  at interior samples, which is ``Δ²q_k / dt²`` on a uniform grid.

A grid counts as uniform when its steps agree to ``UNIFORM_DT_RTOL`` (1e-6); the mean
step is then used, so the rounding of large times (``t = k/300`` near 20 s carries
~1e-12 relative error per step) does not leak into the differences.

Bad input raises :class:`~percussion_gym.errors.KinematicsError` (a
``PercussionGymError`` and a ``ValueError``) with a message naming the argument, the
sample or joint index and what was expected.
"""

from percussion_gym.robot.limits.arrays import UNIFORM_DT_RTOL
from percussion_gym.robot.limits.metrics import (
    TimingDistortion,
    joint_rms_deviation,
    limit_ratios,
    resample_trajectory,
    timing_distortion,
)
from percussion_gym.robot.limits.paper import moving_average, remove_velocity_violations
from percussion_gym.robot.limits.qp import QP_FEASIBILITY_RTOL, QP_MAX_ITERATIONS, QPInfo, enforce_limits_qp
from percussion_gym.robot.limits.time_scaling import time_scale

__all__ = [
    "QP_FEASIBILITY_RTOL",
    "QP_MAX_ITERATIONS",
    "UNIFORM_DT_RTOL",
    "QPInfo",
    "TimingDistortion",
    "enforce_limits_qp",
    "joint_rms_deviation",
    "limit_ratios",
    "moving_average",
    "remove_velocity_violations",
    "resample_trajectory",
    "time_scale",
    "timing_distortion",
]
