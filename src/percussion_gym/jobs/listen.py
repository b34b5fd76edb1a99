"""The ``listen`` job: the target's sound and the robot's baseline program as the newest
env version plays it, compared; the files it writes and its text. ``demo`` and
``refine`` hear with the same settings (:func:`sound_settings`)."""

from __future__ import annotations

import json
from pathlib import Path

from percussion_gym.fileio import prepare_out_dir, write_text_atomic


def sound_settings(n_seeds: int | None = None, controller=None):
    """The env's newest version's settings (target fit and renders, robot GP, limits, the
    controller): the one set ``listen``, ``demo`` and ``refine`` use
    (:mod:`percussion_gym.envs.versions`); ``n_seeds``, ``controller`` override its own."""
    from percussion_gym.envs.versions import NEWEST
    from percussion_gym.errors import PercussionGymError
    from percussion_gym.sim.controller import parse_controller

    if controller is not None:
        parse_controller(controller)  # one program plays through one controller ("randomized" is a pool)
    settings = {**({} if n_seeds is None else {"n_seeds": int(n_seeds)}),
                **({} if controller is None else {"controller": controller})}
    try:
        return NEWEST.with_settings(**settings)
    except ValueError as exc:
        raise PercussionGymError(f"--controller: {exc}") from None


def listen_to(demo, out: Path, *, seed: int = 0, n_seeds: int | None = None, say=print,
              recording: dict | None = None, controller=None) -> dict:
    """Render the target and the robot's baseline program as the refinement env plays it
    (its newest version's settings, :func:`sound_settings`) from a test-split seed state
    drawn from ``seed``; write target.wav, robot.wav, comparison.png and listen.json into
    ``out``, and return the report. ``recording``: :func:`percussion_gym.envs.performance.recorded_target`'s arguments, the
    recording as the target (its offset and calibration reported; calibration.json written)."""
    import time

    from percussion_gym.audio.compare_plot import plot_comparison
    from percussion_gym.audio.similarity import raw_terms
    from percussion_gym.audio.synthesis import RATE, write_wav
    from percussion_gym.envs import WINDOW_ID
    from percussion_gym.envs.performance import demo_context
    from percussion_gym.envs.program import play
    from percussion_gym.envs.seed_states import evaluation_states
    from percussion_gym.envs.versions import controller_name

    config = sound_settings(n_seeds, controller)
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
        f"{config.accel_limit_scale}x the playing acceleration limits, the controller {controller_name(config.controller)}), "
        f"test seed state {state}")
    _, robot = play(context, config.robot_model(), context.gp, state, **config.play_kwargs())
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
            from percussion_gym.audio.sound_calibration import SoundCalibration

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


def format_listen(report: dict) -> str:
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
