"""robot-calibrate: the servoj model fitted to logs of controllers built otherwise (not the
family's own structure), judged on a held-out log; the log's errors; the command."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.signal import butter, lfilter

from percussion_gym.errors import PercussionGymError
from percussion_gym.sim import controller as c
from percussion_gym.sim.controller_fit import ControllerLog, check_on, fit_controller, read_log


def _command(rate_hz: float, seconds: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A shake of every joint: six sines of 0.3-4 Hz each, ramped in over 0.5 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / rate_hz)
    q = np.zeros((t.size, 6))
    for j in range(6):
        for f in rng.uniform(0.3, 4.0, 6):
            q[:, j] += rng.uniform(0.01, 0.04) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return t, q * np.clip(t / 0.5, 0, 1)[:, None]


def butterworth(t, command, rate_hz, cutoff_hz=2.2, delay_s=0.06):
    """A 4th-order low-pass and a transport delay: smoothing of another order than the family's."""
    b, a = butter(4, cutoff_hz, fs=rate_hz)
    y = lfilter(b, a, command - command[0], axis=0) + command[0]
    d = int(round(delay_s * rate_hz))
    return np.vstack([np.repeat(y[:1], d, axis=0), y[:-d]])


def clipped(t, command, rate_hz, stiffness=390.0, lookahead_s=0.08, a_max=30.0):
    """The family's law with the acceleration clipped (a saturating drive)."""
    h, q, qd, out = 1.0 / rate_hz, command[0].copy(), np.zeros(6), []
    for c_k in command:
        out.append(q.copy())
        a = np.clip(stiffness * (c_k - q - lookahead_s * qd), -a_max, a_max)
        q, qd = q + h * qd + 0.5 * h * h * a, qd + h * a
    return np.array(out)


def in_loop(t, command, rate_hz, kp=270.0, kv=33.0, lag=2, tau_s=0.01):
    """PD on a joint reading ``lag`` cycles old, through a first-order actuator lag."""
    h, q, qd, u = 1.0 / rate_hz, command[0].copy(), np.zeros(6), np.zeros(6)
    seen, out = [(q.copy(), qd.copy())] * (lag + 1), []
    for c_k in command:
        out.append(q.copy())
        q_seen, qd_seen = seen[-1 - lag]
        u = u + (h / tau_s) * (kp * (c_k - q_seen) - kv * qd_seen - u)
        q, qd = q + h * qd + 0.5 * h * h * u, qd + h * u
        seen = seen[1:] + [(q.copy(), qd.copy())]
    return np.array(out)


def _log(controller, rate_hz: float, seed: int, seconds: float = 12.0) -> ControllerLog:
    t, command = _command(rate_hz, seconds, seed)
    return ControllerLog(f"log{seed}", t, command, controller(t, command, rate_hz), rate_hz)


@pytest.mark.parametrize("controller", [butterworth, clipped, in_loop])
def test_a_fit_predicts_a_held_out_log_of_a_controller_built_otherwise(controller):
    params, report = fit_controller(_log(controller, 125.0, 1), lookahead_s=0.1, gain=300.0)
    _, errors = check_on(params, _log(controller, 125.0, 2), report["rms_error_rad"]["pure_delay_cycles"])
    assert errors["model"] <= 0.15 * errors["ideal"] and errors["model"] <= 0.3 * errors["pure_delay"], errors


def test_the_familys_own_controller_is_recovered():
    truth = c.ServojParams(125, 0.1, 300, gain_scale=1.7, lookahead_scale=0.6, command_delay_s=0.016)
    t, command = _command(125.0, 12.0, 3)
    log = ControllerLog("own", t, command, c.ServojController(truth, command[0]).play(command), 125.0)
    params, report = fit_controller(log, lookahead_s=0.1, gain=300.0)
    assert report["loop_delay_cycles"] == 1 and report["command_delay_cycles"] == 2
    np.testing.assert_allclose(params.stiffness, truth.stiffness, rtol=0.02)
    np.testing.assert_allclose(params.model_lookahead_s, truth.model_lookahead_s, rtol=0.02)


def _write(path, log: ControllerLog, extra: bool = True) -> None:
    header = ["timestamp", *[f"command_q_{j}" for j in range(6)], *[f"actual_q_{j}" for j in range(6)]]
    rows = np.column_stack([log.t_s + 1000.0, log.command_q, log.actual_q])
    if extra:  # further RTDE columns are ignored
        header.append("actual_TCP_pose_0")
        rows = np.column_stack([rows, np.zeros(len(rows))])
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(f"{v:.10g}" for v in r) for r in rows) + "\n")


def test_the_command_writes_the_controller_and_the_prediction_and_the_env_takes_it(tmp_path, capsys):
    from percussion_gym.cli import main

    _write(tmp_path / "train.csv", _log(in_loop, 125.0, 1, 8.0))
    _write(tmp_path / "check.csv", _log(in_loop, 125.0, 2, 8.0))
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


def test_bad_logs_are_named(tmp_path):
    log = _log(in_loop, 125.0, 1, 2.0)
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
