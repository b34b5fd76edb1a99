import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.trajectory.rotations import (
    from_relative_rotvec,
    geodesic_angle,
    reference_rotation,
    relative_rotvec,
    unwrap_rotvec,
)


def test_unwrap_follows_many_turns_about_a_moving_axis():
    t = np.linspace(0, 10, 3001)
    axis = np.stack([np.cos(0.1 * t), np.sin(0.1 * t), np.full_like(t, 0.3)], axis=1)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    true = axis * (2 * np.pi * 1.3 * t)[:, None]  # 13 full turns: n reaches 13, not only ±1
    raw = Rotation.from_rotvec(true).as_rotvec()
    assert np.abs(raw).max() <= np.pi + 1e-9
    unwrapped = unwrap_rotvec(raw)
    assert np.abs(unwrapped[:-1] - true[:-1]).max() < 1e-9
    # the last sample is exactly the identity: its axis is taken from its neighbour
    assert np.linalg.norm(unwrapped[-1] - true[-1]) < 0.03
    assert np.allclose(Rotation.from_rotvec(unwrapped).as_matrix(), Rotation.from_rotvec(raw).as_matrix())


def test_unwrap_leaves_small_rotations_alone_and_passes_through_identity():
    t = np.linspace(0, 6, 2000)
    small = np.stack([0.4 * np.sin(t), 0.2 * np.cos(3 * t) * 0.01, 0 * t], axis=1)
    assert np.array_equal(unwrap_rotvec(small), small)
    # out to 3.5π and back, passing the 2π shell (raw vectors through the identity)
    # twice: starting in the principal range, the unwrapped path is the true one
    x = -0.5 * np.pi + 4 * np.pi * np.sin(np.linspace(0, np.pi, 6001))
    sweep = np.stack([x, np.full_like(x, 0.05), np.zeros_like(x)], axis=1)
    unwrapped = unwrap_rotvec(Rotation.from_rotvec(sweep).as_rotvec())
    assert np.abs(unwrapped - sweep).max() < 1e-9


def test_relative_vectors_round_trip_and_geodesic_angle():
    rng = np.random.default_rng(3)
    rotations = Rotation.from_rotvec(rng.normal(0, 0.3, (50, 3))) * Rotation.from_rotvec([0.5, 1.0, -2.0])
    reference = reference_rotation(rotations)
    vectors = relative_rotvec(rotations, reference)
    assert np.linalg.norm(vectors, axis=1).max() < 1.5  # small around the mean
    assert geodesic_angle(from_relative_rotvec(vectors, reference), rotations).max() < 1e-12
    angle = geodesic_angle(Rotation.from_rotvec([[0, 0, 0.3]]), Rotation.identity(1))
    assert np.allclose(angle, 0.3)
