"""Benchmark the refinement env: steps per second in window mode (default config, one
process) and each stage's share of a step; optionally a soak that checks memory growth.

Run:  .venv/bin/python scripts/benchmarks/bench_env.py --episodes 3 --out docs/benchmarks.md
      .venv/bin/python scripts/benchmarks/bench_env.py --soak 2000     (memory growth over 2000 steps)
      .venv/bin/python scripts/benchmarks/bench_env.py --baselines --episodes 4 --out docs/benchmarks.md
                        (the zero-action baseline from the reference states vs each episode's own
                         state: steps/s with resets, the two envs alternating episode by episode)
      .venv/bin/python scripts/benchmarks/bench_env.py --profile --episodes 2 --out docs/benchmarks.md
                        (one window step per stage, and inside MuJoCo per phase from data.timer, with
                         the contacts, their geom pairs and the solver's iterations per physics step)
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state

import argparse  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402

import numpy as np  # noqa: E402

from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv  # noqa: E402
from scripts.common import write_section  # noqa: E402

STAGES = ("prediction", "ik", "limits", "simulation", "impacts", "synthesis", "features")


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demo", default="builtin:samba")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--n-seeds", type=int, default=None, help="seeds in the caxixi (default: the env's)")
    parser.add_argument("--soak", type=int, default=0, help="run this many random-action steps and report RSS growth")
    parser.add_argument("--baselines", action="store_true",
                        help="compare baseline='reference' with baseline='state' (fresh train states, resets counted)")
    parser.add_argument("--profile", action="store_true",
                        help="profile a window step: stages, MuJoCo's phases, contacts and solver iterations")
    parser.add_argument("--out", help="replace the env section of this markdown file")
    args = parser.parse_args()
    if args.profile:
        profile(args)
        return
    if args.baselines:
        compare_baselines(args)
        return
    start = time.perf_counter()
    env = CaxixiRefineEnv(demo=args.demo, **({} if args.n_seeds is None else {"n_seeds": args.n_seeds}))
    build_s = time.perf_counter() - start
    rng = np.random.default_rng(0)
    if args.soak:
        env.reset(seed=0)
        rss = []
        for k in range(args.soak):
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            if term or trunc:
                env.reset()
            if k % 100 == 0:
                rss.append(rss_mb())
        text = (f"## Refinement env soak (`scripts/benchmarks/bench_env.py --soak`)\n\n"
                f"Command: `.venv/bin/python scripts/benchmarks/bench_env.py --soak {args.soak} --out docs/benchmarks.md`: "
                f"{args.soak} random-action steps on `{args.demo}` with resets (8 seed states). "
                f"RSS {rss[0]:.0f} MB after the first step, {rss[-1]:.0f} MB at the end "
                f"(growth {rss[-1] - rss[0]:.1f} MB; target < 50 MB); every 100 steps: {[round(r) for r in rss]} MB.\n")
        write_section(args.out, "## Refinement env soak", text)
        return
    stage_s, steps, step_s, reset_s = defaultdict(float), 0, 0.0, []
    for episode in range(args.episodes):
        t0 = time.perf_counter()
        env.reset(seed=episode)
        reset_s.append(time.perf_counter() - t0)
        before = dict(env._performance.timings_s)
        n, wall = play_episode(env, rng)
        steps, step_s = steps + n, step_s + wall
        for stage, value in env._performance.timings_s.items():
            stage_s[stage] += value - before.get(stage, 0.0)
    per_step = step_s / steps
    lines = [
        "## Refinement env (`scripts/benchmarks/bench_env.py`)",
        "",
        f"Command: `.venv/bin/python scripts/benchmarks/bench_env.py --episodes {args.episodes} --out docs/benchmarks.md` "
        f"(one process, one BLAS thread); `CaxixiRefineEnv(demo=\"{args.demo}\")`, window mode, default config "
        f"(6 seeds, 1 s windows), random actions.",
        "",
        f"**{1.0 / per_step:.1f} env steps/s** ({per_step * 1e3:.0f} ms per step, {steps} steps; target ≥ 10). "
        f"First construction (GP fit + target sound: four 20 s renders) {build_s:.1f} s; "
        f"reset {min(reset_s):.2f}–{max(reset_s):.2f} s (the first reset of a seed state also plays its baseline).",
        "",
        *stage_rows(stage_s, steps, per_step),
    ]
    write_section(args.out, "## Refinement env", "\n".join(lines) + "\n")


def play_episode(env, rng: np.random.Generator) -> tuple[int, float]:
    """(window steps, wall s) of one episode of random actions from the current reset."""
    steps, done = 0, False
    t0 = time.perf_counter()
    while not done:
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        steps += 1
        done = term or trunc
    return steps, time.perf_counter() - t0


def stage_rows(stage_s: dict, steps: int, per_step: float) -> list[str]:
    """The markdown table of each stage's ms per window step and share (bookkeeping last)."""
    rows = ["| stage | ms per step | share |", "|---|---:|---:|"]
    for stage in STAGES:
        ms = stage_s[stage] / steps * 1e3
        rows.append(f"| {stage} | {ms:.1f} | {ms / (per_step * 1e3):.0%} |")
    other = per_step * 1e3 - sum(stage_s[s] for s in STAGES) / steps * 1e3
    rows.append(f"| env bookkeeping (observation, GP copy, info) | {other:.1f} | {other / (per_step * 1e3):.0%} |")
    return rows


MUJOCO_PHASES = ("POS_KINEMATICS", "POS_INERTIA", "COL_BROAD", "COL_NARROW", "POS_MAKE", "POS_PROJECT", "VELOCITY",
                 "ACTUATION", "CONSTRAINT", "ADVANCE")  # mjTIMER_*: what one mj_step spends its time on
STATE_SAMPLE = 10  # every 10th physics step's state is analysed again for its contacts


def profile(args) -> None:
    """One window step of the newest env, per stage and inside MuJoCo per phase
    (``data.timer``, accumulated by ``mujoco.rollout`` on the runner's data), with the
    contacts of every ``STATE_SAMPLE``-th physics state (set and forwarded again: geom
    pairs by body kind) and the solver's iterations there (cold-started: an upper bound)."""
    import mujoco

    from percussion_gym.sim import runner

    env = CaxixiRefineEnv(demo=args.demo)
    kept: list[np.ndarray] = []
    original = runner.rollout_steps

    def recording(model, data, state0, control, spec, warmstart):
        states, sens, warm = original(model, data, state0, control, spec, warmstart)
        kept.append(states[::STATE_SAMPLE].copy())
        return states, sens, warm

    runner.rollout_steps = recording
    rng = np.random.default_rng(0)
    stage_s, steps, step_s, physics_steps = defaultdict(float), 0, 0.0, 0
    timer = defaultdict(float)
    try:
        for episode in range(args.episodes):
            env.reset(seed=episode)
            kept.clear()  # the reset's own rollouts (settling, baselines) are not the step's
            perf = env._performance
            data = perf.sim.data
            before_timer = {p: data.timer[int(getattr(mujoco.mjtTimer, f"mjTIMER_{p}"))].duration for p in
                            (*MUJOCO_PHASES, "STEP")}
            before_stage, before_steps = dict(perf.timings_s), perf.sim.step
            n, wall = play_episode(env, rng)
            steps, step_s = steps + n, step_s + wall
            physics_steps += perf.sim.step - before_steps
            for stage, value in perf.timings_s.items():
                stage_s[stage] += value - before_stage.get(stage, 0.0)
            for p, value in before_timer.items():
                timer[p] += data.timer[int(getattr(mujoco.mjtTimer, f"mjTIMER_{p}"))].duration - value
            model = perf.sim.model
    finally:
        runner.rollout_steps = original
    states = np.concatenate(kept)
    kinds = _body_kinds(model)
    data = mujoco.MjData(model)
    ncon, niter, pairs = [], [], defaultdict(int)
    for state in states:
        mujoco.mj_setState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(model, data)
        ncon.append(int(data.ncon))
        niter.append(int(data.solver_niter[0]))
        for c in data.contact[: data.ncon]:
            a, b = sorted((kinds[model.geom_bodyid[c.geom1]], kinds[model.geom_bodyid[c.geom2]]))
            pairs[f"{a}-{b}"] += 1
    per_step = step_s / steps
    per_physics = {p: timer[p] / physics_steps * 1e6 for p in timer}  # µs per physics step
    lines = [
        "## Profile of a window step (`scripts/benchmarks/bench_env.py --profile`)",
        "",
        f"Command: `.venv/bin/python scripts/benchmarks/bench_env.py --profile --episodes {args.episodes} "
        f"--out docs/benchmarks.md` (one process, one BLAS thread; the newest window env on `{args.demo}`, random "
        f"actions). {steps} window steps, {1.0 / per_step:.1f} steps/s ({per_step * 1e3:.0f} ms per step), "
        f"{physics_steps / steps:.0f} physics steps of {model.opt.timestep * 1e3:.1f} ms per window step "
        f"(one 1 s window); {model.ngeom} geoms, {model.nbody} bodies.",
        "",
        *stage_rows(stage_s, steps, per_step),
    ]
    lines += ["", f"Inside MuJoCo (`data.timer`, µs per physics step; `mj_step` {per_physics['STEP']:.1f} µs, "
              f"{per_physics['STEP'] * physics_steps / steps / 1e3:.1f} ms per window step):", "",
              "| phase | µs per physics step | share of mj_step |", "|---|---:|---:|"]
    for p in MUJOCO_PHASES:
        lines.append(f"| {p.lower()} | {per_physics[p]:.2f} | {per_physics[p] / per_physics['STEP']:.0%} |")
    total = sum(pairs.values())
    colliding = defaultdict(int)  # geoms the broad phase considers, by body kind
    for g in range(model.ngeom):
        if model.geom_contype[g] or model.geom_conaffinity[g]:
            colliding[kinds[model.geom_bodyid[g]]] += 1
    mj_ms = per_physics["STEP"] * physics_steps / steps / 1e3
    lines += ["", f"Contacts per physics step (every {STATE_SAMPLE}th of {physics_steps} states, set and forwarded "
              f"again): mean {np.mean(ncon):.2f}, max {max(ncon)}; solver iterations (cold start, an upper bound) "
              f"mean {np.mean(niter):.1f}, p95 {np.percentile(niter, 95):.0f}. Contacts by body pair: " +
              ", ".join(f"{k} {v / total:.0%}" for k, v in sorted(pairs.items(), key=lambda kv: -kv[1])) + ". "
              "Geoms that collide at all (contype or conaffinity set): " +
              ", ".join(f"{v} {k}" for k, v in sorted(colliding.items())) + ".",
              "", f"`mj_step` is {mj_ms / (per_step * 1e3):.0%} of the window step: the env takes "
              f"{per_step * 1e3 / mj_ms:.2f}x the time of its physics steps alone."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_section(args.out, "## Profile of a window step", text)


def _body_kinds(model) -> list[str]:
    """A kind per body: "seed", "caxixi" (the basket's bodies), "robot" (the arm's links) or "world"."""
    import mujoco

    kinds = []
    for b in range(model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
        kinds.append("world" if b == 0 else "seed" if "seed" in name else
                     "caxixi" if any(k in name for k in ("caxixi", "basket", "instrument")) else "robot")
    return kinds


def compare_baselines(args) -> None:
    """Steps/s, resets included, of the two baseline sources on the same fresh train
    states; the envs alternate episode by episode so that the machine's load hits both."""
    envs = {name: CaxixiRefineEnv(demo=args.demo, baseline=name) for name in ("reference", "state")}
    rng = np.random.default_rng(0)
    wall, steps = defaultdict(float), defaultdict(int)
    first = {}
    for name, env in envs.items():  # the first reset builds the context (and the reference baselines)
        t0 = time.perf_counter()
        env.reset(seed=10_000)
        first[name] = time.perf_counter() - t0
    for episode in range(args.episodes):
        for name, env in envs.items():
            t0 = time.perf_counter()
            env.reset(seed=episode)
            done = False
            while not done:
                _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
                steps[name] += 1
                done = term or trunc
            wall[name] += time.perf_counter() - t0
    rate = {name: steps[name] / wall[name] for name in envs}
    text = "\n".join([
        "## Zero-action baseline: reference states vs each episode's own state (`scripts/benchmarks/bench_env.py --baselines`)",
        "",
        f"Command: `.venv/bin/python scripts/benchmarks/bench_env.py --baselines --episodes {args.episodes} --out docs/benchmarks.md` "
        f"(one process, one BLAS thread, `{args.demo}`, random actions, a fresh train seed state every episode, "
        f"resets counted, the two envs alternating episode by episode).",
        "",
        "| `baseline=` | env steps/s | first reset (s) |",
        "|---|---:|---:|",
        *(f"| `{name}` | {rate[name]:.1f} | {first[name]:.1f} |" for name in envs),
        "",
        f"The per-state baseline plays one more episode per new state: {rate['state'] / rate['reference']:.2f}× the "
        "reference's steps/s. v5 uses the reference (8 fixed train states, played once per demonstration).",
        "",
    ])
    write_section(args.out, "## Zero-action baseline: reference states", text)
    print(text)


if __name__ == "__main__":
    main()
