"""ROS bag reader: ROS 1 and ROS 2 fixtures written with write_rosbag from an analytic motion."""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from scipy.spatial.transform import Rotation

pytest.importorskip("rosbags")

from conftest import analytic_pose
from mutations import damaged_bytes

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.readers.rosbag import read_rosbag, write_rosbag
from percussion_gym.errors import DemonstrationError

TOPIC = "/vicon/Shaker/Shaker"
SHOULDER = "/vicon/Shoulder/Shoulder"
START_S = 10.0  # clean stamps; see test_epoch_stamps for realistic ones
VARIANTS = [(1, "TransformStamped"), (1, "PoseStamped"), (2, "TransformStamped"), (2, "PoseStamped")]


def bag_path(tmp_path: Path, version: int, stem: str = "rec") -> Path:
    return tmp_path / (f"{stem}.bag" if version == 1 else stem)


def stamps(duration_s: float = 2.5, rate_hz: float = 200.0, start_s: float = START_S) -> np.ndarray:
    return start_s + np.arange(round(duration_s * rate_hz) + 1) / rate_hz


def truth(t_abs: np.ndarray) -> tuple[np.ndarray, Rotation]:
    return analytic_pose(t_abs - START_S)


def shoulder(t_abs: np.ndarray) -> tuple[np.ndarray, Rotation]:
    """Constant velocity about a fixed axis: linear interpolation and SLERP are exact."""
    s = t_abs - START_S
    position = np.array([0.1, 0.2, 1.4]) + np.outer(s, [0.02, -0.01, 0.005])
    rotation = Rotation.from_rotvec([0.1, 0.2, 0.3]) * Rotation.from_rotvec(np.outer(s, [0.0, 0.15, 0.1]))
    return position, rotation


def write_truth(path: Path, t_abs: np.ndarray, version: int = 1, **options) -> Path:
    position, rotation = truth(t_abs)
    return write_rosbag(path, TOPIC, t_abs, position, rotation.as_quat(), version=version, **options)


def assert_close(demo: Demonstration, position: np.ndarray, rotation: Rotation, tol: float = 1e-6) -> None:
    ok = demo.valid
    assert np.max(np.abs(demo.position[ok] - position[ok])) < tol
    assert np.max((demo.rotation[ok].inv() * rotation[ok]).magnitude()) < tol


# ---------------------------------------------------------------- motion
@pytest.mark.parametrize("version, msgtype", VARIANTS)
def test_recovers_the_analytic_motion(tmp_path, version, msgtype):
    t = stamps()
    path = write_truth(bag_path(tmp_path, version), t, version, msgtype=msgtype)
    demo = read_rosbag(path)
    assert demo.n_samples == t.size and not demo.missing.any()
    assert demo.rate_hz == pytest.approx(200.0) and demo.time_offset_s == pytest.approx(START_S)
    assert_close(demo, *truth(t))
    assert demo.metadata["ros_version"] == version
    assert demo.metadata["msgtype"] == f"geometry_msgs/msg/{msgtype}"
    assert demo.metadata["topic"] == TOPIC and demo.name == "rec"


def test_bare_storage_files_and_mcap(tmp_path):
    t = stamps(1.5)
    sqlite = write_truth(tmp_path / "sq", t, 2)
    mcap = write_truth(tmp_path / "mc", t, 2, storage="mcap")
    assert sorted(os.listdir(sqlite)) == ["metadata.yaml", "sq.db3"]
    for path in (mcap, sqlite / "sq.db3", mcap / "mc.mcap"):
        assert_close(read_rosbag(path), *truth(t))


def test_epoch_stamps_keep_the_offset_and_rate(tmp_path):
    t = stamps(2.0, 100.0, start_s=1.7e9)
    position, rotation = analytic_pose(t - t[0])
    demo = read_rosbag(write_rosbag(tmp_path / "epoch.bag", TOPIC, t, position, rotation.as_quat()))
    assert demo.time_offset_s == pytest.approx(1.7e9, abs=1e-6)
    assert demo.rate_hz == pytest.approx(100.0, rel=1e-6) and demo.n_samples == t.size
    assert_close(demo, position, rotation, tol=1e-5)


def test_rate_override_sets_the_grid(tmp_path):
    t = stamps()
    demo = read_rosbag(write_truth(tmp_path / "r.bag", t), rate_hz=100.0)
    assert demo.n_samples == 251 and demo.rate_hz == pytest.approx(100.0)
    assert_close(demo, *truth(t[::2]))


# ---------------------------------------------------------------- occlusion and order
@pytest.mark.parametrize("version", [1, 2])
def test_dropped_messages_are_missing_samples_at_their_times(tmp_path, version):
    t = stamps()
    position, rotation = truth(t)
    position[100:140] = np.nan  # 40 messages not published: 0.2 s occlusion
    position[300] = np.nan  # one dropped message: 2 steps, more than 1.5
    demo = read_rosbag(
        write_rosbag(bag_path(tmp_path, version), TOPIC, t, position, rotation.as_quat(), version=version)
    )
    assert demo.n_samples == t.size
    assert np.flatnonzero(demo.missing).tolist() == list(range(100, 140)) + [300]
    np.testing.assert_allclose(demo.t[demo.missing][[0, -1]], [0.5, 1.5])
    assert_close(demo, *truth(t))
    assert demo.metadata["n_messages"] == t.size - 41


def test_bag_order_differs_from_stamp_order(tmp_path):
    t = stamps()
    rng = np.random.default_rng(0)
    receive = t + rng.uniform(0.0, 0.02, t.size)  # latency reorders messages in the bag
    assert (np.diff(receive) < 0).any()
    demo = read_rosbag(write_truth(tmp_path / "late.bag", t, receive_t_s=receive))
    assert not demo.missing.any()
    assert_close(demo, *truth(t))


def test_duplicate_stamps_name_the_topic_and_messages(tmp_path):
    t = stamps()
    t[51] = t[50]
    with pytest.raises(
        DemonstrationError, match=rf"dup\.bag: topic '{TOPIC}': messages 50 and 51 have the same header stamp"
    ):
        read_rosbag(write_truth(tmp_path / "dup.bag", t))


# ---------------------------------------------------------------- reference
@pytest.mark.parametrize("version", [1, 2])
def test_reference_topic_at_another_rate(tmp_path, version):
    t = stamps()
    t_ref = stamps(rate_hz=120.0)
    rel_position, rel_rotation = truth(t)
    ref_position, ref_rotation = shoulder(t)
    lab_position = ref_position + ref_rotation.apply(rel_position)
    lab_rotation = ref_rotation * rel_rotation
    ref_p, ref_r = shoulder(t_ref)
    path = write_rosbag(
        bag_path(tmp_path, version),
        TOPIC,
        t,
        lab_position,
        lab_rotation.as_quat(),
        version=version,
        extra_topics={SHOULDER: (t_ref, ref_p, ref_r.as_quat())},
    )
    with pytest.raises(DemonstrationError, match="several pose topics"):
        read_rosbag(path)
    demo = read_rosbag(path, topic=TOPIC, reference_topic=SHOULDER)
    assert demo.metadata["reference_topic"] == SHOULDER
    assert not demo.missing.any()
    assert_close(demo, rel_position, rel_rotation)
    lab = read_rosbag(path, topic=TOPIC.lstrip("/"))  # the leading slash is optional
    assert_close(lab, lab_position, lab_rotation)


def test_reference_is_never_extrapolated(tmp_path):
    t = stamps()
    t_ref = stamps(1.5, 100.0, start_s=START_S + 0.5)
    ref_p, ref_r = shoulder(t_ref)
    ref_p[50:60] = np.nan  # the shoulder lost for 0.1 s
    path = write_truth(tmp_path / "cover.bag", t, extra_topics={SHOULDER: (t_ref, ref_p, ref_r.as_quat())})
    demo = read_rosbag(path, topic=TOPIC, reference_topic=SHOULDER)
    inside = (demo.t >= 0.5 - 1e-9) & (demo.t <= 2.0 + 1e-9)
    hole = (demo.t > 0.5 + 0.49 + 1e-9) & (demo.t < 0.5 + 0.60 - 1e-9)
    np.testing.assert_array_equal(demo.missing, ~inside | hole)


# ---------------------------------------------------------------- bad input
def _write_other(path: Path, version: int, topics: dict[str, str]) -> Path:
    """A bag with std_msgs/msg/String topics (and no pose)."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if version == 1 else Stores.ROS2_HUMBLE)
    writer = Writer1(path) if version == 1 else Writer2(path, version=9)
    serialize = store.serialize_ros1 if version == 1 else store.serialize_cdr
    with writer:
        for topic, text in topics.items():
            connection = writer.add_connection(topic, "std_msgs/msg/String", typestore=store)
            for i in range(3):
                msg = store.types["std_msgs/msg/String"](data=text)
                writer.write(connection, (i + 1) * 10**9, serialize(msg, "std_msgs/msg/String"))
    return path


@pytest.mark.parametrize("version", [1, 2])
def test_no_pose_topic_and_wrong_message_type(tmp_path, version):
    path = _write_other(bag_path(tmp_path, version, "chat"), version, {"/chatter": "hi"})
    with pytest.raises(DemonstrationError, match=r"chat(\.bag)?: no pose topic .*'/chatter'"):
        read_rosbag(path)
    with pytest.raises(DemonstrationError, match=r"topic '/chatter' carries std_msgs/msg/String; expected"):
        read_rosbag(path, topic="/chatter")


def test_unknown_topics_list_the_candidates(tmp_path):
    path = write_truth(tmp_path / "u.bag", stamps())
    with pytest.raises(DemonstrationError, match=rf"no instrument topic '/vicon/Drum/Drum'.*{TOPIC}"):
        read_rosbag(path, topic="/vicon/Drum/Drum")
    with pytest.raises(DemonstrationError, match="no reference topic '/shoulder'"):
        read_rosbag(path, reference_topic="/shoulder")
    with pytest.raises(DemonstrationError, match="is the instrument topic"):
        read_rosbag(path, reference_topic=TOPIC)
    with pytest.raises(DemonstrationError, match=r"u\.bag: rate_hz must be a positive"):
        read_rosbag(path, rate_hz=0.0)


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("empty.bag", b"", "file is empty"),
        ("junk.bag", bytes(range(256)) * 4, "cannot read the ROS bag"),
        ("junk.mcap", b"not an mcap file at all" * 10, "cannot read the ROS bag"),
        ("junk.db3", b"SQLite format 3\x00" + b"\x01" * 200, "cannot read the ROS bag"),
        ("notes.txt", b"hello", "unknown ROS bag type"),
    ],
)
def test_empty_and_garbage_files(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(DemonstrationError, match=message) as info:
        read_rosbag(path)
    assert name in str(info.value)


def test_missing_paths_and_folders(tmp_path):
    with pytest.raises(DemonstrationError, match="not found"):
        read_rosbag(tmp_path / "nowhere.bag")
    (tmp_path / "folder").mkdir()
    with pytest.raises(DemonstrationError, match="no metadata.yaml"):
        read_rosbag(tmp_path / "folder")
    bag = write_truth(tmp_path / "two", stamps(), 2)
    (bag / "two.db3").unlink()
    with pytest.raises(DemonstrationError, match="two: cannot read the ROS bag"):
        read_rosbag(bag)


def test_short_recording_and_no_valid_samples(tmp_path):
    with pytest.raises(DemonstrationError, match=r"short\.bag: .*at least 1"):
        read_rosbag(write_truth(tmp_path / "short.bag", stamps(0.5)))
    t = stamps()
    position, _ = truth(t)
    with pytest.raises(DemonstrationError, match=r"zero\.bag: topic .* 0 valid message\(s\) of 501"):
        read_rosbag(write_rosbag(tmp_path / "zero.bag", TOPIC, t, position, np.zeros((t.size, 4))))
    with pytest.raises(DemonstrationError, match=r"one\.bag: topic .* has 1 message"):
        read_rosbag(write_rosbag(tmp_path / "one.bag", TOPIC, t[:1], position[:1], [[0, 0, 0, 1.0]]))


def test_bad_values_name_the_message(tmp_path):
    t = stamps()
    position, rotation = truth(t)
    quat = rotation.as_quat()
    quat[7] *= 2.0
    with pytest.raises(DemonstrationError, match=r"norm\.bag: topic .*: message 7 has a quaternion of norm 2"):
        read_rosbag(write_rosbag(tmp_path / "norm.bag", TOPIC, t, position, quat))
    position[9] = 1e6
    with pytest.raises(DemonstrationError, match=r"far\.bag: topic .*: message 9 puts the body"):
        read_rosbag(write_rosbag(tmp_path / "far.bag", TOPIC, t, position, rotation.as_quat()))


def test_missing_rosbags_names_the_extra(tmp_path, monkeypatch):
    path = write_truth(tmp_path / "x.bag", stamps())
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(DemonstrationError, match=r'pip install "percussion-gym\[rosbag\]"'):
        read_rosbag(path)


# ---------------------------------------------------------------- writer
def test_writer_is_atomic(tmp_path):
    t = stamps(1.5)
    position, rotation = truth(t)
    path = write_truth(tmp_path / "keep.bag", t)
    before = path.read_bytes()
    with pytest.raises(DemonstrationError, match="expected 301 positions"):
        write_rosbag(path, TOPIC, t, position[:-1], rotation.as_quat())
    with pytest.raises(DemonstrationError, match="unknown pose message type"):
        write_rosbag(path, TOPIC, t, position, rotation.as_quat(), msgtype="Odometry")
    with pytest.raises(DemonstrationError, match=r"\*\.bag"):
        write_rosbag(tmp_path / "plain", TOPIC, t, position, rotation.as_quat(), version=1)
    folder = write_truth(tmp_path / "folder", t, 2)
    with pytest.raises(DemonstrationError, match="exists already"):
        write_truth(folder, t, 2)
    with pytest.raises(DemonstrationError, match="cannot write the ROS bag"):
        write_rosbag(tmp_path / "neg.bag", TOPIC, t, position, rotation.as_quat(), frame_id=None)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["folder", "keep.bag"]


# ---------------------------------------------------------------- damage
def _fixture_bags() -> dict[str, bytes]:
    """Small valid bags (bytes of the ROS 1 file and of the ROS 2 storage files)."""
    t = stamps(1.2, 100.0)
    position, rotation = truth(t)
    position[40:45] = np.nan
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        write_rosbag(folder / "v.bag", TOPIC, t, position, rotation.as_quat())
        write_rosbag(folder / "sq", TOPIC, t, position, rotation.as_quat(), version=2, msgtype="PoseStamped")
        write_rosbag(folder / "mc", TOPIC, t, position, rotation.as_quat(), version=2, storage="mcap")
        return {
            "bag": (folder / "v.bag").read_bytes(),
            "db3": (folder / "sq" / "sq.db3").read_bytes(),
            "db3_meta": (folder / "sq" / "metadata.yaml").read_bytes(),
            "mcap": (folder / "mc" / "mc.mcap").read_bytes(),
            "mcap_meta": (folder / "mc" / "metadata.yaml").read_bytes(),
        }


BAGS = _fixture_bags()


def _read_or_refuse(path: Path) -> None:
    try:
        demo = read_rosbag(path)
    except DemonstrationError as exc:
        assert path.name in str(exc)
    else:
        assert isinstance(demo, Demonstration)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=damaged_bytes(BAGS["bag"]))
def test_damaged_ros1_bag_reads_or_raises_the_documented_error(tmp_path, blob):
    path = tmp_path / "damaged.bag"
    path.write_bytes(blob)
    _read_or_refuse(path)


def _damaged_folder(tmp_path: Path, storage: str, blob: bytes) -> Path:
    folder = tmp_path / ("sq" if storage == "db3" else "mc")
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    (folder / "metadata.yaml").write_bytes(BAGS[f"{storage}_meta"])
    (folder / f"{folder.name}.{storage}").write_bytes(blob)
    return folder


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=damaged_bytes(BAGS["db3"]))
def test_damaged_ros2_sqlite_bag_reads_or_raises_the_documented_error(tmp_path, blob):
    _read_or_refuse(_damaged_folder(tmp_path, "db3", blob))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=damaged_bytes(BAGS["mcap"]))
def test_damaged_ros2_mcap_bag_reads_or_raises_the_documented_error(tmp_path, blob):
    _read_or_refuse(_damaged_folder(tmp_path, "mcap", blob))
