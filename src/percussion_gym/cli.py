"""The ``percussion-gym`` command: it parses the arguments and calls the job
(:mod:`percussion_gym.jobs`); ``percussion-gym --help`` lists the commands, ``percussion-gym
demo`` runs the main job on the built-in demo. DEMO is a recording (NPZ, CSV, Vicon CSV,
C3D, ROS bag, a video of a marker cube with ``-o camera=... -o board=... [-o imu=...]``),
``builtin:NAME[/SEED]`` or ``suite:STYLE/PERFORMER``; ``listen``, ``refine`` and ``demo`` take
``--audio FILE [--audio-offset S] [--calibration JSON|none]``, a recording as the target.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from percussion_gym.errors import PercussionGymError
from percussion_gym.fileio import prepare_out_dir
from percussion_gym.options import key_value_options

DEFAULT_DEMO = "builtin:samba"


def _reader_options(pairs: Sequence[str]) -> dict[str, Any]:
    try:
        return key_value_options(pairs)
    except ValueError as exc:
        raise PercussionGymError(f"reader option {exc.args[0]!r}: expected KEY=VALUE, e.g. subject=Caxixi") from None


def _add_job_arguments(parser: argparse.ArgumentParser) -> None:
    """DEMO, --out and --json, shared by the commands that write a folder."""
    parser.add_argument("demo", metavar="DEMO", help="a recording path or builtin:NAME[/SEED]")
    parser.add_argument("--out", required=True, help="output folder (new or empty, unless --overwrite)")
    parser.add_argument("--overwrite", action="store_true",
                        help="write into a folder that holds an earlier export (its files of the same names are replaced)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def _add_demo_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--format", help="force the file format (npz, csv, vicon-nexus, vicon-object, c3d, rosbag)")
    parser.add_argument("-o", "--option", action="append", default=[], metavar="KEY=VALUE",
                        help="reader option, e.g. -o subject=Caxixi -o reference_subject=Shoulder")
    parser.add_argument("--max-gap-s", type=float, default=0.05, help="fill gaps up to this long (s, default 0.05)")
    parser.add_argument("--truth", action="store_true", help="built-ins: the noise-free ground truth")


def _load(args: argparse.Namespace, source: str):
    from percussion_gym.demo.loading import load_demonstration, load_segments

    options = _reader_options(args.option)
    if getattr(args, "long_gaps", "keep") == "split":
        return load_segments(source, format=args.format, max_fill_s=args.max_gap_s, truth=args.truth, **options)
    return [load_demonstration(source, format=args.format, max_fill_s=args.max_gap_s, truth=args.truth, **options)]


def _say(text: str) -> None:
    print(text, flush=True)


def cmd_inspect(args: argparse.Namespace) -> int:
    from percussion_gym.jobs.inspect import builtin_list, format_summary, plot_segments

    if args.list:
        print(builtin_list())
        return 0
    if not args.demo:
        raise PercussionGymError("inspect: give a DEMO (a path or builtin:NAME) or --list")
    segments = _load(args, args.demo)
    summaries = [segment.summary() for segment in segments]
    for path in plot_segments(segments, Path(args.plot)) if args.plot else ():
        if not args.json:
            print(f"plot written to {path}")
    if args.json:
        print(json.dumps(summaries[0] if len(summaries) == 1 else summaries, indent=2))
    else:
        print("\n".join(format_summary(s) for s in summaries))
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from percussion_gym.jobs.fit import fit_demos, format_fit

    demos = [_load(args, source)[0] for source in args.demos]
    _, comparison = fit_demos(demos, inducing_dt_s=args.inducing_dt_s, lengthscale_s=args.lengthscale_s,
                              kernel=args.kernel, gmm_init=args.gmm_init, plot=args.plot, save_gp=args.save_gp)
    text = format_fit(comparison.report) + (f"\nplot written to {args.plot}" if args.plot else "")
    print(json.dumps(comparison.report, indent=2) if args.json else text)
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """fit → retarget → IK → filter → limits → tracking check → export."""
    from percussion_gym.jobs.reproduce import format_reproduction, run_reproduce
    from percussion_gym.reproduction import ReproductionConfig
    from percussion_gym.robot.export import servoj_settings
    from percussion_gym.robot.retarget import Placement

    servoj_settings(args.controller or "cb3")  # a controller the script cannot take: before any work
    out = prepare_out_dir(args.out, overwrite=args.overwrite)
    (demo,) = _load(args, args.demo)
    placement = Placement(scale=args.scale) if args.shoulder is None else Placement(tuple(args.shoulder), scale=args.scale)
    config = ReproductionConfig(limits=args.limits, placement=placement, auto_place=args.auto_place,
                                allow_partial=args.partial, accel_limit_rad_s2=args.accel_limit)
    say = (lambda text: None) if args.json else _say
    report = run_reproduce(demo, out, config, track=not args.no_track, controller=args.controller or "cb3", say=say)
    print(json.dumps(report, indent=2) if args.json else format_reproduction(report))
    return 0


def recording_env_kwargs(args: argparse.Namespace) -> dict:
    """The env kwargs of ``--audio FILE [--audio-offset S] [--calibration JSON|none]`` (none
    without a file; the calibration is fitted unless one is given)."""
    if args.audio is None:
        if args.audio_offset is not None or args.calibration is not None:
            raise PercussionGymError("--audio-offset and --calibration need --audio FILE (the recording)")
        return {}
    return {"target_audio": str(args.audio), "audio_offset_s": args.audio_offset,
            "calibration": "fit" if args.calibration is None else args.calibration}


def cmd_listen(args: argparse.Namespace) -> int:
    """Render the target (human motion) and the robot's baseline, compare them."""
    from percussion_gym.envs.performance import recorded_target
    from percussion_gym.jobs.listen import format_listen, listen_to

    out = prepare_out_dir(args.out, overwrite=args.overwrite, create=False)  # created once the inputs pass
    recording = recorded_target(**recording_env_kwargs(args))  # bad audio: nothing written
    (demo,) = _load(args, args.demo)
    say = (lambda text: None) if args.json else _say
    report = listen_to(demo, out, seed=args.seed, n_seeds=args.n_seeds, say=say, recording=recording,
                       controller=args.controller)
    print(json.dumps(report, indent=2) if args.json else format_listen(report))
    return 0


def cmd_refine(args: argparse.Namespace) -> int:
    """Refine a demonstration, export the refined and the baseline programs, hear both."""
    from agents.refine import format_report
    from percussion_gym.jobs.refine import refine_problems, run_refine

    if args.resume and args.overwrite:
        raise PercussionGymError("--resume goes on with the training run in --out and --overwrite starts it again: "
                                 "pick one")
    out = prepare_out_dir(args.out, overwrite=args.overwrite or args.resume, create=False)  # made by refine
    (demo,) = _load(args, args.demo)
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if args.json else _say
    if args.robot is not None:
        return _refine_by_playing(args, demo, out, say)
    report = run_refine(demo, out, say=say, demo_source=args.demo if not args.option else None, method=args.method,
                        policy=args.policy, budget=args.budget, workers=args.workers, seed=args.seed,
                        n_states=args.states, strict=args.strict, track=not args.no_track, meet_limits=args.meet_limits,
                        env_overrides={**recording_env_kwargs(args),
                                       **({} if args.controller is None else {"controller": args.controller})},
                        env_version=args.env_version, cmaes_start=args.cmaes_start,
                        resume=not args.overwrite)
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    problems = refine_problems(report)
    if args.strict and problems:
        print("percussion-gym: error: --strict: " + "; ".join(problems), file=sys.stderr)
        return 1
    return 0


def _refine_by_playing(args: argparse.Namespace, demo, out: Path, say) -> int:
    """refine --robot: trials played on the robot or its twin (agents/refine_by_playing.py)."""
    try:
        from agents.refine_by_playing import refine_by_playing
    except ImportError as exc:
        raise PercussionGymError(f"refine --robot needs the rl extra (pip install 'percussion-gym[rl]'): {exc}") from None
    search = {k: v for k, v in (("radius_units", args.search_radius), ("bound_units", args.search_bound))
              if v is not None}  # unset: refine_by_playing's defaults
    report = refine_by_playing(demo, out, args.robot, trials=args.trials, repeats=args.repeats, **search,
                               joint_box=args.joint_box, controller=args.controller or "cb3", seed=args.seed,
                               resume=args.resume, overwrite=args.overwrite, env_overrides=recording_env_kwargs(args),
                               say=say, **_robot_options(args))
    if args.json:
        print(json.dumps(report, indent=2, default=float))
    else:
        c = report["comparison"]
        for name in ("recalibrated", "refined"):
            g = c[name]["clip"]
            ci = g["gap_closure_ci95"] or [float("nan")] * 2
            say(f"  {name}: similarity {g['mean']:.3f} against the baseline's {c['baseline']['mean']:.3f}: "
                f"G {g['gap_closure']:.3f} [{ci[0]:.2f}, {ci[1]:.2f}]")
        print(f"recommended: {report['recommended']} ({report['recommended_program']}); report in {out}/report.json")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on the built-in demo (:func:`percussion_gym.jobs.demo.run_demo`)."""
    from percussion_gym.envs.performance import recorded_target
    from percussion_gym.jobs.demo import run_demo

    out = prepare_out_dir(args.out, overwrite=args.overwrite)
    print(f"[1/6] loading {args.demo}", flush=True)
    (demo,) = _load(args, args.demo)
    env_overrides = recording_env_kwargs(args)
    run_demo(demo, out, demo_source=args.demo if not args.option else None, recording=recorded_target(**env_overrides),
             env_overrides=env_overrides, say=_say)
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """A camera calibration (OpenCV's file) from checkerboard photos."""
    from percussion_gym.jobs.camera import calibrate_camera, format_camera_calibration

    report = calibrate_camera(args.images, args.pattern, args.square, Path(args.out))
    print(json.dumps(report, indent=2) if args.json else format_camera_calibration(report, args.pattern, len(args.images)))
    return 0


def cmd_sound_calibrate(args: argparse.Namespace) -> int:
    """The synthesis fitted to a recording of the instrument alone (no motion needed)."""
    from percussion_gym.jobs.sound_calibrate import calibrate_sound, format_sound_calibration

    report = calibrate_sound(args.recording, Path(args.out), overwrite=args.overwrite, seed=args.seed,
                             evaluations=args.evaluations)
    print(json.dumps(report, indent=2) if args.json else format_sound_calibration(report, args.recording))
    return 0


def cmd_cube(args: argparse.Namespace) -> int:
    """The marker cube's board file and its faces to print."""
    from percussion_gym.jobs.camera import make_cube

    out = prepare_out_dir(args.out, overwrite=args.overwrite)
    print(make_cube(out, args.edge, args.marker, dictionary=args.dictionary, first_id=args.first_id, dpi=args.dpi))
    return 0


def cmd_robot_calibrate(args: argparse.Namespace) -> int:
    """The servoj model fitted to a log of the user's own robot."""
    from percussion_gym.jobs.robot_calibrate import calibrate_robot, format_robot_calibration

    report = calibrate_robot(args.log, Path(args.out), rate_hz=args.rate_hz, lookahead_s=args.lookahead_s,
                             gain=args.gain, check=args.check, overwrite=args.overwrite,
                             check_out=None if args.check_out is None else Path(args.check_out))
    print(json.dumps(report, indent=2) if args.json else format_robot_calibration(report))
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    """An exported program played on a robot or the twin, with a microphone (exit 1 on a fault)."""
    from percussion_gym.jobs.play import run_play

    report = run_play(args.program, args.robot, Path(args.out), joint_box=args.joint_box,
                      controller_model=args.controller_model, dry_run=not args.no_dry_run, yes=args.yes,
                      sync_tap=args.sync_tap,
                      target_demo=args.target, overwrite=args.overwrite, say=(lambda _: None) if args.json else _say,
                      **_robot_options(args))
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        score = (report.get("play") or {}).get("score")
        if score:
            print(f"similarity to {args.target}: clip {score['similarity']:.3f}, windows {score['window_similarity']:.3f}")
        print(f"wrote {report['out']}/log.csv, take.wav, report.json")
    return 1 if report.get("fault") or report.get("stopped") else 0


def _add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """The joint box, the microphone and the twin's own settings (play and refine --robot)."""
    parser.add_argument("--joint-box", metavar="JSON", help="the joint angles a program may use (required: match the "
                                                            "robot's own safety configuration)")
    parser.add_argument("--mic", metavar="DEVICE", help="ur: the sounddevice input to record (the mic extra)")
    parser.add_argument("--twin-sound", metavar="JSON", help="twin: its sound (a sound-calibrate file; default the project's)")
    parser.add_argument("--twin-noise-dbfs", type=float, default=-80.0, help="twin: its room tone, dBFS RMS (default -80)")
    parser.add_argument("--twin-latency-s", type=float, default=0.05, help="twin: the microphone's lead on the log (0.05)")
    parser.add_argument("--twin-seed", type=int, default=0, help="twin: the seeds' start and the noise (default 0)")
    parser.add_argument("--twin-protective-stop-at", type=float, metavar="S",
                        help="twin: a protective stop S seconds into each program (to test the fault path)")


def _robot_options(args: argparse.Namespace) -> dict:
    return {"twin_sound": args.twin_sound, "twin_noise_dbfs": args.twin_noise_dbfs, "twin_latency_s": args.twin_latency_s,
            "twin_seed": args.twin_seed, "twin_protective_stop_at_s": args.twin_protective_stop_at, "mic": args.mic}


def _add_controller_argument(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--controller", metavar="SPEC", help=f"{what}: cb3 (125 Hz, lookahead 0.05 s, gain 1000), "
                        "e-series (500 Hz, 0.03 s, 2000), servoj:RATE:LOOKAHEAD:GAIN or a robot-calibrate file")


def _add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--audio", metavar="FILE", help="a recording of the performance (WAV/FLAC/OGG/MP3) as the "
                                                         "target instead of the simulated caxixi")
    parser.add_argument("--audio-offset", type=float, metavar="S", help="audio time - motion time of the same event, "
                                                                         "s (default: estimated from the onsets)")
    parser.add_argument("--calibration", metavar="JSON", help="the synthesis calibration to hear the robot with "
                                                              "(a calibration.json; 'none': the default synthesis; "
                                                              "default: fitted to the recording)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="percussion-gym", description="Teach a robot arm to play a shaker by ear.")
    sub = parser.add_subparsers(dest="command", required=True)

    inspect = sub.add_parser("inspect", help="summarise a demonstration and plot it")
    inspect.add_argument("demo", nargs="?", help="a recording path or builtin:NAME[/SEED]")
    inspect.add_argument("--list", action="store_true", help="list the built-in performances")
    inspect.add_argument("--plot", metavar="PNG", help="write a PNG (3-D path + six pose components)")
    inspect.add_argument("--json", action="store_true", help="print a JSON object instead of text")
    inspect.add_argument("--long-gaps", choices=("keep", "split", "error"), default="keep", help="gaps over --max-gap-s")
    _add_demo_arguments(inspect)
    inspect.set_defaults(func=cmd_inspect)

    fit = sub.add_parser("fit", help="fit the GP and the GMM baseline, Table-1 comparison")
    fit.add_argument("demos", nargs="+", metavar="DEMO", help="one demonstration, or several of one piece (aligned to the first)")
    fit.add_argument("--inducing-dt-s", type=float, default=0.1, help="GP inducing spacing (s, default 0.1)")
    fit.add_argument("--lengthscale-s", type=float, default=None, help="GP lengthscale (s; default: chosen by held-out error)")
    fit.add_argument("--kernel", choices=("se", "matern52"), default="se", help="GP kernel (default se)")
    fit.add_argument("--gmm-init", choices=("kmeans", "time_bins"), default="kmeans", help="the paper-style GMM row's start")
    fit.add_argument("--plot", metavar="PNG", help="write a Figure-5-style PNG (measured vs GP vs GMM)")
    fit.add_argument("--save-gp", metavar="NPZ", help="save the fitted GP")
    fit.add_argument("--json", action="store_true", help="print a JSON object instead of the table")
    _add_demo_arguments(fit)
    fit.set_defaults(func=cmd_fit)

    rep = sub.add_parser("reproduce", help="reproduce a demonstration on the UR3 and export it")
    _add_job_arguments(rep)
    rep.add_argument("--limits", choices=("qp", "paper", "timescale"), default="qp", help="limit handling (default qp)")
    rep.add_argument("--auto-place", action="store_true", help="choose the shoulder placement with the most reach margin")
    rep.add_argument("--shoulder", type=float, nargs=3, metavar=("X", "Y", "Z"), help="the shoulder in the base frame (m)")
    rep.add_argument("--scale", type=float, default=1.0, help="uniform scaling of the motion (default 1)")
    rep.add_argument("--accel-limit", type=float, metavar="RAD_S2", help="joint acceleration limit (default: the playing limits)")
    rep.add_argument("--partial", action="store_true", help="drop unreachable samples instead of failing")
    _add_controller_argument(rep, "the servoj settings the URScript uses (default cb3)")
    rep.add_argument("--no-track", action="store_true", help="skip the MuJoCo tracking check")
    _add_demo_arguments(rep)
    rep.set_defaults(func=cmd_reproduce)

    listen = sub.add_parser("listen", help="render target and robot sound and compare them")
    _add_job_arguments(listen)
    listen.add_argument("--n-seeds", type=int, default=None, help="simulated seeds (default: sim.scene.DEFAULT_N_SEEDS, 6)")
    listen.add_argument("--seed", type=int, default=0, help="random seed of the seeds' initial state")
    _add_controller_argument(listen, "the UR controller the program meets (default: the newest version's, cb3)")
    _add_recording_arguments(listen)
    _add_demo_arguments(listen)
    listen.set_defaults(func=cmd_listen)

    ref = sub.add_parser("refine", help="refine the robot's sound, export the refined program, hear it on held-out states")
    _add_job_arguments(ref)
    _add_recording_arguments(ref)
    ref.add_argument("--method", choices=("policy", "inversion", "cmaes", "ppo"), default=None,
                     help="policy: one episode of a trained policy (default when it fits); cmaes: a black-box search "
                          "within --budget windows; ppo: train --budget steps, then act")
    ref.add_argument("--policy", metavar="NAME_or_PATH", help="a pretrained name or a run folder / model zip")
    ref.add_argument("--budget", type=int, help="cmaes: simulated windows (default 6000); ppo: training steps (default 20000)")
    ref.add_argument("--cmaes-start", choices=("zero", "inversion"), default=None,
                     help="cmaes: a global search from the zero action (step 0.3), or a local one around the "
                          "controller model's inversion (step 0.05, each generation ranked on one seed state; v10+). "
                          "Default: inversion where the version has it, else zero")
    ref.add_argument("--workers", type=int, default=1, help="cmaes: processes evaluating a population (default 1)")
    ref.add_argument("--seed", type=int, default=0, help="draws the train seed state played and the test states heard")
    ref.add_argument("--states", type=int, default=16, help="held-out test seed states to hear both programs on (default 16)")
    ref.add_argument("--strict", action="store_true", help="exit 1 if the refined program exceeds a limit the baseline meets")
    ref.add_argument("--meet-limits", action="store_true", help="limit the played program once more (joins included)")
    ref.add_argument("--no-track", action="store_true", help="skip the MuJoCo tracking check of the programs")
    ref.add_argument("--resume", action="store_true",
                     help="write into --out again: --method ppo goes on with its training run there (--overwrite "
                          "starts it again); the exports are replaced")
    ref.add_argument("--env-version", type=int, metavar="N", help="play env vN (default: the policy's, else the newest)")
    _add_controller_argument(ref, "the UR controller the programs are refined, heard and exported for (v10+; "
                             "default: the version's, cb3)")
    ref.add_argument("--robot", metavar="ur:HOST|twin:CONTROLLER", help="refine by playing: every trial played on this "
                     "robot (or its twin) and heard through the microphone (play's --robot)")
    ref.add_argument("--trials", type=int, default=30, help="--robot: programs played in the search (default 30)")
    ref.add_argument("--search-radius", type=float, metavar="UNITS",
                     help="--robot: how far around its answer the search plays each window's share and strokes, "
                          "in the generalist's units (default 3: share 0.15, strokes 0.09)")
    ref.add_argument("--search-bound", type=float, metavar="UNITS",
                     help="--robot: the box the search keeps each window's share and strokes in, in the same units "
                          "(default 6: share 1 +- 0.3)")
    ref.add_argument("--repeats", type=int, default=8,
                     help="--robot: plays of each program in the final paired comparison (default 8)")
    _add_robot_arguments(ref)
    _add_demo_arguments(ref)
    ref.set_defaults(func=cmd_refine)

    cal = sub.add_parser("calibrate", help="calibrate a camera from checkerboard photos (OpenCV's calibration file)")
    cal.add_argument("images", nargs="+", metavar="IMAGE", help="photos of the checkerboard (PNG, JPEG, ...)")
    cal.add_argument("--pattern", required=True, metavar="COLSxROWS", help="inner corners per row and column, e.g. 9x6")
    cal.add_argument("--square", required=True, type=float, metavar="M", help="the squares' side, metres")
    cal.add_argument("--out", required=True, help="the calibration file to write (camera.yaml or .json)")
    cal.add_argument("--json", action="store_true", help="print the report as JSON")
    cal.set_defaults(func=cmd_calibrate)

    snd = sub.add_parser("sound-calibrate", help="fit the synthesis to a recording of the instrument alone (--calibration)")
    snd.add_argument("recording", help="a recording of the instrument shaken in any way (WAV/FLAC/OGG/MP3)")
    snd.add_argument("--out", required=True, help="the calibration file to write (JSON)")
    snd.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    snd.add_argument("--seed", type=int, default=0, help="the generic shake's seed states (default 0)")
    snd.add_argument("--evaluations", type=int, default=160, help="the source search's budget (default 160)")
    snd.add_argument("--json", action="store_true", help="print the report as JSON")
    snd.set_defaults(func=cmd_sound_calibrate)

    cube = sub.add_parser("cube", help="a marker cube for the camera reader: its board file and faces to print")
    cube.add_argument("--edge", type=float, default=0.06, help="the cube's edge, m (default 0.06)")
    cube.add_argument("--marker", type=float, default=0.05, help="the markers' side, m (default 0.05)")
    cube.add_argument("--dictionary", default="DICT_4X4_50", help="OpenCV ArUco dictionary (default DICT_4X4_50)")
    cube.add_argument("--first-id", type=int, default=0, help="the first marker id (default 0)")
    cube.add_argument("--dpi", type=int, default=600, help="print resolution of the faces (default 600)")
    cube.add_argument("--out", required=True, help="output folder (new or empty, unless --overwrite)")
    cube.add_argument("--overwrite", action="store_true", help="write into a folder that holds earlier files")
    cube.set_defaults(func=cmd_cube)

    rob = sub.add_parser("robot-calibrate", help="fit the servoj model to a log of your robot")
    rob.add_argument("log", help="the log CSV: RTDE's timestamp and actual_q_0..5, the command_q_0..5 sent")
    rob.add_argument("--out", required=True, help="the controller file to write (JSON; the env's controller= takes it)")
    rob.add_argument("--rate-hz", type=float, help="the control rate (default: the timestamps', 125 or 500)")
    rob.add_argument("--lookahead-s", type=float, default=0.1, help="the logged program's servoj lookahead_time (0.1)")
    rob.add_argument("--gain", type=float, default=300.0, help="the logged program's servoj gain (default 300)")
    rob.add_argument("--check", metavar="LOG2", help="a second log, whose actual joints the fit predicts")
    rob.add_argument("--check-out", metavar="PRED.csv", help="the prediction: timestamp, predicted_q_0..5")
    rob.add_argument("--json", action="store_true", help="print the report as JSON")
    rob.add_argument("--overwrite", action="store_true", help="replace --out and --check-out if they exist")
    rob.set_defaults(func=cmd_robot_calibrate)

    play = sub.add_parser("play", help="play an exported program on a UR3 or its twin, with a microphone")
    play.add_argument("program", metavar="PROGRAM", help="an exported program: NAME_trajectory.csv with its .json sidecar")
    play.add_argument("--robot", required=True, metavar="ur:HOST|twin:CONTROLLER",
                      help="a UR3 at HOST (RTDE; the robot extra), or the twin with CONTROLLER: a robot-calibrate "
                           "file, servoj:RATE:LOOKAHEAD:GAIN, or a .py file defining joint_motion(t_s, command_q, rate_hz)")
    play.add_argument("--out", required=True, help="output folder (new or empty, unless --overwrite)")
    play.add_argument("--overwrite", action="store_true", help="write into a folder that holds an earlier play")
    _add_robot_arguments(play)
    play.add_argument("--controller-model", metavar="SPEC", help="the project's model of the robot's controller for "
                      "the checks (a robot-calibrate file; default: the program's servoj settings)")
    play.add_argument("--target", metavar="DEMO", help="score the take against this demonstration's target sound")
    play.add_argument("--no-dry-run", action="store_true", help="skip the dry run at half amplitude and speed (needs --yes)")
    play.add_argument("--yes", action="store_true", help="play at full speed without asking after the dry run")
    play.add_argument("--sync-tap", action="store_true", help="start with a short sharp flick of wrist 3 and 0.6 s "
                                                              "still: an onset that places a take the rhythm leaves ambiguous")
    play.add_argument("--json", action="store_true", help="print the report as JSON")
    play.set_defaults(func=cmd_play)

    demo = sub.add_parser("demo", help="run the main job on a built-in demonstration")
    demo.add_argument("--demo", default=DEFAULT_DEMO, help=f"demonstration to use (default {DEFAULT_DEMO})")
    demo.add_argument("--out", default="out/demo", help="output folder (default out/demo; new or empty, unless --overwrite)")
    demo.add_argument("--overwrite", action="store_true",
                      help="write into a folder that holds an earlier run (its files of the same names are replaced)")
    _add_recording_arguments(demo)
    _add_demo_arguments(demo)
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except PercussionGymError as exc:
        print(f"percussion-gym: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
