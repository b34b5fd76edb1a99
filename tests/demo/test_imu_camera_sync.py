"""The IMU's clock offset on periodic shakes, at any epoch (pose level: the camera's rotations
with PnP-like noise, no video rendered; the filmed take is in test_reader_video.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from percussion_gym.demo.readers.imu_camera_sync import estimate_imu_offset, fit_at_offset
from percussion_gym.demo.synthetic_take import TakeSettings, pose_level_take
from percussion_gym.errors import DemonstrationError

# docs/results/imu_sync.md: every offset within 0.30 ms of the truth; these takes measured
# 0.003-0.26 ms here; half a millisecond leaves room for another machine's floating point
OFFSET_TOLERANCE_S = 0.0005


def shake(tmp_path, **settings):
    """(settings, frame times, camera <- object, IMU times, IMU rotations) of a 10 s shake whose
    IMU records from 3 s before the video to 3 s after it."""
    s = TakeSettings(duration_s=10.0, imu_span_s=(-3.0, 13.0), **settings)
    return (s, *pose_level_take(s, tmp_path / "imu.csv"))


@pytest.mark.parametrize(("hz", "clock_s", "drift_rad", "start_s"), [
    (1.0, 0.1, 0.25, -5.0),  # drifts under a shake that runs through the whole take
    (3.5, 7.0, 0.25, -5.0),
    (8.0, 3600.0, 0.25, -5.0),
    (1.0, 3600.0, 0.0, 1.0),  # no drift: the shake's start, in the video, tells the lags apart
    (3.5, 0.1, 0.0, 1.0),
    (8.0, 7.0, 0.0, 1.0),
])
def test_the_offset_is_found_within_half_a_ms_at_any_clock_and_shake_frequency(tmp_path, hz, clock_s, drift_rad, start_s):
    s, t, camera, imu_t, imu_rotation = shake(tmp_path, shake_hz=hz, drift_rad=drift_rad, shake_start_s=start_s,
                                              imu_offset_s=clock_s)
    found = estimate_imu_offset(t, camera, imu_t, imu_rotation)
    assert found.offset_s == pytest.approx(clock_s, abs=OFFSET_TOLERANCE_S)
    assert found.confidence >= 0.5 and found.method == "rotation fit"
    # the half- and whole-period twins are among the candidates, and worse
    twins = [lag for lag, _ in found.candidates[1:]]
    assert twins and all(abs(lag - clock_s) > 0.05 for lag in twins)
    assert found.residual_deg < 0.7  # the rotation noise (0.3 deg per axis: 0.52 deg RMS)
    if drift_rad == 0:  # a turn about one axis leaves the mounting free about that axis: only the product counts
        return
    # the fitted rotations are the take's
    assert np.degrees((found.mount * Rotation.from_rotvec(s.imu_mount_rotvec).inv()).magnitude()) < 0.5
    assert np.degrees((found.world * Rotation.from_rotvec(s.imu_world_rotvec).inv()).magnitude()) < 0.5


def test_a_truly_periodic_take_asks_for_the_offset_instead_of_guessing(tmp_path):
    """One axis, no drift, shaking all through: every half period explains the take as well."""
    _, t, camera, imu_t, imu_rotation = shake(tmp_path, shake_hz=3.5, shake_start_s=-5.0, imu_offset_s=1000.0)
    with pytest.raises(DemonstrationError, match=r"ambiguous \(confidence 0\.\d\d\).*imu_offset_s=.*sync=tap"):
        estimate_imu_offset(t, camera, imu_t, imu_rotation)
    given = fit_at_offset(t, camera, imu_t, imu_rotation, 1000.0)  # the answer to the question
    assert given.method == "given" and given.offset_s == 1000.0 and given.residual_deg < 0.7
    with pytest.raises(DemonstrationError, match="does not cover the video"):
        fit_at_offset(t, camera, imu_t, imu_rotation, 50.0)


def test_a_sync_tap_pins_the_offset(tmp_path):
    _, t, camera, imu_t, imu_rotation = shake(tmp_path, shake_hz=8.0, shake_start_s=1.0, tap_at_s=0.5,
                                              imu_offset_s=7.0)
    found = estimate_imu_offset(t, camera, imu_t, imu_rotation, sync="tap")
    assert found.method == "sync tap" and found.offset_s == pytest.approx(7.0, abs=OFFSET_TOLERANCE_S)
    assert all(abs(lag - 7.0) < 2 / 30 for lag, _ in found.candidates)  # only lags within the tap's frames
    _, t, camera, imu_t, imu_rotation = shake(tmp_path, shake_hz=3.5, shake_start_s=-5.0, imu_offset_s=7.0)
    with pytest.raises(DemonstrationError, match="no tap found in the video.*hold the instrument still"):
        estimate_imu_offset(t, camera, imu_t, imu_rotation, sync="tap")
    with pytest.raises(DemonstrationError, match="sync must be"):
        estimate_imu_offset(t, camera, imu_t, imu_rotation, sync="clap")


def test_a_bound_on_the_offset_and_streams_that_never_meet_are_clear(tmp_path):
    _, t, camera, imu_t, imu_rotation = shake(tmp_path, shake_hz=3.5, drift_rad=0.25, imu_offset_s=0.137)
    bounded = estimate_imu_offset(t, camera, imu_t, imu_rotation, max_offset_s=2.0)
    assert bounded.offset_s == pytest.approx(0.137, abs=OFFSET_TOLERANCE_S)
    with pytest.raises(DemonstrationError, match="do not overlap at any allowed offset"):
        estimate_imu_offset(t, camera, imu_t - 500.0, imu_rotation, max_offset_s=2.0)
    with pytest.raises(DemonstrationError, match="fewer than 20 detected frames"):
        estimate_imu_offset(t[:10], camera[:10], imu_t, imu_rotation)


@pytest.mark.parametrize("ppm", [0.0, 300.0, -150.0])  # on a 3.5 Hz shake (a 1 Hz one: too slow to tell 300 ppm)
def test_the_imu_clocks_rate_is_found_with_its_offset(tmp_path, ppm):
    """A small board's crystal runs tens to hundreds of ppm off: 300 ppm is 3 ms over the 10 s
    take, a degree of a 3.5 Hz shake, which a constant offset would leave at both ends."""
    s, t, camera, imu_t, imu_rotation = shake(tmp_path, shake_hz=3.5, drift_rad=0.25, shake_start_s=-5.0,
                                              imu_offset_s=7.0, imu_clock_ppm=ppm)
    found = estimate_imu_offset(t, camera, imu_t, imu_rotation)
    assert found.drift_ppm == pytest.approx(ppm, abs=30.0)
    assert found.offset_s == pytest.approx(7.0, abs=OFFSET_TOLERANCE_S)
    assert np.abs(found.imu_time(t) - (7.0 + (1 + 1e-6 * ppm) * t)).max() < OFFSET_TOLERANCE_S
    assert found.residual_deg < 0.7 and found.report()["drift_ppm"] == found.drift_ppm
