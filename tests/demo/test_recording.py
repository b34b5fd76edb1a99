"""A recording as the target: reading, bad audio, the clock offset, the calibration, the env and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("librosa")
sf = pytest.importorskip("soundfile")

from percussion_gym.audio.audio_offset import estimate_audio_offset  # noqa: E402
from percussion_gym.audio.plain_fit import fit_calibration  # noqa: E402
from percussion_gym.audio.render import TARGET_FIT_MATERN, render_target, target_poses  # noqa: E402
from percussion_gym.audio.similarity import raw_terms  # noqa: E402
from percussion_gym.audio.sound_calibration import SoundCalibration, spectrum_db  # noqa: E402
from percussion_gym.audio.standin import StandInSettings, standin_recording, write_standin  # noqa: E402
from percussion_gym.audio.synthesis import RATE, synthesize  # noqa: E402
from percussion_gym.demo.recording import Recording, attach, read_recording  # noqa: E402
from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.errors import AudioError  # noqa: E402
from percussion_gym.sim.scene import target_scene  # noqa: E402

SHORT = perform("samba", 0, duration_s=6.0).measured


@pytest.fixture(autouse=True)
def quick_grain_fit(monkeypatch):
    """The newest env's recorded targets fit the grain model: at an eighth of its budget here
    (CI's time; the full budget is measured in docs/results/real_sound.md)."""
    from percussion_gym.audio import recorded_target as target

    monkeypatch.setattr(target, "GRAIN_FIT_EVALUATIONS", (12, 3))


@pytest.fixture(scope="module")
def renders():
    """Three renders of the caxixi along SHORT (the simulation the recording is aligned to)."""
    poses, model, rng = target_poses(SHORT, fit=TARGET_FIT_MATERN), target_scene(), np.random.default_rng(0)
    return [render_target(SHORT, rng, model=model, fit=TARGET_FIT_MATERN, poses=poses) for _ in range(3)]


@pytest.fixture(scope="module")
def standin_flac(tmp_path_factory):
    return write_standin(tmp_path_factory.mktemp("rec") / "take.flac", SHORT, seed=3)


def test_a_recording_is_read_as_mono_at_the_synthesis_rate(tmp_path):
    rate, n = 48000, 48000 * 2
    t = np.arange(n) / rate
    stereo = np.column_stack([0.2 * np.sin(2 * np.pi * 1000 * t), 0.1 * np.sin(2 * np.pi * 1000 * t)])
    for suffix, subtype in ((".wav", "PCM_16"), (".flac", "PCM_24"), (".mp3", "MPEG_LAYER_III")):
        path = tmp_path / f"tone{suffix}"
        sf.write(path, stereo, rate, subtype=subtype)
        rec = read_recording(path)
        assert (rec.rate, rec.source_rate, rec.channels) == (RATE, rate, 2)
        assert rec.duration_s == pytest.approx(2.0, abs=0.06)  # MP3 pads a frame
        middle = rec.samples[RATE // 2 : RATE]
        assert np.sqrt(np.mean(middle**2)) == pytest.approx(0.15 / np.sqrt(2), rel=0.05)  # the channels' mean


@pytest.mark.parametrize("kind, match", [
    ("missing", "no such audio file"), ("not audio", "cannot read it as audio"), ("empty", "no samples"),
    ("silent", "silent"), ("clipped", "clipped throughout"),
])
def test_bad_audio_is_a_clear_error_naming_the_file(tmp_path, kind, match):
    path = tmp_path / "take.wav"
    rng = np.random.default_rng(0)
    if kind == "not audio":
        path.write_text("not a wave file")
    elif kind == "empty":
        sf.write(path, np.zeros(0), RATE)
    elif kind == "silent":
        sf.write(path, np.zeros(RATE), RATE)
    elif kind == "clipped":
        sf.write(path, np.clip(3.0 * rng.standard_normal(RATE), -1, 1), RATE, subtype="FLOAT")
    with pytest.raises(AudioError, match=match) as error:
        read_recording(path)
    assert str(path) in str(error.value)


def test_a_recording_shorter_than_the_motion_is_refused():
    rec = Recording(np.full(RATE * 2, 0.1, np.float32), RATE, RATE, 1, "short.wav")
    assert rec.motion_segment(0.5, 1.5).size == int(1.5 * RATE)
    with pytest.raises(AudioError, match="short.wav.*shorter than the motion"):
        rec.motion_segment(0.5, 1.6)


def test_listen_refuses_a_recording_shorter_than_the_motion_naming_it_and_writing_nothing(tmp_path, capsys):
    from percussion_gym.cli import main
    from percussion_gym.demo.readers.native import write_npz

    npz = write_npz(perform("samba", 0, duration_s=2.0).measured, tmp_path / "short.npz")
    sf.write(tmp_path / "tiny.wav", (0.1 * np.random.default_rng(0).standard_normal(RATE // 2)).astype(np.float32), RATE)
    out = tmp_path / "out"
    assert main(["listen", str(npz), "--audio", str(tmp_path / "tiny.wav"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'tiny.wav'}: the recording (0.50 s) is shorter than the motion" in err and "Traceback" not in err
    assert not out.exists()  # the inputs are checked before the folder is made


def test_a_recording_missing_a_little_of_the_motion_is_filled_with_its_room_tone():
    rng = np.random.default_rng(0)
    samples = (0.001 * rng.standard_normal(RATE * 2)).astype(np.float32)  # the room
    samples[RATE // 2 : RATE] += 0.3  # something played in the middle
    rec = Recording(samples, RATE, RATE, 1, "trimmed.wav")
    with pytest.warns(UserWarning, match=r"trimmed.wav: the recording misses 0.0 ms .* start and 30.0 ms at the end"):
        segment = rec.motion_segment(0.53, 1.5)  # the motion ends 30 ms after the recording
    tail = segment[-int(0.03 * RATE) :]
    assert np.sqrt(np.mean(tail**2)) == pytest.approx(0.001, rel=0.3)  # the room, not silence, not the playing
    with pytest.warns(UserWarning, match=r"misses 20.0 ms of the motion at the start"):
        head = rec.motion_segment(-0.02, 1.0)[: int(0.02 * RATE)]
    assert np.sqrt(np.mean(head**2)) == pytest.approx(0.001, rel=0.3)
    with pytest.raises(AudioError, match="trimmed.wav.*by more than the 50 ms"):
        rec.motion_segment(0.58, 1.5)  # 80 ms missing
    assert rec.motion_segment(0.58, 1.5, tolerance_s=0.1).size == int(1.5 * RATE)  # a documented parameter


@pytest.mark.parametrize("lead_s, trim_start_s", [(0.283, 0.0), (0.0, 0.02)])
def test_a_recording_trimmed_to_the_take_aligns_within_5_ms(renders, lead_s, trim_start_s):
    """Ends with the motion (tail 0), and (second case) starts 20 ms after the motion does."""
    heard = standin_recording(SHORT, np.random.default_rng(9), StandInSettings(audio_offset_s=lead_s, tail_s=0.0,
                                                                              rate=RATE))
    heard = heard[int(round(trim_start_s * RATE)) :]
    estimate = estimate_audio_offset(heard, [r.audio for r in renders], RATE)
    assert abs(estimate.audio_offset_s - (lead_s - trim_start_s)) < 0.005
    assert estimate.confidence > 0.3 and estimate.candidates[0][0] == estimate.audio_offset_s
    assert all(c <= estimate.correlation for _, c in estimate.candidates)  # the best first
    rec = Recording(heard, RATE, RATE, 1, "trimmed.flac")
    with pytest.warns(UserWarning, match="room tone"):
        segment = rec.motion_segment(estimate.audio_offset_s + 0.002, renders[0].duration_s)  # 2 ms late
    assert segment.size == int(round(renders[0].duration_s * RATE))


def test_a_steady_loop_asks_for_the_offset_instead_of_guessing(renders):
    """A recording that repeats one bar (a loop, or tiled, as a sample pack's is) fits every
    bar's lag alike: a low confidence, the candidates named, and a request for the offset."""
    from percussion_gym.audio.audio_offset import require_confident

    heard = standin_recording(SHORT, np.random.default_rng(9), StandInSettings(rate=RATE))
    bar = heard[int(1.3 * RATE) : int(2.3 * RATE)]
    loop = np.tile(bar, 9)
    estimate = estimate_audio_offset(loop, [r.audio for r in renders], RATE)
    assert estimate.confidence < 0.1 and len(estimate.candidates) == 4
    with pytest.raises(AudioError, match=r"loop.wav: the recording's offset is ambiguous .*--audio-offset SECONDS"):
        require_confident(estimate, "loop.wav")
    good = estimate_audio_offset(heard, [r.audio for r in renders], RATE)
    assert require_confident(good, "take.wav") is good


@pytest.mark.parametrize("offset_s, snr_db, rate", [(0.137, 20.0, 48000), (0.421, 30.0, 44100)])
def test_the_offset_is_recovered_within_5_ms(renders, offset_s, snr_db, rate):
    # another seed state, another instrument, reverb, microphone colouring, hum, noise, gain, another rate
    settings = StandInSettings(audio_offset_s=offset_s, snr_db=snr_db, rate=rate)
    heard = standin_recording(SHORT, np.random.default_rng(9), settings)
    if rate != RATE:
        from scipy.signal import resample_poly

        heard = resample_poly(heard, 147, 160).astype(np.float32)
    estimate = estimate_audio_offset(heard, [r.audio for r in renders], RATE)
    assert abs(estimate.audio_offset_s - offset_s) < 0.005
    assert estimate.confidence > 0.3
    with pytest.raises(AudioError, match="shorter than the motion .* by more than the 50 ms"):
        estimate_audio_offset(heard[: RATE], [r.audio for r in renders], RATE)


def test_the_calibration_closes_the_timbre_and_level_gap_and_round_trips(renders, standin_flac, tmp_path):
    rec = read_recording(standin_flac)
    offset = estimate_audio_offset(rec.samples, [r.audio for r in renders], RATE).audio_offset_s
    segment = rec.motion_segment(offset, renders[0].duration_s)
    calibration = fit_calibration(segment, [r.events for r in renders[:2]], renders[0].duration_s, max_evaluations=80)
    errors = calibration.report["spectrum_error_db"]
    assert errors["fitted"] < 0.5 * errors["before_gains"]
    assert calibration.scales["woven"]["frequency"] == pytest.approx(1.12, abs=0.08)  # the stand-in's instrument
    # a render it never saw: its impacts heard with the default and with the calibrated synthesis
    heard = {name: synthesize(renders[2].events, renders[2].duration_s, sound, np.random.default_rng(1))
             for name, sound in (("default", None), ("calibrated", calibration.sound))}
    from percussion_gym.audio.features import compute_features

    target = compute_features(segment, RATE, fmin=500.0, fmax=16000.0)
    terms = {name: raw_terms(target, compute_features(a, RATE, fmin=500.0, fmax=16000.0)) for name, a in heard.items()}
    assert terms["calibrated"]["timbre"] > terms["default"]["timbre"] + 0.1
    assert terms["calibrated"]["loudness"] > terms["default"]["loudness"]
    path = calibration.save(tmp_path / "calibration.json")
    loaded = SoundCalibration.load(path)
    assert loaded.sound == calibration.sound and loaded.scales == calibration.scales
    assert np.array_equal(spectrum_db(heard["calibrated"]),
                          spectrum_db(synthesize(renders[2].events, renders[2].duration_s, loaded.sound,
                                                 np.random.default_rng(1))))
    (tmp_path / "bad.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(AudioError, match="bad.json: not a sound calibration"):
        SoundCalibration.load(tmp_path / "bad.json")


def test_the_env_hears_the_robot_against_the_recording(standin_flac):
    gym = pytest.importorskip("gymnasium")
    env = gym.make("PercussionGym/CaxixiRefine-v4", demo=SHORT, target_audio=str(standin_flac),
                   n_target_renders=3, disable_env_checker=True)
    raw = env.unwrapped
    target = raw.context.target
    assert target.recording["audio_offset_s"] == pytest.approx(StandInSettings().audio_offset_s, abs=0.005)
    assert target.sound is not None and target.sound == SoundCalibration.load_dict(target.recording["calibration"]).sound
    env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
    robot = info["clip_similarity"]
    shake, silence = target.score(target.random.audio)[0], target.score(0.0 * target.target.audio)[0]
    assert robot > shake >= silence
    # raw terms, unnormalised: the random shake is closer than silence too
    from percussion_gym.audio.similarity import similarity

    raw_score = {name: similarity(target.features, target.features_of(audio))[0]
                 for name, audio in (("shake", target.random.audio), ("silence", 0.0 * target.target.audio))}
    assert raw_score["shake"] > raw_score["silence"]


def test_an_attached_recording_is_kept_in_the_npz(tmp_path, standin_flac):
    from percussion_gym.demo.readers.native import read_npz, write_npz

    rec = read_recording(standin_flac)
    demo = attach(SHORT, rec, 0.3)
    write_npz(demo, tmp_path / "take.npz")
    back = read_npz(tmp_path / "take.npz")
    assert back.audio.offset_s == pytest.approx(-0.3) and back.audio.rate_hz == RATE
    assert np.allclose(back.audio.samples, rec.samples)


def test_the_reader_option_attaches_a_recording(tmp_path, standin_flac):
    from percussion_gym.demo.loading import load_demonstration
    from percussion_gym.demo.readers.native import write_npz

    write_npz(SHORT, tmp_path / "take.npz")
    demo = load_demonstration(tmp_path / "take.npz", audio=str(standin_flac), audio_offset_s="0.3")
    assert demo.audio.offset_s == pytest.approx(-0.3) and demo.audio.samples.size == read_recording(standin_flac).samples.size
    with pytest.raises(AudioError, match="no such audio file"):
        load_demonstration(tmp_path / "take.npz", audio=str(tmp_path / "none.wav"))


def test_our_mel_bands_and_onsets_agree_with_librosa():
    """librosa is the reference for the features (HTK mel scale, bands of unit sum here:
    a band's value is the mean power in it; librosa's bands are unnormalised)."""
    import librosa

    from percussion_gym.audio.features import compute_features, mel_filterbank

    ours, _ = mel_filterbank(RATE, 1024, 40, 500.0, 16000.0)
    theirs = librosa.filters.mel(sr=RATE, n_fft=1024, n_mels=40, fmin=500.0, fmax=16000.0, htk=True, norm=None)
    theirs = theirs / theirs.sum(axis=1, keepdims=True)
    assert np.abs(ours - theirs).max() < 1e-3
    rng = np.random.default_rng(0)
    audio = np.zeros(RATE * 2, np.float32)
    audio[rng.integers(0, audio.size - 2000, 40)] = 1.0
    audio = np.convolve(audio, np.exp(-np.arange(400) / 40.0) * rng.standard_normal(400))[: audio.size]
    features = compute_features(audio.astype(np.float32), RATE, fmin=500.0, fmax=16000.0)
    spec = np.abs(librosa.stft(audio, n_fft=1024, hop_length=441, window="hann", center=True)) ** 2
    log_mel = librosa.power_to_db(theirs @ spec, ref=1.0, amin=1e-12, top_db=None)
    onset = librosa.onset.onset_strength(S=log_mel, lag=1, max_size=1, aggregate=np.sum, center=False)
    assert onset.size == features.onset.size  # frame i centred at i hops in both
    # tolerance: our analysis window is the symmetric Hann without its zero end points,
    # librosa's the periodic one; the envelopes still agree frame for frame
    assert np.corrcoef(features.onset, onset)[0, 1] > 0.95


@pytest.mark.long
def test_listen_hears_the_robot_against_a_recording_trimmed_to_the_take_or_not(tmp_path, standin_flac, capsys):
    """``listen`` against the stand-in take (motion from 0.3 s, 0.5 s of room after it), and
    against it cut to start 0.283 s before the motion and to end with it: the offsets (within
    5 ms) and the same figures; bad audio is a clear error with nothing written. One test: both
    takes are heard in one process (the untrimmed one is the reference of the trimmed)."""
    from percussion_gym.cli import main
    from percussion_gym.demo.readers.native import write_npz

    npz = write_npz(SHORT, tmp_path / "short.npz")
    samples, rate = sf.read(standin_flac, dtype="float32")
    trimmed = tmp_path / "trimmed.flac"
    sf.write(trimmed, samples[int(round(0.017 * rate)) : int(round(6.3 * rate))], rate, subtype="PCM_24")
    reports = {}
    for name, path in (("untrimmed", standin_flac), ("trimmed", trimmed)):
        assert main(["listen", str(npz), "--audio", str(path), "--out", str(tmp_path / name), "--json"]) == 0
        reports[name] = json.loads(capsys.readouterr().out)
    report = reports["untrimmed"]
    assert report["audio_offset_s"] == pytest.approx(0.3, abs=0.005)
    assert report["similarity"] > report["random_motion_similarity"]
    assert report["calibration"]["report"]["spectrum_error_db"]["fitted"] < 5.0
    assert SoundCalibration.load(report["files"]["calibration.json"]).sound is not None
    assert reports["trimmed"]["audio_offset_s"] == pytest.approx(0.283, abs=0.005)
    assert reports["trimmed"]["audio_offset_s"] - report["audio_offset_s"] == pytest.approx(-0.017, abs=0.002)
    for key in ("similarity", "ceiling_similarity", "random_motion_similarity"):
        assert reports["trimmed"][key] == pytest.approx(report[key], abs=0.02), key
    # bad audio: a clear error, nothing written
    (tmp_path / "noise.wav").write_text("x")
    assert main(["listen", str(npz), "--audio", str(tmp_path / "noise.wav"), "--out", str(tmp_path / "out2")]) != 0
    assert not (tmp_path / "out2").exists()
    assert "noise.wav" in capsys.readouterr().err
