"""Benchmark the shaker stage, side by side in one run:

* real-time factor of the default robot scene (UR3 + caxixi + 10 seeds) on one core;
* our window runner (rollout + recording) plus impact extraction against a bare
  Python ``mj_step`` loop of the same model and the same number of steps (target
  overhead ≤ 1.15×);
* synthesis + features for 20 s of audio from the target render of builtin:samba
  (target ≤ 100 ms).

Run:  .venv/bin/python scripts/benchmarks/bench_sound.py --out docs/benchmarks.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from percussion_gym.audio.features import compute_features  # noqa: E402
from percussion_gym.audio.render import render_target  # noqa: E402
from percussion_gym.audio.synthesis import RATE, synthesize  # noqa: E402
from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.reproduction import SOUND_BASELINE, reproduce  # noqa: E402
from percussion_gym.sim.impacts import impacts_of_window  # noqa: E402
from percussion_gym.sim.runner import ShakerSim, joint_controls  # noqa: E402
from percussion_gym.sim.scene import DEFAULT_N_SEEDS, robot_scene  # noqa: E402
from scripts.common import median_time, write_section  # noqa: E402

WINDOW_S = 5.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", help="replace the shaker section of this markdown file")
    args = parser.parse_args()
    import mujoco

    demo = load_demonstration("builtin:samba")
    reproduction = reproduce(demo, SOUND_BASELINE)
    keep = reproduction.t_ref_s <= WINDOW_S
    t, q = reproduction.t_ref_s[keep], reproduction.q_ref[keep]
    model = robot_scene()

    def ours():
        sim = ShakerSim(model)
        sim.reset(np.random.default_rng(0), start_q=q[0], settle_s=0.0)
        start = time.perf_counter()
        record = sim.run_window(t, q_ref=q)
        impacts_of_window(model, record)
        return time.perf_counter() - start, record.n_steps

    def bare(n_steps: int):
        """The same model, start state and joint reference, one Python mj_step per step."""
        sim = ShakerSim(model)
        sim.reset(np.random.default_rng(0), start_q=q[0], settle_s=0.0)
        data = sim.data
        steps_t = np.arange(n_steps) * model.opt.timestep
        q_steps, qd_steps = joint_controls(steps_t, t, q, None)
        control = np.hstack([q_steps, qd_steps])
        start = time.perf_counter()
        for k in range(n_steps):
            data.ctrl[:12] = control[k]
            mujoco.mj_step(model, data)
        return time.perf_counter() - start

    ours_times, bare_times = [], []
    for _ in range(3):  # interleaved, so both see the same machine load
        seconds, n_steps = ours()
        ours_times.append(seconds)
        bare_times.append(bare(n_steps))
    ours_s, bare_s = float(np.median(ours_times)), float(np.median(bare_times))
    simulated_s = n_steps * model.opt.timestep

    render = render_target(demo, np.random.default_rng(0))
    synth_s = median_time(lambda: synthesize(render.events, render.duration_s, None, np.random.default_rng(0)), 5)
    audio = synthesize(render.events, render.duration_s, None, np.random.default_rng(0))
    features_s = median_time(lambda: compute_features(audio, RATE), 5)

    lines = [
        "## Shaker simulation and sound (`scripts/benchmarks/bench_sound.py`)",
        "",
        "Command: `.venv/bin/python scripts/benchmarks/bench_sound.py --out docs/benchmarks.md` (one BLAS thread); "
        f"robot scene with {DEFAULT_N_SEEDS} seeds, {simulated_s:.1f} s of builtin:samba's reproduction, "
        f"timestep {1e3 * model.opt.timestep:g} ms; medians of 3 interleaved runs.",
        "",
        "| | wall time (s) | real-time factor | ratio |",
        "|---|---:|---:|---:|",
        f"| bare `mj_step` loop (Python, same reference) | {bare_s:.2f} | {simulated_s / bare_s:.1f}× | 1.00 |",
        f"| our runner (rollout + recording) + impact extraction | {ours_s:.2f} | {simulated_s / ours_s:.1f}× | {ours_s / bare_s:.2f} |",
        "",
        f"Synthesis of 20 s ({len(render.events)} impacts): {1e3 * synth_s:.0f} ms; features: {1e3 * features_s:.0f} ms; "
        f"together {1e3 * (synth_s + features_s):.0f} ms (target ≤ 100 ms).",
        "",
    ]
    write_section(args.out, "## Shaker simulation", "\n".join(lines))


if __name__ == "__main__":
    main()
