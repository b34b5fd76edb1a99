"""The synthetic percussionist (``builtin:NAME[/SEED]``): determinism, timing, stroke
shape, smoothness, tilt, noise and occlusions, spec parsing."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from functools import lru_cache

import numpy as np
import pytest

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.synthetic import (
    BUILTIN_STYLES,
    HANDLE_OFFSET_M,
    Style,
    SyntheticPerformance,
    load_builtin,
    parse_builtin,
    perform,
)
from percussion_gym.errors import DemonstrationError

STYLES = sorted(BUILTIN_STYLES)
SEEDS = (0, 1, 2)


@lru_cache(maxsize=None)
def cached(name: str, seed: int = 0) -> SyntheticPerformance:
    return perform(name, seed)


def digest(demo: Demonstration) -> str:
    h = hashlib.sha256()
    for array in (demo.t, demo.position, demo.quat_xyzw, demo.missing):
        h.update(np.ascontiguousarray(array).tobytes())
    for stream in demo.streams.values():
        h.update(np.ascontiguousarray(stream.position).tobytes())
        h.update(np.ascontiguousarray(stream.quat_xyzw).tobytes())
    return h.hexdigest()


def main_axis_signal(demo: Demonstration, start_s: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Truth position along its main axis after removing a 0.5 s moving average (the
    slow drift and the posture changes), for t >= start_s."""
    dt = 1.0 / demo.rate_hz
    window = int(0.5 / dt) | 1
    kernel = np.ones(window) / window
    x = demo.position - demo.position.mean(axis=0)
    high = x - np.stack([np.convolve(x[:, i], kernel, mode="same") for i in range(3)], axis=1)
    keep = (demo.t >= start_s) & (demo.t <= demo.t[-1] - 0.5)
    _, _, vt = np.linalg.svd(high[keep] - high[keep].mean(axis=0), full_matrices=False)
    return demo.t[keep], high[keep] @ vt[0]


def dominant_frequency_hz(demo: Demonstration) -> float:
    _, x = main_axis_signal(demo)
    spectrum = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    freqs = np.fft.rfftfreq(x.size, 1.0 / demo.rate_hz)
    return float(freqs[np.argmax(spectrum)])


def positions_along_stroke(demo: Demonstration, times: np.ndarray) -> np.ndarray:
    """Raw truth positions at ``times`` projected on the main axis of the playing motion."""
    play = demo.t > 1.5
    x = demo.position[play] - demo.position[play].mean(axis=0)
    _, _, vt = np.linalg.svd(x, full_matrices=False)
    index = np.round(times * demo.rate_hz).astype(int)
    return demo.position[index] @ vt[0]


# ------------------------------------------------------------------- determinism
def test_same_spec_is_bit_identical_and_seeds_differ():
    a, b = perform("samba", 3), perform("samba", 3)
    assert digest(a.measured) == digest(b.measured)
    assert digest(a.truth) == digest(b.truth)
    np.testing.assert_array_equal(a.onsets_s, b.onsets_s)
    np.testing.assert_array_equal(a.accents, b.accents)
    c = perform("samba", 4)
    assert digest(c.measured) != digest(a.measured)
    assert not np.array_equal(c.truth.position, a.truth.position)
    assert not np.array_equal(c.measured.missing, a.measured.missing)  # gaps elsewhere
    assert not np.array_equal(c.accents[: min(c.accents.size, a.accents.size)],
                              a.accents[: min(c.accents.size, a.accents.size)])
    # same character: tempo within a few percent
    assert np.median(np.diff(c.onsets_s)) == pytest.approx(np.median(np.diff(a.onsets_s)), rel=0.03)


def test_bit_identical_across_processes():
    code = (
        "import hashlib, numpy as np\n"
        "from percussion_gym.demo.synthetic import load_builtin\n"
        "d = load_builtin('builtin:tilt/7')\n"
        "h = hashlib.sha256()\n"
        "for a in (d.t, d.position, d.quat_xyzw, d.missing):\n"
        "    h.update(np.ascontiguousarray(a).tobytes())\n"
        "for s in d.streams.values():\n"
        "    h.update(np.ascontiguousarray(s.position).tobytes()); h.update(np.ascontiguousarray(s.quat_xyzw).tobytes())\n"
        "print(h.hexdigest())\n"
    )
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == digest(load_builtin("builtin:tilt/7"))


def test_truth_does_not_depend_on_sampling():
    coarse = perform("eighths", 1, duration_s=4.0, rate_hz=100.0).truth
    fine = perform("eighths", 1, duration_s=4.0, rate_hz=1000.0).truth
    np.testing.assert_allclose(fine.position[::10], coarse.position, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", fine.quat_xyzw[::10], coarse.quat_xyzw)), 1.0, atol=1e-12)


# ---------------------------------------------------------------------- the styles
def test_styles_are_described_and_distinct():
    assert len(BUILTIN_STYLES) >= 3
    for name, style in BUILTIN_STYLES.items():
        assert style.name == name
        assert style.description and "\n" not in style.description
        assert 2.0 <= style.shake_frequency_hz <= 5.0
    assert len({(s.tempo_bpm, s.strokes_per_beat) for s in BUILTIN_STYLES.values()}) == len(BUILTIN_STYLES)


@pytest.mark.parametrize("name", STYLES)
def test_duration_rate_names_metadata_and_reach(name):
    p = cached(name)
    for demo, kind in ((p.truth, "truth"), (p.measured, "measured")):
        assert demo.n_samples == 6001
        assert demo.duration_s == pytest.approx(20.0)
        assert demo.rate_hz == pytest.approx(300.0)
        assert demo.name == f"{name}/0 ({kind})"
        assert demo.metadata["builtin"] == name and demo.metadata["seed"] == 0
        assert demo.metadata["source"] == "synthetic"
        assert demo.metadata["style"]["tempo_bpm"] == BUILTIN_STYLES[name].tempo_bpm
        valid = demo.position[demo.valid]
        assert np.linalg.norm(valid, axis=1).max() < 0.6
        hand = demo.streams["hand"].position[demo.valid]
        assert np.linalg.norm(hand, axis=1).max() < 0.6
        assert valid[:, 0].min() > 0.15  # in front of the shoulder
    assert not p.truth.missing.any()
    assert p.onsets_s.size == p.accents.size == p.bottom_hits.size == p.amplitudes_m.size
    assert np.all(np.diff(p.onsets_s) > 0) and p.onsets_s[0] > 0.5 and p.onsets_s[-1] <= 20.0


@pytest.mark.parametrize("name", STYLES)
def test_dominant_shake_frequency(name):
    f = dominant_frequency_hz(cached(name).truth)
    assert 2.0 <= f <= 5.0
    assert f == pytest.approx(BUILTIN_STYLES[name].shake_frequency_hz, rel=0.08)


def test_samba_and_eighths_shake_at_different_frequencies():
    assert abs(dominant_frequency_hz(cached("samba").truth) - dominant_frequency_hz(cached("eighths").truth)) > 0.5


@pytest.mark.parametrize("name", STYLES)
def test_stroke_amplitude_and_accents(name):
    p = cached(name)
    x = positions_along_stroke(p.truth, p.onsets_s)
    half_stroke = np.abs(np.diff(x))[4:] / 2.0  # after the ramp-in
    assert 0.015 <= np.median(half_stroke) <= 0.04
    assert half_stroke.max() < 0.08
    # excursion of each reversal from the middle of its neighbours: larger when accented
    excursion = np.abs(x[1:-1] - 0.5 * (x[:-2] + x[2:])) / 2.0
    accented = p.accents[1:-1]
    plain_neighbours = ~p.accents[:-2] & ~p.accents[2:]
    late = p.onsets_s[1:-1] > 2.0
    big = excursion[accented & plain_neighbours & late]
    small = excursion[~accented & plain_neighbours & late]
    assert big.size >= 10 and small.size >= 10
    assert np.median(big) > 1.15 * np.median(small)
    assert 5 <= p.accents.sum() < p.accents.size


@pytest.mark.parametrize("name", STYLES)
def test_onsets_are_speed_minima(name):
    p = cached(name)
    demo = p.truth
    dt = 1.0 / demo.rate_hz
    speed = np.linalg.norm(np.gradient(demo.position, dt, axis=0), axis=1)
    errors = []
    for onset in p.onsets_s[(p.onsets_s > 1.0) & (p.onsets_s < demo.duration_s - 0.05)]:
        i = int(round(onset / dt))
        j = i - 6 + int(np.argmin(speed[i - 6 : i + 7]))
        errors.append(abs(demo.t[j] - onset))
    errors = np.array(errors)
    assert np.median(errors) <= 2.0e-3
    assert np.mean(errors <= 3.5e-3) >= 0.85  # the tilt style's posture changes move some minima
    if not BUILTIN_STYLES[name].tilt_every_beats:
        assert errors.max() <= 5.0e-3


@pytest.mark.parametrize("name", STYLES)
def test_position_is_c1_with_sharp_but_finite_reversals(name):
    coarse = cached(name).truth.slice_time(0.0, 6.0)
    fine = perform(name, 0, duration_s=6.0, rate_hz=3000.0).truth

    def max_velocity_step(demo):
        velocity = np.diff(demo.position, axis=0) * demo.rate_hz
        return np.linalg.norm(np.diff(velocity, axis=0), axis=1).max()

    dv_coarse, dv_fine = max_velocity_step(coarse), max_velocity_step(fine)
    # C1: velocity steps shrink with the sample interval (a jump would not)
    assert dv_fine < 0.25 * dv_coarse
    peak_acceleration = dv_fine * fine.rate_hz
    assert 25.0 <= peak_acceleration <= 200.0
    # velocity stays high through the stroke: mean speed is most of the peak speed
    speed = np.linalg.norm(np.diff(fine.position, axis=0), axis=1) * fine.rate_hz
    playing = speed[fine.t[1:] > 2.0]
    assert playing.mean() > 0.45 * np.percentile(playing, 99)
    # the start is at rest and smooth
    assert speed[fine.t[1:] < 0.45].max() < 0.01
    # orientation smooth as well
    rotation = fine.rotation
    step = (rotation[:-1].inv() * rotation[1:]).magnitude() * fine.rate_hz  # rad/s
    assert np.abs(np.diff(step)).max() * fine.rate_hz < 2000.0  # rad/s², no jumps


def test_wrist_pitch_follows_the_shake():
    demo = cached("samba").truth
    axis = demo.rotation.apply([0.0, 0.0, 1.0])
    tilt_deg = np.degrees(np.arctan2(-axis[:, 0], axis[:, 2]))  # lean back in x-z
    late = demo.t > 3.0
    swing = np.percentile(tilt_deg[late], 95) - np.percentile(tilt_deg[late], 5)
    assert 5.0 <= swing / 2.0 <= 25.0


# ---------------------------------------------------------------------------- tilt
@pytest.mark.parametrize("seed", SEEDS)
def test_tilt_style_bottom_versus_wall_strokes(seed):
    p = cached("tilt", seed)
    axis = p.truth.rotation.apply([0.0, 0.0, 1.0])
    angle_deg = np.degrees(np.arccos(np.clip(axis[:, 2], -1.0, 1.0)))
    at = angle_deg[np.round(p.onsets_s * p.truth.rate_hz).astype(int)]
    assert p.bottom_hits.sum() >= 10 and (~p.bottom_hits).sum() >= 10
    assert at[p.bottom_hits].mean() - at[~p.bottom_hits].mean() > 30.0
    assert np.median(at[p.bottom_hits]) > 55.0  # tilted ~60° (a few mid-transition ones less)
    assert np.sort(at[~p.bottom_hits])[: int(0.4 * (~p.bottom_hits).sum())].max() < 30.0  # upright strokes
    for name in ("samba", "eighths"):
        assert not cached(name, seed).bottom_hits.any()


# ----------------------------------------------------------- noise and occlusions
@pytest.mark.parametrize("name", STYLES)
@pytest.mark.parametrize("seed", SEEDS)
def test_measurement_noise_and_gaps(name, seed):
    p = cached(name, seed)
    truth, measured = p.truth, p.measured
    valid = measured.valid
    error = measured.position[valid] - truth.position[valid]
    assert np.sqrt(np.mean(np.sum(error**2, axis=1))) == pytest.approx(1.0e-3, rel=0.3)
    angle = (truth.rotation[valid].inv() * measured.rotation[valid]).magnitude()
    assert np.degrees(np.sqrt(np.mean(angle**2))) == pytest.approx(0.5, rel=0.3)
    assert np.isnan(measured.position[measured.missing]).all()
    gaps = measured.gaps()
    assert 3 <= len(gaps) <= 6
    durations = np.array([g.duration_s for g in gaps])
    assert (durations < 0.05).any() and (durations > 0.05).any()
    assert durations.min() >= 0.015 - 1e-9 and durations.max() <= 0.2 + 1e-9
    assert all(1.0 <= g.start_s and g.end_s <= measured.duration_s - 1.0 for g in gaps)
    np.testing.assert_array_equal(measured.streams["hand"].missing, measured.missing)


def test_hand_stream_at_the_handle_offset():
    p = cached("tilt")
    offset = np.asarray(HANDLE_OFFSET_M)
    truth = p.truth
    hand = truth.streams["hand"]
    local = truth.rotation.inv().apply(hand.position - truth.position)
    np.testing.assert_allclose(local, np.broadcast_to(offset, local.shape), atol=1e-12)
    np.testing.assert_allclose(hand.quat_xyzw, truth.quat_xyzw, atol=1e-12)
    measured = p.measured
    valid = measured.valid
    local = measured.rotation[valid].inv().apply(measured.streams["hand"].position[valid] - measured.position[valid])
    assert np.sqrt(np.mean(np.sum((local - offset) ** 2, axis=1))) < 3e-3


def test_quaternions_are_sign_continuous():
    for demo in (cached("tilt").truth, cached("tilt").measured):
        q = demo.quat_xyzw[demo.valid]
        assert np.einsum("ij,ij->i", q[1:], q[:-1]).min() > 0.9


# ------------------------------------------------------------------------- parsing
def test_parse_builtin():
    assert parse_builtin("builtin:samba") == ("samba", 0)
    assert parse_builtin("builtin:tilt/12") == ("tilt", 12)
    with pytest.raises(DemonstrationError) as info:
        parse_builtin("builtin:bossa")
    message = str(info.value)
    assert "builtin:bossa" in message and all(name in message for name in BUILTIN_STYLES)
    for bad in ("builtin:samba/x", "builtin:samba/-1", "builtin:samba/", "builtin:samba/1.5", "samba", "builtin:"):
        with pytest.raises(DemonstrationError) as info:
            parse_builtin(bad)
        assert repr(bad) in str(info.value) and "eighths" in str(info.value)


def test_load_builtin_and_perform_arguments():
    measured = load_builtin("builtin:eighths/2", duration_s=3.0, rate_hz=120.0)
    truth = load_builtin("builtin:eighths/2", truth=True, duration_s=3.0, rate_hz=120.0)
    assert measured.name == "eighths/2 (measured)" and truth.name == "eighths/2 (truth)"
    assert truth.n_samples == 361 and not truth.missing.any()
    with pytest.raises(DemonstrationError, match="known names"):
        perform("bossa")
    for kwargs in ({"seed": -1}, {"duration_s": 0.5}, {"rate_hz": 0.0}):
        with pytest.raises(DemonstrationError):
            perform("samba", **kwargs)
    custom = Style(name="slow", description="test", tempo_bpm=70.0, strokes_per_beat=4)
    assert perform(custom, duration_s=2.0).truth.metadata["builtin"] == "slow"
    with pytest.raises(DemonstrationError, match="accent_pattern"):
        Style(name="bad", description="", tempo_bpm=100.0, accent_pattern="X..")
