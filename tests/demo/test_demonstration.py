import numpy as np
import pytest
from conftest import analytic_pose, make_demo

from percussion_gym.demo.demonstration import AudioClip, Demonstration
from percussion_gym.errors import DemonstrationError, PercussionGymError


def test_construction_zeroes_time_and_estimates_rate():
    t = 5.0 + np.arange(601) / 300.0
    position, rotation = analytic_pose(t)
    d = Demonstration(t, position, rotation)
    assert d.t[0] == 0.0 and d.time_offset_s == pytest.approx(5.0)
    assert d.rate_hz == pytest.approx(300.0)
    assert d.duration_s == pytest.approx(2.0)
    assert d.n_samples == len(d) == 601
    np.testing.assert_allclose(d.rotation.as_quat(), rotation.as_quat())


def test_arrays_are_read_only(demo):
    with pytest.raises(ValueError):
        demo.position[0, 0] = 1.0


def test_quaternions_are_renormalised_within_tolerance():
    d = make_demo()
    quat = d.quat_xyzw * (1 + 5e-4)
    assert np.allclose(np.linalg.norm(d.replace(rotation=quat).quat_xyzw, axis=1), 1.0)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda t, p, q, m: (t[:-1], p, q, m), "shape"),
        (lambda t, p, q, m: (np.r_[t[:5], t[4], t[6:]], p, q, m), "duplicate time stamp at sample 5"),
        (lambda t, p, q, m: (np.r_[t[:5], t[3], t[6:]], p, q, m), "decreasing time stamp at sample 5"),
        (lambda t, p, q, m: (t, np.where(np.arange(len(t))[:, None] == 7, np.nan, p), q, m), "non-finite pose at sample 7"),
        (lambda t, p, q, m: (t, p, np.where(np.arange(len(t))[:, None] == 9, 2 * q, q), m), "sample 9 has norm 2"),
        (lambda t, p, q, m: (t, p, q, np.ones(len(t), bool)), "all 601 samples are marked missing"),
        (lambda t, p, q, m: (t[:200], p[:200], q[:200], m[:200]), "expected at least 1.0 s"),
        (lambda t, p, q, m: (t, p[:, :2], q, m), "shape (601, 3)"),
        (lambda t, p, q, m: (t, p, q[:, :3], m), "(601, 4)"),
    ],
)
def test_bad_input_names_the_problem(change, message):
    d = make_demo()
    t, p, q, m = change(d.t.copy(), d.position.copy(), d.quat_xyzw.copy(), d.missing.copy())
    with pytest.raises(DemonstrationError, match=message.replace("(", r"\(").replace(")", r"\)")) as info:
        Demonstration(t, p, q, missing=m)
    assert isinstance(info.value, PercussionGymError) and isinstance(info.value, ValueError)


def test_missing_samples_may_hold_nan_and_are_normalised_to_nan():
    d = make_demo(missing_ranges=[(0.5, 0.52)])
    assert d.missing.sum() == 7
    assert np.isnan(d.position[d.missing]).all() and np.isnan(d.quat_xyzw[d.missing]).all()
    assert np.allclose(d.rotation[np.flatnonzero(d.missing)[0]].as_quat(), [0, 0, 0, 1])


def test_slice_time_rezeros_and_keeps_offset(demo):
    part = demo.slice_time(0.5, 1.75)
    assert part.t[0] == 0.0 and part.duration_s == pytest.approx(1.25)
    assert part.time_offset_s == pytest.approx(0.5)
    np.testing.assert_array_equal(part.position[0], demo.position[150])
    with pytest.raises(DemonstrationError):
        demo.slice_time(1.0, 0.5)


def test_gaps_are_reported_with_times():
    d = make_demo(missing_ranges=[(0.5, 0.6), (1.2, 1.21)])
    gaps = d.gaps()
    assert [g.n_samples for g in gaps] == [31, 4]
    assert gaps[0].start_s == pytest.approx(0.5) and gaps[0].end_s == pytest.approx(0.6)
    assert gaps[0].duration_s == pytest.approx(0.6 - 0.5 + 2 / 300)


def test_resample_matches_the_analytic_motion():
    d = make_demo(rate_hz=300.0)
    r = d.resample(120.0, method="cubic")
    assert r.rate_hz == pytest.approx(120.0)
    position, rotation = analytic_pose(r.t)
    np.testing.assert_allclose(r.position, position, atol=1e-6)
    assert (r.rotation * rotation.inv()).magnitude().max() < 1e-4


def test_resample_keeps_gaps_missing():
    d = make_demo(missing_ranges=[(0.5, 0.7)])
    r = d.resample(100.0)
    inside = (r.t > 0.5 + 1e-6) & (r.t < 0.7 - 1e-6)
    assert r.missing[inside].all() and not r.missing[~((r.t >= 0.49) & (r.t <= 0.71))].any()


def test_streams_and_audio_are_validated_and_kept():
    d = make_demo()
    position, rotation = analytic_pose(d.t)
    audio = AudioClip(np.zeros(44100), 44100.0)
    d2 = d.replace(streams={"hand": (position + [0, 0, 0.1], rotation)}, audio=audio)
    assert np.allclose(d2.streams["hand"].position[:, 2], position[:, 2] + 0.1)
    assert d2.audio.duration_s == pytest.approx(1.0)
    with pytest.raises(DemonstrationError, match="stream 'hand'"):
        d.replace(streams={"hand": (position[:10], rotation)})
    with pytest.raises(DemonstrationError, match="audio: non-finite sample at index 3"):
        AudioClip(np.r_[0, 0, 0, np.nan], 100.0)
