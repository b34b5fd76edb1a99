"""robot-calibrate judged on controllers built otherwise than the servoj family: for each
setting (125 Hz 0.1 / 300, URScript's default; 500 Hz 0.03 / 2000, the drivers' fast one),
logs of three controllers of other structures, scaled to the setting's bandwidth and delay:

* ``butterworth``: a 4th-order low-pass and a transport delay (smoothing of another order);
* ``clipped``: the family's law with the acceleration clipped (a saturating drive);
* ``in_loop``: PD on a joint reading two cycles old, through a first-order actuator lag.

Each is fitted on one log (12 s of a six-sine shake per joint) and judged on another (other
sines): the fitted model's RMS error against ideal tracking's (actual = command) and against
the best pure delay's (fitted on the first log).

    .venv/bin/python scripts/experiments/controller/foreign_controllers.py --markdown docs/results/controller_fit_table.md
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.signal import butter, lfilter

SETTINGS = ((125.0, 0.1, 300.0), (500.0, 0.03, 2000.0))


def shake(rate_hz: float, seconds: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A command shaking every joint: six sines of 0.3-4 Hz each, ramped in over 0.5 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / rate_hz)
    q = np.zeros((t.size, 6))
    for j in range(6):
        for f in rng.uniform(0.3, 4.0, 6):
            q[:, j] += rng.uniform(0.01, 0.04) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return t, q * np.clip(t / 0.5, 0, 1)[:, None]


def butterworth(command, rate_hz, gain, lookahead_s):
    """A 4th-order low-pass at 0.8x the setting's natural frequency and a delay of 0.6x its lookahead."""
    b, a = butter(4, 0.8 * np.sqrt(gain) / (2 * np.pi), fs=rate_hz)
    y = lfilter(b, a, command - command[0], axis=0) + command[0]
    d = max(1, int(round(0.6 * lookahead_s * rate_hz)))
    return np.vstack([np.repeat(y[:1], d, axis=0), y[:-d]])


def clipped(command, rate_hz, gain, lookahead_s, a_max=30.0):
    """The family's law at 1.3x the gain and 0.8x the lookahead, the acceleration clipped at ``a_max``."""
    h, q, qd, out = 1.0 / rate_hz, command[0].copy(), np.zeros(6), []
    for c_k in command:
        out.append(q.copy())
        a = np.clip(1.3 * gain * (c_k - q - 0.8 * lookahead_s * qd), -a_max, a_max)
        q, qd = q + h * qd + 0.5 * h * h * a, qd + h * a
    return np.array(out)


def in_loop(command, rate_hz, gain, lookahead_s, lag=2, tau_s=0.01):
    """PD (0.9x the gain, 1.1x gain x lookahead) on a joint reading ``lag`` cycles old,
    through a first-order actuator lag of ``tau_s``."""
    h, q, qd, u = 1.0 / rate_hz, command[0].copy(), np.zeros(6), np.zeros(6)
    kp, kv = 0.9 * gain, 1.1 * gain * lookahead_s
    seen, out = [(q.copy(), qd.copy())] * (lag + 1), []
    for c_k in command:
        out.append(q.copy())
        q_seen, qd_seen = seen[-1 - lag]
        u = u + (h / tau_s) * (kp * (c_k - q_seen) - kv * qd_seen - u)
        q, qd = q + h * qd + 0.5 * h * h * u, qd + h * u
        seen = seen[1:] + [(q.copy(), qd.copy())]
    return np.array(out)


CONTROLLERS = {"butterworth": butterworth, "clipped": clipped, "in_loop": in_loop}


def log_of(name: str, rate_hz: float, lookahead_s: float, gain: float, seed: int, seconds: float = 12.0):
    from percussion_gym.sim.controller_fit import ControllerLog

    t, command = shake(rate_hz, seconds, seed)
    return ControllerLog(f"{name}:{seed}", t, command, CONTROLLERS[name](command, rate_hz, gain, lookahead_s), rate_hz)


def row(name: str, rate_hz: float, lookahead_s: float, gain: float) -> dict:
    from percussion_gym.sim.controller_fit import check_on, fit_controller

    clock = time.perf_counter()
    params, report = fit_controller(log_of(name, rate_hz, lookahead_s, gain, 1), lookahead_s=lookahead_s, gain=gain)
    _, errors = check_on(params, log_of(name, rate_hz, lookahead_s, gain, 2), report["rms_error_rad"]["pure_delay_cycles"])
    return {"controller": name, "rate_hz": rate_hz, "lookahead_s": lookahead_s, "gain": gain,
            "over_ideal": errors["model"] / errors["ideal"], "over_pure_delay": errors["model"] / errors["pure_delay"],
            "rms_mrad": 1e3 * errors["model"], "fit_s": time.perf_counter() - clock,
            "delays": [report["loop_delay_cycles"], report["command_delay_cycles"]]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--markdown", type=Path, help="write the table here")
    args = parser.parse_args(argv)
    lines = ["| setting | controller | model / ideal | model / pure delay | model RMS (mrad) | fit (s) |",
             "|---|---|---|---|---|---|"]
    for rate, lookahead, gain in SETTINGS:
        for name in CONTROLLERS:
            r = row(name, rate, lookahead, gain)
            lines.append(f"| {rate:g} Hz, {lookahead:g} / {gain:g} | {name} | {r['over_ideal']:.3f} | "
                         f"{r['over_pure_delay']:.3f} | {r['rms_mrad']:.3f} | {r['fit_s']:.1f} |")
            print(lines[-1], file=sys.stderr, flush=True)
    text = "\n".join(lines) + "\n"
    if args.markdown:
        from percussion_gym.fileio import write_text_atomic

        write_text_atomic(args.markdown, text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
