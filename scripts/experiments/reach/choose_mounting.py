"""Choose the caxixi's one adapter on the flange (reproduction.placement.OPTIMISED_MOUNTING)
over the built-ins and the suite's train performers of every style.

1. Screen: the default mounting and ``--candidates`` random rotations (grip at the flange
   centre), each scored by the sum over the pool of its best yaw start (no shift).
2. Refine the best ``--refine`` screened mountings by alternating: each demo's placement
   (``optimise_placement``), then the mounting (rotation and grip, Powell) with those
   placements fixed, ``--rounds`` times.
3. Print the best as ``Mounting(...)`` and write the search's report (``--out``, JSON).

    .venv/bin/python scripts/experiments/reach/choose_mounting.py --out docs/results/reach_mounting.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from percussion_gym.demo.loading import load_demonstration
from percussion_gym.envs.versions import VERSIONS
from percussion_gym.fileio import write_text_atomic
from percussion_gym.reproduction.chain import fit_gp
from percussion_gym.reproduction.placement import (
    DEFAULT_MOUNTING,
    GRIP_BOUND_M,
    OPTIMISER_STEP,
    YAW_STARTS_RAD,
    Mounting,
    _placed,
    limit_cost,
    optimise_placement,
)
from percussion_gym.robot.retarget import DEFAULT_SHOULDER_IN_BASE_M

POOL = ["builtin:samba", "builtin:tilt", "builtin:eighths",
        "suite:samba/3", "suite:tilt/4", "suite:eighths/5", "suite:samba/12", "suite:tilt/13", "suite:eighths/14"]


def poses(spec: str, config):
    demo = load_demonstration(spec)
    position, rotation = fit_gp(demo, config).predict(demo.t)
    return demo.t, position, rotation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--version", type=int, default=7, help="the env version whose robot GP and limits are used")
    parser.add_argument("--candidates", type=int, default=48)
    parser.add_argument("--refine", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    clock = time.perf_counter()
    config = VERSIONS[args.version]
    accel = config.accel_limits_rad_s2
    data = [poses(spec, config.reproduction_config()) for spec in POOL]
    sub = [(t[::OPTIMISER_STEP], p[::OPTIMISER_STEP], r[::OPTIMISER_STEP]) for t, p, r in data]

    def screened(mounting: Mounting) -> tuple[float, list[float]]:
        tool, total, yaws = mounting.tool, 0.0, []
        for t, p, r in sub:
            costs = [limit_cost(t, p, r, _placed(np.array([0, 0, 0, y]), tool), accel).total for y in YAW_STARTS_RAD]
            total += min(costs)
            yaws.append(YAW_STARTS_RAD[int(np.argmin(costs))])
        return total, yaws

    rng = np.random.default_rng(args.seed)
    candidates = [DEFAULT_MOUNTING] + [Mounting(tuple(Rotation.random(random_state=rng).as_rotvec()), (0.0, 0.0, 0.0))
                                       for _ in range(args.candidates)]
    scores = [screened(m)[0] for m in candidates]
    order = np.argsort(scores)
    print(f"screened {len(candidates)} mountings: default {scores[0]:.3f}, best {scores[order[0]]:.3f}", flush=True)
    results = []
    for rank in order[: args.refine]:
        mounting = candidates[rank]
        for round_ in range(args.rounds):
            placements = [optimise_placement(t, p, r, accel, mounting)[0] for t, p, r in data]
            shifts = [np.array([*np.subtract(pl.shoulder_in_base_m, DEFAULT_SHOULDER_IN_BASE_M), pl.yaw_rad])
                      for pl in placements]

            def total(z: np.ndarray, shifts=shifts) -> float:
                tool = Mounting(tuple(z[:3]), tuple(z[3:])).tool
                return sum(limit_cost(t, p, r, _placed(x, tool), accel).total for (t, p, r), x in zip(sub, shifts))

            z0 = np.array([*mounting.rotvec_rad, *mounting.grip_m])
            bounds = [(-2 * np.pi, 2 * np.pi)] * 3 + [(-GRIP_BOUND_M, GRIP_BOUND_M)] * 3
            found = minimize(total, z0, method="Powell", bounds=bounds, options={"maxfev": 800, "xtol": 1e-3, "ftol": 1e-7})
            mounting = Mounting(tuple(found.x[:3]), tuple(found.x[3:]))
            print(f"  candidate {rank} round {round_}: pool cost {found.fun:.4f} ({time.perf_counter() - clock:.0f} s)",
                  flush=True)
        placements = [optimise_placement(t, p, r, accel, mounting) for t, p, r in data]
        final = sum(rep["optimised"]["cost"] for _, rep in placements)
        results.append((final, mounting, placements))
    final, mounting, placements = min(results, key=lambda item: item[0])
    rounded = Mounting(tuple(round(v, 3) for v in mounting.rotvec_rad), tuple(round(v, 3) for v in mounting.grip_m))
    print(f"best: {rounded!r} (pool cost at full rate {final:.4f})")
    report = {"pool": POOL, "version": args.version, "mounting": rounded.as_dict(),
              "mounting_code": repr(rounded), "pool_cost": final,
              "default_pool_cost": sum(optimise_placement(t, p, r, accel, DEFAULT_MOUNTING)[1]["optimised"]["cost"]
                                       for t, p, r in data),
              "per_demo": {spec: rep for spec, (_, rep) in zip(POOL, placements)},
              "command": "scripts/experiments/reach/choose_mounting.py", "wall_time_s": time.perf_counter() - clock}
    if args.out:
        write_text_atomic(args.out, json.dumps(report, indent=1) + "\n")
    print(json.dumps({k: v for k, v in report.items() if k != "per_demo"}, indent=1))


if __name__ == "__main__":
    main()
