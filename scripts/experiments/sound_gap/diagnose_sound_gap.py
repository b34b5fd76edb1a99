"""Where does the robot's sound gap come from, and what is the right target?

For each built-in, three targets: the caxixi along the motion-capture recording as the
v1 envs estimate it (SE GP at 1/30 s), as the v2 envs estimate it (Matérn 5/2 GP at
0.025 s), and along the performer's true motion (the synthetic performance's
noise-free ground truth: what a microphone would have heard). Against each, the sound
of the free caxixi along the true motion and along GP fits of the recording; then the
UR3 playing the v1 and v2 robot GPs with IK only (no limit stage), with the limit QP at
twice and at once the playing acceleration limits. Every render is scored against all
three targets; the seeds' chaos makes about ±0.01–0.02 per render.

    .venv/bin/python scripts/experiments/sound_gap/diagnose_sound_gap.py --out docs/results/sound_gap.md
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from percussion_gym.audio.render import TARGET_FIT_MATERN, TARGET_FIT_SE, TargetFit, render_poses, target_poses  # noqa: E402
from percussion_gym.audio.target import TargetSound  # noqa: E402
from percussion_gym.demo.demonstration import Demonstration  # noqa: E402
from percussion_gym.demo.synthetic import load_builtin  # noqa: E402
from percussion_gym.reproduction import SOUND_BASELINE  # noqa: E402
from scripts.common import write_document  # noqa: E402

TARGETS = ("v1 target (SE 1/30 s)", "v2 target (Matérn 0.025 s)", "true motion's sound")
FREE_FITS = {  # free caxixi rows: the recording through these fits
    "recording, SE GP 1/30 s (the v1 target's motion)": TARGET_FIT_SE,
    "recording, Matérn GP 0.025 s (the v2 target's motion; the v2 robot's GP)": TARGET_FIT_MATERN,
    "recording, Matérn GP 0.05 s (the v1 robot's GP)": TargetFit("matern52", 0.05),
    "recording, SE GP 0.1 s (the paper's)": TargetFit("se", 0.1),
}
ROBOT_GPS = {"v1 robot GP (0.05 s)": 0.05, "v2 robot GP (0.025 s)": 0.025}
RENDER_SEED = 7


def robot_rows(demo: Demonstration, inducing_dt_s: float, rng_seed: int) -> dict[str, np.ndarray]:
    """The UR3's audio playing the recording's Matérn GP at ``inducing_dt_s``: IK only,
    then the limit QP at 2× and 1× the playing acceleration limits."""
    from percussion_gym.audio.render import render_robot
    from percussion_gym.reproduction.chain import bridge_unreachable, fit_gp, limit_joints_over, solve_joints
    from percussion_gym.robot.retarget import Placement
    from percussion_gym.sim.scene import robot_scene

    config = replace(SOUND_BASELINE, inducing_dt_s=inducing_dt_s)
    gp = fit_gp(demo, config)
    position, rotation = gp.predict(demo.t)
    _, ik = solve_joints(position, rotation, Placement())
    q = bridge_unreachable(demo.t, ik.q, ik.reachable)
    model = robot_scene()
    references = {"IK only": q,
                  "limit QP at 2× the playing limits": limit_joints_over(demo.t, q, 2 * config.accel_limits),
                  "limit QP at the playing limits": limit_joints_over(demo.t, q, config.accel_limits)}
    return {label: render_robot(demo.t, q_ref, np.random.default_rng(rng_seed), model=model).audio
            for label, q_ref in references.items()}


def diagnose(name: str) -> dict[str, list[float]]:
    """Row label -> similarity against each of :data:`TARGETS`."""
    measured = load_builtin(f"builtin:{name}")
    truth = load_builtin(f"builtin:{name}", truth=True)
    targets = [TargetSound.build(measured, np.random.default_rng(0), fit=TARGET_FIT_SE),  # the envs' target seed 0
               TargetSound.build(measured, np.random.default_rng(0), fit=TARGET_FIT_MATERN),
               TargetSound.build(truth, np.random.default_rng(0), fit=TARGET_FIT_MATERN)]
    audio = {"ceiling: the same motion again (each target's 3rd render)": None,
             "true motion (noise-free ground truth)": render_poses(*target_poses(truth, fit=TARGET_FIT_MATERN),
                                                                   np.random.default_rng(RENDER_SEED)).audio}
    for label, fit in FREE_FITS.items():
        audio[label] = render_poses(*target_poses(measured, fit=fit), np.random.default_rng(RENDER_SEED)).audio
    for gp_label, dt in ROBOT_GPS.items():
        for label, robot_audio in robot_rows(measured, dt, RENDER_SEED).items():
            audio[f"UR3, {gp_label}, {label}"] = robot_audio
    rows = {}
    for label, clip in audio.items():
        rows[label] = [t.ceiling_similarity if clip is None else t.score(clip)[0] for t in targets]
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demos", nargs="+", default=["samba", "tilt", "eighths"], help="built-in names")
    p.add_argument("--out", type=Path)
    args = p.parse_args(argv)
    start = time.perf_counter()
    sections = []
    for name in args.demos:
        rows = diagnose(name)
        lines = [f"### {name}", "", "| sound | " + " | ".join(TARGETS) + " |", "|---|" + "---:|" * len(TARGETS)]
        lines += [f"| {label} | " + " | ".join(f"{v:.3f}" for v in values) + " |" for label, values in rows.items()]
        sections.append("\n".join(lines))
        print(name, "done", round(time.perf_counter() - start), "s", file=sys.stderr)
    write_document(args.out, "\n\n".join([
        "# Where the sound gap comes from, and the right target",
        "Whole-clip similarity (20 s, 6 seeds; one render per cell, the seeds' chaos makes about "
        "±0.01–0.02) of each sound (rows) to three targets (columns): the caxixi carried along the "
        "motion-capture recording (1 mm RMS noise, gaps) as the v1 envs estimate the human's motion "
        "(SE GP, inducing values every 1/30 s), as the v2 envs estimate it (Matérn 5/2 GP every "
        "0.025 s), and along the performer's true motion (the synthetic performance's noise-free "
        "ground truth: what a microphone would have heard). The free caxixi rows carry the "
        "instrument along a motion with no robot; the UR3 rows play a Matérn GP of the recording "
        "on the UR3 in MuJoCo (torque-limited actuators, PD tracking): with IK only, with the "
        "joint-limit QP at twice and at once the playing acceleration limits "
        "(`ur3.PLAYING_ACCEL_LIMIT_RAD_S2`).",
        *sections,
        f"Command: `.venv/bin/python scripts/experiments/sound_gap/diagnose_sound_gap.py --out {args.out or 'docs/results/sound_gap.md'}` "
        f"({time.perf_counter() - start:.0f} s).",
    ]) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
