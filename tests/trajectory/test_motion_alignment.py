"""Time alignment of performances (trajectory/motion_alignment.py).

Warped copies of a synthetic ground truth, with a known smooth monotone warp
t_ref = w(t_demo) = (1 + a) t + A sin(2π t / P + φ) − A sin φ and mocap-like noise
(1 mm, 0.5° RMS), must be mapped back onto the truth's clock. Measured when written:
warp-recovery RMS 2–5 ms over eight random warps (unaligned 140–430 ms; a uniform
stretch, which removes the tempo change only, 110–180 ms).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import AudioClip, Demonstration
from percussion_gym.demo.interpolation import interpolate_rotations, interpolate_vectors
from percussion_gym.demo.synthetic import perform
from percussion_gym.errors import TrajectoryError
from percussion_gym.trajectory.motion_alignment import (
    TimeMap,
    align_to_reference,
    dtw_time_map,
    retime,
)

RATE_HZ = 300.0
POSITION_NOISE_M = 1e-3  # RMS error vector length
ORIENTATION_NOISE_RAD = np.deg2rad(0.5)  # RMS geodesic error
WARP_RMS_LIMIT_S = 0.010  # measured 2–5 ms; unaligned is > 100 ms


@pytest.fixture(scope="module")
def samba0():
    return perform("samba", 0)


@pytest.fixture(scope="module")
def truth(samba0) -> Demonstration:
    return samba0.truth


def make_warp(tempo: float, amplitude_s: float = 0.15, period_s: float = 13.0, phase: float = 0.0):
    def w(t):
        return (1.0 + tempo) * np.asarray(t) + amplitude_s * (np.sin(2 * np.pi * np.asarray(t) / period_s + phase) - np.sin(phase))

    return w


def warped_copy(truth: Demonstration, w, seed: int, missing_ranges=()) -> Demonstration:
    """``truth`` played on the clock t_demo with t_ref = w(t_demo), plus mocap noise."""
    end = brentq(lambda t: w(t) - truth.duration_s, 0.5 * truth.duration_s, 2.0 * truth.duration_s)
    t = np.arange(int(np.floor(end * RATE_HZ)) + 1) / RATE_HZ
    t_ref = np.minimum(w(t), truth.duration_s)
    position = interpolate_vectors(truth.t, truth.position, t_ref, "cubic")
    rotation = interpolate_rotations(truth.t, truth.rotation, t_ref, "slerp")
    rng = np.random.default_rng(seed)
    position = position + rng.normal(0.0, POSITION_NOISE_M / np.sqrt(3), position.shape)
    rotation = rotation * Rotation.from_rotvec(rng.normal(0.0, ORIENTATION_NOISE_RAD / np.sqrt(3), position.shape))
    missing = np.zeros(t.size, dtype=bool)
    for a, b in missing_ranges:
        missing[(t >= a) & (t <= b)] = True
    quat = rotation.as_quat()
    position[missing] = np.nan
    quat[missing] = np.nan
    return Demonstration(t, position, quat, missing=missing, name=f"warped/{seed}")


def rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def position_rmse(demo: Demonstration, reference: Demonstration) -> float:
    """RMS position distance at the reference's valid sample times inside ``demo``'s span,
    both on the same clock (``demo`` linearly interpolated)."""
    ok = demo.valid
    t = reference.t[reference.valid]
    t = t[(t >= demo.t[ok][0]) & (t <= demo.t[ok][-1])]
    p = np.stack([np.interp(t, demo.t[ok], demo.position[ok, k]) for k in range(3)], axis=1)
    q = np.stack([np.interp(t, reference.t[reference.valid], reference.position[reference.valid, k]) for k in range(3)], axis=1)
    return rms(np.linalg.norm(p - q, axis=1))


WARPS = [
    {"tempo": 0.02, "phase": 0.0},
    {"tempo": -0.015, "phase": 1.0},
    {"tempo": 0.01, "amplitude_s": 0.2, "period_s": 9.0, "phase": 2.5},
]


# ------------------------------------------------------------------ TimeMap
def test_time_map_evaluates_inverts_and_extrapolates():
    m = TimeMap(np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0, 3.0]))
    t = np.array([-1.0, 0.0, 0.5, 1.0, 2.0, 3.0, 5.0])
    np.testing.assert_allclose(m(t), [-2.0, 0.0, 1.0, 2.0, 2.5, 3.0, 4.0])
    np.testing.assert_allclose(m.inverse(m(t)), t)
    assert m.max_shift_s == pytest.approx(1.0)
    assert m.time_scale == pytest.approx(1.0)
    assert m.max_deviation_s == pytest.approx(1.0)
    assert float(m(0.5)) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        m.t_ref_s[0] = 1.0  # read-only knots


@pytest.mark.parametrize(
    "t_demo, t_ref",
    [([0.0, 1.0, 1.0], [0.0, 1.0, 2.0]), ([0.0, 1.0], [0.0, 1.0, 2.0]), ([0.0], [0.0]), ([0.0, np.nan], [0.0, 1.0]),
     ([0.0, 1.0], [1.0, 0.5])],
)
def test_time_map_rejects_bad_knots(t_demo, t_ref):
    with pytest.raises(TrajectoryError):
        TimeMap(np.array(t_demo), np.array(t_ref))


# ------------------------------------------------------------------ warp recovery
@pytest.mark.parametrize("k", range(len(WARPS)))
def test_recovers_known_warp(truth, k):
    w = make_warp(**WARPS[k])
    demo = warped_copy(truth, w, seed=k)
    m = dtw_time_map(demo, truth)
    error = rms(m(demo.t) - w(demo.t))
    unaligned = rms(demo.t - w(demo.t))
    stretched = rms(demo.t * truth.duration_s / demo.duration_s - w(demo.t))  # tempo change removed only
    assert unaligned > 0.1 and stretched > 0.08  # the test means something
    assert error < WARP_RMS_LIMIT_S, f"warp RMS error {1e3 * error:.1f} ms"
    # strictly increasing knots and values on a dense grid, inverse consistent
    assert np.all(np.diff(m.t_demo_s) > 0) and np.all(np.diff(m.t_ref_s) > 0)
    dense = np.linspace(-1.0, demo.duration_s + 1.0, 20001)
    assert np.all(np.diff(m(dense)) > 0)
    np.testing.assert_allclose(m.inverse(m(dense)), dense, atol=1e-9)
    assert m(0.0) == pytest.approx(0.0, abs=1e-12)


def test_identity_gives_zero_shift(samba0):
    measured, truth = samba0.measured, samba0.truth
    same = dtw_time_map(measured, measured)
    assert same.max_shift_s < 1e-9
    # the same performance measured (independent noise, occlusions) vs its truth
    m = dtw_time_map(measured, truth)
    assert rms(m(measured.t) - measured.t) < 0.004
    assert m.max_shift_s < 0.02


def test_pinned_ends_and_smoothing_options(truth):
    w = make_warp(**WARPS[0])
    demo = warped_copy(truth, w, seed=10)
    pinned = dtw_time_map(demo, truth, open_end=False)
    assert pinned(demo.duration_s) == pytest.approx(truth.duration_s, abs=1e-9)
    for kwargs in ({"smoothing_s": 0.0}, {"features": "velocity"}, {"features": "pose"}, {"rotation_weight": 0.0},
                   {"step_penalty": 0.0}, {"feature_rate_hz": 100.0, "band_s": 0.5}):
        m = dtw_time_map(demo, truth, **kwargs)
        assert np.all(np.diff(m.t_ref_s) > 0)
        assert rms(m(demo.t) - w(demo.t)) < 2 * WARP_RMS_LIMIT_S, kwargs


def test_missing_samples_do_not_break_it(truth):
    w = make_warp(**WARPS[1])
    gaps = [(0.0, 0.1), (3.0, 3.03), (6.5, 6.7), (11.0, 11.4), (15.2, 15.22)]  # start, short, long, very long
    demo = warped_copy(truth, w, seed=3, missing_ranges=gaps)
    assert demo.missing.sum() > 0.7 * RATE_HZ
    reference = perform("samba", 0).measured  # has its own occlusions
    m = dtw_time_map(demo, reference)
    error = rms(m(demo.t) - w(demo.t))
    assert error < WARP_RMS_LIMIT_S, f"warp RMS error {1e3 * error:.1f} ms with gaps"
    assert np.all(np.diff(m.t_ref_s) > 0)
    (aligned,) = align_to_reference([demo], reference)
    kept = demo.n_samples - aligned.metadata["alignment"]["samples_trimmed"]
    assert aligned.missing.sum() == demo.missing[:kept].sum()


# ------------------------------------------------------------------ align_to_reference
def test_align_to_reference_matches_poses(samba0):
    truth, reference = samba0.truth, samba0.measured
    w = make_warp(**WARPS[2])
    demo = warped_copy(truth, w, seed=7)
    demo = demo.replace(streams={"hand": (demo.position + 0.1, demo.quat_xyzw)},
                        audio=AudioClip(np.zeros(1000), 1000.0))
    aligned, same = align_to_reference([demo, reference], reference, band_s=0.8)
    before, after = position_rmse(demo, reference), position_rmse(aligned, reference)
    assert before > 0.015  # mm-scale strokes at the wrong time: ~20 mm
    assert after < 0.003 and after < 0.15 * before, f"position RMSE {1e3 * before:.1f} -> {1e3 * after:.1f} mm"
    # on the reference clock, trimmed to its span, strictly increasing
    assert aligned.t[0] == 0.0 and aligned.t[-1] <= reference.duration_s
    assert aligned.duration_s > reference.duration_s - 0.1
    assert np.all(np.diff(aligned.t) > 0)
    assert aligned.time_offset_s == reference.time_offset_s
    np.testing.assert_allclose(aligned.t, dtw_time_map(demo, reference, band_s=0.8)(demo.t)[: aligned.n_samples])
    np.testing.assert_array_equal(aligned.position[aligned.valid], demo.position[: aligned.n_samples][aligned.valid])
    np.testing.assert_array_equal(aligned.streams["hand"].position, demo.streams["hand"].position[: aligned.n_samples])
    info = aligned.metadata["alignment"]
    assert info["band_s"] == 0.8 and info["features"] == "both" and info["reference"] == reference.name
    assert info["max_shift_s"] > 0.1 and info["audio_dropped"] is True and aligned.audio is None
    assert 0.05 < info["max_deviation_s"] < 0.3  # the sinusoid's 0.2 s
    # the reference itself: identity
    np.testing.assert_array_equal(same.t, reference.t)
    assert same.metadata["alignment"]["max_shift_s"] == 0.0


def test_retime_trims_to_reference_span(truth):
    w = make_warp(tempo=-0.03, amplitude_s=0.0)  # a slower demo: it ends after the reference
    demo = warped_copy(truth, w, seed=4)
    m = TimeMap(np.array([0.0, demo.duration_s]), np.array([0.0, 1.1 * demo.duration_s]))
    out = retime(demo, m, truth)
    assert out.t[-1] <= truth.duration_s
    assert out.metadata["alignment"]["samples_trimmed"] > 0
    assert np.all(np.diff(out.t) > 0)


def test_different_performances_of_one_style():
    """Two performer seeds of samba: different jitter, accents, drift and tempo wander.
    Measured when written: stroke-onset RMS 167 ms unaligned -> 10 ms aligned (the
    timing jitter of 8 ms per performance is the floor); position RMSE 32.9 -> 16.0 mm
    (what remains is the different drift of the playing position and the accents)."""
    p0, p1 = perform("samba", 0), perform("samba", 1)
    m = dtw_time_map(p1.measured, p0.measured)
    n = min(p0.onsets_s.size, p1.onsets_s.size)
    onset_before = rms(p1.onsets_s[:n] - p0.onsets_s[:n])
    onset_after = rms(m(p1.onsets_s[:n]) - p0.onsets_s[:n])
    assert onset_before > 0.1 and onset_after < 0.02
    (aligned,) = align_to_reference(p1.measured, p0.measured)
    before, after = position_rmse(p1.measured, p0.measured), position_rmse(aligned, p0.measured)
    assert after < 0.7 * before, f"position RMSE {1e3 * before:.1f} -> {1e3 * after:.1f} mm"


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    "kwargs",
    [{"band_s": 0.0}, {"band_s": -1.0}, {"band_s": np.nan}, {"band_s": "wide"}, {"band_s": 0.01},
     {"feature_rate_hz": 0.0}, {"smoothing_s": -0.1}, {"rotation_weight": -1.0}, {"step_penalty": np.inf},
     {"features": "acceleration"}, {"band_s": 12.0}],
)
def test_bad_parameters_raise(samba0, kwargs):
    with pytest.raises(TrajectoryError):
        dtw_time_map(samba0.measured, samba0.truth, **kwargs)


def test_too_short_for_band_raises(samba0):
    short = samba0.measured.slice_time(0.0, 1.5)
    with pytest.raises(TrajectoryError, match="too short"):
        dtw_time_map(short, samba0.measured)
    assert np.all(np.diff(dtw_time_map(short, samba0.measured.slice_time(0.0, 1.6), band_s=0.3).t_ref_s) > 0)
    with pytest.raises(TrajectoryError, match="frames"):
        dtw_time_map(short, short, band_s=0.5, feature_rate_hz=2.0)


def test_non_finite_features_raise(samba0):
    demo = samba0.truth
    huge = demo.replace(position_m=demo.position * 1e306)
    with pytest.raises(TrajectoryError, match="non-finite"):
        dtw_time_map(huge, demo)


def test_bad_arguments_raise(samba0):
    with pytest.raises(TrajectoryError):
        dtw_time_map(samba0.measured.position, samba0.truth)
    with pytest.raises(TrajectoryError):
        align_to_reference([], samba0.truth)
    with pytest.raises(TrajectoryError, match="unknown keyword"):
        align_to_reference([samba0.measured], samba0.truth, bandwidth=1.0)
    with pytest.raises(TrajectoryError):
        align_to_reference([samba0.measured], "builtin:samba")
