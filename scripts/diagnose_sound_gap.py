"""Where does the robot's sound gap come from: the GP's smoothing, the limit stage or the robot?

Renders, for each built-in, the caxixi carried freely (no robot) along the human's
motion and along each GP fit of it; then the UR3 playing the sound baseline's GP with
IK only (no limit stage), with the limit QP at twice and at once the playing
acceleration limits, and as the refinement env plays it (window by window, the zero
action of full mode). Each row is one render; the seeds' chaos makes ±0.01–0.02.

    .venv/bin/python scripts/diagnose_sound_gap.py --out docs/results/sound_gap.md
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scripts_common import write_document  # noqa: E402

from percussion_gym.audio.render import render_target  # noqa: E402
from percussion_gym.audio.target import TargetSound  # noqa: E402
from percussion_gym.demo.demonstration import Demonstration  # noqa: E402
from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.pipeline import SOUND_BASELINE  # noqa: E402
from percussion_gym.trajectory.gp import GPTrajectory  # noqa: E402

FITS = {
    "GP 0.1 s, SE (paper)": replace(SOUND_BASELINE, inducing_dt_s=0.1, kernel="se"),
    "GP 0.05 s, Matérn 5/2 (sound baseline)": SOUND_BASELINE,
    "GP 0.025 s, Matérn 5/2": replace(SOUND_BASELINE, inducing_dt_s=0.025),
}


def gp_motion(demo: Demonstration, config) -> Demonstration:
    """The demonstration with its poses replaced by a GP fit's prediction."""
    gp = GPTrajectory(config.inducing_dt_s, config.lengthscale_s, kernel=config.kernel).fit(demo)
    position, rotation = gp.predict(demo.t)
    return Demonstration(demo.t, position, rotation, name=f"{demo.name} (GP)")


def robot_rows(demo: Demonstration, target: TargetSound) -> dict[str, float]:
    """The UR3 playing the sound baseline's GP: IK only, then the limit QP at 2× and 1×."""
    from percussion_gym.audio.render import render_robot
    from percussion_gym.envs.refine_core import enforce_limits
    from percussion_gym.pipeline import bridge_unreachable
    from percussion_gym.robot.kinematics import solve_trajectory
    from percussion_gym.robot.retarget import Placement, flange_targets
    from percussion_gym.sim.scene import robot_scene

    config = SOUND_BASELINE
    gp = GPTrajectory(config.inducing_dt_s, config.lengthscale_s, kernel=config.kernel).fit(demo)
    position, rotation = gp.predict(demo.t)
    ik = solve_trajectory(flange_targets(position, rotation, Placement()))
    q = bridge_unreachable(demo.t, ik.q, ik.reachable)
    model = robot_scene()
    rows = {}
    for label, q_ref in (("robot, IK only (no limit stage)", q),
                         ("robot, limit QP at 2× the playing acceleration limits", enforce_limits(demo.t, q, 2 * config.accel_limits)),
                         ("robot, limit QP at the playing limits (whole clip)", enforce_limits(demo.t, q))):
        rows[label] = target.score(render_robot(demo.t, q_ref, np.random.default_rng(7), model=model).audio)[0]
    return rows


def robot_baseline(name: str) -> float:
    import gymnasium as gym

    import percussion_gym  # noqa: F401  (registers the ids)

    env = gym.make("PercussionGym/CaxixiRefineFull-v1", demo=name, n_seed_states=1)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    return float(info["similarity"])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demos", nargs="+", default=["builtin:samba", "builtin:tilt", "builtin:eighths"])
    p.add_argument("--out", type=Path)
    args = p.parse_args(argv)
    rows: dict[str, list[float]] = {}
    for name in args.demos:
        demo = load_demonstration(name)
        target = TargetSound.build(demo, np.random.default_rng(0))  # the env's target (seed 0)
        found = {"human (free caxixi, 3rd render)": target.ceiling_similarity}
        for label, config in FITS.items():
            render = render_target(gp_motion(demo, config), np.random.default_rng(7))
            found[label] = target.score(render.audio)[0]
        found.update(robot_rows(demo, target))
        found["robot, window by window (env zero action)"] = robot_baseline(name)
        for label, value in found.items():
            rows.setdefault(label, []).append(value)
        print(name, {k: round(v[-1], 3) for k, v in rows.items()}, file=sys.stderr)
    header = "| motion | " + " | ".join(n.removeprefix("builtin:") for n in args.demos) + " |"
    lines = [header, "|---|" + "---:|" * len(args.demos)]
    lines += [f"| {label} | " + " | ".join(f"{v:.3f}" for v in values) + " |" for label, values in rows.items()]
    table = "\n".join(lines)
    write_document(args.out, "\n\n".join([
        "# Where the sound gap comes from",
        "Whole-clip similarity to the target (20 s, 6 seeds, one render per row: the seeds' chaos "
        "makes about ±0.01–0.02). The free caxixi rows carry the instrument along the motion with "
        "no robot. The robot rows play the sound baseline's GP (inducing values every 0.05 s, "
        "Matérn 5/2) on the UR3 in MuJoCo (torque-limited actuators, PD tracking): with IK only, "
        "with the joint-limit QP at twice and at once the playing acceleration limits "
        "(`ur3.PLAYING_ACCEL_LIMIT_RAD_S2`, half the torque-limited acceleration), and window by "
        "window as the refinement env plays it.",
        table,
        f"Command: `.venv/bin/python scripts/diagnose_sound_gap.py --out {args.out or 'docs/results/sound_gap.md'}`.",
    ]) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
