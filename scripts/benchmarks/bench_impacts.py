"""Benchmark: impact extraction on a synthetic recording.

20 s at 0.5 ms physics steps (40 000 states) × 20 seeds, ~2 000 impacts: each seed gets
~100 kicks (a half sine over 3–6 steps, 0.05–2 m/s, random direction) at random times at
least 5 ms apart, 1e-6 m/s velocity noise, a basket that translates and spins. Positions
are random points inside the basket (the timing does not depend on them). Prints the
median wall time of ``extract_impacts`` and the number of events found.

Run:  .venv/bin/python scripts/benchmarks/bench_impacts.py [--repeat 5] [--seeds 20] [--seconds 20]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse

import numpy as np

from percussion_gym.sim.impacts import BasketGeometry, extract_impacts
from scripts.common import median_time


def synthetic(seconds: float, dt: float, n_seeds: int, hits_per_seed: int, rng: np.random.Generator):
    K = round(seconds / dt) + 1
    t = np.arange(K) * dt
    g = np.array([0.0, 0.0, -9.81])
    dv = np.broadcast_to(g * dt, (K - 1, n_seeds, 3)).copy()
    n_true = 0
    for s in range(n_seeds):
        starts = np.sort(rng.choice(np.arange(10, K - 20, 10), size=hits_per_seed, replace=False))  # ≥ 5 ms apart
        for k in starts:
            n = int(rng.integers(3, 7))
            w = np.sin(np.pi * (np.arange(n) + 0.5) / n)
            d = rng.normal(size=3)
            dv[k : k + n, s] += (w / w.sum())[:, None] * (rng.uniform(0.05, 2.0) * d / np.linalg.norm(d))
            n_true += 1
    vel = np.concatenate([np.zeros((1, n_seeds, 3)), np.cumsum(dv, axis=0)]) + rng.normal(scale=1e-6, size=(K, n_seeds, 3))
    pos = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.12], size=(K, n_seeds, 3))
    omega = np.array([0.5, 1.0, 3.0])
    angle = np.linalg.norm(omega) * t
    quat = np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * omega / np.linalg.norm(omega)], axis=1)
    bpos = 0.03 * np.sin(2 * np.pi * 3 * t)[:, None] * np.array([1.0, 0.0, 0.3])
    bvel = np.gradient(bpos, t, axis=0)
    return t, pos, vel, bpos, quat, bvel, np.tile(omega, (K, 1)), n_true


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--hits", type=int, default=100, help="kicks per seed")
    args = ap.parse_args()
    dt = 5e-4
    rng = np.random.default_rng(0)
    t, pos, vel, bpos, quat, bvel, omega, n_true = synthetic(args.seconds, dt, args.seeds, args.hits, rng)
    geometry = BasketGeometry(0.0, 0.12, 0.035, 0.03, 0.002)

    def run():
        return extract_impacts(t, pos, vel, bpos, quat, bvel, omega, dt_s=dt, seed_mass_kg=1e-4, geometry=geometry)

    events = run()
    sec = median_time(run, args.repeat)
    print(
        f"extract_impacts: {t.size} states × {args.seeds} seeds, {n_true} kicks → {len(events)} events: "
        f"{sec * 1e3:.1f} ms (median of {args.repeat}, one BLAS thread)"
    )


if __name__ == "__main__":
    main()
