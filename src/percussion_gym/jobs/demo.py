"""The main job on one demonstration (``percussion-gym demo``): inspect, fit (GP vs
GMM), reproduce on the UR3 with the MuJoCo tracking check and export, listen (the
human's and the robot's sound), refine (the controller model's inversion, on the version
and controller the sound stage heard), and one report."""

from __future__ import annotations

import json
import time
from pathlib import Path

from percussion_gym.fileio import write_text_atomic
from percussion_gym.jobs.fit import format_fit, truth_of
from percussion_gym.jobs.inspect import format_summary
from percussion_gym.jobs.listen import format_listen, listen_to, sound_settings
from percussion_gym.jobs.refine import DEMO_REFINE_STATES, run_refine
from percussion_gym.jobs.reproduce import format_reproduction


def run_demo(demo, out: Path, *, demo_source: str | None, recording: dict, env_overrides: dict, say=print) -> dict:
    """The main job on ``demo`` into the folder ``out`` (made by the caller): writes the
    plots, the exported programs, the sound files, refine/ and report.json; returns the
    report. ``recording``: the recorded target's context arguments
    (:func:`percussion_gym.envs.performance.recorded_target`); ``env_overrides``: the same
    as env kwargs, for refine; ``demo_source``: how refine may load the demo again (None: it
    is passed as it is)."""
    from agents.refine import format_report
    from percussion_gym.demo.plot import plot_demonstration
    from percussion_gym.reproduction import export_reproduction, reproduce, track_reproduction
    from percussion_gym.trajectory.compare import compare_models
    from percussion_gym.trajectory.plot import plot_fit

    start = time.perf_counter()
    settings = sound_settings()
    summary = demo.summary()
    say(format_summary(summary))
    plot_demonstration(demo, out / "demonstration.png")
    say("[2/6] fitting the GP (and the GMM baseline): the paper's comparison (SE kernel, inducing every 0.1 s)")
    comparison = compare_models([demo], truth=truth_of(demo))
    comparison.report["name"] = demo.name
    say(format_fit(comparison.report))
    plot_fit(demo, {"GP": comparison.gp, "GMM (K = M, k-means)": comparison.gmms["gmm"]}, out / "fit.png")
    say(f"[3/6] reproducing on the UR3 with the env's robot GP (Matérn 5/2 every {settings.inducing_dt_s} s) and "
        f"limits ({settings.accel_limit_scale}x the playing acceleration limits): IK, QP, MuJoCo tracking check")
    reproduction = reproduce(demo, settings.reproduction_config())
    track_reproduction(reproduction)
    files = {k: str(out / k) for k in ("demonstration.png", "fit.png")}
    reproduction.report["files"] = {**files, **export_reproduction(reproduction, out)}
    say(format_reproduction(reproduction.report))
    say("[4/6] sound: the caxixi along the human's motion and on the robot")
    sound = listen_to(demo, out, say=say, recording=recording)
    say(format_listen(sound))
    say(f"[5/6] refining on {sound['settings']['env_id']} through the same controller "
        f"({sound['settings'].get('controller', 'ideal')}): the controller model's inversion (the commands whose "
        "motion comes closest to the program, within the command speed and motion acceleration limits), exported "
        "and heard on held-out seed states beside the baseline")
    refined = run_refine(demo, out / "refine", say=say, demo_source=demo_source, method="inversion",
                         n_states=DEMO_REFINE_STATES, env_overrides=env_overrides)
    say(format_report(refined))
    say("[6/6] report")
    report = {"demonstration": summary, "fit": comparison.report, "reproduction": reproduction.report, "sound": sound,
              "refine": refined, "settings": sound["settings"], "wall_time_s": time.perf_counter() - start}
    write_text_atomic(out / "report.json", json.dumps(report, indent=2))
    say(f"wrote {out / 'report.json'} in {report['wall_time_s']:.0f} s")
    return report
