"""The refinement-by-playing figures on the twin (docs/results/playing.md), from a ``refine
--robot twin:…`` run's report: G of the recalibrated and the refined programs, the curve of G
against trials, the refits, against two ceilings:

* the target's (a third render of the performer's motion, as ``refine`` reports G), and
* the twin's own: the caxixi carried along the performer's motion and heard through the twin's
  sound and room tone (``--twin-sound``, ``--twin-noise-dbfs``), ``RENDERS`` renders scored
  against the target. A robot can do no better than the motion itself played perfectly, and the
  twin's microphone is not the target's: this is the gap the trials can close. The refiner never
  hears of it; only this table does.

    PERCUSSION_GYM_CONTEXT_CACHE=runs/context_store_v11 OPENBLAS_NUM_THREADS=1 .venv/bin/percussion-gym refine \\
        builtin:samba/1001 --robot twin:scripts/experiments/playing/twin_in_loop.py \\
        --twin-sound docs/results/playing/twin_sound.json --controller servoj:125:0.1:300 --trials 30 --repeats 8 \\
        --joint-box docs/results/playing/ur3_full_range_box.json --out runs/playing/samba_1001
    PERCUSSION_GYM_CONTEXT_CACHE=runs/context_store_v11 OPENBLAS_NUM_THREADS=1 PYTHONPATH=. .venv/bin/python \\
        scripts/experiments/playing/twin_table.py --run runs/playing/samba_1001 --demo builtin:samba/1001 \\
        --twin-sound docs/results/playing/twin_sound.json --out docs/results/playing/samba_1001.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

RENDERS = 8


def twin_ceiling(demo_spec: str, sound_file: str | None, noise_dbfs: float | None, renders: int = RENDERS) -> dict:
    """The performer's motion heard through the twin's sound and room tone, scored against the target."""
    import gymnasium as gym

    import percussion_gym.envs  # noqa: F401
    from percussion_gym.audio.render import render_target, target_poses
    from percussion_gym.envs.versions import NEWEST
    from percussion_gym.playing.twin import TwinMicrophone

    env = gym.make("PercussionGym/CaxixiRefine-v11", demo=demo_spec)
    raw = env.unwrapped
    target, demo = raw.context.target, raw.demo
    fit = NEWEST.target_fit()
    microphone = TwinMicrophone.from_file(sound_file, noise_dbfs=noise_dbfs, latency_s=0.0) if sound_file \
        else TwinMicrophone(noise_dbfs=noise_dbfs, latency_s=0.0)
    poses = target_poses(demo, fit=fit)
    scores = []
    for k in range(renders):
        rng = np.random.default_rng([k, 0x7C1])
        render = render_target(demo, rng, fit=fit, poses=poses, n_seeds=raw.config.n_seeds)
        audio = microphone.hear(render.events, render.duration_s, rng)
        scores.append(target.score(audio[: int(round(target.duration_s * microphone.rate_hz))])[0])
    env.close()
    return {"mean": float(np.mean(scores)), "per_render": [float(s) for s in scores]}


def plot_curve(rows: dict, path: Path) -> None:
    """G on the twin's gap of every trial (one play each; the answer trials of the window search
    joined), beside the recalibrated and refined
    programs' paired G over the final plays (95 % intervals)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from percussion_gym.fileio import save_atomically

    fig, ax = plt.subplots(figsize=(7, 3.6))
    answers = [p for p in rows["curve"] if p["kind"] == "answer"]
    others = [p for p in rows["curve"] if p["kind"] != "answer"]
    ax.plot([p["trial"] for p in others], [p["G_twin"] for p in others], "o", color="0.6", ms=3,
            label="trial (one play)" if not answers else "design trial (one play)")
    if answers:
        ax.plot([p["trial"] for p in answers], [p["G_twin"] for p in answers], "s-", color="tab:green", ms=5,
                label="the answer so far (one play)")
    for name, colour in (("recalibrated", "tab:blue"), ("refined", "tab:orange")):
        g, ci = rows[name]["G_twin"], rows[name]["G_twin_ci95"]
        ax.axhline(g, color=colour, label=f"{name}: {g:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]")
        ax.axhspan(ci[0], ci[1], color=colour, alpha=0.2)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(0.5, color="k", ls=":", lw=0.8, label="the goal: G 0.5")
    ax.set_xlabel("trial")
    ax.set_ylabel("G of the twin's gap")
    ax.set_title(f"{rows['demo']} on the twin ({rows['plays']} plays)")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    save_atomically(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", type=Path, required=True, help="the refine --robot folder")
    parser.add_argument("--demo", required=True)
    parser.add_argument("--twin-sound")
    parser.add_argument("--twin-noise-dbfs", type=float, default=-80.0)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--overwrite", action="store_true", help="replace an --out that exists")
    args = parser.parse_args(argv)
    if args.out.exists() and not args.overwrite:
        raise SystemExit(f"{args.out} exists: pass --overwrite to replace it")
    from percussion_gym.fileio import write_text_atomic

    report = json.loads((args.run / "report.json").read_text())
    ceiling = twin_ceiling(args.demo, args.twin_sound, args.twin_noise_dbfs)
    c = report["comparison"]
    baseline = c["baseline"]["mean"]
    twin_gap = ceiling["mean"] - baseline
    rows = {"run": str(args.run), "demo": args.demo, "twin_ceiling": ceiling, "baseline": baseline,
            "target_ceiling": c["ceiling_similarity"], "plays": report["plays"], "wall_time_s": report["wall_time_s"],
            "fits_over_ideal": [f["over_ideal"] for f in report["fits"]], "refined_gains": report["refined_gains"],
            "recommended": report["recommended"]}
    from agents.refine_by_playing import _load_state
    from agents.scores import paired_gap_closure_counted

    plays = _load_state(args.run)["comparison"]
    before = [p["similarity"] for p in plays["baseline"]]
    for k, name in enumerate(("recalibrated", "refined")):
        g = c[name]["clip"]
        after = [p["similarity"] for p in plays[name]]
        g_twin, ci_twin, _ = paired_gap_closure_counted(after, before, [ceiling["mean"]] * len(after), k)
        rows[name] = {"mean": g["mean"], "G_target": g["gap_closure"], "G_target_ci95": g["gap_closure_ci95"],
                      "G_twin": g_twin, "G_twin_ci95": ci_twin, "per_repeat": after}
    rows["baseline_per_repeat"] = before
    rows["curve"] = [{"trial": p["trial"], "kind": p.get("kind", "cmaes"), "similarity": p["similarity"],
                      "G_twin": None if twin_gap <= 0 else (p["similarity"] - baseline) / twin_gap}
                     for p in report["curve"]]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, json.dumps(rows, indent=2))
    plot_curve(rows, args.out.with_suffix(".png"))
    print(json.dumps({k: v for k, v in rows.items() if k != "curve"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
