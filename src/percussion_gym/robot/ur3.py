"""Universal Robots UR3 (CB3) constants, in the standard Denavit-Hartenberg convention.

Frame ``i`` follows frame ``i-1`` by ``T_i = Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)``;
frame 0 is the robot base of the DH table (z up; the frame the UR controller and
``ur_analytic_ik`` use; at q = 0 the flange is at x = a2 + a3 = -0.4569,
y = -(d4 + d6) = -0.19425, z = d1 - d5 = 0.06655 m); frame 6 is the tool flange.
Joint order is UR's: shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3.

Sources: Universal Robots' published DH table for the UR3 (CB3), the UR3 technical
specification (speeds, torques), and the ROS drivers' conservative default
acceleration (the controller's acceleration limit is unpublished). Every array is
float64, read-only and has its unit in its name.
"""

from __future__ import annotations

import math

import numpy as np


def _frozen(values) -> np.ndarray:
    array = np.array(values, dtype=np.float64)
    array.setflags(write=False)
    return array


N_JOINTS = 6
JOINT_NAMES: tuple[str, ...] = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")

# Denavit-Hartenberg parameters (standard convention), one entry per joint.
DH_A_M = _frozen([0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0])  # link length a_i, m
DH_D_M = _frozen([0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819])  # link offset d_i, m
DH_ALPHA_RAD = _frozen([math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0])  # link twist α_i, rad

# Limits.
JOINT_RANGES_RAD = _frozen([[-2 * math.pi, 2 * math.pi]] * N_JOINTS)  # (6, 2) [lower, upper], rad
MAX_JOINT_SPEED_RAD_S = _frozen([math.pi, math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi])  # rad/s
DEFAULT_MAX_JOINT_ACCEL_RAD_S2 = _frozen([5.0] * N_JOINTS)  # rad/s², drivers' conservative default
# rad/s²: about half the torque-limited acceleration measured in our MuJoCo UR3 at the
# built-ins' playing poses (scripts/experiments/limits/compare_limits.py, docs/results/limits.md); a shake
# at 2-5 Hz needs 20-200 rad/s², so the drivers' 5 rad/s² cannot play it.
PLAYING_ACCEL_LIMIT_RAD_S2 = _frozen([50.0, 40.0, 50.0, 150.0, 250.0, 250.0])
MAX_JOINT_TORQUE_NM = _frozen([56.0, 56.0, 28.0, 12.0, 12.0, 12.0])  # N·m, technical specification

# Link masses (shoulder, upper arm, forearm, wrist 1, wrist 2, wrist 3), kg.
LINK_MASSES_KG = _frozen([2.0, 3.42, 1.26, 0.8, 0.8, 0.35])
