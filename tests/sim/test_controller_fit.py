"""robot-calibrate: the servoj model fitted to logs of controllers built otherwise (not the
family's own structure: scripts/experiments/controller/foreign_controllers.py), judged on a
held-out log; the log's errors; the command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from percussion_gym.errors import PercussionGymError
from percussion_gym.sim import controller as c
from percussion_gym.sim.controller_fit import ControllerLog, check_on, fit_controller, read_log
from scripts.experiments.controller import foreign_controllers as foreign


def _log(name: str, rate_hz: float, seed: int, seconds: float = 12.0) -> ControllerLog:
    return foreign.log_of(name, rate_hz, 0.1, 300.0, seed, seconds)


@pytest.mark.parametrize("controller", sorted(foreign.CONTROLLERS))
def test_a_fit_predicts_a_held_out_log_of_a_controller_built_otherwise(controller):
    """At URScript's default (125 Hz, 0.1 / 300); the 500 Hz figures: docs/results/controller.md."""
    params, report = fit_controller(_log(controller, 125.0, 1), lookahead_s=0.1, gain=300.0)
    _, errors = check_on(params, _log(controller, 125.0, 2), report["rms_error_rad"]["pure_delay_cycles"])
    assert errors["model"] <= 0.15 * errors["ideal"] and errors["model"] <= 0.3 * errors["pure_delay"], errors


def test_the_familys_own_controller_is_recovered():
    truth = c.ServojParams(125, 0.1, 300, gain_scale=1.7, lookahead_scale=0.6, command_delay_s=0.016)
    t, command = foreign.shake(125.0, 12.0, 3)
    log = ControllerLog("own", t, command, c.ServojController(truth, command[0]).play(command), 125.0)
    params, report = fit_controller(log, lookahead_s=0.1, gain=300.0)
    assert report["loop_delay_cycles"] == 1 and report["command_delay_cycles"] == 2
    np.testing.assert_allclose(params.stiffness, truth.stiffness, rtol=0.02)
    np.testing.assert_allclose(params.model_lookahead_s, truth.model_lookahead_s, rtol=0.02)


def _write(path, log: ControllerLog, extra: bool = True, commands: str = "command_q_{}") -> None:
    header = ["timestamp", *[commands.format(j) for j in range(6)], *[f"actual_q_{j}" for j in range(6)]]
    rows = np.column_stack([log.t_s + 1000.0, log.command_q, log.actual_q])
    if extra:  # further RTDE columns are ignored
        header.append("actual_TCP_pose_0")
        rows = np.column_stack([rows, np.zeros(len(rows))])
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(f"{v:.10g}" for v in r) for r in rows) + "\n")


def test_the_command_writes_the_controller_and_the_prediction_and_the_env_takes_it(tmp_path, capsys):
    from percussion_gym.cli import main

    _write(tmp_path / "train.csv", _log("in_loop", 125.0, 1, 8.0))
    _write(tmp_path / "check.csv", _log("in_loop", 125.0, 2, 8.0))
    args = ["robot-calibrate", str(tmp_path / "train.csv"), "--out", str(tmp_path / "c.json"), "--check",
            str(tmp_path / "check.csv"), "--check-out", str(tmp_path / "pred.csv"), "--json"]
    assert main(args) == 0
    report = json.loads(capsys.readouterr().out)
    errors = report["check"]["rms_error_rad"]
    assert errors["model"] < 0.15 * errors["ideal"] and report["rate_hz"] == 125.0
    predicted = np.loadtxt(tmp_path / "pred.csv", delimiter=",", skiprows=1)
    assert (tmp_path / "pred.csv").read_text().startswith("timestamp,predicted_q_0,") and predicted.shape[1] == 7
    params = c.parse_controller(str(tmp_path / "c.json"))
    assert params.rate_hz == 125.0 and params.lookahead_s[0] == 0.1 and params.gain[0] == 300.0
    assert main(args) == 2 and "exists" in capsys.readouterr().err  # never overwritten unasked
    assert main([*args, "--overwrite"]) == 0


def test_an_rtde_recording_of_the_exported_program_is_a_log(tmp_path):
    """The exported URScript writes each command to the float output registers 0-5: a raw RTDE
    recording (output_double_register_0..5 beside actual_q_0..5) reads as the same log."""
    log = _log("in_loop", 125.0, 1, 2.0)
    _write(tmp_path / "named.csv", log)
    _write(tmp_path / "rtde.csv", log, commands="output_double_register_{}")
    named, rtde = read_log(tmp_path / "named.csv"), read_log(tmp_path / "rtde.csv")
    np.testing.assert_array_equal(named.command_q, rtde.command_q)
    np.testing.assert_array_equal(named.actual_q, rtde.actual_q)


def test_bad_logs_are_named(tmp_path):
    log = _log("in_loop", 125.0, 1, 2.0)
    good = tmp_path / "good.csv"
    _write(good, log)
    lines = good.read_text().splitlines()
    cases = {
        "missing": (lines[0].replace("actual_q_3", "q3"), lines[1:], "missing column.*actual_q_3"),
        "nan": (lines[0], [lines[1], lines[2].replace(lines[2].split(",")[4], "nan", 1), *lines[3:]],
                "line 3, column command_q_3: nan"),
        "back": (lines[0], [lines[1], lines[3], lines[2], *lines[4:]], "line 4: timestamp .* does not increase"),
    }
    for name, (header, rows, match) in cases.items():
        path = tmp_path / f"{name}.csv"
        path.write_text("\n".join([header, *rows]) + "\n")
        with pytest.raises(PercussionGymError, match=match):
            read_log(path)
    with pytest.raises(PercussionGymError, match="not the rate 500 Hz"):
        read_log(good, 500.0)
    still = ControllerLog("still", log.t_s, np.tile(log.command_q[:1], (log.t_s.size, 1)), log.actual_q, 125.0)
    with pytest.raises(PercussionGymError, match="too little excitation"):
        fit_controller(still)
