"""Refinement by playing: the robot (a real UR3 or its twin) and a microphone in the loop
(``percussion-gym refine DEMO --robot … --trials N``).

What is refined is what is exported: every trial is a program made in simulation, exported,
checked (joint box, limits, a rehearsal), played on the robot, recorded and scored against
the target. The stages, each saved in ``out/state.pkl`` as it ends (a kill loses at most the
play in progress; ``--resume`` goes on):

1. **Calibration.** The baseline — the model inversion under the program's own servoj
   settings, what ``refine`` gives without a robot — plays once; its log fits the controller
   (``robot-calibrate``) into ``out/controller_model.json``.
2. **Recalibrated.** The inversion under the fitted model: the best the simulator gives for
   this robot, and where the search starts (under a ``robot-calibrate`` file the generalist
   trails the inversion by up to 0.07 window G: docs/results/generalist.md).
3. **Trials.** Two numbers per window, the inversion's share and the strokes' scale (the
   generalist's ``share`` and ``amp``, agents/generalist_policy.py, in its units; 0 = the
   inversion), searched by a response surface per window, each told its own window's
   similarity in the take (agents/window_surface.py): a space a few dozen trials can move.
   Each trial's program is made under the newest fit; each trial's log refits the controller.
4. **The comparison.** The baseline, the recalibrated program and the refined one (the
   surfaces' answer after the last trial, its program made under the newest fit) played ``repeats`` times each,
   interleaved, every play on fresh seeds (no trial's own score is reused); G = (refined − baseline) /
   (ceiling − baseline) with its 95 % interval, paired by repeat, for both, so that the
   report separates what recalibration closed from what the trials closed. The refined
   program is recommended only when its interval is above 0; otherwise the baseline stays.

Nothing of the robot (the twin's controller and sound) reaches the refiner but its logs
and takes.
"""

from __future__ import annotations

import json
import pickle
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from percussion_gym.errors import PercussionGymError

MODEL_FILE = "controller_model.json"
STATE_FILE = "state.pkl"
RADIUS_UNITS = 3.0  # the design's half-width around the answer: share ±0.15, strokes ±0.09
BOUND_UNITS = 6.0  # the trial space's box: share 1 ± 0.3, strokes ± 0.18
SEARCH = "a response surface per window"  # what a state was searched by: a resume goes on only with the same


def _save_state(out: Path, state: dict) -> None:
    from percussion_gym.fileio import atomic_output

    with atomic_output(out / STATE_FILE) as handle:
        pickle.dump(state, handle)


def _load_state(out: Path) -> dict | None:
    path = out / STATE_FILE
    if not path.is_file():
        return None
    with path.open("rb") as handle:
        return pickle.load(handle)


class Session:
    """The refinement's robot, env and files (module docstring)."""

    def __init__(self, demo, out: Path, arm, box, servoj: str, overrides: dict, seed: int, say):
        from agents.env_making import make_env
        from percussion_gym.envs import versioned_id
        from percussion_gym.envs.versions import LATEST

        self.out, self.arm, self.box, self.servoj, self.seed, self.say = out, arm, box, servoj, seed, say
        self.env_id = versioned_id("CaxixiRefine", LATEST)
        self.demo = demo
        self.model_file = out / MODEL_FILE
        self._make = lambda controller: make_env(self.env_id, {"demo": demo, "controller": controller,
                                                               "seed_states": "train", **overrides})
        self.envs: dict[str, Any] = {}

    def env(self, controller: str):
        """The window env under ``controller`` (the nominal servoj spec or the model file, which
        every episode reads again: a refit is heard from the next program on)."""
        if controller not in self.envs:
            self.envs[controller] = self._make(controller)
        return self.envs[controller]

    @property
    def target(self):
        return self.env(self.servoj).unwrapped.context.target

    def n_windows(self) -> int:
        return int(self.env(self.servoj).unwrapped.context.n_windows)

    def program(self, z_units, controller: str, name: str):
        """The program that window by window plays the generalist's share and stroke scale
        ``z_units`` (windows, 2; zeros: the inversion) under ``controller``, exported into
        ``out/programs`` (CSV, sidecar, URScript) and read back as the robot will play it."""
        from agents.refine import _export, _finish_episode
        from percussion_gym.playing.program_file import read_program

        env = self.env(controller)
        raw = env.unwrapped
        state = int(raw.reset(seed=self.seed)[1]["seed_state"])
        played = _finish_episode(env, window_policy(env, z_units), self.seed, state)
        folder = self.out / "programs"
        folder.mkdir(exist_ok=True)
        settings = {**raw.config.describe(), "env_id": self.env_id,
                    "accel_limits_rad_s2": raw._performance.accel_limits_rad_s2.tolist()}
        files = _export(played, name, folder, self.demo.name, settings, "refine by playing", raw.context.placement,
                        controller)
        return read_program(files[f"{name}_csv"])

    def play(self, program, name: str, state: dict) -> dict:
        """``program`` checked and played once; its log and take in ``out/plays/NAME``, its figures."""
        from percussion_gym.fileio import atomic_files
        from percussion_gym.jobs.play import check_playable, heard, write_play
        from percussion_gym.playing.safety import caxixi_payload

        model = str(self.model_file) if self.model_file.is_file() else None
        check_playable(program, self.box, model)
        if hasattr(self.arm, "plays"):
            self.arm.plays = state["plays"]  # the twin: fresh seeds per play, the same after a resume
        result = self.arm.play(program, program.urscript(payload=caxixi_payload(program)))
        state["plays"] += 1
        folder = self.out / "plays" / name
        folder.mkdir(parents=True, exist_ok=True)
        with atomic_files(folder) as stage:
            write_play(result, stage)
        figures = heard(result, program, self.target)
        if result.fault is not None:
            raise PercussionGymError(f"{name}: the play stopped: {result.fault}; what was recorded is in {folder}")
        if "score" not in figures:
            raise PercussionGymError(f"{name}: the take could not be aligned: {figures.get('alignment')}")
        return {"name": name, "log": str(folder / "log.csv"), "similarity": figures["score"]["similarity"],
                "window_similarity": figures["score"]["window_similarity"],
                "window_similarities": figures["score"]["window_similarities"],
                "audio_offset_s": figures["alignment"]["audio_offset_s"]}

    def refit(self, log_path: str) -> dict:
        """``robot-calibrate`` on a play's log, into the model file (the program's servoj settings)."""
        from percussion_gym.jobs.robot_calibrate import calibrate_robot
        from percussion_gym.sim.controller import parse_controller

        params = parse_controller(self.servoj)
        report = calibrate_robot(log_path, self.model_file, lookahead_s=params.lookahead_s[0], gain=params.gain[0],
                                 overwrite=True)
        errors = report["rms_error_rad"]
        return {"log": log_path, "model_rms_rad": errors["model"], "ideal_rms_rad": errors["ideal"],
                "over_ideal": errors["model"] / max(errors["ideal"], 1e-12)}


def window_gains(z_units) -> list:
    """Each window's generalist gains from its (share, strokes) in units (the other two gains 0)."""
    from agents.generalist_policy import GeneralistGains

    z = np.asarray(z_units, dtype=np.float64).reshape(-1, 2)
    return [GeneralistGains.from_units([share, 0.0, 0.0, strokes]) for share, strokes in z]


def window_policy(env, z_units):
    """``obs -> action`` for one episode of the window env: window k played by the generalist
    with window k's gains (:func:`window_gains`)."""
    from agents.generalist_policy import generalist_policy

    n_windows = int(env.unwrapped.context.n_windows)
    gains = window_gains(z_units)
    if len(gains) != n_windows:
        raise PercussionGymError(f"expected (share, strokes) for each of the {n_windows} windows, got {len(gains)}")
    policies = [generalist_policy(env, g) for g in gains]
    played = iter(range(n_windows))
    return lambda obs: policies[next(played)](obs)


def _compare(plays: dict[str, list[dict]], ceiling: float, ceiling_window: float, seed: int) -> dict:
    from agents.scores import paired_gap_closure_counted

    def g(name: str, key: str, top: float, offset: int) -> dict:
        after = [p[key] for p in plays[name]]
        before = [p[key] for p in plays["baseline"]]
        value, ci, _ = paired_gap_closure_counted(after, before, [top] * len(after), seed + offset)
        return {"gap_closure": value, "gap_closure_ci95": ci, "mean": float(np.mean(after))}

    result = {"baseline": {"mean": float(np.mean([p["similarity"] for p in plays["baseline"]])),
                           "window_mean": float(np.mean([p["window_similarity"] for p in plays["baseline"]]))},
              "ceiling_similarity": ceiling, "window_ceiling_similarity": ceiling_window}
    for k, name in enumerate(("recalibrated", "refined")):
        result[name] = {"clip": g(name, "similarity", ceiling, 2 * k), "window": g(name, "window_similarity",
                                                                                  ceiling_window, 2 * k + 1)}
    return result


def refine_by_playing(demo, out, robot: str, *, trials: int = 30, repeats: int = 8, joint_box=None,
                      controller: str = "cb3", seed: int = 0, radius_units: float = RADIUS_UNITS,
                      bound_units: float = BOUND_UNITS,
                      resume: bool = False, overwrite: bool = False,
                      env_overrides: dict | None = None, say=print, **robot_options) -> dict[str, Any]:
    """The refinement (module docstring) of ``demo`` on ``robot`` (``twin:…`` or ``ur:HOST``)
    into ``out``; ``controller``: the servoj settings the programs stream with; ``radius_units``:
    the search's design half-width around its answer, ``bound_units`` its box, both in the gains' units."""
    from agents.window_surface import next_trial, surface_answer
    from percussion_gym.envs.versions import controller_name
    from percussion_gym.fileio import prepare_out_dir, write_text_atomic
    from percussion_gym.jobs.play import open_robot
    from percussion_gym.playing.safety import JointBox

    if trials < 1 or repeats < 2:
        raise PercussionGymError(f"--trials must be >= 1 and --repeats >= 2 (a paired interval), got {trials}, {repeats}")
    if not 0 < radius_units <= bound_units:
        raise PercussionGymError(f"--search-radius must be in (0, --search-bound {bound_units:g}] units, got "
                                 f"{radius_units}")
    if joint_box is None:
        raise PercussionGymError("no joint box is configured: give --joint-box FILE (refine --robot never plays "
                                 "without one)")
    out = Path(out)
    state = _load_state(out) if resume else None
    if resume and state is None and out.is_dir() and any(out.iterdir()):
        raise PercussionGymError(f"--resume: {out} holds no refinement state ({STATE_FILE}) to go on from")
    prepare_out_dir(out, overwrite=None if resume else overwrite)
    servoj = controller_name(controller)
    if state is not None and state["settings"].get("search") != SEARCH:
        searched = state["settings"].get("search", "CMA-ES over four gains")
        raise PercussionGymError(f"--resume: {out} was searched by an earlier version ({searched}); start a new "
                                 "refinement in another folder")
    if state is not None and state["settings"]["controller"] != servoj:
        raise PercussionGymError(f"--resume: {out} streams {state['settings']['controller']}, not {servoj}")
    box = JointBox.load(joint_box)
    session = Session(demo, out, open_robot(robot, **robot_options), box, servoj, dict(env_overrides or {}), seed, say)
    start = time.perf_counter()
    if state is None:
        state = {"settings": {"demo": demo.name, "robot": robot, "controller": servoj, "trials": trials,
                              "repeats": repeats, "seed": seed, "search": SEARCH,
                              "radius_units": radius_units, "bound_units": bound_units},
                 "plays": 0, "trials": [], "fits": [], "comparison": {"baseline": [], "recalibrated": [], "refined": []}}
        _save_state(out, state)
    try:
        if "calibration" not in state:
            say(f"[calibrate] the baseline (the inversion under {servoj}) played once; its log fits the controller")
            inversion = np.zeros((session.n_windows(), 2))  # the inversion in every window
            baseline = session.program(inversion, servoj, "baseline")
            played = session.play(baseline, "calibration", state)
            state["calibration"] = {**played, "fit": session.refit(played["log"]), "program": baseline.path}
            state["fits"].append(state["calibration"]["fit"])
            _save_state(out, state)
        n_windows = session.n_windows()
        if "recalibrated" not in state:
            state["recalibrated"] = session.program(np.zeros((n_windows, 2)), str(session.model_file),
                                                    "recalibrated").path
            _save_state(out, state)

        def samples():
            return (np.array([t["z_units"] for t in state["trials"]]).reshape(-1, n_windows, 2),
                    np.array([t["window_similarities"] for t in state["trials"]]).reshape(-1, n_windows))

        while len(state["trials"]) < trials:
            k = len(state["trials"])
            z, kind = next_trial(k, *samples(), n_windows, state["settings"]["radius_units"],
                                 state["settings"]["bound_units"], seed)
            program = session.program(z, str(session.model_file), f"trial_{k:03d}")
            played = session.play(program, f"trial_{k:03d}", state)
            fit = session.refit(played["log"])
            state["fits"].append(fit)
            state["trials"].append({**played, "kind": kind, "z_units": z.tolist(), "fit": fit})
            say(f"  trial {k + 1}/{trials} ({kind}): similarity {played['similarity']:.3f} (window "
                f"{played['window_similarity']:.3f}); refit {fit['over_ideal']:.3f}x ideal tracking's error")
            _save_state(out, state)
        if "refined" not in state:  # the surfaces' answer, made under the newest fit; heard afresh below
            answer = surface_answer(*samples(), state["settings"]["bound_units"])
            state["refined"] = session.program(answer, str(session.model_file), "refined").path
            state["refined_gains"] = [asdict(g) for g in window_gains(answer)]
            _save_state(out, state)
        from percussion_gym.playing.program_file import read_program

        programs = {"baseline": read_program(state["calibration"]["program"]),
                    "recalibrated": read_program(state["recalibrated"]), "refined": read_program(state["refined"])}
        say(f"[compare] baseline, recalibrated and refined, {repeats} plays each, interleaved")
        for r in range(repeats):
            for name, program in programs.items():
                if len(state["comparison"][name]) > r:
                    continue
                state["comparison"][name].append(session.play(program, f"compare_{name}_{r}", state))
                _save_state(out, state)
    finally:
        for env in session.envs.values():
            env.close()
    target = session.target
    ceiling_window = float(np.mean([w.ceiling_similarity for w in target.windows]))
    result = _compare(state["comparison"], float(target.ceiling_similarity), ceiling_window, seed)
    ci = result["refined"]["clip"]["gap_closure_ci95"]
    recommended = "refined" if ci is not None and ci[0] > 0 else "baseline"
    baseline_mean = result["baseline"]["mean"]
    gap = float(target.ceiling_similarity) - baseline_mean
    curve = [{"trial": k + 1, "kind": t["kind"], "similarity": t["similarity"],
              "gap_closure": (t["similarity"] - baseline_mean) / gap if gap > 0 else None}
             for k, t in enumerate(state["trials"])]
    report = {**state["settings"], "comparison": result, "recommended": recommended,
              "recommended_program": state["refined"] if recommended == "refined" else state["calibration"]["program"],
              "curve": curve, "fits": state["fits"], "refined_gains": state.get("refined_gains"),
              "plays": state["plays"], "wall_time_s": time.perf_counter() - start,
              "interval": f"95 % paired bootstrap over the {repeats} repeats"}
    write_text_atomic(out / "report.json", json.dumps(report, indent=2, default=float))
    return {**report, "out": str(out)}
