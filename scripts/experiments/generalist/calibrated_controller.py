"""The transfer table's fifth controller: a robot-calibrate file fitted from a log.

No real UR3 log exists yet, so the log is of a controller built otherwise than the servoj
family (``in_loop`` of scripts/experiments/controller/foreign_controllers.py: PD on a joint
reading two cycles old, through a 10 ms actuator lag), at a setting inside the randomized
pool's held-out region (125 Hz, lookahead 0.08 s, gain 600), so that neither the generalist's
training nor the family's own settings contain it. Two 12 s logs of six-sine shakes (seeds
1 and 2) are written in RTDE's columns; ``percussion-gym robot-calibrate`` fits the first
and checks on the second, and the fitted file is what the table's env plays.

    PYTHONPATH=. .venv/bin/python scripts/experiments/generalist/calibrated_controller.py \\
        --out docs/results/generalist/calibrated_in_loop.json
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

from percussion_gym.cli import main as cli
from scripts.experiments.controller.foreign_controllers import log_of

SETTING = {"rate_hz": 125.0, "lookahead_s": 0.08, "gain": 600.0}  # inside the held-out region (0.06-0.09 x 400-900)
CONTROLLER = "in_loop"


def write_log(path: Path, seed: int) -> None:
    """The controller's log of a six-sine shake, as robot-calibrate reads it (RTDE's columns)."""
    log = log_of(CONTROLLER, SETTING["rate_hz"], SETTING["lookahead_s"], SETTING["gain"], seed)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["timestamp", *[f"command_q_{j}" for j in range(6)], *[f"actual_q_{j}" for j in range(6)]])
        for t, command, actual in zip(log.t_s, log.command_q, log.actual_q):
            writer.writerow([f"{t:.6f}", *[f"{v:.9f}" for v in command], *[f"{v:.9f}" for v in actual]])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="the controller file to write")
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fit, check = Path(tmp) / "fit.csv", Path(tmp) / "check.csv"
        write_log(fit, 1)
        write_log(check, 2)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        return cli(["robot-calibrate", str(fit), "--out", str(args.out), "--check", str(check),
                    "--check-out", str(Path(tmp) / "predicted.csv"),
                    "--lookahead-s", str(SETTING["lookahead_s"]), "--gain", str(SETTING["gain"]), "--json",
                    *(["--overwrite"] if args.overwrite else [])])


if __name__ == "__main__":
    sys.exit(main())
