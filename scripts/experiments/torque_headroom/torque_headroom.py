"""What the playing acceleration limits cost the sound, and what the motors have left.

For each built-in and each scale of the limit stage's joint acceleration limits
(``accel_limit_scale`` × ``ur3.PLAYING_ACCEL_LIMIT_RAD_S2``), plays the zero action (the
baseline reproduction) from the first seed states of the refinement env, on the UR3 in
MuJoCo carrying the caxixi (torque-limited actuators), and reports the sound's
similarity to the target (window mean and the whole clip), the RMS change
the limit stage made to the joints, and the motors' torque use: the peak |torque| /
limit over all joints and physics steps, and the share of steps with some joint at its
limit (where the actuator clamps and the joint stops following its reference).

Run:  .venv/bin/python scripts/experiments/torque_headroom/torque_headroom.py --out docs/results/torque_headroom.md
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from agents.env_making import make_env  # noqa: E402
from percussion_gym.envs import WINDOW_ID  # noqa: E402
from percussion_gym.envs.performance import baseline  # noqa: E402
from scripts.common import write_document  # noqa: E402

DEMOS = ("builtin:samba", "builtin:eighths", "builtin:tilt")
SCALES = (1.0, 1.25, 1.5, 1.75, 2.0)


def measure(env, scale: float, n_states: int) -> dict:
    """Zero-action figures at one acceleration scale, averaged over seed states (torque: max)."""
    raw = env.unwrapped
    play = {**raw.config.play_kwargs(), "accel_limit_scale": scale}  # the version's joins and controller
    runs = [baseline(raw.context, raw.model, s, **play) for s in range(n_states)]
    windows = [w for run in runs for w in run.windows]
    return {
        "window": float(np.mean([w.similarity for w in windows])),
        "clip": float(np.mean([run.clip_similarity for run in runs])),
        "deviation_rad": float(np.mean([w.limit_deviation_rad for w in windows])),
        "torque": float(max(w.max_torque_ratio for w in windows)),
        "saturated": float(np.mean([w.torque_saturated_fraction for w in windows])),
    }


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--demos", nargs="+", default=list(DEMOS))
    p.add_argument("--scales", nargs="+", type=float, default=list(SCALES))
    p.add_argument("--states", type=int, default=3, help="seed states per cell (the evaluations' 3 episodes)")
    p.add_argument("--out", type=Path, help="write the table here (markdown)")
    args = p.parse_args(argv)
    start = time.perf_counter()
    lines = ["# Torque headroom of the playing acceleration limits", "",
             __doc__.split("\n\n")[1].replace("\n", " "), "",
             f"Zero action, seed states 0-{args.states - 1}, `{WINDOW_ID}`.", "",
             "| built-in | accel scale | window similarity | whole clip | limit stage change (rad RMS) | "
             "peak torque / limit | steps at a torque limit |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    ceilings = []
    for demo in args.demos:
        env = make_env(WINDOW_ID, {"demo": demo, "n_seed_states": max(args.states, 1)})
        target = env.unwrapped.context.target
        window_ceiling = np.mean([w.ceiling_similarity for w in target.windows])
        ceilings.append(f"{demo} {window_ceiling:.3f} / {target.ceiling_similarity:.3f}")
        for scale in args.scales:
            m = measure(env, scale, args.states)
            lines.append(f"| {demo} | {scale:g} | {m['window']:.3f} | {m['clip']:.3f} | {m['deviation_rad']:.4f} | "
                         f"{m['torque']:.2f} | {100 * m['saturated']:.3f} % |")
        env.close()
    command = "scripts/experiments/torque_headroom/torque_headroom.py" + (f" --out {args.out}" if args.out else "")
    lines += ["", "Ceilings (a third target render; window mean / whole clip): " + ", ".join(ceilings) + ".", "",
              f"Command: `.venv/bin/python {command}` ({time.perf_counter() - start:.0f} s).", ""]
    text = "\n".join(lines)
    write_document(args.out, text)
    return text


if __name__ == "__main__":
    main()
