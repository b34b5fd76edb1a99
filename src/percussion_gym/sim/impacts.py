"""Impact extraction from recorded seed states (vectorised numpy, no loop over steps).

A seed in free flight changes velocity only by gravity, ``v[k+1] - v[k] = g·dt``. Whatever
is left over, ``Δv[k] = v[k+1] - v[k] - g·dt`` for the physics step ``k`` (from state ``k``
to state ``k + 1``), was done by a contact. MuJoCo's soft contacts spread a collision over
a few steps, so the extraction groups steps into impacts:

1. **active steps**: ``|Δv[k]| > step_dv_m_s`` (default max(0.01 m/s, 2·g·dt)). A seed
   resting on the bottom gets ``g·dt`` (4.9 mm/s at 0.5 ms) per step and stays below it. The
   mask is widened by one step on each side so that the soft ramps of a contact (below
   the threshold) still count towards its impulse; free-flight steps add ~0.
2. **grouping**, per seed: consecutive active steps form one impact; two runs of the
   same seed separated by a gap of inactive steps shorter than ``merge_s`` (default
   1 ms) are merged (the gap is counted after the widening of step 1). Done on the
   flattened ``(S, K-1)`` mask: a new group starts where
   the seed changes or the gap ``(k_i - k_{i-1} - 1)·dt`` reaches ``merge_s``; group ids
   are the ``cumsum`` of those starts and sums are ``np.bincount`` over them.
3. per impact:

   * ``impulse_ns = m·|ΣΔv|`` over the group (N·s); groups below ``min_impulse_ns``
     (default ``m·step_dv_m_s``) are dropped;
   * ``time_s``: the ``|Δv|``-weighted mean of the step mid-times ``(t[k] + t[k+1]) / 2``;
   * contact normal ``n = ΣΔv / |ΣΔv|`` (exact for frictionless contacts; with friction
     it leans towards the sliding direction);
   * ``normal_speed_m_s = max(0, -(v_seed - v_basket_point)·n)`` at the state before the
     group, where ``v_basket_point = v_basket + ω × (p_seed - p_basket)`` is the velocity
     of the basket's material point under the seed. For seed–seed impacts the partner's
     velocity is not known; this is still the speed relative to the basket along ``n``;
   * ``surface``: from the seed's position in the basket frame at the state nearest
     ``time_s``, see :func:`classify_surface`;
   * impacts approaching slower than ``min_normal_speed_m_s`` (default 0.05 m/s) are
     dropped: resting and sliding contact, not hits. Measured on builtin:tilt (8 s):
     they are 63 % of the groups and 50 % of the impulse; dropping them leaves the
     rhythm between two renders at 0.90 and raises their timbre agreement 0.92 → 0.95.

Conventions: positions and velocities in the world frame; the basket pose is its body
frame (origin at the centre of the bottom, z along the axis) given as world position and
unit quaternion **w x y z** (MuJoCo's ``xquat``), rotating basket-frame vectors to world.
Its angular velocity is in the world frame unless ``angular_velocity_frame="body"``
(a MuJoCo free joint's ``qvel[3:6]`` is in the body frame). Without basket velocities they
are estimated from the pose by finite differences (``np.gradient``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from percussion_gym.sim.events import BOTTOM, SEED, TOP, WALL, ImpactEvents

STEP_DV_M_S = 0.01  # smallest per-step velocity change (beyond gravity) that starts an impact
# ... and at least this many steps of gravity: a seed resting on a surface gets g·dt per
# step from its contact, which must stay below the threshold at any timestep
STEP_DV_GRAVITY_STEPS = 2.0
# impacts approaching slower than this are resting or sliding contact, not hits: on tilt
# they are 63 % of the groups and 50 % of the impulse, and leave the rhythm unchanged
MIN_NORMAL_SPEED_M_S = 0.05


@dataclass(frozen=True)
class BasketGeometry:
    """The inside of the basket: a slightly conical cylinder in the basket frame.

    bottom_z_m, top_z_m: heights of the inner bottom and of the inner top (lid), m
    radius_bottom_m, radius_top_m: inner radius at the bottom and at the top, m
      (linear in between)
    seed_radius_m: radius of a seed (sphere), m
    """

    bottom_z_m: float
    top_z_m: float
    radius_bottom_m: float
    radius_top_m: float
    seed_radius_m: float

    def __post_init__(self) -> None:
        if not self.top_z_m > self.bottom_z_m:
            raise ValueError(f"BasketGeometry: top_z_m ({self.top_z_m}) must exceed bottom_z_m ({self.bottom_z_m})")
        if min(self.radius_bottom_m, self.radius_top_m) <= 0 or self.seed_radius_m <= 0:
            raise ValueError("BasketGeometry: radii and seed_radius_m must be positive")

    def radius_at(self, z_m: np.ndarray) -> np.ndarray:
        """Inner radius at height ``z_m`` (basket frame)."""
        return self.radius_bottom_m + self.radius_slope * (np.asarray(z_m) - self.bottom_z_m)

    @property
    def radius_slope(self) -> float:
        """dr/dz of the wall."""
        return (self.radius_top_m - self.radius_bottom_m) / (self.top_z_m - self.bottom_z_m)


def quat_rotate(q_wxyz: np.ndarray, v: np.ndarray, inverse: bool = False) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q_wxyz`` (..., 4); ``inverse``
    applies the conjugate (world → body for a body→world quaternion)."""
    q = np.asarray(q_wxyz, dtype=float)
    w = q[..., :1]
    u = q[..., 1:] * (-1.0 if inverse else 1.0)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def classify_surface(
    pos_basket_m: np.ndarray, normal_basket: np.ndarray, geometry: BasketGeometry, tol_m: float | None = None
) -> np.ndarray:
    """Surface code (events.WALL/BOTTOM/TOP/SEED) of impacts from the seed centre
    ``pos_basket_m`` (E, 3) and the unit impulse direction ``normal_basket`` (E, 3), both in
    the basket frame.

    A surface is a candidate when the seed centre is within ``seed_radius + tol`` of it
    (``tol_m`` defaults to half a seed radius, which covers soft-contact penetration and
    the seed's travel during the contact):

    * bottom: ``z < bottom_z + seed_radius + tol``
    * top: ``z > top_z - seed_radius - tol``
    * wall: ``sqrt(x² + y²) > r(z) - seed_radius - tol``

    and the impulse pushes the seed away from it (``n · inward_normal > 0``). Among
    candidates (a corner has two) the one whose inward normal is best aligned with ``n``
    wins; with none the impact is in the interior and must be with another seed.
    """
    g = geometry
    tol = 0.5 * g.seed_radius_m if tol_m is None else float(tol_m)
    p = np.asarray(pos_basket_m, dtype=float)
    n = np.asarray(normal_basket, dtype=float)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    rho = np.hypot(x, y)
    reach = g.seed_radius_m + tol
    near = np.stack([rho > g.radius_at(z) - reach, z < g.bottom_z_m + reach, z > g.top_z_m - reach], axis=1)
    safe_rho = np.where(rho > 0, rho, 1.0)
    wall_in = np.stack([-x / safe_rho, -y / safe_rho, np.full_like(x, g.radius_slope)], axis=1)
    wall_in /= np.linalg.norm(wall_in, axis=1, keepdims=True)
    score = np.stack([np.einsum("ij,ij->i", n, wall_in), n[:, 2], -n[:, 2]], axis=1)  # columns: WALL, BOTTOM, TOP
    score = np.where(near & (score > 0), score, -np.inf)
    best = np.argmax(score, axis=1)
    surface = np.array([WALL, BOTTOM, TOP])[best]
    return np.where(np.isfinite(score.max(axis=1)), surface, SEED).astype(int)


def _check(name: str, a, shape: tuple) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.shape != shape:
        raise ValueError(f"extract_impacts: {name} must have shape {shape}, got {a.shape}")
    return a


def extract_impacts(
    t_s: np.ndarray,
    seed_pos_m: np.ndarray,
    seed_vel_m_s: np.ndarray,
    basket_pos_m: np.ndarray,
    basket_quat_wxyz: np.ndarray,
    basket_vel_m_s: np.ndarray | None = None,
    basket_ang_vel_rad_s: np.ndarray | None = None,
    *,
    dt_s: float,
    seed_mass_kg: float | np.ndarray,
    geometry: BasketGeometry,
    gravity_m_s2=(0.0, 0.0, -9.81),
    step_dv_m_s: float | None = None,
    min_impulse_ns: float | None = None,
    min_normal_speed_m_s: float = MIN_NORMAL_SPEED_M_S,
    merge_s: float = 1e-3,
    tol_m: float | None = None,
    angular_velocity_frame: str = "world",
) -> ImpactEvents:
    """Impacts of S seeds from K recorded physics states (see the module docstring).

    t_s: (K,) times of the states, s; seed_pos_m, seed_vel_m_s: (K, S, 3) world;
    basket_pos_m: (K, 3) world; basket_quat_wxyz: (K, 4) basket→world, w x y z;
    basket_vel_m_s: (K, 3) world linear velocity of the basket origin;
    basket_ang_vel_rad_s: (K, 3) angular velocity (frame: ``angular_velocity_frame``);
    dt_s: physics step; seed_mass_kg: scalar or (S,).
    Returns events sorted by time.
    """
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"extract_impacts: t_s must be 1-D (K,), got shape {t.shape}")
    K = t.shape[0]
    pos = np.asarray(seed_pos_m, dtype=float)
    if pos.ndim != 3 or pos.shape[0] != K or pos.shape[2] != 3:
        raise ValueError(f"extract_impacts: seed_pos_m must have shape (K={K}, S, 3), got {pos.shape}")
    S = pos.shape[1]
    vel = _check("seed_vel_m_s", seed_vel_m_s, (K, S, 3))
    bpos = _check("basket_pos_m", basket_pos_m, (K, 3))
    bquat = _check("basket_quat_wxyz", basket_quat_wxyz, (K, 4))
    if not dt_s > 0:
        raise ValueError(f"extract_impacts: dt_s must be positive, got {dt_s}")
    if angular_velocity_frame not in ("world", "body"):
        raise ValueError(f"extract_impacts: angular_velocity_frame must be 'world' or 'body', got {angular_velocity_frame!r}")
    if np.ndim(seed_mass_kg) == 0:
        mass = np.broadcast_to(np.asarray(seed_mass_kg, dtype=float), (S,))
    else:
        mass = _check("seed_mass_kg", seed_mass_kg, (S,))
    if S and np.any(mass <= 0):
        raise ValueError("extract_impacts: seed_mass_kg must be positive")
    gvec = _check("gravity_m_s2", gravity_m_s2, (3,))
    if basket_vel_m_s is not None:
        basket_vel_m_s = _check("basket_vel_m_s", basket_vel_m_s, (K, 3))
    if basket_ang_vel_rad_s is not None:
        basket_ang_vel_rad_s = _check("basket_ang_vel_rad_s", basket_ang_vel_rad_s, (K, 3))
    if K < 2 or S == 0:
        return ImpactEvents.empty()
    if step_dv_m_s is None:
        step_dv_m_s = max(STEP_DV_M_S, STEP_DV_GRAVITY_STEPS * float(np.linalg.norm(gvec)) * dt_s)
    bquat = bquat / np.linalg.norm(bquat, axis=1, keepdims=True)

    # 1. velocity change beyond gravity per step and active-step mask, (K-1, S)
    dv = vel[1:] - vel[:-1] - gvec * dt_s
    mag = np.sqrt(np.einsum("ksc,ksc->ks", dv, dv))
    active = mag > step_dv_m_s
    widened = active.copy()
    widened[1:] |= active[:-1]
    widened[:-1] |= active[1:]

    # 2. group per seed on the flattened (S, K-1) mask
    flat = np.flatnonzero(widened.T)
    if flat.size == 0:
        return ImpactEvents.empty()
    seed_i, k_i = np.divmod(flat, K - 1)
    gap_steps = int(np.ceil(merge_s / dt_s - 1e-9))  # merge when (gap steps)·dt < merge_s
    new = np.ones(flat.size, dtype=bool)
    new[1:] = (seed_i[1:] != seed_i[:-1]) | (k_i[1:] - k_i[:-1] - 1 >= max(gap_steps, 1))
    group = np.cumsum(new) - 1
    n_groups = int(group[-1]) + 1
    starts = np.flatnonzero(new)

    dv_a = dv[k_i, seed_i]
    w = mag[k_i, seed_i]
    sum_dv = np.stack([np.bincount(group, weights=dv_a[:, c], minlength=n_groups) for c in range(3)], axis=1)
    w_sum = np.bincount(group, weights=w, minlength=n_groups)
    t_mid = 0.5 * (t[:-1] + t[1:])
    with np.errstate(invalid="ignore", divide="ignore"):
        time = np.bincount(group, weights=w * t_mid[k_i], minlength=n_groups) / w_sum
        k_mean = np.bincount(group, weights=w * (k_i + 0.5), minlength=n_groups) / w_sum
    seed_e = seed_i[starts]
    k0 = k_i[starts]  # state before the group
    dv_norm = np.linalg.norm(sum_dv, axis=1)
    impulse = mass[seed_e] * dv_norm

    min_imp = mass[seed_e] * step_dv_m_s if min_impulse_ns is None else float(min_impulse_ns)
    keep = (impulse >= min_imp) & (dv_norm > 0)
    seed_e, k0, sum_dv, dv_norm, impulse, time, k_mean = (a[keep] for a in (seed_e, k0, sum_dv, dv_norm, impulse, time, k_mean))
    if seed_e.size == 0:
        return ImpactEvents.empty()
    n = sum_dv / dv_norm[:, None]

    # 3a. normal speed relative to the basket before the group
    if basket_vel_m_s is None:
        basket_vel_m_s = np.gradient(bpos, t, axis=0)
    if basket_ang_vel_rad_s is None:
        qdot = np.gradient(bquat, t, axis=0)
        conj = bquat * np.array([1.0, -1.0, -1.0, -1.0])
        omega = 2.0 * _quat_mul(qdot, conj)[:, 1:]  # world frame
    elif angular_velocity_frame == "body":
        omega = quat_rotate(bquat, basket_ang_vel_rad_s)
    else:
        omega = basket_ang_vel_rad_s
    p0 = pos[k0, seed_e]
    v_point = basket_vel_m_s[k0] + np.cross(omega[k0], p0 - bpos[k0])
    v_rel = vel[k0, seed_e] - v_point
    normal_speed = np.maximum(0.0, -np.einsum("ij,ij->i", v_rel, n))
    fast = normal_speed >= min_normal_speed_m_s
    seed_e, k0, n, impulse, time, k_mean, normal_speed = (a[fast] for a in (seed_e, k0, n, impulse, time, k_mean, normal_speed))

    # 3b. surface from the position in the basket frame at the state nearest the impact
    kc = np.clip(np.rint(k_mean).astype(int), 0, K - 1)
    p_local = quat_rotate(bquat[kc], pos[kc, seed_e] - bpos[kc], inverse=True)
    n_local = quat_rotate(bquat[kc], n, inverse=True)
    surface = classify_surface(p_local, n_local, geometry, tol_m)

    order = np.argsort(time, kind="stable")
    return ImpactEvents(time[order], impulse[order], normal_speed[order], surface[order], seed_e[order].astype(int))


def basket_geometry(model) -> BasketGeometry:
    """The :class:`BasketGeometry` of a composed scene (see ``sim.scene``)."""
    from percussion_gym.sim.scene import scene_info

    info = scene_info(model)
    return BasketGeometry(
        bottom_z_m=info.floor_z_m,
        top_z_m=info.ceiling_z_m,
        radius_bottom_m=info.inner_radius_bottom_m,
        radius_top_m=info.inner_radius_top_m,
        seed_radius_m=info.seed_radius_m,
    )


def impacts_of_window(model, record, **options) -> ImpactEvents:
    """Impacts in one simulated window (a ``runner.WindowRecord``) of ``model``.
    Seed masses and the basket geometry come from the model; the record's basket
    velocities are world-frame sensor readings. ``options`` pass to
    :func:`extract_impacts` (thresholds, merge window)."""
    from percussion_gym.sim.scene import scene_info

    info = scene_info(model)
    return extract_impacts(
        record.t_s,
        record.seed_pos_m,
        record.seed_vel_m_s,
        record.basket_pos_m,
        record.basket_quat_wxyz,
        record.basket_linvel_m_s,
        record.basket_angvel_rad_s,
        dt_s=record.dt_s,
        seed_mass_kg=model.body_mass[info.seed_body],
        geometry=basket_geometry(model),
        gravity_m_s2=tuple(model.opt.gravity),
        **options,
    )


def simulate_impacts(model, rng: np.random.Generator, t_s: np.ndarray, *, poses=None, q_ref=None):
    """One simulated take of ``model`` from a fresh seed state drawn from ``rng``: the free
    caxixi carried along ``poses`` (N, 7) or the UR3 playing ``q_ref`` (N, 6) at times
    ``t_s`` (from 0), and its impacts: (``runner.WindowRecord``, :class:`ImpactEvents`)."""
    from percussion_gym.sim.runner import ShakerSim

    sim = ShakerSim(model)
    if poses is not None:
        sim.reset(rng, start_pose=poses[0])
        record = sim.run_window(t_s, poses=poses)
    else:
        sim.reset(rng, start_q=q_ref[0])
        record = sim.run_window(t_s, q_ref=q_ref)
    return record, impacts_of_window(model, record)
