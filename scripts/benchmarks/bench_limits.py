"""Benchmark: joint-limit enforcement on a shake-like UR3 joint reference.

Reference: 6000 samples at 300 Hz (20 s) × 6 joints, each a 3 Hz shake (its own
phase, a slow 0.25 Hz sway of 50 mrad, 0.5 mrad white noise) scaled so that its peak speed is
``--over`` (default 1.5) × the joint's UR3 speed limit (π rad/s base/shoulder/elbow,
2π rad/s wrists). The acceleration limit (default 5 rad/s², the drivers' value) is then
exceeded far more: a 3 Hz shake reaches a·dt²-bounded motion only at amplitudes of
a/ω² ≈ 14 mrad.

Two tables:

* the QP's run time (``enforce_limits_qp``, median of ``--repeat`` runs, one BLAS
  thread), for the default limits, a relaxed acceleration limit and a reference
  already within its limits;
* the reproduction options side by side on the same reference: the paper's (moving
  average, then removal of waypoints that violate the speed limit, executed as linear
  motion between the kept waypoints at their original times), ours (the QP, on the raw
  reference and after the same moving average) and uniform time scaling. Metrics on the
  executed motion: limit ratios (central differences, ≤ 1 means within the limit),
  RMS deviation from the reference on the reference's clock, and how far the beats
  (stroke reversals of the dominant joint) move.

Run:  .venv/bin/python scripts/benchmarks/bench_limits.py [--repeat 5] [--over 1.5] [--accel 5] [--out FILE]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state; set before numpy loads

import argparse
import platform

import numpy as np

from percussion_gym.robot.limits import (
    enforce_limits_qp,
    joint_rms_deviation,
    limit_ratios,
    moving_average,
    remove_velocity_violations,
    resample_trajectory,
    time_scale,
    timing_distortion,
)
from percussion_gym.robot.ur3 import (
    DEFAULT_MAX_JOINT_ACCEL_RAD_S2,
    MAX_JOINT_SPEED_RAD_S,
)
from scripts.common import median_time, write_section

RATE_HZ = 300.0
N_SAMPLES = 6000
SHAKE_HZ = 3.0
WINDOW_SAMPLES = 15  # the paper's window is "chosen experimentally"; 50 ms here


def shake_reference(over: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, q) of the benchmark reference (see the module docstring)."""
    rng = np.random.default_rng(seed)
    t = np.arange(N_SAMPLES) / RATE_HZ
    omega = 2 * np.pi * SHAKE_HZ
    amplitude = over * MAX_JOINT_SPEED_RAD_S / omega  # rad, peak speed = over × limit
    phase = np.linspace(0.0, np.pi, 6)
    home = np.array([0.0, -1.2, 1.4, -1.8, -1.57, 0.3])  # a playing posture, rad
    sway = 0.05 * np.sin(2 * np.pi * 0.25 * t)[:, None]
    q = home + amplitude * np.sin(omega * t[:, None] + phase) + sway + 0.0005 * rng.standard_normal((t.size, 6))
    return t, q


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--over", type=float, default=1.5, help="peak speed of the shake / the speed limit")
    parser.add_argument("--accel", type=float, default=float(DEFAULT_MAX_JOINT_ACCEL_RAD_S2[0]),
                        help="acceleration limit of the comparison table, rad/s² (default: the drivers' 5)")
    parser.add_argument("--out", help="replace the '## Joint limits' section of this markdown file")
    args = parser.parse_args()

    v, a = MAX_JOINT_SPEED_RAD_S, DEFAULT_MAX_JOINT_ACCEL_RAD_S2
    t, q = shake_reference(args.over)
    a_cmp = np.full(6, args.accel)
    inside = q[0] + 0.01 * np.sin(2 * np.pi * 0.5 * t)[:, None]  # far within both limits

    lines = [
        "## Joint limits (`scripts/benchmarks/bench_limits.py`)",
        "",
        (
            f"Command: `.venv/bin/python scripts/benchmarks/bench_limits.py --over {args.over:g} --accel {args.accel:g}` "
            f"({platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"BLAS threads: {os.environ['OPENBLAS_NUM_THREADS']}); medians of {args.repeat} runs."
        ),
        "",
        (
            f"QP limit enforcement, {N_SAMPLES} samples × 6 joints at {RATE_HZ:g} Hz, {SHAKE_HZ:g} Hz shake "
            f"at {args.over:g}× the speed limit:"
        ),
        "",
        "| case | time (ms) | iterations | joints exact | active rows |",
        "|---|---:|---:|---:|---:|",
    ]
    cases = {
        f"UR3 limits (a = {a[0]:g} rad/s²)": (q, v, a),
        "relaxed acceleration (a = 50 rad/s²)": (q, v, 50.0),
        "reference already within limits": (inside, v, a),
    }
    for name, (ref, vv, aa) in cases.items():
        seconds = median_time(lambda ref=ref, vv=vv, aa=aa: enforce_limits_qp(t, ref, vv, aa), args.repeat)
        _, info = enforce_limits_qp(t, ref, vv, aa, return_info=True)
        lines.append(
            f"| {name} | {seconds * 1e3:.0f} | {info.iterations} | {int(info.exact.sum())}/6 | {int(info.n_active.sum())} |"
        )

    # the options side by side
    rows = []

    def row(name, seconds, t_exec, q_exec, on_ref_clock):
        rv, ra = limit_ratios(t_exec, q_exec, v, a_cmp)
        td = timing_distortion(t, q, t_exec, q_exec)
        rows.append(
            f"| {name} | {seconds * 1e3:.1f} | {t_exec[-1] - t_exec[0]:.2f} | {rv:.2f} | {ra:.2f} | "
            f"{joint_rms_deviation(on_ref_clock, q) * 1e3:.0f} | {td.mean_abs_s * 1e3:.1f} / {td.max_abs_s * 1e3:.1f} | "
            f"{td.n_missing}/{td.shifts_s.size} |"
        )

    rv, ra = limit_ratios(t, q, v, a_cmp)
    rows.append(f"| reference | – | {t[-1] - t[0]:.2f} | {rv:.2f} | {ra:.2f} | 0 | 0 / 0 | 0/{timing_distortion(t, q, t, q).shifts_s.size} |")

    def paper():
        filtered = moving_average(q, WINDOW_SAMPLES)
        return remove_velocity_violations(t, filtered, v)

    seconds = median_time(paper, args.repeat)
    t_kept, q_kept, removed = paper()
    executed = resample_trajectory(t_kept, q_kept, t)  # linear between kept waypoints, then waits
    row(f"paper: moving average ({WINDOW_SAMPLES}) + waypoint removal", seconds, t, executed, executed)
    removed_share = removed.size / t.size

    seconds = median_time(lambda: enforce_limits_qp(t, q, v, a_cmp), args.repeat)
    q_qp = enforce_limits_qp(t, q, v, a_cmp)
    row("ours: QP (same timing)", seconds, t, q_qp, q_qp)

    seconds = median_time(lambda: enforce_limits_qp(t, moving_average(q, WINDOW_SAMPLES), v, a_cmp), args.repeat)
    q_maqp = enforce_limits_qp(t, moving_average(q, WINDOW_SAMPLES), v, a_cmp)
    row(f"moving average ({WINDOW_SAMPLES}) + QP", seconds, t, q_maqp, q_maqp)

    seconds = median_time(lambda: time_scale(t, q, v, a_cmp), args.repeat)
    t_slow, q_slow = time_scale(t, q, v, a_cmp)
    factor = (t_slow[-1] - t_slow[0]) / (t[-1] - t[0])
    row(f"uniform time scaling (×{factor:.1f})", seconds, t_slow, q_slow, resample_trajectory(t_slow, q_slow, t))

    lines += [
        "",
        (
            f"Reproduction options on the same reference (UR3 speed limits, a = {args.accel:g} rad/s²; "
            f"the paper's removal dropped "
            f"{removed.size} of {t.size} waypoints, {removed_share:.0%}):"
        ),
        "",
        "| method | time (ms) | duration (s) | max \\|q̇\\|/v | max \\|q̈\\|/a | RMS dev. (mrad) | beat shift mean / max (ms) | beats lost |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
        *rows,
        "",
        (
            "Ratios ≤ 1 meet the limit (central differences on the executed motion). RMS deviation on "
            "the reference's clock. Beats: reversals (velocity sign changes with hysteresis) of the "
            "dominant joint, matched within half a stroke; a beat further away counts as lost."
        ),
        "",
    ]
    write_section(args.out, "## Joint limits", "\n".join(lines))


if __name__ == "__main__":
    main()
