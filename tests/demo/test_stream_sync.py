import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from percussion_gym.demo.stream_sync import TimedStream, demonstration_from_streams, synchronize
from percussion_gym.errors import DemonstrationError, SyncError


def truth_position(t):
    return np.stack([0.3 + 0.04 * np.sin(2 * np.pi * 0.8 * t), 0.02 * np.cos(2 * np.pi * 0.5 * t), -0.2 + 0.01 * t], axis=1)


def truth_rotation(t):
    return Rotation.from_rotvec(np.stack([0.4 * np.sin(2 * np.pi * 0.6 * t), 0.2 * t, 0.3 * np.cos(2 * np.pi * 0.4 * t)], axis=1))


def truth_opening(t):
    return 0.04 + 0.02 * np.sin(2 * np.pi * 1.2 * t)


def test_three_sensors_with_clock_offsets_match_the_truth():
    # Each sensor's clock = common clock - offset; stamps start at different times.
    offsets = {"displacement": 0.013, "imu": -0.021, "camera": 0.5}
    t_disp = np.arange(0, 6, 1 / 800)
    t_imu = np.arange(0.1, 6.2, 1 / 200)
    t_cam = np.arange(-0.3, 5.6, 1 / 30)
    streams = [
        TimedStream("displacement", t_disp, truth_opening(t_disp + offsets["displacement"]), offsets["displacement"]),
        TimedStream("imu", t_imu, truth_rotation(t_imu + offsets["imu"]), offsets["imu"]),
        TimedStream("camera", t_cam, truth_position(t_cam + offsets["camera"]), offsets["camera"]),
    ]
    demo, result = demonstration_from_streams(streams[2], streams[1], 300.0, extra=[streams[0]], vector_method="cubic")
    t = result.t_s
    assert t[0] == pytest.approx(max(0.013, 0.1 - 0.021, -0.3 + 0.5))
    assert t[-1] <= min(6 - 1 / 800 + 0.013, 6.2 - 0.021, 5.6 - 1 / 30 + 0.5) + 1e-9
    assert np.diff(t) == pytest.approx(np.full(t.size - 1, 1 / 300))
    assert np.abs(demo.position - truth_position(t)).max() < 1e-4  # 0.1 mm
    assert (demo.rotation * truth_rotation(t).inv()).magnitude().max() < 1e-3
    assert np.abs(result["displacement"] - truth_opening(t)).max() < 1e-4
    assert demo.time_offset_s == pytest.approx(t[0])
    assert demo.rate_hz == pytest.approx(300.0)


def test_linear_and_spline_methods_also_work():
    t = np.arange(0, 3, 1 / 30)
    result = synchronize([TimedStream("rot", t, truth_rotation(t))], 100.0, rotation_method="spline")
    assert (result["rot"] * truth_rotation(result.t_s).inv()).magnitude().max() < 1e-3


def test_no_overlap_is_an_error_naming_the_spans():
    a = TimedStream("a", np.arange(0, 1, 0.01), np.zeros((100, 1)))
    b = TimedStream("b", np.arange(0, 1, 0.01), np.zeros((100, 1)), clock_offset_s=5.0)
    with pytest.raises(SyncError, match=r"do not overlap.*a: \[0\.000") as info:
        synchronize([a, b], 100.0)
    assert isinstance(info.value, DemonstrationError)


@pytest.mark.parametrize(
    "stream, message",
    [
        (TimedStream("s", [0.0, 0.1, 0.1], np.zeros((3, 1))), "time stamp 2 does not increase"),
        (TimedStream("s", [0.0, 0.1], np.zeros((3, 1))), "2 time stamps for 3 samples"),
        (TimedStream("s", [0.0, 0.1, 0.2], np.array([[0.0], [np.nan], [1.0]])), "sample 1 is not finite"),
    ],
)
def test_bad_streams(stream, message):
    with pytest.raises(SyncError, match=message):
        synchronize([stream], 100.0)


def test_bad_options():
    s = TimedStream("s", [0.0, 0.1, 0.2], np.zeros((3, 1)))
    with pytest.raises(SyncError, match="vector_method"):
        synchronize([s], 100.0, vector_method="quadratic")
    with pytest.raises(SyncError, match="rate_hz"):
        synchronize([s], 0.0)
    with pytest.raises(SyncError, match="unique"):
        synchronize([s, s], 10.0)
