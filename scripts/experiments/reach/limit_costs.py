"""What the limit stage would cut from each performance's IK solution under v6's fixed placement
and under v7's optimised placement and mounting (reproduction.placement.limit_cost), for
docs/results/reach.md.

    .venv/bin/python scripts/experiments/reach/limit_costs.py builtin:tilt/1000 builtin:samba/1000
"""

from __future__ import annotations

import argparse

from percussion_gym.demo.loading import load_demonstration
from percussion_gym.envs.versions import VERSIONS
from percussion_gym.reproduction.chain import fit_gp
from percussion_gym.reproduction.placement import limit_cost, place
from percussion_gym.robot.retarget import Placement


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("performances", nargs="+")
    args = parser.parse_args()
    accel = VERSIONS[7].accel_limits_rad_s2
    print("| performance | placement | cost | peak speed ratio (worst joint) | peak accel ratio | reach margin |")
    print("|---|---|---:|---:|---:|---:|")
    for spec in args.performances:
        demo = load_demonstration(spec)
        position, rotation = fit_gp(demo, VERSIONS[7].reproduction_config()).predict(demo.t)
        optimised = place("optimised", demo.t, position, rotation, accel)[0]
        for label, placement in (("v6: fixed shoulder, default mounting", Placement()),
                                 ("v7: optimised, one adapter", optimised)):
            c = limit_cost(demo.t, position, rotation, placement, accel)
            speed, accel_joint = int(c.peak_speed_ratio.argmax()) + 1, int(c.peak_accel_ratio.argmax()) + 1
            print(f"| {spec} | {label} | {c.total:.3f} | {c.peak_speed_ratio.max():.2f} (joint {speed}) "
                  f"| {c.peak_accel_ratio.max():.2f} (joint {accel_joint}) | {c.reach_margin:.2f} |")


if __name__ == "__main__":
    main()
