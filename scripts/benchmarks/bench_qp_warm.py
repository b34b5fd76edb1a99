"""The limit QP's warm start, old against new, on the refinement env's own QP calls.

Builds ``CaxixiRefineEnv`` for each demo, records the arguments of every moving-start
call of :func:`~percussion_gym.robot.limits.enforce_limits_qp` (the window QP of
``limit_joints_from``) while stepping with seeded random actions and with zero actions,
then solves each recorded call with the old module (``git show HEAD:`` of ``qp.py``,
else the current one with ``warm_start=False``) and the new one, interleaved, and prints
a markdown table: median / mean ms per call, how many results are bit-identical, the
largest difference, the exact flags and the interior-point iterations.

    OPENBLAS_NUM_THREADS=1 python scripts/benchmarks/bench_qp_warm.py [--demos samba tilt] [--steps 12]
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import percussion_gym.robot.limits as limits
import percussion_gym.robot.limits.qp as new_qp

ROOT = Path(__file__).resolve().parents[2]
QP_PATH = "src/percussion_gym/robot/limits/qp.py"


def old_module():
    """``qp.py`` as committed (HEAD), imported under another name; None without git."""
    try:
        text = subprocess.run(["git", "show", f"HEAD:{QP_PATH}"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "qp_head.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("qp_head", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["qp_head"] = module
    spec.loader.exec_module(module)
    return module


def record(demo: str, steps: int, seed: int) -> list[tuple]:
    """(kind, t, q, v, a, q_start, qd_start) of the env's window QPs while stepping."""
    from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv

    calls: list[tuple] = []
    kind = ["construction"]
    original = limits.enforce_limits_qp

    def recorder(t, q, v, a, **kwargs):
        if kwargs.get("qd_start") is not None:
            calls.append((kind[0], np.array(t), np.array(q), np.array(v), np.array(a),
                          np.array(kwargs["q_start"]), np.array(kwargs["qd_start"])))
        return original(t, q, v, a, **kwargs)

    limits.enforce_limits_qp = recorder
    try:
        env = CaxixiRefineEnv(demo=f"builtin:{demo}")
        env.action_space.seed(seed)
        for kind[0], random in (("random actions", True), ("zero actions", False)):
            env.reset(seed=seed)
            for _ in range(steps):
                action = env.action_space.sample() if random else np.zeros(env.action_space.shape)
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
    finally:
        limits.enforce_limits_qp = original
    return [(demo,) + c for c in calls]


def compare(cases, old) -> list[dict]:
    rows = []
    for demo, kind, t, q, v, a, q_start, qd_start in cases:
        kw = dict(q_start=q_start, qd_start=qd_start, return_info=True)
        t0 = time.perf_counter()
        if old is None:
            y_old, info_old = new_qp.enforce_limits_qp(t, q, v, a, warm_start=False, **kw)
        else:
            y_old, info_old = old.enforce_limits_qp(t, q, v, a, **kw)
        t1 = time.perf_counter()
        y_new, info_new = new_qp.enforce_limits_qp(t, q, v, a, **kw)
        t2 = time.perf_counter()
        rows.append(dict(group=f"{demo}, {kind}", joints=q.shape[1], old_ms=1e3 * (t1 - t0), new_ms=1e3 * (t2 - t1),
                         identical=bool(np.array_equal(y_old, y_new)), diff=float(np.abs(y_old - y_new).max()),
                         exact_old=bool(info_old.exact.all()), exact_new=bool(info_new.exact.all()),
                         it_old=info_old.iterations, it_new=info_new.iterations))
    return rows


def table(rows: list[dict]) -> str:
    lines = ["| calls | n | joints (mean) | old ms median | new ms median | old ms mean | new ms mean | speed-up (mean) "
             "| bit-identical | max abs diff (rad) | exact old / new | IPM iterations old / new (median) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    groups = sorted({r["group"] for r in rows}) + ["all"]
    for group in groups:
        sel = [r for r in rows if group == "all" or r["group"] == group]
        if not sel:
            continue
        col = {k: np.array([r[k] for r in sel]) for k in sel[0] if k != "group"}
        lines.append(
            f"| {group} | {len(sel)} | {col['joints'].mean():.1f} | {np.median(col['old_ms']):.2f} "
            f"| {np.median(col['new_ms']):.2f} | {col['old_ms'].mean():.2f} | {col['new_ms'].mean():.2f} "
            f"| {col['old_ms'].mean() / col['new_ms'].mean():.2f}x | {int(col['identical'].sum())}/{len(sel)} "
            f"| {col['diff'].max():.3g} | {int(col['exact_old'].sum())} / {int(col['exact_new'].sum())} "
            f"| {np.median(col['it_old']):.0f} / {np.median(col['it_new']):.0f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", nargs="+", default=["samba", "eighths"])
    parser.add_argument("--steps", type=int, default=12, help="env steps per episode (one random, one zero)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=2, help="timing passes over the recorded calls")
    args = parser.parse_args()
    clock = time.perf_counter()
    cases = [c for demo in args.demos for c in record(demo, args.steps, args.seed)]
    print(f"recorded {len(cases)} window QP calls from {', '.join(args.demos)} in {time.perf_counter() - clock:.0f} s")
    old = old_module()
    print("old: " + ("qp.py at HEAD" if old is not None else "this qp.py with warm_start=False (no git)"))
    rows = []
    for _ in range(args.repeats):
        rows = compare(cases, old) if not rows else [
            dict(r, old_ms=min(r["old_ms"], s["old_ms"]), new_ms=min(r["new_ms"], s["new_ms"]))
            for r, s in zip(rows, compare(cases, old))]
    print(table(rows))


if __name__ == "__main__":
    main()
