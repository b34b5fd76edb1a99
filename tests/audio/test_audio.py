"""Shaker synthesis from impacts, audio features and the normalised similarity."""

from __future__ import annotations

import numpy as np
import pytest

from percussion_gym.audio.features import DB_FLOOR, compute_features
from percussion_gym.audio.similarity import (
    TERMS,
    fit_normaliser,
    loudness_term,
    raw_terms,
    rhythm_term,
    similarity,
    tempo_term,
    timbre_term,
)
from percussion_gym.audio.synthesis import (
    AudioError,
    ShakerSoundParams,
    SurfaceSound,
    read_wav,
    synthesize,
    write_wav,
)
from percussion_gym.sim.events import BOTTOM, SEED, WALL, ImpactEvents

RATE = 44100


def events(times, surface=None, impulse=5e-5, seed=0) -> ImpactEvents:
    times = np.sort(np.asarray(times, dtype=float))
    n = times.size
    if surface is None:
        surface = np.random.default_rng(seed).integers(0, 4, n)
    surface = np.broadcast_to(np.asarray(surface), (n,)).copy()
    return ImpactEvents(times, np.broadcast_to(impulse, (n,)).astype(float), np.full(n, 0.5), surface, np.zeros(n, dtype=int))


def shaking(period_s, duration_s, seed, shift_s=0.0, per_stroke=30, spread_s=0.012) -> ImpactEvents:
    """Bursts of impacts once per stroke, like seeds hitting the wall when the
    shaker reverses."""
    rng = np.random.default_rng(seed)
    strokes = np.arange(0.1, duration_s, period_s) + shift_s
    t = np.concatenate([s + np.abs(rng.normal(0.0, spread_s, per_stroke)) for s in strokes])
    t = t[(t >= 0) & (t < duration_s)]
    return events(t, seed=seed)


def render(ev, duration_s, seed=0, params=None):
    return synthesize(ev, duration_s, params, np.random.default_rng(seed))


def features(ev, duration_s, seed=0):
    return compute_features(render(ev, duration_s, seed), RATE)


def centroid(audio):
    spectrum = np.abs(np.fft.rfft(audio.astype(float))) ** 2
    freqs = np.fft.rfftfreq(audio.size, 1.0 / RATE)
    return float(np.sum(freqs * spectrum) / np.sum(spectrum))


def rms(audio):
    return float(np.sqrt(np.mean(audio.astype(float) ** 2)))


# ---------------------------------------------------------------- synthesis


def test_synthesis_is_deterministic_float32_at_44k1():
    ev = shaking(0.25, 2.0, seed=1)
    a = render(ev, 2.0, seed=7)
    b = render(ev, 2.0, seed=7)
    c = synthesize(ev, 2.0, None, np.random.default_rng(7), workers=2)
    assert a.dtype == np.float32 and a.shape == (2 * RATE,)
    assert ShakerSoundParams().rate == RATE
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert not np.array_equal(a, render(ev, 2.0, seed=8))
    assert np.all(np.isfinite(a)) and rms(a) > 0


def test_no_events_is_silence():
    assert np.array_equal(render(ImpactEvents.empty(), 1.0), np.zeros(RATE, dtype=np.float32))
    outside = events([-0.5, 1.5], surface=WALL)
    assert not np.any(render(outside, 1.0))
    assert render(ImpactEvents.empty(), 0.0).shape == (0,)


def test_level_is_linear_in_impulse():
    t = np.random.default_rng(3).uniform(0, 1, 200)
    one = render(events(t, impulse=5e-5, seed=3), 1.0, seed=5)
    two = render(events(t, impulse=1e-4, seed=3), 1.0, seed=5)
    assert rms(two) / rms(one) == pytest.approx(2.0, rel=1e-5)
    db = compute_features(two, RATE).rms_db - compute_features(one, RATE).rms_db
    assert db == pytest.approx(6.02, abs=0.01)
    # seeds_per_simulated_seed scales the amplitude by its square root
    four = render(events(t, seed=3), 1.0, seed=5, params=ShakerSoundParams(seeds_per_simulated_seed=4.0))
    assert rms(four) / rms(one) == pytest.approx(2.0, rel=1e-5)


def test_bottom_sounds_lower_than_wall_and_seed_clicks_highest():
    t = np.random.default_rng(4).uniform(0, 1, 100)
    wall = render(events(t, surface=WALL), 1.0)
    bottom = render(events(t, surface=BOTTOM), 1.0)
    seed = render(events(t, surface=SEED), 1.0)
    assert centroid(bottom) < centroid(wall) < centroid(seed)


def test_wav_round_trip(tmp_path):
    pytest.importorskip("soundfile")
    audio = render(shaking(0.25, 1.0, seed=2), 1.0)
    audio[10] = 1.5  # float WAV keeps levels beyond full scale
    path = tmp_path / "sub" / "shaker.wav"
    write_wav(path, audio, RATE)
    back, rate = read_wav(path)
    assert rate == RATE and np.array_equal(back, audio)
    assert sorted(p.name for p in path.parent.iterdir()) == ["shaker.wav"]


def test_invalid_parameters_are_rejected():
    with pytest.raises(AudioError):
        SurfaceSound((1000.0,), (1.2,), (1.0,), 1e-4, 1e-3)
    with pytest.raises(AudioError):
        SurfaceSound((1000.0, 2000.0), (0.9,), (1.0,), 1e-4, 1e-3)
    with pytest.raises(AudioError):
        ShakerSoundParams(surfaces=ShakerSoundParams().surfaces[:2])
    with pytest.raises(AudioError):
        render(events([0.1]), -1.0)
    with pytest.raises(AudioError):
        write_wav("unused.wav", np.zeros((2, 10)))


# ---------------------------------------------------------------- features


def test_onset_envelope_peaks_at_event_times():
    t = np.array([0.2, 0.553, 0.907])
    for surface in (WALL, BOTTOM, SEED):
        f = compute_features(render(events(t, surface=surface), 1.2), RATE)
        peaks = np.sort(np.argsort(f.onset)[-3:]) * f.hop_s
        assert np.all(np.abs(peaks - t) <= f.hop_s + 1e-9), (surface, peaks)


def test_onset_autocorrelation_peaks_at_the_period():
    period = 0.3
    f = compute_features(render(events(np.arange(0.05, 6.0, period), surface=WALL), 6.0), RATE)
    ac = f.onset_autocorr
    assert ac[0] == pytest.approx(1.0) and ac.size == int(round(2.0 / f.hop_s)) + 1
    k0 = int(round(0.1 / f.hop_s))
    lag = (k0 + np.argmax(ac[k0 : int(round(0.5 / f.hop_s))])) * f.hop_s
    assert lag == pytest.approx(period, abs=f.hop_s)


def test_rms_db_and_silence_floor():
    audio = render(shaking(0.25, 1.0, seed=1), 1.0)
    full = compute_features(audio, RATE)
    half = compute_features(audio * np.float32(0.5), RATE)
    assert full.rms_db - half.rms_db == pytest.approx(6.02, abs=0.01)
    silent = compute_features(np.zeros(RATE, dtype=np.float32), RATE)
    assert silent.rms_db == DB_FLOOR and not np.any(silent.onset) and not np.any(silent.onset_autocorr)
    assert np.all(np.isfinite(silent.mel_db))


def test_features_work_on_short_windows():
    f = compute_features(render(shaking(0.25, 1.0, seed=1), 1.0), RATE)
    assert f.onset.size == 101 and f.onset_autocorr.size == 101 and f.mel_db.size == 40
    tiny = compute_features(np.zeros(10, dtype=np.float32), RATE)
    assert tiny.onset.size == 1


# ---------------------------------------------------------------- similarity


@pytest.fixture(scope="module")
def target_setup():
    dur = 6.0
    target = features(shaking(0.25, dur, seed=1), dur, seed=0)
    second = features(shaking(0.25, dur, seed=1), dur, seed=1)  # other noise, same motion
    silence = compute_features(np.zeros(int(dur * RATE), dtype=np.float32), RATE)
    random_motion = features(events(np.random.default_rng(9).uniform(0, dur, 720), seed=9), dur, seed=2)
    return dur, target, second, silence, random_motion


def test_identical_features_maximise_every_raw_term(target_setup):
    _, target, *_ = target_setup
    for name, value in raw_terms(target, target).items():
        assert value == pytest.approx(1.0), name


def test_rhythm_tolerates_small_shifts_only(target_setup):
    dur, target, *_ = target_setup
    near = features(shaking(0.25, dur, seed=1, shift_s=0.03), dur, seed=3)
    far = features(shaking(0.25, dur, seed=1, shift_s=0.15), dur, seed=3)
    assert rhythm_term(target, near) > 0.8
    assert rhythm_term(target, far) < 0.5 * rhythm_term(target, near)


def test_rhythm_lag_search_is_passed_through_the_similarity(target_setup):
    """rhythm_max_lag_s reaches the rhythm term in raw_terms, fit_normaliser and
    similarity: lag 0 does not forgive a 30 ms shift; other terms are unchanged."""
    dur, target, second, silence, random_motion = target_setup
    near = features(shaking(0.25, dur, seed=1, shift_s=0.03), dur, seed=3)
    searched, at_zero = raw_terms(target, near), raw_terms(target, near, rhythm_max_lag_s=0.0)
    assert at_zero["rhythm"] == pytest.approx(rhythm_term(target, near, max_lag_s=0.0))
    assert at_zero["rhythm"] < 0.5 * searched["rhythm"]
    assert {k: v for k, v in at_zero.items() if k != "rhythm"} == {k: v for k, v in searched.items() if k != "rhythm"}
    norm0 = fit_normaliser(target, second, [silence, random_motion], rhythm_max_lag_s=0.0)
    norm = fit_normaliser(target, second, [silence, random_motion])
    assert norm0.chance["rhythm"] != norm.chance["rhythm"] and norm0.chance["timbre"] == norm.chance["timbre"]
    assert similarity(target, near, norm0, rhythm_max_lag_s=0.0)[1]["rhythm"] < similarity(target, near, norm)[1]["rhythm"]
    with pytest.raises(AudioError, match="rhythm_max_lag_s"):
        raw_terms(target, near, rhythm_max_lag_s=-0.01)


def test_other_tempo_lowers_rhythm_and_tempo(target_setup):
    dur, target, second, *_ = target_setup
    other = features(shaking(0.37, dur, seed=1), dur, seed=3)
    assert rhythm_term(target, other) < 0.5 * rhythm_term(target, second)
    assert tempo_term(target, other) < 0.5 * tempo_term(target, second)


def test_half_amplitude_lowers_loudness(target_setup):
    dur, target, second, *_ = target_setup
    quiet = compute_features(render(shaking(0.25, dur, seed=1), dur, seed=1) * np.float32(0.5), RATE)
    assert loudness_term(target, quiet) == pytest.approx(np.exp(-6.02 / 6.0), abs=0.02)
    assert loudness_term(target, quiet) < loudness_term(target, second)


def test_bottom_versus_wall_lowers_timbre():
    t = shaking(0.25, 3.0, seed=1).time_s
    wall = features(events(t, surface=WALL), 3.0, seed=0)
    wall2 = features(events(t, surface=WALL), 3.0, seed=1)
    bottom = features(events(t, surface=BOTTOM), 3.0, seed=0)
    assert timbre_term(wall, bottom) < 0.5 * timbre_term(wall, wall2)


def test_normalised_similarity(target_setup):
    _, target, second, silence, random_motion = target_setup
    norm = fit_normaliser(target, second, [silence, random_motion])
    for name in TERMS:
        assert norm.ceiling[name] > norm.chance[name], name
    total, terms = similarity(target, target, norm)
    assert total == pytest.approx(1.0) and set(terms) == set(TERMS)
    total, terms = similarity(target, silence, norm)
    assert total == pytest.approx(0.0, abs=1e-9)
    total_second, _ = similarity(target, second, norm)
    total_random, _ = similarity(target, random_motion, norm)
    assert total_second == pytest.approx(1.0) and total_random < 0.5
    assert 0.0 <= total_random <= 1.0
    # weights: only the weighted terms count
    loud_only, _ = similarity(target, silence, norm, {"loudness": 1.0})
    assert loud_only == 0.0
    with pytest.raises(AudioError):
        similarity(target, target, norm, {"pitch": 1.0})


def test_a_degenerate_term_gives_no_credit_below_chance():
    """A term whose ceiling is not above its chance level (a quiet lead-in window) tells
    only 'as good as both or not': below chance it scores 0 even above the ceiling."""
    from percussion_gym.audio.similarity import Normaliser

    norm = Normaliser({"rhythm": 0.5, "tempo": 0.2}, {"rhythm": 0.3, "tempo": 0.2})
    assert norm.normalise({"rhythm": 0.4, "tempo": 0.1}) == {"rhythm": 0.0, "tempo": 0.0}  # worse than chance
    assert norm.normalise({"rhythm": 0.5, "tempo": 0.2}) == {"rhythm": 1.0, "tempo": 1.0}
    assert norm.normalise({"rhythm": 0.6, "tempo": 0.3}) == {"rhythm": 1.0, "tempo": 1.0}


def test_window_vs_clip_terms_shows_the_per_window_lag(tmp_path, monkeypatch):
    """Clicks shifted by +-30 ms in alternate windows: each window's lag search forgives
    the shift, the whole clip's single lag cannot; a missing WAV is named."""

    from percussion_gym.audio.similarity import rhythm_term
    from percussion_gym.audio.synthesis import RATE, write_wav
    from scripts.experiments.refinement import window_vs_clip_terms as probe

    rng = np.random.default_rng(3)
    n_s, shift = 6, int(0.03 * RATE)
    target = np.zeros(n_s * RATE, np.float32)
    shifted = np.zeros_like(target)
    for second in range(n_s):
        for t in np.sort(rng.uniform(0.1, 0.85, 6)):  # clear of the window edges
            i = second * RATE + int(t * RATE)
            target[i:i + 200] = rng.uniform(-1, 1, 200)
            j = i + (shift if second % 2 else -shift)
            shifted[j:j + 200] = target[i:i + 200]
    win_lag, clip_lag = probe.window_and_clip(rhythm_term, target, shifted)
    win_zero, _ = probe.window_and_clip(rhythm_term, target, shifted, max_lag_s=0.0)
    assert win_lag > 0.8 and win_zero < 0.3 and clip_lag < 0.6
    with pytest.raises(SystemExit, match="target.wav not found"):
        probe.main([str(tmp_path)])
    for name in ("target", "baseline", "refined"):
        write_wav(tmp_path / f"{name}.wav", target if name != "refined" else shifted)
    assert "| rhythm, lag 0 (v3's window term) |" in probe.main([str(tmp_path)])
