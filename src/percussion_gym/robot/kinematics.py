"""Closed-form UR3 kinematics, vectorised over poses: FK, all eight IK branches, and a
continuity-based branch choice along a timed trajectory.

Conventions
-----------
Standard DH (:mod:`percussion_gym.robot.ur3`): ``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(α_i)``,
``T = T_1 ⋯ T_6`` is the flange (frame 6) in the DH base frame. With the UR3's
a = (0, a2, a3, 0, 0, 0), d = (d1, 0, 0, d4, d5, d6), α = (π/2, 0, 0, π/2, −π/2, 0):

* ``z1 = (sin q1, −cos q1, 0)`` is the common axis of joints 2, 3 and 4,
  ``x1 = (cos q1, sin q1, 0)`` and ``y1 = (0, 0, 1)`` span the arm plane;
* the wrist centre ``p5`` (origin of frame 5) is ``p6 − d6 z6`` and always lies at
  ``p5 · z1 = d4`` (d4 is the only offset along z1);
* ``z1`` seen from the flange is ``(sin q5 cos q6, −sin q5 sin q6, cos q5)``;
* in the arm plane, frame 4's origin is ``X = a2 cos q2 + a3 cos(q2+q3)``,
  ``Y = a2 sin q2 + a3 sin(q2+q3)`` (relative to the shoulder-lift axis), and frame 4's
  x axis makes the angle ``q2 + q3 + q4`` with x1.

Inverse kinematics (derived from the above, every step closed form)
--------------------------------------------------------------------
1. Shoulder: ``r sin(q1 − φ) = d4`` with ``(r, φ)`` the polar coordinates of p5 in
   the base xy plane, so ``q1 = φ + asin(d4/r)`` (shoulder bit 0) or
   ``q1 = φ + π − asin(d4/r)`` (shoulder bit 1). Needs ``r ≥ d4``.
2. Wrist 2: ``cos q5 = z6 · z1`` and ``|sin q5| = |z6 × z1|`` (taken as the norm of
   z6's components along x1 and y1, accurate near q5 = 0):
   ``q5 = ±atan2(|sin q5|, cos q5)`` (wrist bit 0: sin q5 ≥ 0; bit 1: sin q5 ≤ 0).
3. Wrist 3: from ``x6·z1 = sin q5 cos q6`` and ``y6·z1 = −sin q5 sin q6``:
   ``q6 = atan2(−sgn(s5) y6·z1, sgn(s5) x6·z1)`` (the two wrist bits differ by π).
4. Frame 5 = frame 6 rotated by −q6 about z6; frame 4 follows from frame 5 by
   ``Rz(−q5)`` after ``Rx(π/2)``: ``x4 = cos q5 x5 − sin q5 z5``, ``z4 = −y5``. Frame 4's
   origin is ``p4 = p5 − d5 z4``; ``q2+q3+q4 = atan2(x4 · y1, x4 · x1)``.
5. Elbow (planar 2R for p4): ``cos q3 = (X² + Y² − a2² − a3²) / (2 a2 a3)``,
   ``q3 = ±acos`` (elbow bit 0: q3 ≥ 0; bit 1: q3 ≤ 0); needs |cos q3| ≤ 1. Then
   ``q2 = atan2(Y, X) − atan2(a3 sin q3, a2 + a3 cos q3)`` (evaluated as one atan2 of
   the angle difference) and ``q4 = (q2+q3+q4) − q2 − q3``.

Branch order (fixed): branch ``k = 4·shoulder + 2·wrist + elbow`` with the bits above,
see :data:`BRANCH_NAMES`. Arguments within :data:`IK_COSINE_TOL` of ±1 (steps 1 and 5)
are clipped; beyond it the branch is invalid (NaN joints, ``valid`` False).

Wrist singularity (``|sin q5| < wrist_eps``, z6 ∥ z1): joint 6's axis is then parallel
to joints 2–4, only ``q2+q3+q4 + q6`` (q5 ≈ 0) or ``q2+q3+q4 − q6`` (q5 ≈ π) is fixed by
the pose, and q6 is free: moving q6 moves q2..q4 with it (frame 4's origin circles the
wrist centre). :func:`ik_all` still returns a complete, NaN-free solution with
FK(q) = T: step 3's q6 is used as long as sin q5 is not numerically zero (its rounding
error enters FK multiplied by sin q5); below 1e-12 (``_S5_ZERO``) q6 is undefined and
is *chosen*, deterministically, so that frame 4's origin sits as close to the middle of
the elbow's reach as the circle allows (best conditioned, and reachable if any q6 is;
see ``_degenerate_q6``), and steps 4–5 absorb the rest of the rotation in q2..q4. Both
wrist bits then give the same solution. Branches with ``|sin q5| < wrist_eps`` are
flagged in ``wrist_singular`` so that :func:`~percussion_gym.robot.joint_path.solve_trajectory` can keep the previous q6
instead (re-solving q2..q4 for it; that leaves an FK error of order
|sin q5|·|Δq6| rad, × ~0.2 m in position, reported in the result).
"""

from __future__ import annotations

import math

import numpy as np

from percussion_gym.errors import KinematicsError
from percussion_gym.robot import ur3

__all__ = [
    "BRANCH_NAMES",
    "KinematicsError",
    "conditioning",
    "fk",
    "fk_frames",
    "ik_all",
    "jacobian",
    "manipulability",
    "reach_margin",
    "wrap_angle",
]

D1, D4, D5, D6 = (float(ur3.DH_D_M[i]) for i in (0, 3, 4, 5))
A2, A3 = float(ur3.DH_A_M[1]), float(ur3.DH_A_M[2])
REACH_MAX_M = abs(A2) + abs(A3)  # largest shoulder-lift-axis → wrist-1-axis distance, m
REACH_MIN_M = abs(abs(A2) - abs(A3))  # smallest one (arm folded), m
SHOULDER_SCALE_M = REACH_MAX_M + D5  # largest possible shoulder term, m

IK_COSINE_TOL = 1e-10  # asin/acos arguments this far beyond ±1 are clipped (≤ 2e-10 m of FK error), not rejected
WRIST_SINGULAR_EPS = 1e-6  # |sin q5| below this flags the wrist singularity
_S5_ZERO = 1e-12  # |sin q5| below this, q6 is numerically undefined: chosen (see _degenerate_q6)
_TRANSFORM_TOL = 1e-6  # tolerance on the homogeneous row and rotation orthonormality
_TWO_PI = 2.0 * math.pi

BRANCH_NAMES: tuple[str, ...] = tuple(
    f"shoulder{'+-'[s]} wrist{'+-'[w]} elbow{'+-'[e]}" for s in (0, 1) for w in (0, 1) for e in (0, 1)
)
"""Branch ``k = 4s + 2w + e``: shoulder ``+`` is q1 = φ + asin(d4/r), ``-`` is
q1 = φ + π − asin(d4/r); wrist ``+`` has sin q5 ≥ 0; elbow ``+`` has q3 ≥ 0."""


# ---------------------------------------------------------------------------- helpers


def wrap_angle(x):
    """Angles wrapped to (−π, π] (a new float64 array)."""
    x = np.asarray(x, dtype=np.float64)
    return _wrap_inplace(np.array(x, ndmin=1)).reshape(x.shape)  # a copy, also for scalars


def _wrap_inplace(w: np.ndarray) -> np.ndarray:
    """Wrap a float64 array to (−π, π] in place (x − 2π·round(x / 2π), then the ends);
    one pass of cheap operations, much faster than ``np.remainder``."""
    k = w * (1.0 / _TWO_PI)
    np.round(k, out=k)
    k *= _TWO_PI
    w -= k
    w[w <= -math.pi] += _TWO_PI
    w[w > math.pi] -= _TWO_PI
    return w


def _sample_name(flat_index: int, lead_shape: tuple[int, ...]) -> str:
    if len(lead_shape) <= 1:
        return f"sample {flat_index}"
    return f"sample {tuple(int(i) for i in np.unravel_index(flat_index, lead_shape))}"


def _as_joints(q, name: str = "q") -> np.ndarray:
    try:
        q = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(f"{name} must be numeric joint angles (..., 6) in rad: {exc}") from None
    if q.ndim == 0 or q.shape[-1] != ur3.N_JOINTS:
        raise KinematicsError(f"{name} must have shape (..., 6) (joint angles in rad), got {q.shape}")
    finite = np.isfinite(q).all(axis=-1).reshape(-1)
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        raise KinematicsError(f"{name} at {_sample_name(bad, q.shape[:-1])} is not finite: {q.reshape(-1, 6)[bad]}")
    return q


def _as_transforms(T, name: str = "T") -> np.ndarray:
    """(..., 4, 4) float64 rigid transforms, or a KinematicsError naming the sample."""
    try:
        T = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(f"{name} must be numeric homogeneous transforms (..., 4, 4): {exc}") from None
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise KinematicsError(f"{name} must have shape (..., 4, 4) (homogeneous flange transforms), got {T.shape}")
    lead = T.shape[:-2]
    flat = T.reshape(-1, 4, 4)
    finite = np.isfinite(flat).all(axis=(1, 2))
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        raise KinematicsError(f"{name} at {_sample_name(bad, lead)} is not finite (NaN or inf in the pose)")
    row_err = np.abs(flat[:, 3, :] - (0.0, 0.0, 0.0, 1.0)).max(axis=1)
    # R is a rotation iff its first two columns are orthonormal and the third is their cross product
    c0, c1, c2 = flat[:, :3, 0], flat[:, :3, 1], flat[:, :3, 2]
    ortho_err = np.maximum.reduce(
        [
            np.abs(np.einsum("ij,ij->i", c0, c0) - 1.0),
            np.abs(np.einsum("ij,ij->i", c1, c1) - 1.0),
            np.abs(np.einsum("ij,ij->i", c0, c1)),
            np.abs(np.cross(c0, c1) - c2).max(axis=1),
        ]
    )
    bad_mask = ~((row_err <= _TRANSFORM_TOL) & (ortho_err <= _TRANSFORM_TOL))
    if bad_mask.any():
        bad = int(np.flatnonzero(bad_mask)[0])
        raise KinematicsError(
            f"{name} at {_sample_name(bad, lead)} is not a rigid transform: last row error {row_err[bad]:.2g}, "
            f"rotation error {ortho_err[bad]:.2g} (expected [R p; 0 0 0 1] with R a proper rotation, "
            f"tolerance {_TRANSFORM_TOL:g})"
        )
    return T


# ---------------------------------------------------------------------- forward model


def _chain(q: np.ndarray, keep_frames: bool):
    """Compose the DH links by column algebra (no batched 4×4 products). Returns the
    flange's (x, y, z, p) columns (..., 3) each, or every frame's as (..., 7, 3)."""
    shape = q.shape[:-1] + (3,)
    x, y, z, p = (np.zeros(shape) for _ in range(4))
    x[..., 0], y[..., 1], z[..., 2] = 1.0, 1.0, 1.0
    frames = [(x, y, z, p)]
    ct, st = np.cos(q)[..., None], np.sin(q)[..., None]
    for i in range(6):
        a, d, alpha = float(ur3.DH_A_M[i]), float(ur3.DH_D_M[i]), float(ur3.DH_ALPHA_RAD[i])
        ca, sa = round(math.cos(alpha), 15), round(math.sin(alpha), 15)  # exact 0/±1 for the UR's twists
        c, s_ = ct[..., i, :], st[..., i, :]
        xr = c * x + s_ * y  # Rz(θ): x' = c x + s y, y' = −s x + c y
        yr = c * y - s_ * x
        p = p + d * z + a * xr  # Tz(d) along z, Tx(a) along x'
        y, z = ca * yr + sa * z, ca * z - sa * yr  # Rx(α)
        x = xr
        if keep_frames:
            frames.append((x, y, z, p))
    if keep_frames:
        return tuple(np.stack([f[k] for f in frames], axis=-2) for k in range(4))
    return x, y, z, p


def _assemble(x, y, z, p) -> np.ndarray:
    T = np.zeros(x.shape[:-1] + (4, 4))
    T[..., :3, 0], T[..., :3, 1], T[..., :3, 2], T[..., :3, 3] = x, y, z, p
    T[..., 3, 3] = 1.0
    return T


def fk_frames(q) -> np.ndarray:
    """All DH frames in the base frame: (..., 7, 4, 4), frame 0 (identity) … frame 6 (flange)."""
    return _assemble(*_chain(_as_joints(q), keep_frames=True))


def fk(q) -> np.ndarray:
    """Flange transforms (..., 4, 4) in the robot base frame for joint angles q (..., 6), rad."""
    return _assemble(*_chain(_as_joints(q), keep_frames=False))


def jacobian(q) -> np.ndarray:
    """Geometric Jacobian (..., 6, 6) of the flange in the base frame: rows (v; ω),
    columns joints; ``v`` is the flange origin's velocity."""
    frames = fk_frames(q)
    z = frames[..., :6, :3, 2]
    o = frames[..., :6, :3, 3]
    p = frames[..., 6:7, :3, 3]
    J = np.concatenate([np.cross(z, p - o), z], axis=-1)  # (..., 6 joints, 6)
    return np.swapaxes(J, -1, -2)


def manipulability(q) -> np.ndarray:
    """Yoshikawa's measure |det J| (m³), zero at every singularity. In closed form it is
    ``|a2 a3 sin q3 sin q5 (a2 cos q2 + a3 cos(q2+q3) + d5 sin(q2+q3+q4))|``: the elbow,
    wrist and shoulder terms of :func:`reach_margin`."""
    return np.abs(np.linalg.det(jacobian(q)))


def conditioning(q) -> np.ndarray:
    """|sin q5| · |sin q3|: the wrist and elbow factors of det J, the score used to pick
    the starting branch when none is given (dimensionless, 0 at those singularities)."""
    q = _as_joints(q)
    return np.abs(np.sin(q[..., 4]) * np.sin(q[..., 2]))


def reach_margin(q, *, per_sample: bool = False) -> dict:
    """How far joint configurations are from losing reach or conditioning.

    Terms (per sample; NaN rows, e.g. unreachable samples of an :class:`IKResult`, are
    ignored by the minima):

    * ``wrist``: |sin q5| (0 at the wrist singularity, z6 ∥ joints 2–4);
    * ``elbow``: |sin q3| (0 stretched or folded);
    * ``reach_m``: distance (m) of the shoulder-lift → wrist-1 axis distance
      ρ = √(a2² + a3² + 2 a2 a3 cos q3) from the ends of its range
      [|a2| − |a3|, |a2| + |a3|] (the planar cosine leaving [−1, 1]);
    * ``shoulder_m``: |a2 cos q2 + a3 cos(q2+q3) + d5 sin(q2+q3+q4)| (m), the distance of
      the wrist centre from the vertical plane through the base axis that contains
      joint 2's axis (0 where the two shoulder branches meet, r = d4);
    * ``overall``: min(wrist, elbow, reach_m / |a3|, shoulder_m / (|a2| + |a3| + d5)),
      every term scaled to [0, 1].

    Returns the minimum over samples of each term (floats), or with
    ``per_sample=True`` the arrays (q.shape[:-1]).
    """
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 0 or q.shape[-1] != ur3.N_JOINTS:
        raise KinematicsError(f"q must have shape (..., 6) (joint angles in rad), got {q.shape}")
    rows = q.reshape(-1, 6)
    bad = np.flatnonzero(np.isinf(rows).any(axis=1))
    if bad.size:
        raise KinematicsError(f"q at {_sample_name(int(bad[0]), q.shape[:-1])} is infinite")
    q2, q3, q4, q5 = q[..., 1], q[..., 2], q[..., 3], q[..., 4]
    rho = np.sqrt(np.maximum(A2 * A2 + A3 * A3 + 2 * A2 * A3 * np.cos(q3), 0.0))
    terms = {
        "wrist": np.abs(np.sin(q5)),
        "elbow": np.abs(np.sin(q3)),
        "reach_m": np.minimum(rho - REACH_MIN_M, REACH_MAX_M - rho),
        "shoulder_m": np.abs(A2 * np.cos(q2) + A3 * np.cos(q2 + q3) + D5 * np.sin(q2 + q3 + q4)),
    }
    terms["overall"] = np.minimum.reduce(
        [terms["wrist"], terms["elbow"], terms["reach_m"] / abs(A3), terms["shoulder_m"] / SHOULDER_SCALE_M]
    )
    if per_sample:
        return terms
    out = {}
    for key, value in terms.items():
        value = value[np.isfinite(value)]
        out[key] = float(value.min()) if value.size else float("nan")
    return out


# ---------------------------------------------------------------------- inverse model


def _frame4(p5, x6, y6, z6, s5, c5, s6, c6):
    """Step 4: frame 4's origin p4 = p5 − d5 z4 = p5 + d5 y5 and x axis x4 from the
    flange axes and q5, q6 (as sines/cosines, broadcast shape S; vectors S + (3,))."""
    s6, c6 = s6[..., None], c6[..., None]
    x5 = c6 * x6 - s6 * y6
    y5 = s6 * x6 + c6 * y6
    x4 = c5[..., None] * x5 - s5[..., None] * z6
    return p5 + D5 * y5, x4  # z4 = −y5, p4 = p5 − d5 z4


def _angle_234(x4, s1, c1):
    """q2 + q3 + q4: the angle of frame 4's x axis about z1, from x1 toward y1."""
    return np.arctan2(x4[..., 2], x4[..., 0] * c1 + x4[..., 1] * s1)


def _planar(p4, q234, s1, c1):
    """Step 5: q2, q3, q4 (shape S + (2,), elbow bits 0/1; q4 not wrapped) and the
    elbow validity S from frame 4's origin (S + (3,)), q2+q3+q4 and q1's sine/cosine (S)."""
    X = p4[..., 0] * c1 + p4[..., 1] * s1
    Y = p4[..., 2] - D1
    c3 = (X * X + Y * Y - A2 * A2 - A3 * A3) / (2.0 * A2 * A3)
    elbow_ok = np.abs(c3) <= 1.0 + IK_COSINE_TOL
    c3 = np.clip(c3, -1.0, 1.0)
    q3_abs = np.arccos(c3)
    s3_abs = np.sqrt((1.0 - c3) * (1.0 + c3))
    q3 = np.stack([q3_abs, -q3_abs], axis=-1)
    s3 = np.stack([s3_abs, -s3_abs], axis=-1)
    # q2 = atan2(Y, X) − atan2(B, A) with A = a2 + a3 cos q3, B = a3 sin q3, as one atan2
    A = (A2 + A3 * c3)[..., None]
    B = A3 * s3
    X, Y = X[..., None], Y[..., None]
    q2 = np.arctan2(Y * A - X * B, X * A + Y * B)
    q4 = q234[..., None] - q2 - q3
    return q2, q3, q4, elbow_ok


def _degenerate_q6(p5, x6, s1, c1, c5):
    """q6 at the exact wrist singularity (z6 = ±z1), where every q6 is a solution
    with q2+q3+q4 ± q6 fixed: the one that puts frame 4's origin p4 (on the circle of
    radius d5 around the wrist centre, in the arm plane) at the reach closest to the
    middle of the elbow's range, so the arm is best conditioned (and reachable if any
    q6 is). Inputs (K, 3) / (K,); returns (K,)."""
    X5 = p5[:, 0] * c1 + p5[:, 1] * s1  # wrist centre in the arm plane, from the shoulder-lift axis
    Y5 = p5[:, 2] - D1
    rho5 = np.hypot(X5, Y5)
    target = np.clip(0.5 * (REACH_MIN_M + REACH_MAX_M), np.abs(rho5 - D5), rho5 + D5)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos_gamma = (rho5 * rho5 + D5 * D5 - target * target) / (2.0 * D5 * rho5)
    gamma = np.arccos(np.clip(np.nan_to_num(cos_gamma, nan=1.0), -1.0, 1.0))
    # z4 = (sin q234, −cos q234) in (x1, y1) points at angle atan2(Y5, X5) + γ
    q234 = np.arctan2(Y5, X5) + gamma + 0.5 * math.pi
    theta = np.arctan2(x6[:, 2], x6[:, 0] * c1 + x6[:, 1] * s1)  # x6's angle about z1
    # q5 = 0: R6 = R1 Rz(q234 + q6); q5 = π: R6 = R1 Rz(q234 − q6) Ry(π), x6 = −R1 Rz(q234 − q6) e_x
    return np.where(c5 > 0, theta - q234, q234 - theta - math.pi)


def _ik_core(T: np.ndarray, wrist_eps: float):
    """All eight branches of (M, 4, 4) checked transforms: q (M, 8, 6) wrapped, with
    NaN where invalid, valid (M, 8), wrist_singular (M, 8)."""
    M = T.shape[0]
    x6, y6, z6, p6 = T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3]
    p5 = p6 - D6 * z6
    r = np.hypot(p5[:, 0], p5[:, 1])
    phi = np.arctan2(p5[:, 1], p5[:, 0])
    with np.errstate(divide="ignore"):
        u = D4 / r  # ≥ 0; inf on the base axis
    shoulder_ok = u <= 1.0 + IK_COSINE_TOL
    alpha = np.arcsin(np.minimum(u, 1.0))
    q1 = np.stack([phi + alpha, phi + math.pi - alpha], axis=1)  # (M, 2): shoulder bit
    s1, c1 = np.sin(q1), np.cos(q1)

    def along_x1(v):
        return v[:, 0, None] * c1 + v[:, 1, None] * s1

    def along_z1(v):
        return v[:, 0, None] * s1 - v[:, 1, None] * c1

    # wrist 2 (per shoulder bit; the wrist bit only flips signs)
    c5 = along_z1(z6)  # (M, 2)
    s5_abs = np.hypot(along_x1(z6), z6[:, 2, None])
    q5_abs = np.arctan2(s5_abs, c5)
    # wrist 3: (cos q6, sin q6) ∝ (x6·z1, −y6·z1) for sin q5 > 0, negated for sin q5 < 0
    xz, yz = along_z1(x6), along_z1(y6)
    q6_pos = np.arctan2(-yz, xz)
    q6_neg = q6_pos + math.pi
    degenerate = s5_abs < _S5_ZERO  # q6 numerically undefined: choose it (both wrist bits)
    if degenerate.any():
        rows, sh = np.nonzero(degenerate)
        q6_deg = _degenerate_q6(p5[rows], x6[rows], s1[rows, sh], c1[rows, sh], c5[rows, sh])
        q6_pos[rows, sh] = q6_deg
        q6_neg[rows, sh] = q6_deg
    c6_pos, s6_pos = np.cos(q6_pos), np.sin(q6_pos)

    # frame 4 for sin q5 > 0; the other wrist bit negates sin q5, cos q6 and sin q6, hence
    # x5, y5 and x4: p4 mirrors through p5 and q2+q3+q4 turns by π. Degenerate entries
    # share q6, so only the sign of the (≈ 0) sin q5 differs.
    vec = (slice(None), None, slice(None))  # (M, 3) → (M, 1, 3)
    p4_pos, x4_pos = _frame4(p5[vec], x6[vec], y6[vec], z6[vec], s5_abs, c5, s6_pos, c6_pos)
    q234_pos = _angle_234(x4_pos, s1, c1)
    p4_neg = 2.0 * p5[vec] - p4_pos
    q234_neg = q234_pos + math.pi
    if degenerate.any():
        p4_neg[rows, sh] = p4_pos[rows, sh]
        x4_deg = x4_pos[rows, sh] + 2.0 * s5_abs[rows, sh, None] * z6[rows]
        q234_neg[rows, sh] = _angle_234(x4_deg, s1[rows, sh], c1[rows, sh])

    def pair(pos, neg):  # (M, 2, ...) × wrist bit → (M, 2, 2, ...)
        return np.stack([pos, neg], axis=2)

    q5 = pair(q5_abs, -q5_abs)
    q6 = pair(q6_pos, q6_neg)
    p4 = pair(p4_pos, p4_neg)
    q2, q3, q4, elbow_ok = _planar(p4, pair(q234_pos, q234_neg), s1[:, :, None], c1[:, :, None])
    # (M, 2, 2, 2) each; q1, q4 and q6 may leave (−π, π], the others are atan2/acos values
    q1, q4, q6 = _wrap_inplace(q1), _wrap_inplace(q4), _wrap_inplace(q6)

    q = np.empty((M, 2, 2, 2, 6))
    q[..., 0] = q1[:, :, None, None]
    q[..., 1], q[..., 2], q[..., 3] = q2, q3, q4
    q[..., 4] = q5[..., None]
    q[..., 5] = q6[..., None]
    q = q.reshape(M, 8, 6)
    q[q <= -math.pi] += _TWO_PI  # atan2/acos may return exactly −π
    valid = np.repeat((shoulder_ok[:, None, None] & elbow_ok).reshape(M, 4), 2, axis=1)
    singular = np.repeat((s5_abs < wrist_eps).reshape(M, 2), 4, axis=1) & valid
    q[~valid] = np.nan
    return q, valid, singular


def ik_all(T, *, wrist_eps: float = WRIST_SINGULAR_EPS):
    """All eight closed-form IK branches of flange poses T (..., 4, 4) (base frame).

    Returns ``(q, valid, wrist_singular)``: q (..., 8, 6) in rad wrapped to (−π, π]
    in the branch order of :data:`BRANCH_NAMES` (NaN where invalid), valid (..., 8)
    (False where the pose is out of that branch's reach), wrist_singular (..., 8)
    (|sin q5| < ``wrist_eps``: q6 is then a free parameter; the returned q still
    satisfies FK(q) = T, see the module docstring). A single (4, 4) pose gives (8, 6).
    """
    T = _as_transforms(T)
    lead = T.shape[:-2]
    q, valid, singular = _ik_core(T.reshape(-1, 4, 4), float(wrist_eps))
    return q.reshape(lead + (8, 6)), valid.reshape(lead + (8,)), singular.reshape(lead + (8,))
