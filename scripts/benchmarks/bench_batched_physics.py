"""Batched physics in native threads (``mujoco.rollout`` with one MjData per thread) against
the same windows stepped one after another, and against two processes (issue #37).

Two seed states of the newest env's robot scene play builtin:samba's zero-action program,
window by window (2000 physics steps each). ``sequential``: one rollout per state, one
thread. ``threads``: both states in one rollout call, two threads. ``processes``: two
processes each stepping one state (what SubprocVecEnv does with the physics). The three
take turns ``--repeat`` times; medians. A ratio is physics windows per second against
``sequential``; the env's other stages (the limit QP, IK, synthesis: about half a step)
stay serial in one process under ``threads``, so the env would gain at most
1 / (1 - p + p / speed-up) with p the physics' share.

Run:  .venv/bin/python scripts/benchmarks/bench_batched_physics.py --repeat 5
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import multiprocessing as mp  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

WINDOW_STEPS = 2000
N_WINDOWS = 3


def _case():
    """(model, [state per seed state], controls (N_WINDOWS * WINDOW_STEPS, nu)) of samba."""
    from percussion_gym.envs.versions import NEWEST
    from percussion_gym.sim.runner import ShakerSim, joint_controls
    from percussion_gym.sim.ur3_model import position_actuator_ids, velocity_actuator_ids
    from scripts.common import zero_action_program

    context, program = zero_action_program("samba")
    model = NEWEST.robot_model()
    context.seat(model)
    sims = [ShakerSim(model) for _ in range(2)]
    for k, sim in enumerate(sims):
        sim.reset(np.random.default_rng([k, 0x5EED]), start_q=program.q_rad[0])
    steps = N_WINDOWS * WINDOW_STEPS
    t_steps = model.opt.timestep * np.arange(steps)
    q, qd = joint_controls(t_steps, program.t_s, program.q_rad, program.qd_rad_s)
    control = np.zeros((steps, model.nu))
    control[:, position_actuator_ids(model)] = q  # the servos only: the torque feedforward stays 0
    control[:, velocity_actuator_ids(model)] = qd
    return model, [sim.state() for sim in sims], control


def _windows(model, datas, states, control, spec) -> None:
    from mujoco import rollout

    for w in range(N_WINDOWS):
        block = control[w * WINDOW_STEPS:(w + 1) * WINDOW_STEPS]
        out, _ = rollout.rollout(model, datas, np.stack(states), np.broadcast_to(block, (len(states),) + block.shape),
                                 control_spec=spec)
        states = list(out[:, -1])


def _child(args) -> float:
    model, state, control, spec = args
    import mujoco

    data = mujoco.MjData(model)
    start = time.perf_counter()
    _windows(model, data, [state], control, spec)
    return time.perf_counter() - start


def main() -> None:
    import mujoco

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    model, states, control = _case()
    spec = int(mujoco.mjtState.mjSTATE_CTRL)
    one, two = mujoco.MjData(model), [mujoco.MjData(model) for _ in range(2)]
    times = {"sequential": [], "threads": [], "processes": []}
    ctx = mp.get_context("fork")
    with ctx.Pool(2) as pool:
        for _ in range(args.repeat):
            start = time.perf_counter()
            for state in states:
                _windows(model, one, [state], control, spec)
            times["sequential"].append(time.perf_counter() - start)
            start = time.perf_counter()
            _windows(model, two, states, control, spec)
            times["threads"].append(time.perf_counter() - start)
            start = time.perf_counter()
            pool.map(_child, [(model, s, control, spec) for s in states])
            times["processes"].append(time.perf_counter() - start)
    base = statistics.median(times["sequential"])
    print(f"{2 * N_WINDOWS} physics windows of {WINDOW_STEPS} steps (2 seed states x {N_WINDOWS}), median of {args.repeat}:")
    print("| how | wall (s) | windows/s | vs sequential |")
    print("|---|---:|---:|---:|")
    for name, values in times.items():
        wall = statistics.median(values)
        print(f"| {name} | {wall:.3f} | {2 * N_WINDOWS / wall:.1f} | {base / wall:.2f}× |")


if __name__ == "__main__":
    main()
