import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from percussion_gym.cli import main
from percussion_gym.demo.synthetic import BUILTIN_STYLES
from percussion_gym.robot import ur3

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_list_names_every_builtin(capsys):
    assert main(["inspect", "--list"]) == 0
    out = capsys.readouterr().out
    assert len(BUILTIN_STYLES) >= 3
    for name in BUILTIN_STYLES:
        assert f"builtin:{name}" in out


@pytest.mark.parametrize("name", sorted(BUILTIN_STYLES))
def test_inspect_json_has_the_documented_keys(capsys, name):
    assert main(["inspect", f"builtin:{name}", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["duration_s"] == pytest.approx(20.0)
    assert summary["rate_hz"] == pytest.approx(300.0)
    assert summary["n_samples"] == 6001
    assert all(len(gap) == 2 and gap[0] <= gap[1] for gap in summary["gaps"])
    assert len(summary["position_range_m"]) == 3
    assert all(lo < hi for lo, hi in summary["position_range_m"])
    assert summary["max_distance_from_origin_m"] < 0.6  # within a human arm's reach


def test_inspect_plot_and_split(tmp_path, capsys):
    png = tmp_path / "tilt.png"
    assert main(["inspect", "builtin:tilt/2", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == PNG_MAGIC
    capsys.readouterr()  # drop the plot's text output
    assert main(["inspect", "builtin:samba", "--long-gaps", "split", "--json"]) == 0
    segments = json.loads(capsys.readouterr().out)
    assert isinstance(segments, list) and len(segments) == 2  # samba/0 has one gap > 50 ms
    assert all(segment["gaps"] == [] for segment in segments)
    assert main(["inspect", "builtin:samba", "--truth"]) == 0
    assert "samba/0 (truth)" in capsys.readouterr().out


def test_reader_options_pass_through(tmp_path, capsys):
    from conftest import make_demo

    from percussion_gym.demo.readers.native import write_csv

    path = write_csv(make_demo(), tmp_path / "d.csv")
    assert main(["inspect", str(path), "-o", "name=renamed", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["name"] == "renamed"


def test_bad_input_gives_a_clear_message_and_exit_code_2(tmp_path, capsys):
    assert main(["inspect", "builtin:polka"]) == 2
    assert "polka" in capsys.readouterr().err
    (tmp_path / "bad.csv").write_text("t_s,x_m\n")
    assert main(["inspect", str(tmp_path / "bad.csv")]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and "missing column" in err and "Traceback" not in err
    assert main(["inspect", "builtin:samba", "-o", "novalue"]) == 2


@pytest.mark.parametrize("command", ["reproduce", "listen", "refine"])
def test_out_that_is_a_file_is_a_clear_error_before_any_work(tmp_path, capsys, command):
    taken = tmp_path / "taken"
    taken.write_text("x")
    assert main([command, "no_such_demo.csv", "--out", str(taken)]) == 2  # the demo is not even read
    err = capsys.readouterr().err
    assert "--out" in err and "existing file" in err and "Traceback" not in err and taken.read_text() == "x"


@pytest.mark.long
def test_demo_writes_plot_and_report(tmp_path):
    out = tmp_path / "demo"
    result = subprocess.run(
        [sys.executable, "-m", "percussion_gym.cli", "demo", "--out", str(out)], capture_output=True, text=True, check=True
    )
    assert "[6/6]" in result.stdout and "similarity of the robot to the target" in result.stdout
    for png in ("demonstration.png", "fit.png", "comparison.png"):
        assert (out / png).read_bytes()[:8] == PNG_MAGIC
    report = json.loads((out / "report.json").read_text())
    assert report["demonstration"]["n_samples"] == 6001
    assert report["fit"]["gp"]["position_rmse_m"] <= 0.006
    assert report["reproduction"]["max_acceleration_ratio"] <= 1 + 1e-6
    assert report["reproduction"]["tracking_rms_rad"] <= 0.010
    assert (out / "trajectory.script").read_text().startswith("def ")
    sound = report["sound"]
    assert sound["random_motion_similarity"] < sound["similarity"] < sound["ceiling_similarity"]
    assert (out / "target.wav").stat().st_size > 44100 * 4 * 19 and (out / "robot.wav").stat().st_size > 44100 * 4 * 19
    assert "PercussionGym/CaxixiRefine-v11" in result.stdout and sound["settings"]["target_fit"]["kernel"] == "matern52"
    assert sound["settings"]["env_id"] == "PercussionGym/CaxixiRefine-v11"
    assert sound["settings"]["target_fit"]["prior_weight"] == 1e-4
    assert sound["settings"]["placement"] == "optimised" and sound["settings"]["join"] == "qp"
    assert sound["settings"]["controller"] == "servoj:125:0.05:1000"
    assert report["reproduction"]["placement_search"]["placement"] == "optimised"
    script = (out / "trajectory.script").read_text()
    assert "set_tcp(p[" in script and "servoj(q, 0, 0, 0.0080, 0.05, 1000)" in script  # the settings v10 simulates
    # the main job refines on the sound stage's version and controller, by the controller model's inversion
    refine = report["refine"]
    assert refine["settings"]["env_id"] == sound["settings"]["env_id"] and refine["method"] == "inversion"
    assert refine["settings"]["controller"] == sound["settings"]["controller"] and "newest" not in refine
    # its baseline is the sound stage's: the same program heard from the same first held-out state
    import soundfile  # (the files' bytes differ: libsndfile's PEAK chunk holds the time of writing)

    np.testing.assert_array_equal(soundfile.read(out / "robot.wav")[0], soundfile.read(out / "refine" / "baseline.wav")[0])
    assert refine["similarity_per_state"]["before"][0] == pytest.approx(sound["similarity"])
    assert refine["similarity_after"] > refine["similarity_before"] and refine["gap_closure_ci95"][0] > 0
    assert refine["warnings"] == [] and refine["recommended"] == "refined"
    assert refine["files"]["trajectory_csv"] == refine["files"]["refined_csv"]
    for key in ("trajectory_csv", "baseline_csv", "urscript", "refined_wav", "baseline_wav"):
        path = Path(refine["files"][key])
        assert path.parent == out / "refine" and path.stat().st_mode & 0o044 == 0o044  # readable by others
    refined = np.loadtxt(refine["files"]["refined_csv"], delimiter=",", skiprows=1)
    baseline = np.loadtxt(refine["files"]["baseline_csv"], delimiter=",", skiprows=1)
    assert refined.shape == baseline.shape and not np.allclose(refined[:, 1:7], baseline[:, 1:7])
    # every command the refined URScript sends is within the UR3's joint speed limits (a UR's protective stop)
    sent = np.array([json.loads(line.strip()[5:-1]) for line in Path(refine["files"]["urscript"]).read_text().splitlines()
                     if line.strip().startswith("send([")])
    assert (np.abs(np.diff(sent, axis=0)) / 0.008 <= ur3.MAX_JOINT_SPEED_RAD_S * 1.001).all()
    checks = refine["checks"]["refined"]
    assert checks["max_velocity_ratio"] <= 1.001 and checks["max_acceleration_ratio"] <= 1.001  # command / motion side
    assert checks["max_torque_ratio"] < 1 and refine["meet_limits"] is False and 0 < refine["similarity_before"] < 1
