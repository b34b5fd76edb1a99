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
flagged in ``wrist_singular`` so that :func:`solve_trajectory` can keep the previous q6
instead (re-solving q2..q4 for it; that leaves an FK error of order
|sin q5|·|Δq6| rad, × ~0.2 m in position, reported in the result).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from percussion_gym.errors import KinematicsError, UnreachablePoseError
from percussion_gym.robot import ur3

__all__ = [
    "BRANCH_NAMES",
    "IKResult",
    "KinematicsError",
    "conditioning",
    "fk",
    "fk_frames",
    "ik_all",
    "jacobian",
    "manipulability",
    "reach_margin",
    "solve_trajectory",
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
_TIE_RAD2 = 1e-12  # squared joint distances closer than this are a tie (rad²)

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


# ------------------------------------------------------------------ trajectory solver


@dataclass(frozen=True)
class IKResult:
    """One continuous joint path for a timed pose sequence (see :func:`solve_trajectory`).

    Attributes
    ----------
    q : (N, 6) joint angles, rad, unwrapped (continuous) and within the joint ranges;
        NaN at unreachable samples.
    branch : (N,) index into :data:`BRANCH_NAMES` of the chosen branch, −1 if unreachable.
    reachable : (N,) at least one branch reaches the pose.
    wrist_singular : (N,) the chosen branch is at the wrist singularity (q6 held).
    branch_switches : sample indices where the branch differs from the previous
        reachable sample's. Crossing a singularity changes the label continuously;
        anywhere else a switch is a jump in joint space: check ``max_joint_step_rad``.
    q6_jumps : sample indices inside a wrist-singular stretch where the held q6 could
        not be kept (holding it would take frame 4 out of reach): q6 and q2..q4 jump.
    range_wraps : (K, 2) int [sample, joint] where a joint had to jump by 2π to stay
        within its range (the path winds more than the range allows): a discontinuity.
    position_error_m, rotation_error_rad : (N,) |FK(q) − T| per sample (NaN where
        unreachable); rotation error is the geodesic angle.
    max_joint_step_rad : (6,) largest |Δq| between consecutive reachable samples.
    """

    q: np.ndarray
    branch: np.ndarray
    reachable: np.ndarray
    wrist_singular: np.ndarray
    branch_switches: np.ndarray
    q6_jumps: np.ndarray
    range_wraps: np.ndarray
    position_error_m: np.ndarray
    rotation_error_rad: np.ndarray
    max_joint_step_rad: np.ndarray

    @property
    def max_position_error_m(self) -> float:
        """Largest FK position error over reachable samples, m (0 if none)."""
        err = self.position_error_m[self.reachable]
        return float(err.max()) if err.size else 0.0

    @property
    def max_rotation_error_rad(self) -> float:
        """Largest FK rotation error (geodesic angle) over reachable samples, rad."""
        err = self.rotation_error_rad[self.reachable]
        return float(err.max()) if err.size else 0.0

    @property
    def all_reachable(self) -> bool:
        return bool(self.reachable.all())

    def unreachable_ranges(self, t) -> list[list[float]]:
        """Time ranges ``[[start_s, end_s], ...]`` of the runs of unreachable samples
        (times of the first and last unreachable sample of each run)."""
        t = np.asarray(t, dtype=np.float64)
        if t.shape != self.reachable.shape:
            raise KinematicsError(f"t must have shape {self.reachable.shape} (one time per pose), got {t.shape}")
        bad = (~self.reachable).astype(np.int8)
        edges = np.diff(np.concatenate([[0], bad, [0]]))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
        return [[float(t[a]), float(t[b])] for a, b in zip(starts, stops)]

    def check_reachable(self, t=None) -> IKResult:
        """Return self, or raise :class:`UnreachablePoseError` naming the unreachable
        samples (and their time ranges when ``t`` is given)."""
        if self.all_reachable:
            return self
        bad = np.flatnonzero(~self.reachable)
        where = f"{bad.size} of {self.reachable.size} poses, first at sample {bad[0]}"
        if t is not None:
            ranges = self.unreachable_ranges(t)
            shown = ", ".join(f"[{a:.3f}, {b:.3f}] s" for a, b in ranges[:5])
            where += f"; time ranges {shown}{' ...' if len(ranges) > 5 else ''}"
        raise UnreachablePoseError(f"the UR3 cannot reach {where} (no IK branch within reach)")


def _check_ranges(joint_ranges) -> np.ndarray:
    ranges = np.asarray(joint_ranges, dtype=np.float64)
    if ranges.shape != (ur3.N_JOINTS, 2) or not np.isfinite(ranges).all():
        raise KinematicsError(f"joint_ranges must be a finite (6, 2) array of [lower, upper] rad, got {ranges.shape}")
    narrow = np.flatnonzero(ranges[:, 1] - ranges[:, 0] < _TWO_PI)
    if narrow.size:
        j = int(narrow[0])
        raise KinematicsError(
            f"joint_ranges of {ur3.JOINT_NAMES[j]} spans {ranges[j, 1] - ranges[j, 0]:.4g} rad; the solver needs "
            "at least 2π so that every angle has an equivalent within range"
        )
    return ranges


def _into_range(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Shift each angle by multiples of 2π into [lo, hi] (assumes hi − lo ≥ 2π)."""
    q = np.where(q > hi, q - _TWO_PI * np.ceil((q - hi) / _TWO_PI), q)
    return np.where(q < lo, q + _TWO_PI * np.ceil((lo - q) / _TWO_PI), q)


def _resolve_with_q6(T, cand, rows, branches, q6):
    """q2..q4 of the (sample, branch) entries re-solved for a given q6 (q1, q5 kept):
    (K, 3) and the entries' validity (K,)."""
    Ts = T[rows]
    q1, q5 = cand[rows, branches, 0], cand[rows, branches, 4]
    x6, y6, z6 = Ts[:, :3, 0], Ts[:, :3, 1], Ts[:, :3, 2]
    s1, c1 = np.sin(q1), np.cos(q1)
    p4, x4 = _frame4(Ts[:, :3, 3] - D6 * z6, x6, y6, z6, np.sin(q5), np.cos(q5), np.sin(q6), np.cos(q6))
    q2, q3, q4, ok = _planar(p4, _angle_234(x4, s1, c1), s1, c1)
    elbow = branches & 1
    pick = np.arange(rows.size)
    return np.stack([q2[pick, elbow], q3[pick, elbow], q4[pick, elbow]], axis=-1), ok


def _hold_singular_q6(T, cand, valid, singular, q6_seed):
    """Keep q6 through the wrist singularity, per branch: every run of consecutive
    singular samples of a branch takes the q6 of that branch's last non-singular
    sample (else ``q6_seed``, else its own first raw q6), and q2..q4 are re-solved for
    it. Where the held q6 leaves the branch's reach (frame 4's origin moves with q6),
    that sample keeps its raw solution and the rest of the run holds the raw q6 from
    there: a forced jump, returned as a (R, 8) mask. Modifies ``cand`` in place.
    Vectorised over all runs; one pass per forced jump within a run."""
    R = cand.shape[0]
    jumps = np.zeros_like(singular)
    branches, rows = np.nonzero(singular.T)  # branch-major, samples ascending
    if rows.size == 0:
        return jumps
    regular = valid & ~singular
    last = np.where(regular, np.arange(R)[:, None], -1)
    np.maximum.accumulate(last, axis=0, out=last)
    start = np.ones(rows.size, dtype=bool)
    start[1:] = (branches[1:] != branches[:-1]) | (rows[1:] != rows[:-1] + 1)
    run = np.cumsum(start) - 1
    first = np.flatnonzero(start)  # entry index of each run's first sample
    src = last[rows[first], branches[first]]
    raw_q6 = cand[rows, branches, 5].copy()
    seed = np.where(src >= 0, cand[np.maximum(src, 0), branches[first], 5], raw_q6[first] if q6_seed is None else q6_seed)
    q6 = seed[run]
    pending = np.arange(rows.size)
    while pending.size:
        new, ok = _resolve_with_q6(T, cand, rows[pending], branches[pending], q6[pending])
        # the first failure of each run: entries before it are accepted; it keeps its raw
        # solution; the entries after it are solved again holding its raw q6
        fail_runs, fail_at = np.unique(run[pending[~ok]], return_index=True)
        first_fail = np.full(run[-1] + 1, rows.size)
        first_fail[fail_runs] = pending[~ok][fail_at]
        limit = first_fail[run[pending]]
        accept = pending < limit
        entries = pending[accept]
        cand[rows[entries], branches[entries], 1:4] = wrap_angle(new[accept])
        cand[rows[entries], branches[entries], 5] = wrap_angle(q6[entries])
        failed = first_fail[fail_runs]
        jumps[rows[failed], branches[failed]] = True
        pending = pending[pending > limit]
        q6[pending] = raw_q6[first_fail[run[pending]]]
    return jumps


def _carry_branches(cand: np.ndarray, valid: np.ndarray, first: int) -> np.ndarray:
    """Branch per sample by continuity: sample k takes the valid branch b nearest to the
    previous sample's choice a, distance Σ_j wrap(q[k,b,j] − q[k-1,a,j])² (the squared
    joint distance after unwrapping each joint toward the previous value).

    Speculative blocks keep it vectorised: assuming the branch stays ``a`` over a
    block, the distances from ``q[k-1, a]`` to all 8 branches of every sample k in the
    block are one array operation; the block is accepted up to the first sample whose
    nearest branch is not ``a``, where the carry switches and a new (short, then
    doubling) block starts. Exactly the sequential argmin (ties within ``_TIE_RAD2``
    keep the current branch), at ~8×6 operations per sample.
    """
    R = cand.shape[0]
    chosen = np.empty(R, dtype=np.intp)
    chosen[0] = first
    filled = np.where(valid[..., None], cand, 0.0)
    penalty = np.where(valid, 0.0, np.inf)
    a, i, block = first, 0, 64
    while i < R - 1:
        stop = min(R - 1, i + block)
        prev = filled[i:stop, a, :]  # (n, 6): the carried branch at samples i .. stop-1
        d = np.abs(filled[i + 1 : stop + 1] - prev[:, None, :])  # (n, 8, 6) toward samples i+1 .. stop
        np.minimum(d, _TWO_PI - d, out=d)  # |wrap(Δ)| for Δ in (−2π, 2π)
        dist = np.einsum("kbj,kbj->kb", d, d) + penalty[i + 1 : stop + 1]
        best = dist.argmin(axis=-1)
        rows = np.arange(stop - i)
        # switch only for a strictly nearer branch: duplicates (e.g. both wrist bits at
        # q5 = 0, both elbow bits stretched) keep the current label
        moved = np.flatnonzero(dist[rows, a] > dist[rows, best] + _TIE_RAD2)
        if moved.size == 0:
            chosen[i + 1 : stop + 1] = a
            i, block = stop, min(4 * block, 4096)
            continue
        m = int(moved[0])
        chosen[i + 1 : i + 1 + m] = a
        a = int(best[m])
        chosen[i + 1 + m] = a
        i, block = i + 1 + m, 64
    return chosen


def _fit_ranges(path: np.ndarray, lo: np.ndarray, hi: np.ndarray, anchored: bool):
    """Put each joint's continuous path within [lo, hi]: by one 2π·k shift when the
    path fits (only if not ``anchored`` to q_start), else by 2π jumps where it would
    leave the range. Returns the path and the [sample, joint] jumps."""
    wraps = []
    for j in range(path.shape[1]):
        col = path[:, j]
        if col.min() >= lo[j] and col.max() <= hi[j]:
            continue
        if not anchored:
            k_lo = math.ceil((lo[j] - col.min()) / _TWO_PI)
            k_hi = math.floor((hi[j] - col.max()) / _TWO_PI)
            if k_lo <= k_hi:
                path[:, j] = col + _TWO_PI * min(max(0, k_lo), k_hi)
                continue
        values = col.tolist()
        offset = 0.0
        for i, v in enumerate(values):
            shifted = v + offset
            if shifted > hi[j] or shifted < lo[j]:
                step = -_TWO_PI if shifted > hi[j] else _TWO_PI
                while not lo[j] <= shifted <= hi[j]:
                    offset += step
                    shifted += step
                if i:
                    wraps.append((i, j))
            values[i] = shifted
        path[:, j] = values
    return path, np.array(wraps, dtype=np.intp).reshape(-1, 2)


def _rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotations, accurate near 0: ‖Ra − Rb‖_F = 2√2 |sin(θ/2)|."""
    chord = np.linalg.norm(Ra - Rb, axis=(-2, -1)) / (2.0 * math.sqrt(2.0))
    return 2.0 * np.arcsin(np.minimum(chord, 1.0))


def solve_trajectory(
    T,
    q_start=None,
    *,
    joint_ranges=ur3.JOINT_RANGES_RAD,
    wrist_eps: float = WRIST_SINGULAR_EPS,
) -> IKResult:
    """One continuous joint path for the timed flange poses T (N, 4, 4).

    1. :func:`ik_all` once for all samples (vectorised).
    2. Wrist singularity: every run of samples where a branch is flagged singular
       keeps the q6 of that branch's last non-singular sample (or q_start's q6, or
       the run's first raw q6) and q2..q4 are re-solved for it, so that the arm
       absorbs the rotation (q2+q3+q4 + q6 at q5 ≈ 0, q2+q3+q4 − q6 at q5 ≈ π, is what
       the pose fixes). Where holding would take frame 4 out of reach, q6 jumps to
       the raw solution and is held from there (``q6_jumps``).
    3. Branch choice by continuity: the first reachable sample takes the valid branch
       nearest to ``q_start`` or, without it, the one with the best
       :func:`conditioning` (|sin q5|·|sin q3|, ties to the lower index); every later
       reachable sample the valid branch nearest (Σ_j of the squared joint differences
       after unwrapping each joint toward the previous value) to the previous reachable
       sample's choice; exact ties keep the branch. Vectorised in speculative blocks
       (see ``_carry_branches``); the Python loop runs once per block.
    4. Unwrapping: each joint continues from the previous sample (from q_start for the
       first one); without q_start, each joint's path is shifted by one 2π·k (k nearest
       0) if needed to fit ``joint_ranges``; when it cannot fit, it jumps by 2π where
       it would leave its range (recorded in ``range_wraps``).
    5. FK of the result against T, per sample (``position_error_m``,
       ``rotation_error_rad``): the check that nothing is silently wrong.

    Unreachable samples (no valid branch) get NaN joints, branch −1 and
    ``reachable`` False; the path continues across them from the last reachable sample.
    """
    T = _as_transforms(T)
    if T.ndim != 3 or T.shape[0] == 0:
        raise KinematicsError(f"T must be a sequence of flange poses (N, 4, 4) with N ≥ 1, got {T.shape}")
    ranges = _check_ranges(joint_ranges)
    lo, hi = ranges[:, 0], ranges[:, 1]
    if q_start is not None:
        q_start = _as_joints(q_start, "q_start")
        if q_start.shape != (6,):
            raise KinematicsError(f"q_start must have shape (6,), got {q_start.shape}")
        outside = np.flatnonzero((q_start < lo) | (q_start > hi))
        if outside.size:
            j = int(outside[0])
            raise KinematicsError(
                f"q_start {ur3.JOINT_NAMES[j]} = {q_start[j]:.4g} rad is outside its range [{lo[j]:.4g}, {hi[j]:.4g}]"
            )

    N = T.shape[0]
    sol, valid, singular = _ik_core(T, float(wrist_eps))
    reachable = valid.any(axis=1)
    idx = np.flatnonzero(reachable)
    q_out = np.full((N, 6), np.nan)
    branch_out = np.full(N, -1, dtype=np.intp)
    singular_out = np.zeros(N, dtype=bool)
    pos_err = np.full(N, np.nan)
    rot_err = np.full(N, np.nan)
    if idx.size == 0:
        none = np.zeros(0, np.intp)
        return IKResult(q_out, branch_out, reachable, singular_out, none, none, none.reshape(0, 2), pos_err, rot_err,
                        np.zeros(6))

    if idx.size == N:  # everything reachable: no copies (sol is ours to modify)
        Tr, cand, ok, sing = T, sol, valid, singular
    else:
        Tr, cand, ok, sing = T[idx], sol[idx], valid[idx], singular[idx]
    q6_jump = np.zeros_like(sing)
    if sing.any():
        q6_jump = _hold_singular_q6(Tr, cand, ok, sing, None if q_start is None else float(wrap_angle(q_start[5])))

    # branch choice: first sample, then argmin carry
    if q_start is not None:
        d = wrap_angle(cand[0] - q_start)
        first_score = np.where(ok[0], (d * d).sum(axis=1), np.inf)
        b = int(np.argmin(first_score))
    else:
        score = np.where(ok[0], conditioning(np.where(ok[0, :, None], cand[0], 0.0)), -np.inf)
        b = int(np.argmax(score))
    branch = _carry_branches(cand, ok, b)
    path_w = cand[np.arange(idx.size), branch]  # wrapped (R, 6)

    # unwrap: continue every joint from the previous sample (and from q_start)
    start = path_w[0] if q_start is None else path_w[0] + _TWO_PI * np.round((q_start - path_w[0]) / _TWO_PI)
    steps = wrap_angle(np.diff(path_w, axis=0))
    path = start + np.concatenate([np.zeros((1, 6)), np.cumsum(steps, axis=0)])
    path = path_w + _TWO_PI * np.round((path - path_w) / _TWO_PI)  # exact multiples of 2π from the IK values
    path, wraps = _fit_ranges(path, lo, hi, anchored=q_start is not None)

    T_fk = fk(path)
    q_out[idx] = path
    branch_out[idx] = branch
    singular_out[idx] = sing[np.arange(idx.size), branch]
    pos_err[idx] = np.linalg.norm(T_fk[:, :3, 3] - Tr[:, :3, 3], axis=1)
    rot_err[idx] = _rotation_angle(T_fk[:, :3, :3], Tr[:, :3, :3])
    switches = idx[1:][branch[1:] != branch[:-1]]
    if wraps.size:
        wraps[:, 0] = idx[wraps[:, 0]]
    max_step = np.abs(np.diff(path, axis=0)).max(axis=0) if idx.size > 1 else np.zeros(6)
    jumps = idx[q6_jump[np.arange(idx.size), branch]]
    return IKResult(q_out, branch_out, reachable, singular_out, switches, jumps, wraps, pos_err, rot_err, max_step)
