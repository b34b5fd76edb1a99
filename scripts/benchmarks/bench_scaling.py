"""Env steps per second for 1, 2, … workers with each backend: in-process (DummyVecEnv, one
core whatever the count: the reference), SubprocVecEnv and Ray (agents/ray_vec_env.py), and
each backend's per-step overhead against stepping the same env in-process.

A vec env of N envs (one per worker) steps the refinement env (window mode, default demo) with
random actions; the first steps after the reset are left out (the workers build their
targets and baselines, which is not stepping). Every configuration is built first, then they
take turns, ``--block`` vec steps each, until each has stepped ``--steps``: the machine's
drift (it is shared) hits them alike; a configuration's time per vec step is the median of its
blocks, steps/s = N / that. Overhead (1 worker) = (time per step − in-process time per
step) / in-process time per step.

Run:  .venv/bin/python scripts/benchmarks/bench_scaling.py --backend ray --workers 1 2 --json
      .venv/bin/python scripts/benchmarks/bench_scaling.py --backend inprocess subproc ray --out docs/benchmarks.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core per env, as the figures state

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from percussion_gym.envs import WINDOW_ID  # noqa: E402
from scripts.common import replace_section  # noqa: E402

BACKENDS = ("inprocess", "subproc", "ray")
WARMUP_STEPS = 3


def make_vec(backend: str, n: int, env_kwargs: dict, seed: int):
    """train_ppo's vec env of ``n`` envs on ``backend`` (in-process: DummyVecEnv), without normalisation."""
    from agents.train_ppo import make_vec as training_vec

    return training_vec(WINDOW_ID, env_kwargs, n, seed, None, 0.0, True,
                        backend="dummy" if backend == "inprocess" else backend)


class Stepper:
    """A vec env of ``n`` envs on ``backend``, reset and warmed up, stepped in timed blocks."""

    def __init__(self, backend: str, n: int, env_kwargs: dict, seed: int):
        self.backend, self.n = backend, n
        self.venv = make_vec(backend, n, env_kwargs, seed)  # seeded: env i resets with seed + i
        self.venv.reset()
        space = self.venv.action_space
        self.rng = np.random.default_rng(seed)
        self.sample = lambda: self.rng.uniform(space.low, space.high, (n, *space.shape)).astype(np.float32)
        for _ in range(WARMUP_STEPS):
            self.venv.step(self.sample())
        self.block_s: list[float] = []  # seconds per vec step, one entry per timed block

    def time_block(self, steps: int) -> None:
        actions = [self.sample() for _ in range(steps)]
        start = time.perf_counter()
        for a in actions:
            self.venv.step(a)
        self.block_s.append((time.perf_counter() - start) / steps)

    def close(self) -> None:
        self.venv.close()


def measure(configs: list[tuple[str, int]], env_kwargs: dict, steps: int, block: int, seed: int) -> dict:
    """Seconds per vec step of every (backend, workers), the configurations timed in turn,
    ``block`` steps at a time, so that the machine's drift hits them alike (median of the blocks)."""
    steppers = []
    try:
        for backend, n in configs:
            print(f"  making {backend}, {n} worker(s) ...", file=sys.stderr, flush=True)
            steppers.append(Stepper(backend, n, env_kwargs, seed))
        for k in range(max(1, steps // block)):
            print(f"  round {k + 1}/{max(1, steps // block)}", file=sys.stderr, flush=True)
            for stepper in steppers:
                stepper.time_block(block)
    finally:
        for stepper in steppers:
            stepper.close()
    return {(st.backend, st.n): float(np.median(st.block_s)) for st in steppers}


def learner_seconds_per_sample(obs_dim: int, act_dim: int, n_envs: int = 2, updates: int = 3) -> float:
    """PPO's update time per collected sample with the shipped hyperparameters (n_steps 64 per
    env, batch 64, 10 epochs, a [64, 64] MLP), on an env that costs nothing: what the learner
    (one process, the driver) adds to every env step however many workers there are."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Free(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (act_dim,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return np.zeros(obs_dim, np.float32), {}

        def step(self, action):
            return np.zeros(obs_dim, np.float32), 0.0, False, False, {}

    model = PPO("MlpPolicy", DummyVecEnv([Free] * n_envs), n_steps=64, batch_size=64, n_epochs=10, device="cpu",
                policy_kwargs={"net_arch": [64, 64]}, seed=0)
    model.learn(64 * n_envs)  # warm-up
    start = time.perf_counter()
    model.learn(64 * n_envs * updates, reset_num_timesteps=False)
    return (time.perf_counter() - start) / (64 * n_envs * updates)


def projection(step_s: float, overhead: float, learner_s: float, machines: list[int], cores: int = 2) -> list[dict]:
    """Steps/s on paper for M machines of ``cores`` cores, one env per core: a PPO cycle collects
    64 steps per env (each step_s × (1 + overhead)) and then updates on all of them in the
    driver (learner_s per sample), so the learner's share grows with the env count."""
    rows = []
    for m in machines:
        n = m * cores
        cycle = 64 * step_s * (1 + overhead) + 64 * n * learner_s
        rows.append({"machines": m, "envs": n, "steps_per_s": 64 * n / cycle, "ideal": n / step_s})
    return rows


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--backend", nargs="+", choices=BACKENDS, default=list(BACKENDS))
    p.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    p.add_argument("--demo", default="builtin:samba")
    p.add_argument("--steps", type=int, default=60, help="timed vec steps per configuration")
    p.add_argument("--block", type=int, default=10, help="vec steps per timed block (configurations take turns)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="more env kwargs (e.g. n_target_renders=2)")
    p.add_argument("--json", action="store_true", help="print JSON (one backend: {backend, steps_per_s}; several: a list)")
    p.add_argument("--out", help="replace the section in this markdown file")
    p.add_argument("--project", action="store_true", help="also time PPO's update and project N machines on paper")
    args = p.parse_args(argv)
    from agents.env_making import parse_env_kwargs

    env_kwargs = {"demo": args.demo, **parse_env_kwargs(args.env_kwargs)}
    configs = [(backend, n) for backend in args.backend for n in args.workers]
    if "ray" in args.backend:  # every configuration's actors stay alive while the others take their turn:
        from agents.ray_vec_env import connect  # Ray's CPU count is a scheduling token, one per actor

        connect(num_cpus=max(os.cpu_count() or 1, sum(args.workers)))
    seconds = measure(configs, env_kwargs, args.steps, args.block, args.seed)
    results = []
    reference = seconds.get(("inprocess", 1))
    for backend in args.backend:
        entry = {"backend": backend,
                 "steps_per_s": {str(n): n / seconds[(backend, n)] for n in args.workers},
                 "s_per_step": {str(n): seconds[(backend, n)] for n in args.workers}}
        if "1" in entry["steps_per_s"] and "2" in entry["steps_per_s"]:
            entry["ratio_2_over_1"] = entry["steps_per_s"]["2"] / entry["steps_per_s"]["1"]
        results.append(entry)
    for entry in results:
        if reference is not None and "1" in entry["s_per_step"]:
            entry["overhead_vs_inprocess"] = entry["s_per_step"]["1"] / reference - 1.0
    learner = None
    if args.project and reference is not None:
        from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv

        probe = CaxixiRefineEnv(demo=args.demo, n_reference_states=1, n_target_renders=1)
        learner = learner_seconds_per_sample(probe.observation_space.shape[0], probe.action_space.shape[0])
        ray_entry = next((e for e in results if e["backend"] == "ray"), None)
        overhead = max(0.0, ray_entry.get("overhead_vs_inprocess", 0.0)) if ray_entry else 0.0
        rows = projection(reference, overhead, learner, [1, 2, 4, 8, 16, 32])
    if args.json:
        print(json.dumps(results[0] if len(results) == 1 else results, indent=2))
    lines = [
        "## Scaling over workers (`scripts/benchmarks/bench_scaling.py`)",
        "",
        f"Command: `.venv/bin/python scripts/benchmarks/bench_scaling.py --backend {' '.join(args.backend)} "
        f"--workers {' '.join(map(str, args.workers))} --steps {args.steps} --out docs/benchmarks.md` "
        f"({args.demo}, {WINDOW_ID}, one env per worker, one BLAS thread each; {os.cpu_count()} cores):",
        "",
        "| backend | " + " | ".join(f"{n} worker(s), steps/s" for n in args.workers)
        + " | 2 / 1 | per-step overhead vs in-process |",
        "|---|" + "---:|" * (len(args.workers) + 2),
    ]
    for e in results:
        overhead = e.get("overhead_vs_inprocess")
        lines.append(f"| {e['backend']} | " + " | ".join(f"{e['steps_per_s'][str(n)]:.2f}" for n in args.workers)
                     + f" | {e.get('ratio_2_over_1', float('nan')):.2f}× | "
                     + ("-" if overhead is None else f"{100 * overhead:+.1f} %") + " |")
    if learner is not None:
        lines += ["", f"On paper, with the in-process step ({1e3 * reference:.0f} ms), the Ray overhead above and PPO's "
                  f"update in the driver ({1e3 * learner:.2f} ms per sample: n_steps 64, batch 64, 10 epochs, "
                  f"measured on an env that costs nothing), for machines of {2} cores, one env per core:", "",
                  "| machines | envs | steps/s | ideal (no learner) |", "|---:|---:|---:|---:|"]
        lines += [f"| {r['machines']} | {r['envs']} | {r['steps_per_s']:.1f} | {r['ideal']:.1f} |" for r in rows]
        lines += ["", f"The learner caps it at {1 / learner:.0f} steps/s (one update per sample, in one process): "
                  "past that, more machines only wait for the driver."]
    text = "\n".join(lines) + "\n"
    print(text, file=sys.stderr if args.json else sys.stdout)  # with --json, stdout holds only the JSON
    if args.out:
        replace_section(Path(args.out), "## Scaling over workers", text)
    return results[0] if len(results) == 1 else {"results": results}


if __name__ == "__main__":
    main()
