"""Retargeting, the reproduction chain (fit → IK → limits), export and the CLI."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from percussion_gym.cli import main
from percussion_gym.demo.loading import load_demonstration
from percussion_gym.errors import PercussionGymError, UnreachablePoseError
from percussion_gym.reproduction import ReproductionConfig, reproduce
from percussion_gym.robot import ur3
from percussion_gym.robot.export import resample_for_controller, urscript, write_joint_csv
from percussion_gym.robot.kinematics import fk
from percussion_gym.robot.limits import limit_ratios
from percussion_gym.robot.retarget import Placement, auto_place, default_tool, flange_targets, invert


@pytest.fixture(scope="module")
def short_demo():
    return load_demonstration("builtin:samba").slice_time(2.0, 6.0)


def test_targets_put_the_instrument_where_the_demonstration_says(short_demo):
    placement = Placement((0.05, -0.02, 0.3), yaw_rad=0.4)
    position, rotation = short_demo.position[short_demo.valid], short_demo.rotation[np.flatnonzero(short_demo.valid)]
    targets = flange_targets(position, rotation, placement)
    instrument = targets @ placement.tool
    expected = placement.base_from_shoulder[:3, :3] @ position.T + np.asarray(placement.shoulder_in_base_m)[:, None]
    np.testing.assert_allclose(instrument[:, :3, 3], expected.T, atol=1e-12)
    # the instrument axis (its z) points from the flange back along -z of the flange
    np.testing.assert_allclose(targets[:, :3, 2], -instrument[:, :3, 2], atol=1e-12)
    assert np.allclose(invert(invert(default_tool())), default_tool())


def test_placement_validation():
    with pytest.raises(PercussionGymError, match="shoulder_in_base_m"):
        Placement((0.0, 0.0))
    with pytest.raises(PercussionGymError, match="scale"):
        Placement(scale=0.0)
    with pytest.raises(PercussionGymError, match="not finite"):
        flange_targets(np.full((2, 3), np.nan), Rotation.identity(2), Placement())


@pytest.mark.parametrize("method", ["qp", "timescale", "paper"])
def test_every_limit_method_gives_a_reference_within_limits(short_demo, method):
    result = reproduce(short_demo, ReproductionConfig(limits=method))
    v_ratio, a_ratio = limit_ratios(result.t_ref_s, result.q_ref, ur3.MAX_JOINT_SPEED_RAD_S, ur3.PLAYING_ACCEL_LIMIT_RAD_S2)
    report = result.report
    assert report["reachable_fraction"] == 1.0 and report["reach_margin"]["overall"] > 0
    assert v_ratio <= 1 + 1e-6 and report["max_velocity_ratio"] == pytest.approx(v_ratio)
    if method != "paper":  # the paper's removal bounds speed only
        assert a_ratio <= 1 + 1e-6
    if method == "timescale":
        assert report["duration_s"] > short_demo.duration_s
    else:
        assert report["duration_s"] == pytest.approx(short_demo.duration_s, abs=0.01)
    # the IK solution itself reproduces the GP poses exactly
    np.testing.assert_allclose(fk(result.q_ik)[:, :3, 3], result.targets[:, :3, 3], atol=1e-9)


def test_unreachable_poses_are_named_or_dropped(short_demo):
    far = Placement((0.6, 0.0, 0.35))
    with pytest.raises(UnreachablePoseError, match=r"1201 samples are out of the UR3's reach, in \[0\.000, 4\.000\] s"):
        reproduce(short_demo, ReproductionConfig(placement=far, limits="timescale"))
    with pytest.raises(UnreachablePoseError, match="no sample"):
        reproduce(short_demo, ReproductionConfig(placement=far, limits="timescale", allow_partial=True))
    # a placement where the far strokes leave the reach: partial reproduction bridges them
    edge = Placement((0.15, 0.0, 0.35))
    partial = reproduce(short_demo, ReproductionConfig(placement=edge, limits="timescale", allow_partial=True))
    report = partial.report
    assert 0.0 < report["reachable_fraction"] < 1.0 and report["unreachable_ranges_s"]
    assert np.isfinite(partial.q_ref).all()


def test_auto_placement_is_reachable_with_margin(short_demo):
    position, rotation = short_demo.position[short_demo.valid], short_demo.rotation[np.flatnonzero(short_demo.valid)]
    placement, margin = auto_place(position, rotation, offsets_m=(-0.05, 0.0, 0.05))
    assert margin["overall"] > 0
    result = reproduce(short_demo, ReproductionConfig(placement=placement, limits="timescale"))
    assert result.report["reachable_fraction"] == 1.0


def test_csv_keeps_the_velocities_a_reference_was_played_with(tmp_path):
    t = np.arange(0, 1.0, 1 / 300)
    q = np.stack([0.1 * np.sin(2 * np.pi * t + k) for k in range(6)], axis=1)
    qd = np.full_like(q, 0.25)  # not q's derivative: the CSV must keep what it is given
    csv, _ = write_joint_csv(tmp_path / "traj.csv", t, q, sidecar={}, qd=qd)
    np.testing.assert_allclose(np.loadtxt(csv, delimiter=",", skiprows=1)[:, 7:], qd)
    with pytest.raises(PercussionGymError, match="qd"):
        write_joint_csv(tmp_path / "bad.csv", t, q, sidecar={}, qd=qd[:-1])
    assert not (tmp_path / "bad.csv").exists()


def test_csv_sidecar_and_urscript(tmp_path):
    t = np.arange(0, 2.0, 1 / 300)
    q = np.stack([0.1 * np.sin(2 * np.pi * t + k) for k in range(6)], axis=1)
    csv, sidecar = write_joint_csv(tmp_path / "traj.csv", t, q, sidecar={"limits": {"method": "qp"}})
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 1:7], q, atol=1e-8)
    np.testing.assert_allclose(table[:, 7], 0.1 * 2 * np.pi * np.cos(2 * np.pi * t), atol=2e-3)
    info = json.loads(sidecar.read_text())
    assert info["joint_order"][0] == "shoulder_pan" and info["rate_hz"] == pytest.approx(300.0) and info["limits"]["method"] == "qp"
    program = urscript(t, q)
    lines = program.splitlines()
    assert lines[0].startswith("def ") and sum("movej(" in line for line in lines) == 1
    grid, _ = resample_for_controller(t, q, "cb3")
    assert program.count("send([") == grid.size and program.count("servoj(") == 1  # one servoj, in send()
    assert np.allclose(np.diff(grid), 1 / 125)
    assert program.index("movej(") < program.index("send([")  # the approach first
    assert resample_for_controller(t, q, "e-series")[0].size == pytest.approx(2 * 500 - 0, abs=2)
    with pytest.raises(PercussionGymError, match="NaN"):
        urscript(t, np.where(t[:, None] > 1, np.nan, q))
    with pytest.raises(PercussionGymError, match="controller"):
        urscript(t, q, controller="cb2")


def test_reproduce_command_json(tmp_path, capsys):
    pytest.importorskip("mujoco")
    assert main(["reproduce", "builtin:eighths", "--out", str(tmp_path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("reachable_fraction", "max_velocity_ratio", "max_acceleration_ratio", "tracking_rms_rad", "pose_rms_m", "pose_rms_rad"):
        assert np.isfinite(report[key])
    assert report["max_velocity_ratio"] <= 1 + 1e-6 and report["max_acceleration_ratio"] <= 1 + 1e-6
    assert report["tracking_rms_rad"] <= 0.010
    for path in report["files"].values():
        assert (tmp_path / path.split("/")[-1]).exists()
    assert "servoj(q, 0, 0, 0.0080, 0.05, 1000)" in (tmp_path / "trajectory.script").read_text()  # cb3, v10's


def test_reproduce_exports_for_the_asked_controller_and_names_a_bad_one(tmp_path, capsys):
    pytest.importorskip("mujoco")
    assert main(["reproduce", "builtin:eighths", "--out", str(tmp_path / "e"), "--controller", "e-series",
                 "--no-track", "--json"]) == 0
    script = (tmp_path / "e" / "trajectory.script").read_text()
    assert "servoj(q, 0, 0, 0.0020, 0.03, 2000)" in script and script.count("send([") > 20 * 500
    sidecar = json.loads((tmp_path / "e" / "trajectory.json").read_text())
    assert sidecar["urscript_controller"] == "servoj:500:0.03:2000"
    capsys.readouterr()
    assert main(["reproduce", "builtin:eighths", "--out", str(tmp_path / "b"), "--controller", "servoj:200:0.1:300",
                 "--no-track"]) == 2
    err = capsys.readouterr().err
    assert "rate_hz" in err and "Traceback" not in err


def test_limit_stage_on_violating_joints_equals_the_full_qp():
    """The window stage solves only the joints over a limit: the same as the QP on all six."""
    from percussion_gym.demo.synthetic import perform
    from percussion_gym.reproduction import SOUND_BASELINE, reproduce
    from percussion_gym.reproduction.chain import limit_joints_over
    from percussion_gym.robot import limits, ur3

    short = perform("samba", 0, duration_s=3.0).measured

    reproduction = reproduce(short, SOUND_BASELINE)
    t, q = reproduction.t_s[150:570], reproduction.q_ik[150:570]
    full = limits.enforce_limits_qp(t, q, ur3.MAX_JOINT_SPEED_RAD_S, SOUND_BASELINE.accel_limits)
    ours = limit_joints_over(t, q, SOUND_BASELINE.accel_limits)
    assert not np.allclose(full, q)  # the stretch does need the limit stage
    np.testing.assert_allclose(ours, full, rtol=0, atol=1e-9)
