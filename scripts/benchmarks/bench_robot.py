"""Benchmark: UR3 closed-form IK on 6000 poses (20 s at 300 Hz), ours vectorised, the
same code called per pose, the continuity solver, and the peer C++ library
``ur_analytic_ik`` (if installed; ``pip install ur-analytic-ik``, not a dependency);
then the limit enforcement (our QP) on 6000 samples × 6 joints of a shake.

  ik_all (vectorised)     : all 8 branches of all poses in one call (ours)
  ik_all per pose         : the same function called once per pose in a Python loop
  solve_trajectory        : ik_all + singularity hold + branch carry + unwrap + FK check
  branch carry (blocks)   : the sequential nearest-branch choice inside solve_trajectory,
                            vectorised in speculative blocks (ours)
  branch carry (Python)   : the same choice as a plain per-sample, per-branch Python loop
  fk                      : forward kinematics of the 6000 configurations
  peer inverse_kinematics : ur_analytic_ik.ur3.inverse_kinematics, one call per pose
  peer ..._closest        : ur_analytic_ik's solution closest to the previous one, per pose
                            (its way of following a trajectory)

The poses are FK of a smooth random joint path (wrist 3 winding more than a turn).
The peer's solutions are compared with ours pose by pose: same count of valid
solutions, and the largest joint difference of each peer solution to the nearest of
ours (mod 2π).

Run:  .venv/bin/python scripts/benchmarks/bench_robot.py [--repeat 20] [--out docs/benchmarks.md]
Figures are medians of repeated runs on one core; ratios are measured side by side.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state; set before numpy loads

import argparse
import contextlib
import io
import math
import platform

import numpy as np

from percussion_gym.robot.joint_path import _carry_branches, solve_trajectory
from percussion_gym.robot.kinematics import (
    fk,
    ik_all,
    wrap_angle,
)
from scripts.common import median_time, write_section

N_POSES = 6000


def smooth_joint_path(n: int, seed: int = 0) -> np.ndarray:
    """A smooth random joint path over 20 s: three random-phase sinusoids per joint."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 20.0, n)
    q = np.tile([0.3, -1.2, 1.5, -0.8, 1.3, 0.2], (n, 1))
    amplitude = [0.3, 0.2, 0.2, 0.4, 0.2, 1.8]
    for j in range(6):
        for f in (0.05, 0.13, 0.31):
            q[:, j] += amplitude[j] * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return q


def python_carry(cand: np.ndarray, valid: np.ndarray, first: int) -> list[int]:
    """The branch carry as a plain Python loop (the alternative to the block version)."""
    two_pi = 2 * math.pi
    rows = np.where(valid[..., None], cand, np.nan).tolist()
    chosen, a = [first], first
    for k in range(1, len(rows)):
        prev = rows[k - 1][a]
        dists = []
        for sol in rows[k]:
            if sol[0] != sol[0]:  # NaN: invalid branch
                dists.append(math.inf)
                continue
            d = 0.0
            for x, y in zip(sol, prev):
                e = abs(x - y)
                e = min(e, two_pi - e)
                d += e * e
            dists.append(d)
        best = min(range(8), key=dists.__getitem__)
        if dists[a] <= dists[best] + 1e-12:  # ties keep the branch
            best = a
        a = best
        chosen.append(a)
    return chosen


def compare_with_peer(peer, T: np.ndarray, ours: np.ndarray, valid: np.ndarray) -> dict:
    """Pose-by-pose comparison of the peer's solution set with ours."""
    count_mismatch, worst = 0, 0.0
    for i in range(T.shape[0]):
        theirs = np.array(peer.ur3.inverse_kinematics(T[i]))
        mine = ours[i, valid[i]]
        if len(theirs) != len(mine):
            count_mismatch += 1
        if len(theirs) and len(mine):
            d = np.abs(wrap_angle(theirs[:, None, :] - mine[None, :, :])).max(axis=-1)
            worst = max(worst, float(d.min(axis=1).max()))
    return {"count_mismatch": count_mismatch, "max_joint_diff_rad": worst}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--out", help="replace the robot section of this markdown file")
    args = parser.parse_args()
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        report(args)
    write_section(args.out, "## UR3 IK", buffer.getvalue())


def limits_rows(repeat: int) -> dict[str, float]:
    """QP limit enforcement on the samba IK solution (6000 × 6) at the playing limits
    and at the drivers' 5 rad/s²."""
    from percussion_gym.demo.loading import load_demonstration
    from percussion_gym.reproduction import ReproductionConfig, reproduce
    from percussion_gym.robot import ur3
    from percussion_gym.robot.limits import enforce_limits_qp, time_scale

    solution = reproduce(load_demonstration("builtin:samba"), ReproductionConfig(limits="timescale"))
    t, q = solution.t_s, solution.q_ik
    rows = {}
    for label, accel in (("playing limits", ur3.PLAYING_ACCEL_LIMIT_RAD_S2), ("5 rad/s²", np.full(6, 5.0))):
        rows[f"QP limit enforcement, {label} ({t.size} × 6)"] = median_time(
            lambda accel=accel: enforce_limits_qp(t, q, ur3.MAX_JOINT_SPEED_RAD_S, accel), max(repeat // 4, 3)
        )
    rows[f"time scaling ({t.size} × 6)"] = median_time(lambda: time_scale(t, q, ur3.MAX_JOINT_SPEED_RAD_S, ur3.PLAYING_ACCEL_LIMIT_RAD_S2), repeat)
    return rows


def report(args) -> None:

    q_true = smooth_joint_path(N_POSES)
    T = np.ascontiguousarray(fk(q_true))
    ours, valid, _ = ik_all(T)
    result = solve_trajectory(T, q_true[0])
    first = int(result.branch[0])

    rows = {
        "ik_all (vectorised, ours)": median_time(lambda: ik_all(T), args.repeat),
        "ik_all per pose (same code, Python loop)": median_time(lambda: [ik_all(T[i]) for i in range(N_POSES)], 3),
        "solve_trajectory (ours)": median_time(lambda: solve_trajectory(T), args.repeat),
        "branch carry, speculative blocks (ours)": median_time(lambda: _carry_branches(ours, valid, first), args.repeat),
        "branch carry, plain Python loop": median_time(lambda: python_carry(ours, valid, first), 3),
        "fk (ours)": median_time(lambda: fk(q_true), args.repeat),
    }
    assert python_carry(ours, valid, first) == _carry_branches(ours, valid, first).tolist()
    comparison = None
    try:
        import ur_analytic_ik as peer
    except ImportError:
        peer = None
    if peer is not None:
        poses = [np.ascontiguousarray(T[i]) for i in range(N_POSES)]
        rows["peer inverse_kinematics (per pose, C++)"] = median_time(
            lambda: [peer.ur3.inverse_kinematics(p) for p in poses], 5
        )

        def peer_follow():
            prev = q_true[0]
            for p in poses:
                sol = peer.ur3.inverse_kinematics_closest(p, *prev)
                if sol:
                    prev = sol[0]
            return prev

        rows["peer inverse_kinematics_closest (per pose, C++)"] = median_time(peer_follow, 5)
        comparison = compare_with_peer(peer, T, ours, valid)

    base = rows["ik_all (vectorised, ours)"]
    limit_rows = limits_rows(args.repeat)
    print(f"## UR3 IK and limits, {N_POSES} poses\n")
    print(f"`.venv/bin/python scripts/benchmarks/bench_robot.py --out docs/benchmarks.md` — Python {platform.python_version()}, "
          f"numpy {np.__version__}, {platform.machine()}, one thread; medians.\n")
    print("| step | time (ms) | µs / pose | × ik_all |")
    print("|---|---:|---:|---:|")
    for name, seconds in rows.items():
        print(f"| {name} | {seconds * 1e3:.2f} | {seconds / N_POSES * 1e6:.2f} | {seconds / base:.2f} |")
    print()
    print("| limit stage | time (ms) |")
    print("|---|---:|")
    for name, seconds in limit_rows.items():
        print(f"| {name} | {seconds * 1e3:.1f} |")
    print()
    step = np.abs(np.diff(result.q, axis=0)).max()
    print(f"solve_trajectory from the true start: max |q − q_true| = {np.abs(result.q - q_true).max():.2e} rad, "
          f"max FK position error {result.max_position_error_m:.2e} m, rotation {result.max_rotation_error_rad:.2e} rad, "
          f"branch switches {result.branch_switches.size}, largest joint step {step:.4f} rad "
          f"(true path {np.abs(np.diff(q_true, axis=0)).max():.4f}).")
    if comparison is not None:
        print(f"Peer comparison on the same poses: {comparison['count_mismatch']} poses with a different number "
              f"of solutions; every peer solution is within {comparison['max_joint_diff_rad']:.2e} rad "
              f"(mod 2π) of one of ours.")
    else:
        print("Peer `ur_analytic_ik` not installed: `pip install ur-analytic-ik` to compare.")
    assert math.isfinite(base)


if __name__ == "__main__":
    main()
