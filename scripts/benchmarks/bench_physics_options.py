"""The robot scene's physics under trims of MuJoCo's options, side by side (issue #37): what
each would save per ``mj_step`` on the newest env's scene, and whether the seeds stay in.

Each variant is the newest env's robot scene (six seeds, the caxixi on its mounting, the
torque feedforward) changed in one way, playing 5 s of builtin:samba's zero-action program
from one seed state; the variants take turns ``--repeat`` times, medians. "outside" counts
seed-samples outside the basket (0: none escaped). Only a trim with the same numbers could
enter an existing id; any other is a new physics (and needs the sound-equivalence test).

Run:  .venv/bin/python scripts/benchmarks/bench_physics_options.py --repeat 5
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def _robot_geoms_off(model) -> None:
    """The UR3's own collision geoms off (they can only touch each other)."""
    from percussion_gym.sim.scene import refresh_collision_bits, scene_info

    surface = scene_info(model).geom_surface
    for g in range(model.ngeom):
        if surface[g] < 0:
            model.geom_contype[g] = model.geom_conaffinity[g] = 0
    refresh_collision_bits(model)


def _variants():
    import mujoco

    bit = mujoco.mjtDisableBit

    def disable(*names):
        def apply(model):
            for name in names:
                model.opt.disableflags |= int(getattr(bit, name))
        return apply

    def option(**values):
        def apply(model):
            for name, value in values.items():
                setattr(model.opt, name, value)
        return apply

    def midphase(model):
        model.opt.disableflags &= ~int(bit.mjDSBL_MIDPHASE)

    return {
        "as shipped": None,
        "robot self-collision off": _robot_geoms_off,
        "dense Jacobian": option(jacobian=mujoco.mjtJacobian.mjJAC_DENSE),
        "midphase on": midphase,
        "no equality, frictionloss, limit, spring": disable("mjDSBL_EQUALITY", "mjDSBL_FRICTIONLOSS", "mjDSBL_LIMIT",
                                                             "mjDSBL_SPRING"),
        "4 solver iterations": option(iterations=4, ls_iterations=4),
        "tolerance 1e-6": option(tolerance=1e-6),
        "Euler integrator": option(integrator=mujoco.mjtIntegrator.mjINT_EULER),
        "CG solver": option(solver=mujoco.mjtSolver.mjSOL_CG),
    }


def main() -> None:
    from percussion_gym.envs.versions import NEWEST
    from percussion_gym.sim.runner import ShakerSim
    from scripts.common import zero_action_program

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()
    context, program = zero_action_program("samba")
    keep = program.t_s <= args.seconds + 1e-9
    t, q = program.t_s[keep], program.q_rad[keep]
    models = {}
    for name, change in _variants().items():
        model = NEWEST.robot_model()
        context.seat(model)
        if change is not None:
            change(model)
        models[name] = model
    per_step = {name: [] for name in models}
    outside, digests = {}, {}
    for _ in range(args.repeat):
        for name, model in models.items():
            sim = ShakerSim(model)
            sim.reset(np.random.default_rng([0, 0x5EED]), start_q=q[0])
            start = time.perf_counter()
            record = sim.run_window(t, q_ref=q)
            per_step[name].append((time.perf_counter() - start) / record.n_steps)
            outside[name] = record.n_outside_samples
            digests[name] = record.seed_pos_m.tobytes()
    base = statistics.median(per_step["as shipped"])
    print(f"{args.seconds:g} s of builtin:samba's zero-action program on the newest env's robot scene, median of "
          f"{args.repeat} (one BLAS thread):")
    print("| variant | µs per physics step | speed-up | seeds outside (samples) | same trajectory |")
    print("|---|---:|---:|---:|---|")
    for name, values in per_step.items():
        median = statistics.median(values)
        same = "yes" if digests[name] == digests["as shipped"] else "no"
        print(f"| {name} | {1e6 * median:.1f} | {base / median:.2f}× | {outside[name]} | {same} |")


if __name__ == "__main__":
    main()
