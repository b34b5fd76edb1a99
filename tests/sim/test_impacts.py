"""Impact extraction on synthetic analytic seed trajectories (pure numpy, no MuJoCo)."""

from __future__ import annotations

import numpy as np
import pytest

from percussion_gym.sim.events import BOTTOM, SEED, TOP, WALL, ImpactEvents
from percussion_gym.sim.impacts import (
    BasketGeometry,
    classify_surface,
    extract_impacts,
    quat_rotate,
)

DT = 5e-4
G = np.array([0.0, 0.0, -9.81])
MASS = 1e-4  # 0.1 g seed
GEOM = BasketGeometry(bottom_z_m=0.0, top_z_m=0.12, radius_bottom_m=0.035, radius_top_m=0.03, seed_radius_m=0.002)
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def half_sine(n: int) -> np.ndarray:
    w = np.sin(np.pi * (np.arange(n) + 0.5) / n)
    return w / w.sum()


def trajectory(K: int, v0, kicks=(), anchor=(0, (0.0, 0.0, 0.05))):
    """Seed states under gravity plus contact kicks, semi-implicit Euler like MuJoCo.

    kicks: (first_step, n_steps, Δv vector) — Δv spread as a half sine over steps
    first_step .. first_step + n_steps - 1 (step k goes from state k to k + 1).
    anchor: (state index, position) the trajectory passes through.
    """
    dv = np.tile(G * DT, (K - 1, 1))
    for k, n, vec in kicks:
        dv[k : k + n] += half_sine(n)[:, None] * np.asarray(vec, float)
    vel = np.asarray(v0, float) + np.concatenate([np.zeros((1, 3)), np.cumsum(dv, axis=0)])
    pos = np.concatenate([np.zeros((1, 3)), DT * np.cumsum(vel[1:], axis=0)])
    ka, pa = anchor
    pos += np.asarray(pa, float) - pos[ka]
    return pos, vel


def static_basket(K: int):
    return np.zeros((K, 3)), np.tile(IDENTITY, (K, 1)), np.zeros((K, 3)), np.zeros((K, 3))


def run(t, pos, vel, basket, **kw):
    if pos.ndim == 2:
        pos, vel = pos[:, None], vel[:, None]
    kw.setdefault("seed_mass_kg", MASS)
    return extract_impacts(t, pos, vel, *basket, dt_s=DT, geometry=GEOM, **kw)


def times(K):
    return np.arange(K) * DT


def test_free_fall_has_no_events():
    K = 2000
    pos, vel = trajectory(K, (0.1, -0.05, 0.3))
    ev = run(times(K), pos, vel, static_basket(K))
    assert len(ev) == 0


@pytest.mark.parametrize("n_steps", [3, 4, 6])
def test_bouncing_on_bottom(n_steps):
    """A ball dropped onto the bottom, restitution e, each bounce spread over n steps."""
    e, r = 0.7, GEOM.seed_radius_m
    K = 8000
    z0 = 0.04
    dv = np.tile(G * DT, (K - 1, 1))
    vz, z = 0.0, z0
    expected = []  # (time of contact centre, impulse, incoming speed)
    k = 0
    while k < K - 1 - n_steps:
        if z <= r and vz < 0:
            if -vz < 0.2:  # stop before the bounces chatter (closer than merge_s)
                break
            kick = (1 + e) * -vz
            dv[k : k + n_steps, 2] += half_sine(n_steps) * kick
            expected.append(((k + n_steps / 2) * DT, MASS * kick, -vz))
            for j in range(n_steps):
                vz += dv[k + j, 2]
                z += vz * DT
            k += n_steps
            continue
        vz += dv[k, 2]
        z += vz * DT
        k += 1
    K = k  # states 0..k-1: the last kick is complete
    dv = dv[: K - 1]
    vel = np.concatenate([np.zeros((1, 3)), np.cumsum(dv, axis=0)])
    pos = np.concatenate([np.zeros((1, 3)), DT * np.cumsum(vel[1:], axis=0)]) + np.array([0.01, 0.0, z0])
    assert len(expected) >= 3
    ev = run(times(K), pos, vel, static_basket(K))
    assert len(ev) == len(expected)
    exp_t, exp_j, exp_v = (np.array(c) for c in zip(*expected))
    np.testing.assert_allclose(ev.impulse_ns, exp_j, rtol=0.01)
    assert np.all(np.abs(ev.time_s - exp_t) <= DT)
    np.testing.assert_allclose(ev.normal_speed_m_s, exp_v, rtol=0.01, atol=2 * 9.81 * DT)
    assert np.all(ev.surface == BOTTOM) and np.all(ev.seed == 0)


def moving_basket(t):
    """Basket translating (constant velocity plus gravity-free drift) and spinning."""
    v_b = np.array([0.3, -0.2, 0.1])
    omega = np.array([0.5, 1.0, 3.0])  # rad/s, world frame, constant
    angle = np.linalg.norm(omega) * t
    axis = omega / np.linalg.norm(omega)
    q = np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * axis], axis=1)
    q0 = np.array([np.cos(0.4), np.sin(0.4), 0.0, 0.0])  # initial tilt about x
    qw, qx, qy, qz = q.T
    aw, ax, ay, az = q0
    quat = np.stack(
        [qw * aw - qx * ax - qy * ay - qz * az, qw * ax + qx * aw + qy * az - qz * ay, qw * ay - qx * az + qy * aw + qz * ax, qw * az + qx * ay - qy * ax + qz * aw],
        axis=1,
    )
    pos = np.array([0.2, 0.1, 0.5]) + v_b * t[:, None]
    return pos, quat, np.tile(v_b, (t.size, 1)), np.tile(omega, (t.size, 1))


def hit_in_basket(basket, t, local_point, local_inward, approach=1.0, e=0.5, n_steps=4, kc=200):
    """Seed hitting the basket at ``local_point`` (basket frame) around state ``kc``."""
    bpos, bquat, bvel, bomega = basket
    p_world = bpos[kc] + quat_rotate(bquat[kc], np.asarray(local_point, float))
    n_world = quat_rotate(bquat[kc], np.asarray(local_inward, float) / np.linalg.norm(local_inward))
    k_start = kc - n_steps // 2
    v_point = bvel[k_start] + np.cross(bomega[k_start], p_world - bpos[k_start])
    v_in = v_point - approach * n_world  # at the start of the contact
    v0 = v_in - G * DT * k_start
    kick = (1 + e) * approach * n_world
    pos, vel = trajectory(t.size, v0, [(k_start, n_steps, kick)], anchor=(kc, p_world))
    return pos, vel, MASS * (1 + e) * approach, (k_start + n_steps / 2) * DT


def test_wall_hit_in_moving_rotated_basket():
    K = 400
    t = times(K)
    basket = moving_basket(t)
    z = 0.06
    r = GEOM.radius_at(z) - GEOM.seed_radius_m
    phi = 2.0
    point = (r * np.cos(phi), r * np.sin(phi), z)
    inward = (-np.cos(phi), -np.sin(phi), GEOM.radius_slope)
    pos, vel, j, tc = hit_in_basket(basket, t, point, inward)
    ev = run(t, pos, vel, basket)
    assert len(ev) == 1
    assert ev.surface[0] == WALL
    np.testing.assert_allclose(ev.impulse_ns, j, rtol=0.01)
    assert abs(ev.time_s[0] - tc) <= DT
    np.testing.assert_allclose(ev.normal_speed_m_s, 1.0, rtol=0.02)
    # without basket velocities they are estimated from the pose
    ev2 = run(t, pos, vel, basket[:2])
    np.testing.assert_allclose(ev2.normal_speed_m_s, 1.0, rtol=0.02)
    assert ev2.surface[0] == WALL


def test_body_frame_angular_velocity():
    K = 400
    t = times(K)
    bpos, bquat, bvel, bomega = moving_basket(t)
    z = 0.05
    r = GEOM.radius_at(z) - GEOM.seed_radius_m
    pos, vel, _, _ = hit_in_basket((bpos, bquat, bvel, bomega), t, (r, 0, z), (-1, 0, GEOM.radius_slope))
    omega_body = quat_rotate(bquat, bomega, inverse=True)
    ev = run(t, pos, vel, (bpos, bquat, bvel, omega_body), angular_velocity_frame="body")
    np.testing.assert_allclose(ev.normal_speed_m_s, 1.0, rtol=0.02)


def test_top_hit():
    K = 400
    t = times(K)
    basket = moving_basket(t)
    point = (0.01, -0.005, GEOM.top_z_m - GEOM.seed_radius_m)
    pos, vel, j, _ = hit_in_basket(basket, t, point, (0, 0, -1), approach=0.7)
    ev = run(t, pos, vel, basket)
    assert len(ev) == 1 and ev.surface[0] == TOP
    np.testing.assert_allclose(ev.impulse_ns, j, rtol=0.01)
    np.testing.assert_allclose(ev.normal_speed_m_s, 0.7, rtol=0.02)


def test_seed_seed_collision_in_interior():
    """Two seeds meeting head-on in the middle: both events are 'seed'."""
    K = 400
    t = times(K)
    r = GEOM.seed_radius_m
    kicks_a = [(198, 4, (-1.6, 0, 0))]
    kicks_b = [(198, 4, (1.6, 0, 0))]
    pa, va = trajectory(K, (1.0, 0, 0), kicks_a, anchor=(200, (-r, 0, 0.05)))
    pb, vb = trajectory(K, (-1.0, 0, 0), kicks_b, anchor=(200, (r, 0, 0.05)))
    pos = np.stack([pa, pb], axis=1)
    vel = np.stack([va, vb], axis=1)
    ev = run(t, pos, vel, static_basket(K))
    assert len(ev) == 2
    assert np.all(ev.surface == SEED)
    assert sorted(ev.seed.tolist()) == [0, 1]
    np.testing.assert_allclose(ev.impulse_ns, MASS * 1.6, rtol=0.01)


def test_successive_hits_split_or_merged_by_merge_s():
    K = 400
    t = times(K)
    r = GEOM.seed_radius_m
    # two kicks 4 ms apart near the bottom (think: bounce, then a second tap)
    kicks = [(100, 4, (0, 0, 1.5)), (112, 4, (0, 0, 0.5))]
    pos, vel = trajectory(K, (0, 0, -1.0), kicks, anchor=(102, (0, 0.01, r)))
    pos[:, 2] = np.clip(pos[:, 2], r, None)  # stays at the bottom around the taps
    # the second tap pushes a seed already leaving the bottom (no approach speed): the
    # approach-speed filter is off for this test of the grouping
    ev = run(t, pos, vel, static_basket(K), merge_s=1e-3, min_normal_speed_m_s=0.0)
    assert len(ev) == 2
    np.testing.assert_allclose(ev.impulse_ns, [MASS * 1.5, MASS * 0.5], rtol=0.01)
    assert np.all(ev.surface == BOTTOM)
    merged = run(t, pos, vel, static_basket(K), merge_s=5e-3, min_normal_speed_m_s=0.0)
    assert len(merged) == 1
    np.testing.assert_allclose(merged.impulse_ns, MASS * 2.0, rtol=0.01)


def test_numerical_noise_gives_no_events():
    K, S = 3000, 5
    rng = np.random.default_rng(0)
    pos, vel = trajectory(K, (0.2, 0.1, 0.5))
    vel = np.repeat(vel[:, None], S, axis=1) + rng.normal(scale=1e-6, size=(K, S, 3))
    pos = np.repeat(pos[:, None], S, axis=1)
    ev = run(times(K), pos, vel, static_basket(K))
    assert len(ev) == 0


def test_resting_seed_gives_no_events():
    """A seed lying on the bottom: the support cancels gravity, g·dt per step < threshold."""
    K = 2000
    vel = np.zeros((K, 1, 3))
    pos = np.tile([0.0, 0.0, GEOM.seed_radius_m], (K, 1, 1))
    ev = run(times(K), pos, vel, static_basket(K))
    assert len(ev) == 0


def test_min_impulse_filters_small_hits():
    K = 400
    t = times(K)
    pos, vel = trajectory(K, (0, 0, -0.1), [(200, 4, (0, 0, 0.15))], anchor=(202, (0, 0, GEOM.seed_radius_m)))
    assert len(run(t, pos, vel, static_basket(K))) == 1
    assert len(run(t, pos, vel, static_basket(K), min_impulse_ns=MASS * 0.2)) == 0


def test_events_sorted_across_seeds_and_per_seed_mass():
    K = 600
    t = times(K)
    r = GEOM.seed_radius_m
    a = trajectory(K, (0, 0, -1), [(400, 4, (0, 0, 1.5))], anchor=(402, (0, 0, r)))
    b = trajectory(K, (0, 0, -1), [(100, 4, (0, 0, 1.5))], anchor=(102, (0.01, 0, r)))
    pos = np.stack([a[0], b[0]], axis=1)
    vel = np.stack([a[1], b[1]], axis=1)
    ev = run(t, pos, vel, static_basket(K), seed_mass_kg=np.array([1e-4, 2e-4]))
    assert ev.seed.tolist() == [1, 0]
    assert np.all(np.diff(ev.time_s) > 0)
    np.testing.assert_allclose(ev.impulse_ns, [2e-4 * 1.5, 1e-4 * 1.5], rtol=0.01)


def test_empty_inputs():
    K = 10
    basket = static_basket(K)
    ev = run(times(K), np.zeros((K, 0, 3)), np.zeros((K, 0, 3)), basket)
    assert isinstance(ev, ImpactEvents) and len(ev) == 0
    ev = extract_impacts(np.zeros(0), np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 4)), dt_s=DT, seed_mass_kg=MASS, geometry=GEOM)
    assert len(ev) == 0
    ev = run(times(1), np.zeros((1, 2, 3)), np.zeros((1, 2, 3)), static_basket(1))
    assert len(ev) == 0


@pytest.mark.parametrize(
    "change, match",
    [
        ({"seed_pos_m": np.zeros((10, 2))}, "seed_pos_m"),
        ({"seed_vel_m_s": np.zeros((10, 3, 3))}, "seed_vel_m_s"),
        ({"basket_pos_m": np.zeros((9, 3))}, "basket_pos_m"),
        ({"basket_quat_wxyz": np.zeros((10, 3))}, "basket_quat_wxyz"),
        ({"basket_vel_m_s": np.zeros((10, 4))}, "basket_vel_m_s"),
        ({"t_s": np.zeros((10, 1))}, "t_s"),
        ({"seed_mass_kg": np.ones(3)}, "seed_mass_kg"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"angular_velocity_frame": "local"}, "angular_velocity_frame"),
    ],
)
def test_bad_shapes(change, match):
    K, S = 10, 2
    args = {
        "t_s": times(K),
        "seed_pos_m": np.zeros((K, S, 3)),
        "seed_vel_m_s": np.zeros((K, S, 3)),
        "basket_pos_m": np.zeros((K, 3)),
        "basket_quat_wxyz": np.tile(IDENTITY, (K, 1)),
        "dt_s": DT,
        "seed_mass_kg": MASS,
        "geometry": GEOM,
    }
    args.update(change)
    with pytest.raises(ValueError, match=match):
        extract_impacts(**args)


def test_bad_geometry():
    with pytest.raises(ValueError, match="top_z_m"):
        BasketGeometry(0.1, 0.0, 0.03, 0.03, 0.002)


def test_classify_corner_and_direction():
    """At the bottom edge the impulse direction picks the surface; an impulse pushing
    the seed towards a nearby wall cannot come from that wall."""
    r = GEOM.seed_radius_m
    x = GEOM.radius_bottom_m - r
    p = np.array([[x, 0, r], [x, 0, r], [x, 0, 0.06], [0, 0, 0.06]])
    n = np.array([[0, 0, 1.0], [-1.0, 0, 0], [1.0, 0, 0], [0, 0, 1.0]])
    assert classify_surface(p, n, GEOM).tolist() == [BOTTOM, WALL, SEED, SEED]


def test_slow_approach_is_contact_not_a_hit():
    """A seed arriving at 0.1 m/s is a hit; at 0.03 m/s (sliding/settling) it is dropped
    by the default approach-speed filter, and kept when the filter is off."""
    K = 400
    t = times(K)
    for v_in, expected in ((0.1, 1), (0.03, 0)):
        v0 = -v_in + 9.81 * 199 * DT  # falling at v_in when the contact starts (state 199)
        pos, vel = trajectory(K, (0, 0, v0), [(200, 4, (0, 0, 1.5 * v_in))], anchor=(202, (0, 0, GEOM.seed_radius_m)))
        events = run(t, pos, vel, static_basket(K))
        assert len(events) == expected, v_in
        assert len(run(t, pos, vel, static_basket(K), min_normal_speed_m_s=0.0)) == 1


def test_resting_seed_at_a_1_ms_step_gives_no_events():
    """g·dt = 9.8 mm/s at 1 ms: the default threshold scales with the step."""
    dt = 1e-3
    K = 1000
    vel = np.zeros((K, 1, 3))
    pos = np.tile([0.0, 0.0, GEOM.seed_radius_m], (K, 1, 1))
    vel[:, 0, 2] = 1e-4 * np.sin(np.arange(K))  # solver jitter
    events = extract_impacts(np.arange(K) * dt, pos, vel, *static_basket(K), dt_s=dt, geometry=GEOM, seed_mass_kg=MASS,
                             min_normal_speed_m_s=0.0)
    assert len(events) == 0


def test_events_since_keeps_the_later_events_with_all_fields():
    ev = ImpactEvents(np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.6, 0.7]),
                      np.array([WALL, BOTTOM, SEED]), np.array([0, 1, 2]))
    later = ev.since(0.2)
    assert np.allclose(later.time_s, [0.2, 0.3]) and np.allclose(later.impulse_ns, [2.0, 3.0])
    assert list(later.surface) == [BOTTOM, SEED] and list(later.seed) == [1, 2]
    assert len(ev.since(1.0)) == 0
