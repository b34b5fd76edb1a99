"""Benchmark: shaker synthesis and audio features for 20 s with ~3000 impacts.

Impacts come in strokes at 4 Hz (bursts of ~37 impacts spread over ~10 ms), on
random surfaces, impulses log-uniform in 1e-5..1e-4 N s. Prints the median wall
time of ``synthesize`` (sequential and with 2 threads), ``compute_features`` and
one ``similarity`` evaluation, and synthesis with 10,000 against 12 impacts side by side
(its cost should not depend on the impact count). Target: synthesis + features <= 100 ms.

Run:  .venv/bin/python scripts/benchmarks/bench_audio.py [--repeat 7] [--seconds 20] [--events 3000]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse

import numpy as np

from percussion_gym.audio.features import compute_features
from percussion_gym.audio.similarity import similarity
from percussion_gym.audio.synthesis import RATE, synthesize
from percussion_gym.sim.events import ImpactEvents
from scripts.common import median_time


def stroke_events(seconds: float, n_events: int, rng: np.random.Generator) -> ImpactEvents:
    strokes = np.arange(0.1, seconds, 0.25)
    per = max(1, n_events // strokes.size)
    t = np.concatenate([s + np.abs(rng.normal(0.0, 0.01, per)) for s in strokes])
    t = np.sort(t[t < seconds])
    n = t.size
    return ImpactEvents(
        t, 10.0 ** rng.uniform(-5, -4, n), rng.uniform(0.05, 1.0, n), rng.integers(0, 4, n), rng.integers(0, 30, n)
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--events", type=int, default=3000)
    args = ap.parse_args()
    events = stroke_events(args.seconds, args.events, np.random.default_rng(0))

    audio = synthesize(events, args.seconds, None, np.random.default_rng(1))
    target = compute_features(audio, RATE)
    candidate = compute_features(synthesize(events, args.seconds, None, np.random.default_rng(2)), RATE)

    t_syn = median_time(lambda: synthesize(events, args.seconds, None, np.random.default_rng(1)), args.repeat)
    t_syn2 = median_time(lambda: synthesize(events, args.seconds, None, np.random.default_rng(1), workers=2), args.repeat)
    t_feat = median_time(lambda: compute_features(audio, RATE), args.repeat)
    t_sim = median_time(lambda: similarity(target, candidate), args.repeat)
    # the synthesis filters each surface's impulse train: its cost should not grow with the impacts
    rng = np.random.default_rng(3)
    few, many = (ImpactEvents(np.sort(rng.uniform(0, args.seconds, n)), np.full(n, 5e-5), np.full(n, 0.5),
                              np.arange(n) % 4, np.zeros(n, dtype=int)) for n in (12, 10_000))
    t_few = median_time(lambda: synthesize(few, args.seconds, None, np.random.default_rng(1)), args.repeat)
    t_many = median_time(lambda: synthesize(many, args.seconds, None, np.random.default_rng(1)), args.repeat)
    peak = float(np.max(np.abs(audio)))
    print(f"{args.seconds:g} s audio at {RATE} Hz, {len(events)} impacts (peak {20 * np.log10(peak):.1f} dBFS, RMS {target.rms_db:.1f} dB)")
    print(f"synthesize:        {t_syn * 1e3:7.1f} ms   (workers=2: {t_syn2 * 1e3:.1f} ms)")
    print(f"compute_features:  {t_feat * 1e3:7.1f} ms")
    print(f"synthesis+features:{(t_syn + t_feat) * 1e3:7.1f} ms   (target 100 ms)")
    print(f"similarity:        {t_sim * 1e3:7.2f} ms   (median of {args.repeat})")
    print(f"synthesize, 10,000 vs 12 impacts: {t_many * 1e3:.1f} vs {t_few * 1e3:.1f} ms ({t_many / t_few:.2f}x)")


if __name__ == "__main__":
    main()
