"""The many-particle grain, the microphone and room of the synthesis, and the texture figures."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from percussion_gym.audio.sound_calibration import SoundCalibration
from percussion_gym.audio.synthesis import AudioError, GrainSound, MicRoom, ShakerSoundParams, synthesize
from percussion_gym.audio.texture import texture
from percussion_gym.sim.events import WALL, ImpactEvents

RATE = 44100


def strokes(n_strokes=8, per_stroke=6, period_s=0.25, impulse=5e-5) -> ImpactEvents:
    """Clusters of wall impacts at stroke reversals, silence between: the simulated caxixi's texture."""
    rng = np.random.default_rng(3)
    times = np.sort(np.concatenate([0.05 + k * period_s + rng.uniform(0, 0.01, per_stroke) for k in range(n_strokes)]))
    n = times.size
    return ImpactEvents(times, np.full(n, impulse), np.full(n, 0.5), np.full(n, WALL), np.zeros(n, dtype=int))


def energy(x: np.ndarray) -> float:
    return float(np.sum(np.asarray(x, dtype=np.float64) ** 2))


def test_without_grain_or_mic_the_synthesis_is_unchanged():
    ev = strokes()
    plain = synthesize(ev, 2.0, ShakerSoundParams(), np.random.default_rng(1))
    again = synthesize(ev, 2.0, ShakerSoundParams(grain=None, mic=None), np.random.default_rng(1))
    np.testing.assert_array_equal(plain, again)


def test_grains_keep_the_energy_fill_the_silences_and_are_deterministic():
    ev = strokes(n_strokes=40, per_stroke=1)  # isolated impacts: the plain synthesis adds no overlaps
    base = ShakerSoundParams()
    grainy = replace(base, grain=GrainSound(grains_per_impact=16, spread_s=0.02, resonance_spread=0.0, variants=1))
    a = synthesize(ev, 10.2, base, np.random.default_rng(0))
    b = synthesize(ev, 10.2, grainy, np.random.default_rng(0))
    np.testing.assert_array_equal(b, synthesize(ev, 10.2, grainy, np.random.default_rng(0)))
    assert energy(b) == pytest.approx(energy(a), rel=0.25)  # the grains' energies sum to the impact's
    plain, grains = texture(a, RATE), texture(b, RATE)
    assert grains.quiet_frame_fraction < plain.quiet_frame_fraction - 0.1  # each click becomes a 20 ms grain
    assert grains.grain_rate_hz > 2.0 * plain.grain_rate_hz


def test_grain_draws_one_seed_per_sounding_surface():
    ev = strokes()
    rng = np.random.default_rng(5)
    synthesize(ev, 2.0, replace(ShakerSoundParams(), grain=GrainSound()), rng)
    probe = np.random.default_rng(5)
    probe.random(int(round(2.0 * RATE)), dtype=np.float32)
    probe.integers(2**63)
    assert rng.bit_generator.state == probe.bit_generator.state


def test_resonance_spread_smears_the_lines():
    ev = strokes(n_strokes=40, per_stroke=20)
    narrow = replace(ShakerSoundParams(), grain=GrainSound(8, 0.003, 0.0, 1))
    spread = replace(ShakerSoundParams(), grain=GrainSound(8, 0.003, 0.25, 8))
    ridge = [texture(synthesize(ev, 10.2, p, np.random.default_rng(0)), RATE).ridge_height_db for p in (narrow, spread)]
    assert ridge[1] < ridge[0] - 0.3, ridge
    scales = GrainSound(resonance_spread=0.1, variants=4).frequency_scales()
    assert scales.size == 4 and np.all(np.diff(scales) > 0) and np.prod(scales) == pytest.approx(1.0)


def test_the_microphone_colours_without_delay_and_the_room_rings_on():
    x = np.zeros(RATE)
    x[RATE // 2] = 1.0
    flat6 = MicRoom((500.0, 16000.0), (6.0, 6.0)).apply(x, RATE)
    assert int(np.argmax(np.abs(flat6))) == RATE // 2  # linear phase, centred: no delay
    assert np.max(np.abs(flat6)) == pytest.approx(10 ** (6 / 20), rel=0.02)
    tilt = MicRoom((500.0, 16000.0), (-12.0, 12.0)).apply(np.random.default_rng(0).standard_normal(RATE), RATE)
    spectrum = np.abs(np.fft.rfft(tilt)) ** 2
    freqs = np.fft.rfftfreq(RATE, 1 / RATE)
    low, high = spectrum[(freqs > 400) & (freqs < 600)].mean(), spectrum[(freqs > 14000) & (freqs < 18000)].mean()
    assert 10 * np.log10(high / low) == pytest.approx(24.0, abs=2.0)
    wet = MicRoom(rt60_s=0.3, wet=0.5).apply(x, RATE)
    after = wet[RATE // 2 + int(0.1 * RATE): RATE // 2 + int(0.2 * RATE)]
    assert energy(after) > 1e-3 * energy(wet) and energy(wet[: RATE // 2]) < 1e-20  # a causal tail (FFT round-off before)


@pytest.mark.parametrize("bad, match", [
    (lambda: GrainSound(grains_per_impact=0), "grains_per_impact"),
    (lambda: GrainSound(spread_s=0.0), "spread_s"),
    (lambda: GrainSound(resonance_spread=2.0), "resonance_spread"),
    (lambda: GrainSound(variants=0), "variants"),
    (lambda: MicRoom((1000.0,), ()), "one eq_db per eq_hz"),
    (lambda: MicRoom((2000.0, 1000.0), (0.0, 0.0)), "increasing"),
    (lambda: MicRoom(rt60_s=-1.0), "rt60_s"),
])
def test_bad_grain_and_room_settings_are_refused(bad, match):
    with pytest.raises(AudioError, match=match):
        bad()


def test_a_calibration_with_grain_and_mic_round_trips(tmp_path):
    sound = replace(ShakerSoundParams(), grain=GrainSound(12, 0.004, 0.1, 3), mic=MicRoom((500.0, 8000.0), (3.0, -2.0), 0.2, 0.1))
    path = SoundCalibration(sound, report={"source": "instrument"}).save(tmp_path / "c.json")
    assert SoundCalibration.load(path).sound == sound


def test_texture_tells_clicks_from_a_continuous_grain():
    clicks = synthesize(strokes(n_strokes=40), 10.2, ShakerSoundParams(), np.random.default_rng(0))
    grain = np.random.default_rng(0).standard_normal(10 * RATE) * 0.1
    a, b = texture(clicks, RATE), texture(grain, RATE)
    assert a.quiet_frame_fraction > 0.3 and b.quiet_frame_fraction == 0.0
    assert b.ridge_height_db < 2.0  # white noise: no lines
    with pytest.raises(AudioError, match="silence"):
        texture(np.zeros(RATE), RATE)
    with pytest.raises(AudioError, match="at least"):
        texture(np.ones(10), RATE)
