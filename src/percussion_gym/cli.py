"""The ``percussion-gym`` command.

    percussion-gym demo [--out DIR]           the main job on the built-in demo
    percussion-gym inspect DEMO [--plot PNG] [--json]
    percussion-gym inspect --list             the built-in performances
    percussion-gym fit DEMO [DEMO ...] [--plot PNG] [--json]   GP vs GMM (Table 1)
    percussion-gym reproduce DEMO --out DIR [--limits qp|paper|timescale] [--json]
    percussion-gym listen DEMO --out DIR [--json]   target vs robot sound, similarity
    percussion-gym refine DEMO --out DIR [--method policy|cmaes|ppo] [--json]   a refined robot program
    percussion-gym calibrate IMAGE... --pattern COLSxROWS --square M --out camera.yaml   camera intrinsics
    percussion-gym sound-calibrate RECORDING --out calibration.json [--json]   the synthesis, from the instrument alone
    percussion-gym cube --out DIR [--edge M] [--marker M]   a marker cube's board file and faces to print

``listen``, ``refine`` and ``demo`` take ``--audio FILE [--audio-offset S] [--calibration JSON|none]``:
a recording of the sound as the target. DEMO is a recording (NPZ, CSV, Vicon CSV, C3D, ROS
bag, a video of a marker cube with ``-o camera=... -o board=... [-o imu=...]``),
``builtin:NAME[/SEED]`` or ``suite:STYLE/PERFORMER``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from percussion_gym.errors import PercussionGymError
from percussion_gym.fileio import prepare_out_dir, write_text_atomic

DEFAULT_DEMO = "builtin:samba"


def _option_value(text: str) -> Any:
    """``-o key=value``: JSON values (numbers, lists, true) or plain strings."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def _reader_options(pairs: Sequence[str]) -> dict[str, Any]:
    options = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise PercussionGymError(f"reader option {pair!r}: expected KEY=VALUE, e.g. subject=Caxixi")
        options[key.strip()] = _option_value(value)
    return options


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


def _format_summary(summary: dict[str, Any]) -> str:
    ranges = ", ".join(f"{axis} [{lo:+.3f}, {hi:+.3f}]" for axis, (lo, hi) in zip("xyz", summary["position_range_m"]))
    gaps = summary["gaps"]
    lines = [
        f"{summary['name']}",
        f"  duration      {summary['duration_s']:.3f} s, {summary['n_samples']} samples at {summary['rate_hz']:.2f} Hz",
        f"  missing       {summary['n_missing']} samples in {len(gaps)} gap(s)"
        + ("".join(f"\n                [{a:.3f}, {b:.3f}] s" for a, b in gaps)),
        f"  filled gaps   {len(summary.get('gaps_filled', []))} (<= max gap)",
        f"  position (m)  {ranges}; farthest {summary['max_distance_from_origin_m']:.3f} m from the origin",
        f"  peaks         speed {summary['peak_speed_m_s']:.2f} m/s, acceleration "
        f"{summary['peak_acceleration_m_s2']:.1f} m/s^2, angular speed {summary['peak_angular_speed_rad_s']:.2f} rad/s",
        f"  streams       {', '.join(summary['streams']) or '-'}; audio {'yes' if summary['has_audio'] else 'no'}",
    ]
    return "\n".join(lines)


def cmd_inspect(args: argparse.Namespace) -> int:
    if args.list:
        from percussion_gym.demo.synthetic import BUILTIN_STYLES

        for name, style in BUILTIN_STYLES.items():
            print(f"builtin:{name:10s} {style.description}")
        return 0
    if not args.demo:
        raise PercussionGymError("inspect: give a DEMO (a path or builtin:NAME) or --list")
    from percussion_gym.demo.plot import plot_demonstration

    segments = _load(args, args.demo)
    summaries = [segment.summary() for segment in segments]
    if args.plot:
        for k, segment in enumerate(segments):
            path = Path(args.plot)
            if len(segments) > 1:
                path = path.with_name(f"{path.stem}_{k}{path.suffix}")
            plot_demonstration(segment, path)
            if not args.json:
                print(f"plot written to {path}")
    if args.json:
        print(json.dumps(summaries[0] if len(summaries) == 1 else summaries, indent=2))
    else:
        print("\n".join(_format_summary(s) for s in summaries))
    return 0


def _truth_of(demo):
    """The ground truth of a built-in (synthetic) demonstration, else None."""
    from percussion_gym.demo.loading import load_demonstration

    spec = demo.metadata.get("spec")
    if demo.metadata.get("source") != "synthetic" or not spec or demo.metadata.get("truth"):
        return None
    return load_demonstration(spec, truth=True)


def _format_fit(report: dict) -> str:
    rows = [
        ("GP", report["gp"]),
        (f"GMM K=M, {report['gmm']['init']}", report["gmm"]),
        (f"GMM equal params, {report['gmm_equal_params']['init']}", report["gmm_equal_params"]),
        (f"GMM K=M, {report['gmm_other_init']['init']}", report["gmm_other_init"]),
    ]
    has_truth = "position_rmse_m_vs_truth" in report["gp"]
    head = f"  {'model':30s} {'params':>7s} {'pos RMSE (m)':>13s} {'rot RMSE (rad)':>15s}"
    if has_truth:
        head += f" {'pos vs truth':>13s} {'rot vs truth':>13s}"
    lines = [
        f"{report['name']}: {report['n_raw_poses']} raw poses, GP of {report['gp']['n_inducing']} inducing points "
        f"(lengthscale {report['gp']['lengthscale_s']:.2f} s, {report['gp']['kernel']}), "
        f"compression {100 * report['compression']:.2f} %",
        head,
    ]
    for label, row in rows:
        line = f"  {label:30s} {row['n_params']:7d} {row['position_rmse_m']:13.4f} {row['orientation_rmse_rad']:15.4f}"
        if has_truth:
            line += f" {row['position_rmse_m_vs_truth']:13.4f} {row['orientation_rmse_rad_vs_truth']:13.4f}"
        lines.append(line)
    lines.append(
        f"  GMM (K=M, {report['gmm']['init']}) / GP: {report['gmm_over_gp_position']:.1f}x in position, "
        f"{report['gmm_over_gp_orientation']:.1f}x in orientation"
    )
    return "\n".join(lines)


def fit_demos(args: argparse.Namespace):
    """Load the DEMOs, align the others to the first, compare GP and GMM."""
    from percussion_gym.trajectory.compare import compare_models
    from percussion_gym.trajectory.gp import GPTrajectory

    demos = [_load(args, source)[0] for source in args.demos]
    if len(demos) > 1:
        from percussion_gym.trajectory.align import align_to_reference

        demos = [demos[0], *align_to_reference(demos[1:], demos[0])]
    gp = GPTrajectory(args.inducing_dt_s, args.lengthscale_s, kernel=args.kernel)
    comparison = compare_models(demos, truth=_truth_of(demos[0]), gp=gp, gmm_init=args.gmm_init)
    comparison.report["name"] = demos[0].name if len(demos) == 1 else f"{demos[0].name} + {len(demos) - 1} aligned"
    return demos, comparison


def cmd_fit(args: argparse.Namespace) -> int:
    from percussion_gym.trajectory.plot import plot_fit

    demos, comparison = fit_demos(args)
    if args.plot:
        gmm = comparison.gmms["gmm"]
        plot_fit(demos[0], {"GP": comparison.gp, f"GMM (K = M, {gmm.init})": gmm}, args.plot)
    if args.save_gp:
        comparison.gp.save(args.save_gp)
    if args.json:
        print(json.dumps(comparison.report, indent=2))
    else:
        print(_format_fit(comparison.report))
        if args.plot:
            print(f"plot written to {args.plot}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """fit → retarget → IK → filter → limits → tracking check → export."""
    from percussion_gym.reproduction import ReproductionConfig, export_reproduction, reproduce, track_reproduction
    from percussion_gym.robot.retarget import Placement

    out = prepare_out_dir(args.out, overwrite=args.overwrite)
    (demo,) = _load(args, args.demo)
    placement = Placement(scale=args.scale) if args.shoulder is None else Placement(tuple(args.shoulder), scale=args.scale)
    config = ReproductionConfig(
        limits=args.limits,
        placement=placement,
        auto_place=args.auto_place,
        allow_partial=args.partial,
        accel_limit_rad_s2=args.accel_limit,
    )
    if not args.json:
        print(f"[1/3] reproducing {demo.name} (limits: {args.limits})", flush=True)
    result = reproduce(demo, config)
    if not args.no_track:
        if not args.json:
            print("[2/3] tracking check in MuJoCo", flush=True)
        track_reproduction(result)
    if not args.json:
        print("[3/3] exporting", flush=True)
    report = {**result.report, "files": export_reproduction(result, out, controller=args.controller)}
    write_text_atomic(out / "reproduction.json", json.dumps(report, indent=2))
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(_format_reproduction(report))
    return 0


def _format_reproduction(r: dict) -> str:
    lines = [
        f"{r['demo']}: limits {r['limits']}, reachable {100 * r['reachable_fraction']:.1f} %, reach margin "
        f"{r['reach_margin']['overall']:.2f} (wrist |sin q5| {r['reach_margin']['wrist']:.2f}, elbow |sin q3| "
        f"{r['reach_margin']['elbow']:.2f}, {100 * r['reach_margin']['reach_m']:.0f} cm from the reach limit)",
        f"  max |q̇|/limit {r['max_velocity_ratio']:.3f}, max |q̈|/limit {r['max_acceleration_ratio']:.3f}",
        f"  deviation from the IK solution: joints {r['joint_rms_deviation_rad']:.4f} rad RMS, instrument "
        f"{1e3 * r['instrument_rms_deviation_m']:.1f} mm / {r['instrument_rms_deviation_rad']:.4f} rad RMS",
        f"  beats moved by {1e3 * r['timing_shift_mean_s']:.1f} ms on average (max {1e3 * r['timing_shift_max_s']:.1f} ms)",
    ]
    if "tracking_rms_rad" in r:
        lines.append(
            f"  MuJoCo tracking: {1e3 * r['tracking_rms_rad']:.2f} mrad RMS (max {1e3 * r['tracking_max_rad']:.2f}), "
            f"flange {1e3 * r['pose_rms_m']:.2f} mm / {1e3 * r['pose_rms_rad']:.2f} mrad RMS"
        )
    lines.append("  files: " + ", ".join(r["files"].values()))
    return "\n".join(lines)


def sound_settings(n_seeds: int | None = None):
    """The env's newest version's settings (target fit and renders, robot GP, limits): the
    one set ``listen``, ``demo`` and ``refine`` use (:mod:`percussion_gym.envs.versions`)."""
    from dataclasses import replace

    from percussion_gym.envs.versions import LATEST, VERSIONS

    config = VERSIONS[LATEST]
    return config if n_seeds is None else replace(config, n_seeds=int(n_seeds))


def recording_env_kwargs(args: argparse.Namespace) -> dict:
    """The env kwargs of ``--audio FILE [--audio-offset S] [--calibration JSON|none]`` (none
    without a file; the calibration is fitted unless one is given)."""
    if args.audio is None:
        if args.audio_offset is not None or args.calibration is not None:
            raise PercussionGymError("--audio-offset and --calibration need --audio FILE (the recording)")
        return {}
    return {"target_audio": str(args.audio), "audio_offset_s": args.audio_offset,
            "calibration": "fit" if args.calibration is None else args.calibration}


def recorded_target(args: argparse.Namespace) -> dict:
    """demo_context's arguments for the recording options (none without ``--audio``)."""
    from percussion_gym.envs.performance import recorded_target as context_arguments

    return context_arguments(**recording_env_kwargs(args))


def listen_to(demo, out: Path, *, seed: int = 0, n_seeds: int | None = None, say=print,
              recording: dict | None = None) -> dict:
    """Render the target and the robot's baseline program as the refinement env plays it
    (its newest version's settings, :func:`sound_settings`) from a test-split seed state
    drawn from ``seed``; write target.wav, robot.wav, comparison.png and listen.json into
    ``out``, and return the report. ``recording``: :func:`recorded_target`'s arguments, the
    recording as the target (its offset and calibration reported; calibration.json written)."""
    import time

    from percussion_gym.audio.compare_plot import plot_comparison
    from percussion_gym.audio.similarity import raw_terms
    from percussion_gym.audio.synthesis import RATE, write_wav
    from percussion_gym.envs import WINDOW_ID
    from percussion_gym.envs.performance import demo_context
    from percussion_gym.envs.program import play
    from percussion_gym.envs.seed_states import evaluation_states

    config = sound_settings(n_seeds)
    settings = {"env_id": WINDOW_ID, **config.describe()}
    prepare_out_dir(out, create=False)
    start = time.perf_counter()
    recording = recording or {}
    if recording:
        say(f"  target: the recording {recording['target_audio'].path}, aligned and calibrated against "
            f"{config.n_target_renders} renders of the caxixi along {demo.name}")
    else:
        say(f"  target: the mean of {config.n_target_renders} renders of the caxixi along {demo.name} "
            f"({config.target_kernel} GP every {config.target_inducing_dt_s} s: the settings of {WINDOW_ID})")
    context = demo_context(demo, **config.context_kwargs(), show_progress=True, **recording)
    out = prepare_out_dir(out)  # the recording, if any, is aligned and accepted: now the folder
    target = context.target
    state = evaluation_states(1, seed, "test")[0]
    say(f"  robot: the baseline program as {WINDOW_ID} plays it (Matérn 5/2 GP every {config.inducing_dt_s} s, "
        f"{config.accel_limit_scale}x the playing acceleration limits), test seed state {state}")
    _, robot = play(context, config.robot_model(), context.gp, state, lead_in_s=config.lead_in_s,
                    accel_limit_scale=config.accel_limit_scale, join=config.join)
    total, terms = target.score(robot.audio)
    robot_features = target.features_of(robot.audio)
    write_wav(out / "target.wav", target.target.audio, RATE)
    write_wav(out / "robot.wav", robot.audio, RATE)
    label = "target (human motion)" if target.recording is None else "target (the recording)"
    plot_comparison({label: (target.target.audio, target.features), "robot": (robot.audio, robot_features)},
                    out / "comparison.png")
    renders = (*target.renders, target.second, target.third, target.random)
    report = {
        "demo": demo.name,
        "similarity": total,
        "terms": terms,
        "raw_terms": raw_terms(target.features, robot_features),
        "ceiling_similarity": target.ceiling_similarity,
        "random_motion_similarity": target.score(target.random.audio)[0],
        "events_per_s": {"target": target.target.events_per_s, "robot": robot.n_events / target.duration_s},
        "realtime_factor": (sum(r.duration_s for r in renders) + target.duration_s) / (time.perf_counter() - start),
        "sim_realtime_factor": {"target": target.target.realtime_factor},
        "sim_unstable": bool(robot.unstable or any(r.unstable for r in renders)),
        "n_seeds": config.n_seeds,
        "seed_state": int(state),
        "settings": settings,
        "files": {name: str(out / name) for name in ("target.wav", "robot.wav", "comparison.png")},
    }
    if target.recording is not None:
        heard = target.recording
        calibration = heard["calibration"]
        report.update({
            "target": "recording", "audio_offset_s": heard["audio_offset_s"], "offset_confidence": heard["confidence"],
            "offset_method": heard["method"], "recording": {k: v for k, v in heard.items() if k != "calibration"},
            "silence_similarity": target.score(0.0 * target.target.audio)[0],
            "calibration": None if calibration is None else {
                "file": str(out / "calibration.json"), "scales": calibration["scales"],
                "noise_mix": calibration["noise_mix"], "report": calibration["report"]},
        })
        report["events_per_s"]["target"] = None  # a recording has no simulated impacts
        if calibration is not None:
            from percussion_gym.audio.calibration import SoundCalibration

            SoundCalibration.load_dict(calibration).save(out / "calibration.json")
            report["files"]["calibration.json"] = str(out / "calibration.json")
    write_text_atomic(out / "listen.json", json.dumps(report, indent=2))
    return report


def _calibration_line(report: dict) -> str:
    """The calibration's spectrum error before and after, as ``listen`` prints it."""
    error = report["spectrum_error_db"]
    before = error.get("before_gains", error.get("before"))  # the plain model's, or the grain model's
    model = "grain, microphone and room" if "eq" in report else "plain"
    return f"{model} model, spectrum error {before:.1f} dB -> {error['fitted']:.1f} dB"


def _format_listen(report: dict) -> str:
    if report.get("target") == "recording":
        cal = report["calibration"]
        head = [f"{report['demo']}: similarity of the robot to the recording {report['similarity']:.3f} "
                f"(the simulated caxixi along the motion: {report['ceiling_similarity']:.3f}, a random shake: "
                f"{report['random_motion_similarity']:.3f}, silence {report['silence_similarity']:.3f})",
                f"  audio_offset_s {report['audio_offset_s']:+.4f} s ({report['offset_method']}, confidence "
                f"{report['offset_confidence']:.2f})",
                "  calibration: " + ("none (the default synthesis)" if cal is None else _calibration_line(cal["report"]))]
        undefined = report["recording"].get("undefined_terms") or []
        if undefined:
            head.insert(1, f"  undefined (ceiling not above chance: left out of the similarity): {', '.join(undefined)}")
        impacts = f"  robot impacts per s {report['events_per_s']['robot']:.0f}; "
    else:
        head = [f"{report['demo']}: similarity of the robot to the target {report['similarity']:.3f} "
                f"(a third target render: {report['ceiling_similarity']:.3f}, a random shake: "
                f"{report['random_motion_similarity']:.3f})"]
        impacts = (f"  impacts per s: target {report['events_per_s']['target']:.0f}, robot "
                   f"{report['events_per_s']['robot']:.0f}; ")
    return "\n".join([*head, "  terms: " + ", ".join(f"{k} {v:.3f}" for k, v in report["terms"].items()),
                      impacts + f"{report['realtime_factor']:.1f}x real time overall",
                      "  files: " + ", ".join(report["files"].values())])


def cmd_listen(args: argparse.Namespace) -> int:
    """Render the target (human motion) and the robot's baseline, compare them."""
    out = prepare_out_dir(args.out, overwrite=args.overwrite, create=False)  # created once the inputs pass
    recording = recorded_target(args)  # bad audio: nothing written
    (demo,) = _load(args, args.demo)
    say = (lambda text: None) if args.json else (lambda text: print(text, flush=True))
    report = listen_to(demo, out, seed=args.seed, n_seeds=args.n_seeds, say=say, recording=recording)
    print(json.dumps(report, indent=2) if args.json else _format_listen(report))
    return 0


DEMO_REFINE_STATES = 8  # held-out seed states the demo job hears the refinement on (refine's default: 16)


def run_refine(demo, out: Path, *, say, **options) -> dict:
    """:func:`agents.refine.refine` (needs the ``rl`` extra: the policy and the searches)."""
    try:
        from agents.refine import refine
    except ImportError as exc:
        raise PercussionGymError(f"refine needs the rl extra (pip install 'percussion-gym[rl]'): {exc}") from None
    return refine(demo, out, say=say, **options)


def cmd_refine(args: argparse.Namespace) -> int:
    """Refine a demonstration, export the refined and the baseline programs, hear both."""
    from agents.refine import format_report

    if args.resume and args.overwrite:
        raise PercussionGymError("--resume goes on with the training run in --out and --overwrite starts it again: "
                                 "pick one")
    out = prepare_out_dir(args.out, overwrite=args.overwrite or args.resume, create=False)  # made by refine
    (demo,) = _load(args, args.demo)
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if args.json else (lambda text: print(text, flush=True))
    report = run_refine(demo, out, say=say, demo_source=args.demo if not args.option else None, method=args.method,
                        policy=args.policy, budget=args.budget, workers=args.workers, seed=args.seed,
                        n_states=args.states, strict=args.strict, track=not args.no_track, meet_limits=args.meet_limits,
                        env_overrides=recording_env_kwargs(args), env_version=args.env_version,
                        resume=not args.overwrite)
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    problems = list(report["warnings"])
    if report["recommended"] != "refined":
        problems.append(f"the refined program is {report['verdict']} than the baseline on the held-out states "
                        "(the baseline is the recommended program)")
    if args.strict and problems:
        print("percussion-gym: error: --strict: " + "; ".join(problems), file=sys.stderr)
        return 1
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on the built-in demo: inspect, fit (GP vs GMM), reproduce on the
    UR3 with the MuJoCo tracking check and export, render the human's and the robot's
    sound and score the baseline similarity, then refine it with the shipped policy."""
    import time

    start = time.perf_counter()
    from percussion_gym.demo.plot import plot_demonstration
    from percussion_gym.reproduction import export_reproduction, reproduce, track_reproduction
    from percussion_gym.trajectory.compare import compare_models
    from percussion_gym.trajectory.plot import plot_fit

    out = prepare_out_dir(args.out, overwrite=args.overwrite)
    settings = sound_settings()
    print(f"[1/6] loading {args.demo}", flush=True)
    (demo,) = _load(args, args.demo)
    summary = demo.summary()
    print(_format_summary(summary))
    plot_demonstration(demo, out / "demonstration.png")
    print("[2/6] fitting the GP (and the GMM baseline): the paper's comparison (SE kernel, inducing every 0.1 s)", flush=True)
    comparison = compare_models([demo], truth=_truth_of(demo))
    comparison.report["name"] = demo.name
    print(_format_fit(comparison.report))
    plot_fit(demo, {"GP": comparison.gp, "GMM (K = M, k-means)": comparison.gmms["gmm"]}, out / "fit.png")
    print(f"[3/6] reproducing on the UR3 with the env's robot GP (Matérn 5/2 every {settings.inducing_dt_s} s) and "
          f"limits ({settings.accel_limit_scale}x the playing acceleration limits): IK, QP, MuJoCo tracking check", flush=True)
    reproduction = reproduce(demo, settings.reproduction_config())
    track_reproduction(reproduction)
    files = {k: str(out / k) for k in ("demonstration.png", "fit.png")}
    reproduction.report["files"] = {**files, **export_reproduction(reproduction, out)}
    print(_format_reproduction(reproduction.report))
    print("[4/6] sound: the caxixi along the human's motion and on the robot", flush=True)
    say = lambda text: print(text, flush=True)  # noqa: E731
    sound = listen_to(demo, out, say=say, recording=recorded_target(args))
    print(_format_listen(sound))
    print("[5/6] refining with the shipped policy (v7: every program within the UR3's limits, joins included), "
          "exporting the refined program, hearing it on held-out seed states on v7 and on the newest version's "
          "physics (recommended only if better on both)", flush=True)
    from agents.refine import format_report

    refined = run_refine(demo, out / "refine", say=say, demo_source=args.demo if not args.option else None,
                         method="policy", n_states=DEMO_REFINE_STATES,
                         env_overrides=recording_env_kwargs(args))
    print(format_report(refined))
    print("[6/6] report", flush=True)
    report = {"demonstration": summary, "fit": comparison.report, "reproduction": reproduction.report, "sound": sound,
              "refine": refined, "settings": sound["settings"], "wall_time_s": time.perf_counter() - start}
    write_text_atomic(out / "report.json", json.dumps(report, indent=2))
    print(f"wrote {out / 'report.json'} in {report['wall_time_s']:.0f} s")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """A camera calibration (OpenCV's file) from checkerboard photos."""
    from percussion_gym.demo.readers.camera_calibration import calibrate

    cols, sep, rows = args.pattern.lower().partition("x")
    if not sep or not cols.isdigit() or not rows.isdigit():
        raise PercussionGymError(f"--pattern {args.pattern!r}: expected COLSxROWS inner corners, e.g. 9x6")
    out = Path(args.out)
    if out.is_dir():
        raise PercussionGymError(f"--out {out}: is a folder; give the calibration file's path, e.g. camera.yaml")
    out.parent.mkdir(parents=True, exist_ok=True)
    calibration, report = calibrate(args.images, (int(cols), int(rows)), args.square)
    calibration.save(out)
    report = {**report, "file": str(out), "image_size": list(calibration.image_size),
              "camera_matrix": calibration.camera_matrix.tolist(), "distortion": calibration.distortion.tolist()}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"calibrated from {len(report['used'])} of {len(args.images)} images (RMS reprojection "
              f"{report['rms_px']:.3f} px), wrote {out}")
        for skipped in report["skipped"]:
            print(f"  no {args.pattern} checkerboard found in {skipped}")
    return 0


def cmd_sound_calibrate(args: argparse.Namespace) -> int:
    """The synthesis fitted to a recording of the instrument alone (no motion needed)."""
    from percussion_gym.audio.instrument import calibrate_instrument
    from percussion_gym.audio.recording import read_recording

    out = Path(args.out)
    if out.is_dir():
        raise PercussionGymError(f"--out {out}: is a folder; give the calibration file's path, e.g. calibration.json")
    if out.exists() and not args.overwrite:
        raise PercussionGymError(f"--out {out} exists: give --overwrite to replace it, or another path")
    recording = read_recording(args.recording)
    calibration = calibrate_instrument(recording.samples, recording.rate, path=str(args.recording), seed=args.seed,
                                       max_evaluations=args.evaluations, source_rate=recording.source_rate)
    out.parent.mkdir(parents=True, exist_ok=True)
    calibration.save(out)
    report = {**calibration.report, "file": str(out)}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        error = report["spectrum_error_db"]
        texture = report["texture"]
        held = report["held_out"]
        judged = (f"{error['held_out']:.2f} dB on the held-out {held['held_out_s'][0]:.2f}-{held['held_out_s'][1]:.2f} s"
                  if held["split_s"] is not None else f"no held-out figure ({held['reason']})")
        print(f"calibrated the synthesis to {args.recording}: long-term spectrum error {error['before']:.1f} dB "
              f"(default synthesis) -> {error['fitted']:.2f} dB fitted (in sample), {judged} "
              f"({error['source_only']:.1f} dB without the microphone's colouring); wrote {out}")
        for name in ("quiet_frame_fraction", "grain_rate_hz", "ridge_height_db"):
            print(f"  {name}: recording {texture['recording'][name]:.3f}, default {texture['before'][name]:.3f}, "
                  f"fitted {texture['fitted'][name]:.3f}")
    return 0


def cmd_cube(args: argparse.Namespace) -> int:
    """The marker cube's board file and its faces to print."""
    from percussion_gym.demo.readers.marker_board import cube_board, write_printable_faces

    out = prepare_out_dir(args.out, overwrite=args.overwrite)
    board = cube_board(args.edge, args.marker, dictionary=args.dictionary, first_id=args.first_id)
    board.save(out / "cube.json")
    faces = write_printable_faces(board, out, args.edge, args.marker, dpi=args.dpi)
    print(f"wrote {out / 'cube.json'} and {len(faces)} faces to print at {args.dpi} dpi (100 %): "
          + ", ".join(p.name for p in faces))
    return 0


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
    inspect.add_argument("--long-gaps", choices=("keep", "split", "error"), default="keep",
                         help="gaps longer than --max-gap-s: keep as missing, split into segments, or fail")
    _add_demo_arguments(inspect)
    inspect.set_defaults(func=cmd_inspect)

    fit = sub.add_parser("fit", help="fit the GP and the GMM baseline, Table-1 comparison")
    fit.add_argument("demos", nargs="+", metavar="DEMO", help="one demonstration, or several of one piece (aligned to the first)")
    fit.add_argument("--inducing-dt-s", type=float, default=0.1, help="GP inducing spacing (s, default 0.1)")
    fit.add_argument("--lengthscale-s", type=float, default=None, help="GP lengthscale (s; default: chosen by held-out error)")
    fit.add_argument("--kernel", choices=("se", "matern52"), default="se", help="GP kernel (default se)")
    fit.add_argument("--gmm-init", choices=("kmeans", "time_bins"), default="kmeans",
                     help="GMM initialisation of the paper-style row (default kmeans); the other is reported too")
    fit.add_argument("--plot", metavar="PNG", help="write a Figure-5-style PNG (measured vs GP vs GMM)")
    fit.add_argument("--save-gp", metavar="NPZ", help="save the fitted GP")
    fit.add_argument("--json", action="store_true", help="print a JSON object instead of the table")
    _add_demo_arguments(fit)
    fit.set_defaults(func=cmd_fit)

    rep = sub.add_parser("reproduce", help="reproduce a demonstration on the UR3 and export it")
    _add_job_arguments(rep)
    rep.add_argument("--limits", choices=("qp", "paper", "timescale"), default="qp", help="limit handling (default qp)")
    rep.add_argument("--auto-place", action="store_true", help="choose the shoulder placement with the most reach margin")
    rep.add_argument("--shoulder", type=float, nargs=3, metavar=("X", "Y", "Z"),
                     help="shoulder position in the robot base frame (m)")
    rep.add_argument("--scale", type=float, default=1.0, help="uniform scaling of the motion (default 1)")
    rep.add_argument("--accel-limit", type=float, default=None, metavar="RAD_S2",
                     help="joint acceleration limit (default: the measured playing limits; drivers use 5)")
    rep.add_argument("--partial", action="store_true", help="drop unreachable samples instead of failing")
    rep.add_argument("--controller", choices=("cb3", "e-series"), default="cb3", help="URScript servo rate: 125 or 500 Hz")
    rep.add_argument("--no-track", action="store_true", help="skip the MuJoCo tracking check")
    _add_demo_arguments(rep)
    rep.set_defaults(func=cmd_reproduce)

    listen = sub.add_parser("listen", help="render target and robot sound and compare them")
    _add_job_arguments(listen)
    listen.add_argument("--n-seeds", type=int, default=None, help="simulated seeds (default: sim.scene.DEFAULT_N_SEEDS, 6)")
    listen.add_argument("--seed", type=int, default=0, help="random seed of the seeds' initial state")
    _add_recording_arguments(listen)
    _add_demo_arguments(listen)
    listen.set_defaults(func=cmd_listen)

    ref = sub.add_parser("refine", help="refine the robot's sound, export the refined program, hear it on held-out states")
    _add_job_arguments(ref)
    _add_recording_arguments(ref)
    ref.add_argument("--method", choices=("policy", "cmaes", "ppo"), default=None,
                     help="policy: one episode of a trained policy (default when it fits); cmaes: a black-box search "
                          "within --budget windows; ppo: train --budget steps, then act")
    ref.add_argument("--policy", metavar="NAME_or_PATH", help="a pretrained name or a run folder / model zip "
                                                               "(default: agents/pretrained/ppo_samba_v7)")
    ref.add_argument("--budget", type=int, help="cmaes: simulated windows (default 6000); ppo: training steps (default 20000)")
    ref.add_argument("--workers", type=int, default=1, help="cmaes: processes evaluating a population (default 1)")
    ref.add_argument("--seed", type=int, default=0, help="draws the train seed state played and the test states heard")
    ref.add_argument("--states", type=int, default=16, help="held-out test seed states to hear both programs on (default 16)")
    ref.add_argument("--strict", action="store_true", help="exit 1 if the refined program exceeds a limit the baseline meets")
    ref.add_argument("--meet-limits", action="store_true",
                     help="limit the played program once more (the window joins may exceed the acceleration limit)")
    ref.add_argument("--no-track", action="store_true", help="skip the MuJoCo tracking check of the programs")
    ref.add_argument("--resume", action="store_true",
                     help="write into --out again: --method ppo goes on with its training run there (--overwrite "
                          "starts it again); the exports are replaced")
    ref.add_argument("--env-version", type=int, metavar="N",
                     help="play env vN's settings (default: the policy's version, else the newest)")
    _add_demo_arguments(ref)
    ref.set_defaults(func=cmd_refine)

    cal = sub.add_parser("calibrate", help="calibrate a camera from checkerboard photos (OpenCV's calibration file)")
    cal.add_argument("images", nargs="+", metavar="IMAGE", help="photos of the checkerboard (PNG, JPEG, ...)")
    cal.add_argument("--pattern", required=True, metavar="COLSxROWS", help="inner corners per row and column, e.g. 9x6")
    cal.add_argument("--square", required=True, type=float, metavar="M", help="the squares' side, metres")
    cal.add_argument("--out", required=True, help="the calibration file to write (camera.yaml or .json)")
    cal.add_argument("--json", action="store_true", help="print the report as JSON")
    cal.set_defaults(func=cmd_calibrate)

    snd = sub.add_parser("sound-calibrate", help="fit the shaker synthesis to a recording of the instrument alone "
                                                 "(no motion needed); use the result as --calibration")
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
