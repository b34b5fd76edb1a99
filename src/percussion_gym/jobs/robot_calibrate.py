"""The ``robot-calibrate`` job: the servoj model fitted to a log of the user's own robot
(:mod:`percussion_gym.sim.controller_fit`), written as a controller file that the env's
``controller`` setting takes; with ``check``, its prediction of a second log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from percussion_gym.errors import PercussionGymError
from percussion_gym.fileio import write_text_atomic


def _file_out(out: Path, overwrite: bool, flag: str) -> Path:
    if out.is_dir():
        raise PercussionGymError(f"{flag} {out}: is a folder; give a file's path")
    if out.exists() and not overwrite:
        raise PercussionGymError(f"{flag} {out} exists: give --overwrite to replace it, or another path")
    return out


def calibrate_robot(log_path, out: Path, *, rate_hz: float | None = None, lookahead_s: float = 0.1,
                    gain: float = 300.0, check=None, check_out: Path | None = None, overwrite: bool = False) -> dict:
    """Fit the model to the log at ``log_path`` (sent with ``lookahead_s`` and ``gain`` at
    ``rate_hz``, default the timestamps' rate), save it to ``out``; with ``check`` (another
    log) also its prediction there, to ``check_out`` (CSV ``timestamp, predicted_q_0..5``).
    Every input is read and checked before anything is written."""
    from percussion_gym.sim.controller import FORMAT
    from percussion_gym.sim.controller_fit import check_on, fit_controller, read_log

    _file_out(out, overwrite, "--out")
    if (check is None) != (check_out is None):
        raise PercussionGymError("--check LOG2 and --check-out PRED.csv go together")
    if check_out is not None:
        _file_out(check_out, overwrite, "--check-out")
    log = read_log(log_path, rate_hz)
    checked = None if check is None else read_log(check, log.rate_hz)
    params, report = fit_controller(log, lookahead_s=lookahead_s, gain=gain)
    from percussion_gym.sim.controller import low_frequency_delay_s

    report["low_frequency_delay_s"] = [low_frequency_delay_s(params, j) for j in range(6)]
    report["log"] = str(log_path)
    if checked is not None:
        predicted, errors = check_on(params, checked, report["rms_error_rad"]["pure_delay_cycles"])
        report["check"] = {"log": str(check), "rms_error_rad": errors, "predictions": str(check_out)}
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, json.dumps({"format": FORMAT, **params.as_dict(), "report": report}, indent=2))
    if checked is not None:
        rows = np.column_stack([checked.t_s, predicted])
        header = "timestamp," + ",".join(f"predicted_q_{j}" for j in range(6))
        check_out.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(check_out, header + "\n" + "\n".join(",".join(f"{v:.9g}" for v in row) for row in rows) + "\n")
    return {**report, "file": str(out)}


def format_robot_calibration(report: dict) -> str:
    """The delays, each joint's parameters and the prediction errors, as the command prints them."""
    errors = report["rms_error_rad"]
    lines = [f"fitted the servoj model to {report['log']} at {report['rate_hz']:g} Hz: loop delay "
             f"{report['loop_delay_cycles']} cycle(s), transport {report['command_delay_cycles']} cycle(s); wrote "
             f"{report['file']}",
             "  joint  K (1/s²)  T (s)  low-frequency delay (ms)"]
    for j in range(6):
        lines.append(f"  {j:5d}  {report['stiffness_per_s2'][j]:8.1f}  {report['model_lookahead_s'][j]:.4f}  "
                     f"{1e3 * report['low_frequency_delay_s'][j]:.1f}")
    lines.append(f"  RMS error on the log: model {1e3 * errors['model']:.3f} mrad, ideal tracking "
                 f"{1e3 * errors['ideal']:.3f}, a pure delay of {errors['pure_delay_cycles']} cycles "
                 f"{1e3 * errors['pure_delay']:.3f}")
    if "check" in report:
        c = report["check"]["rms_error_rad"]
        lines.append(f"  on {report['check']['log']}: model {1e3 * c['model']:.3f} mrad, ideal {1e3 * c['ideal']:.3f}, "
                     f"pure delay {1e3 * c['pure_delay']:.3f}; predictions in {report['check']['predictions']}")
    return "\n".join(lines)
