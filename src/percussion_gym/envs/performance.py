"""The robot's performance, window by window: what the refinement env plays.

:class:`DemoContext` is everything fixed per demonstration (built once, cached by
:func:`demo_context`): the robot's GP fit (the sound baseline's Matérn 5/2 at the
env's inducing spacing), the placement, the target sound with its per-window
normalisers, the windows and their inducing indices. The env's version
(:mod:`percussion_gym.envs.versions`) sets every argument.

:class:`Performance` plays one performance window by window on the robot scene:
``play_window(i, gamma)`` re-predicts the instrument poses from inducing values
``gamma`` on the window plus a short context (``CONTEXT_BEFORE_S``, ``CONTEXT_AFTER_S``), solves IK (continuing from the
joints already played), enforces the joint limits (our QP) on that stretch, joins the
result onto what was already played (a C¹ Hermite blend over ``blend_s``: the past cannot
change), simulates the window continuing the physical state, synthesises its audio and
scores it against the target's same window.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import OrderedDict, defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from percussion_gym.audio.recorded_target import recorded_target_sound
from percussion_gym.audio.render import TargetFit, target_poses
from percussion_gym.audio.synthesis import RATE, synthesize
from percussion_gym.audio.target import TargetSound
from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.envs import context_store
from percussion_gym.envs.task import sound_error
from percussion_gym.envs.versions import JOINS, controller_name
from percussion_gym.errors import AudioError, PercussionGymError
from percussion_gym.parallel import fork_map
from percussion_gym.reproduction.chain import (
    bridge_unreachable,
    fit_gp,
    hermite_join,
    limit_joints_from,
    limit_joints_over,
    solve_joints,
)
from percussion_gym.reproduction.config import SOUND_BASELINE
from percussion_gym.reproduction.placement import place
from percussion_gym.robot.retarget import Placement, invert
from percussion_gym.sim.camera import model_fingerprint
from percussion_gym.sim.controller import ServojController, parse_controller
from percussion_gym.sim.events import ImpactEvents
from percussion_gym.sim.impacts import impacts_of_window
from percussion_gym.sim.runner import ShakerSim
from percussion_gym.sim.scene import DEFAULT_N_SEEDS, seat_robot
from percussion_gym.trajectory.gp import GAP_PRIOR_WEIGHT, GPTrajectory

# IK/limit stretch around the window: before it, the joints already played (the join
# overrides them, IK needs them for branch continuity); after it, enough look-ahead for
# the QP to slow down in time (stopping from pi rad/s at 40 rad/s² takes 0.08 s). The
# QP's cost grows with the stretch (51 ms for 2 s, 34 ms for 1.2 s): keep it short.
CONTEXT_BEFORE_S = 0.1
CONTEXT_AFTER_S = 0.3
BLEND_S = 0.1  # join onto the joints already played over this time (join="hermite", v0-v6)
CACHE_SIZE = 8  # demonstrations kept per process (a training set of several fits)
# zero-action baselines kept per demonstration: the reference states, and with
# baseline="state" the latest episodes' own states (every episode draws a new one)
MAX_BASELINES = 64


def demo_key(demo: Demonstration) -> str:
    """A content hash of a demonstration (name, times, poses)."""
    h = hashlib.sha1(demo.name.encode())
    for array in (demo.t, demo.position, demo.quat_xyzw):
        h.update(np.ascontiguousarray(np.nan_to_num(array)).tobytes())
    return h.hexdigest()


@dataclass
class DemoContext:
    """Everything fixed per demonstration (see the module docstring)."""

    demo: Demonstration
    gp: GPTrajectory
    placement: Placement
    target: TargetSound
    n_seeds: int
    window_inducing: list[np.ndarray]  # per window, the inducing indices it perturbs
    # (seed-state id, lead-in s, accel scale, model hash) -> Baseline, the MAX_BASELINES latest
    baselines: OrderedDict = field(default_factory=OrderedDict)
    stored_at: Path | None = None  # its file in the context store (envs.context_store), if on
    placement_report: dict = field(default_factory=dict)  # how the placement was chosen (reproduction.placement.place)

    @property
    def n_windows(self) -> int:
        return self.target.n_windows

    def seat(self, model) -> None:
        """Seat the robot scene's UR3 for this context: an optimised placement puts the
        base so that the world is the performer's frame (:func:`percussion_gym.sim.scene.seat_robot`);
        the default placement keeps it at the origin, as v0-v6 simulated it."""
        optimised = self.placement_report.get("placement", "default") != "default"
        seat_robot(model, invert(self.placement.base_from_shoulder) if optimised else None)

    @property
    def per_window(self) -> int:
        return max(len(idx) for idx in self.window_inducing)


_CACHE: OrderedDict = OrderedDict()


def recorded_target(target_audio=None, audio_offset_s: float | None = None, calibration="fit") -> dict:
    """:func:`demo_context`'s arguments for a recording as the target (none without
    ``target_audio``, a file path): the recording read and checked; ``calibration``
    "fit", "none" / None (the default synthesis) or a calibration JSON, loaded."""
    if target_audio is None:
        return {}
    from percussion_gym.audio.sound_calibration import SoundCalibration
    from percussion_gym.demo.recording import read_recording

    if audio_offset_s is not None and not np.isfinite(audio_offset_s):
        raise AudioError(f"audio_offset_s must be a number of seconds or None (estimate it), got {audio_offset_s!r}")
    if calibration not in ("fit", None, "none"):
        calibration = SoundCalibration.load(calibration)
    return {"target_audio": read_recording(target_audio), "audio_offset_s": audio_offset_s,
            "calibration": None if calibration == "none" else calibration}


def demo_context(demo: Demonstration, *, window_s: float, inducing_dt_s: float, target_fit: TargetFit,
                 window_rhythm_lag_s: float, n_target_renders: int, n_seeds: int = DEFAULT_N_SEEDS,
                 target_seed: int = 0, show_progress: bool = False, target_audio=None,
                 audio_offset_s: float | None = None, calibration="fit",
                 robot_prior_weight: float = GAP_PRIOR_WEIGHT, placement: str = "default",
                 accel_limits_rad_s2=None, calibration_model: str = "plain") -> DemoContext:
    """The cached :class:`DemoContext` of ``demo`` (built on first use, a few seconds
    per target render): the robot's GP has inducing values every ``inducing_dt_s`` (the
    sound baseline's kernel, prior ridge ``robot_prior_weight``), the target's motion is
    estimated by ``target_fit``, its windows' rhythm term searches lags within
    +-``window_rhythm_lag_s``, and the target is the mean of ``n_target_renders`` renders
    (:class:`TargetSound`; ``show_progress``:
    a progress bar over them when it is built). ``target_audio``: a
    :class:`~percussion_gym.demo.recording.Recording` of the performance, the target
    instead of the simulation (:func:`~percussion_gym.audio.recorded_target.recorded_target_sound`, with ``audio_offset_s``
    and ``calibration``). ``placement``: "default" (the fixed shoulder and mounting of
    v0-v6) or "optimised" (:func:`percussion_gym.reproduction.placement.place`, chosen by
    what the limit stage at ``accel_limits_rad_s2`` would cut from the robot GP's IK).
    ``calibration_model``: how a recorded target's calibration "fit" is fitted ("plain" or
    "grain", :func:`~percussion_gym.audio.recorded_target.recorded_target_sound`; a simulated target does not use it)."""
    heard = None
    if target_audio is not None:
        calibration_key = calibration if calibration in ("fit", None) else json.dumps(calibration.as_dict(), sort_keys=True)
        offset = None if audio_offset_s is None else float(audio_offset_s)
        heard = (target_audio.path, hashlib.sha1(target_audio.samples.tobytes()).hexdigest(), offset, calibration_key)
        if calibration_model != "plain":  # (the key of v0-v8 recorded contexts stays as it was)
            heard = heard + (str(calibration_model),)
    key = (demo_key(demo), float(window_s), int(n_seeds), int(target_seed), float(inducing_dt_s), target_fit,
           float(window_rhythm_lag_s), int(n_target_renders), heard, float(robot_prior_weight))
    if placement != "default":  # (the key of v0-v6 contexts stays as it was)
        if accel_limits_rad_s2 is None:
            raise PercussionGymError(f"placement {placement!r} needs the limit stage's accel_limits_rad_s2")
        accel_limits_rad_s2 = tuple(float(v) for v in accel_limits_rad_s2)
        key = key + (str(placement), accel_limits_rad_s2)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    path = context_store.stored_path(key)
    context = context_store.load_or_build(path, lambda: _build_context(
        demo, window_s, inducing_dt_s, target_fit, window_rhythm_lag_s, n_target_renders, n_seeds, target_seed,
        show_progress, target_audio, audio_offset_s, calibration, robot_prior_weight, placement, accel_limits_rad_s2,
        calibration_model))
    context.stored_at = path  # this process's store (a loaded context names where it was found, not its writer's)
    _CACHE[key] = context
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return context


def _build_context(demo, window_s, inducing_dt_s, target_fit, window_rhythm_lag_s, n_target_renders, n_seeds,
                   target_seed, show_progress, target_audio, audio_offset_s, calibration,
                   robot_prior_weight, placement="default", accel_limits_rad_s2=None,
                   calibration_model="plain") -> DemoContext:
    """A new :class:`DemoContext` (:func:`demo_context`'s arguments)."""
    config = replace(SOUND_BASELINE, inducing_dt_s=float(inducing_dt_s), prior_weight=float(robot_prior_weight))
    # the robot's GP and the target's motion: two independent fits, side by side
    gp, poses = fork_map(lambda k: target_poses(demo, fit=target_fit) if k else fit_gp(demo, config), 2)
    settings = {"window_s": window_s, "n_seeds": n_seeds, "fit": target_fit, "window_rhythm_lag_s": window_rhythm_lag_s,
                "show_progress": show_progress, "poses": poses}
    if target_audio is None:
        target = TargetSound.build(demo, np.random.default_rng(target_seed), n_renders=int(n_target_renders), **settings)
    else:
        target = recorded_target_sound(demo, target_audio, np.random.default_rng(target_seed),
                                       audio_offset_s=audio_offset_s, calibration=calibration,
                                       calibration_model=calibration_model,
                                       n_renders=max(2, int(n_target_renders)), **settings)
    z = gp.inducing_times_
    per_window = max(1, int(round(window_s / config.inducing_dt_s)))
    windows = []
    for lo in target.edges_s[:-1]:
        first = int(np.searchsorted(z, lo - 1e-9))
        windows.append(np.arange(first, min(first + per_window, z.size)))
    if placement == "default":
        chosen, report = Placement(), {"placement": "default"}
    else:
        chosen, report = place(placement, demo.t, *gp.predict(demo.t), accel_limits_rad_s2)
    return DemoContext(demo, gp, chosen, target, int(n_seeds), windows, placement_report=report)


@dataclass
class WindowResult:
    """One played window."""

    similarity: float
    terms: dict
    audio: np.ndarray  # float32, the window's audio
    limit_deviation_rad: float  # RMS change the limit stage made on the window
    unreachable_fraction: float
    unstable: bool
    n_escaped_seeds: int
    n_events: int
    features: object = None  # the window's AudioFeatures (None if unstable)
    max_torque_ratio: float = float("nan")  # max |tau| / torque limit over the window's steps and joints
    torque_saturated_fraction: float = float("nan")  # fraction of the window's steps with a joint at its limit
    controller_fault: bool = False  # a command over a joint's speed limit (a UR's protective stop), or no inversion found

    @property
    def failed(self) -> bool:
        """The window could not be played to the end: unstable, seeds escaped, or a controller fault."""
        return bool(self.unstable or self.n_escaped_seeds or self.controller_fault)


class Performance:
    """One performance on the robot scene, played window by window."""

    def __init__(self, context: DemoContext, model, state_index: int, *, lead_in_s: float, accel_limit_scale: float,
                 blend_s: float = BLEND_S, join: str = "hermite", controller="ideal"):
        if join not in JOINS:
            raise PercussionGymError(f"join must be one of {JOINS}, got {join!r}")
        self.join = join
        self.context = context
        self.timings_s: dict[str, float] = defaultdict(float)  # wall time per stage, summed over windows
        context.seat(model)
        self.sim = ShakerSim(model)
        self.state_index = int(state_index)
        self.blend_s = float(blend_s)
        self.lead_in_s = float(lead_in_s)  # lead_in_s and accel_limit_scale: checked by the env
        self.accel_limits_rad_s2 = SOUND_BASELINE.accel_limits * float(accel_limit_scale)
        self._last_events = None  # the previous window's impacts (for the lead-in)
        demo = context.demo
        self.t = demo.t
        self.q_played = np.full((self.t.size, 6), np.nan)
        self.qd_played = np.full((self.t.size, 6), np.nan)
        # what is sent to the controller (exported): the program, or with a model inversion its commands
        self.command_q, self.command_qd = self.q_played.copy(), self.qd_played.copy()
        self._ahead = None
        self.window_ends: list[tuple[int, np.ndarray, np.ndarray]] = []  # (index, q, qd) of each played window's last sample
        # the start: the baseline's first joints, at rest; seeds from the state index
        q0 = self._solve(context.gp, 0, min(self.t.size, 2))[1][0]
        self.sim.reset(np.random.default_rng([self.state_index, 0x5EED]), start_q=q0)
        self.q_start = q0
        self.window = 0
        params = parse_controller(controller)  # None: the ideal controller, the arm follows the program itself
        self.servo = None if params is None else ServojController(params, q0, t0_s=float(self.t[0]))

    def _tick(self, stage: str, since: float) -> float:
        now = time.perf_counter()
        self.timings_s[stage] += now - since
        return now

    def _solve(self, gp: GPTrajectory, a: int, b: int, q_start=None):
        t = self.t[a:b]
        clock = time.perf_counter()
        position, rotation = gp.predict(t)
        clock = self._tick("prediction", clock)
        _, ik = solve_joints(position, rotation, self.context.placement, q_start)
        self._tick("ik", clock)
        reachable = ik.reachable
        if not reachable.any():
            return t, np.tile(q_start if q_start is not None else np.zeros(6), (t.size, 1)), 1.0
        return t, bridge_unreachable(t, ik.q, reachable), float(1.0 - reachable.mean())

    def joint_reference(self, i: int, gp: GPTrajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
        """(t, q, qd, limit deviation rad, unreachable fraction) of window ``i``."""
        lo, hi = self.context.target.edges_s[i], self.context.target.edges_s[i + 1]
        a = int(np.searchsorted(self.t, lo - CONTEXT_BEFORE_S - 1e-9))
        b = int(np.searchsorted(self.t, hi + CONTEXT_AFTER_S + 1e-9))
        w0 = int(np.searchsorted(self.t, lo - 1e-9))
        w1 = min(int(np.searchsorted(self.t, hi - 1e-9)) + 1, self.t.size)
        q_start = self.q_played[a] if i > 0 and np.all(np.isfinite(self.q_played[a])) else None
        t, q_ik, unreachable = self._solve(gp, a, b, q_start)
        clock = time.perf_counter()
        inside = slice(w0 - a, w1 - a)
        if self.join == "qp":  # the QP from the state already played (at rest at the start)
            q_lim, qd = self._limited_from(i, w0, t[w0 - a :], q_ik[w0 - a :])
            self._ahead = (t[w0 - a :], q_lim, qd)  # the window and its look-ahead (a model inversion's preview)
            q_lim, qd = q_lim[: w1 - w0], qd[: w1 - w0]
            deviation = float(np.sqrt(np.mean((q_lim - q_ik[inside]) ** 2)))
            self._tick("limits", clock)
            return t[inside], q_lim, qd, deviation, unreachable
        q_lim = limit_joints_over(t, q_ik, self.accel_limits_rad_s2)
        if i > 0:  # continue from the joints already played
            q_lim = hermite_join(t, q_lim, self.t[w0], self.q_played[w0], self.qd_played[w0], self.blend_s)
        deviation = float(np.sqrt(np.mean((q_lim[inside] - q_ik[inside]) ** 2)))
        qd = np.gradient(q_lim, t, axis=0)
        self._tick("limits", clock)
        return t[inside], q_lim[inside], qd[inside], deviation, unreachable

    def _limited_from(self, i: int, w0: int, t: np.ndarray, q_ik: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) from sample ``w0`` on: the limit QP started from the joints played up to
        it (window 0: at rest at the start), so that every step of the program meets the
        limits; qd by central differences with the sample before ``w0``."""
        if i == 0:
            q_before, q_start = self.q_start, self.q_start
        else:
            q_before, q_start = self.q_played[w0 - 1], self.q_played[w0]
        dt = float(self.t[1] - self.t[0])
        q_lim = limit_joints_from(t, q_ik, q_start, (q_start - q_before) / dt, self.accel_limits_rad_s2)
        qd = np.gradient(np.vstack([q_before, q_lim]), dt, axis=0)[1:]
        return q_lim, qd

    def play_window(self, i: int, gp: GPTrajectory, inversion=None) -> WindowResult:
        """Simulate window ``i`` (the next one) following ``gp``; see the module docstring.
        ``inversion`` (6,): per joint, the share of the controller model's inversion in the
        command (0: the program itself; 1: :func:`~percussion_gym.sim.inversion.invert`'s)."""
        if i != self.window:
            raise PercussionGymError(f"window {i} played out of order (next is {self.window})")
        self._ahead = None
        t, q, qd, deviation, unreachable = self.joint_reference(i, gp)
        w0 = int(np.searchsorted(self.t, t[0] - 1e-9))
        self.q_played[w0 : w0 + t.size] = q
        self.qd_played[w0 : w0 + t.size] = qd
        clock = time.perf_counter()
        commands, fault = None, False
        if inversion is not None and self.servo is not None and np.any(np.asarray(inversion) != 0.0):
            try:
                commands, q, qd = self._inverted(t, q, qd, np.asarray(inversion, dtype=np.float64))
            except PercussionGymError:  # the solver found no commands: the window cannot be played (a fault)
                fault = True
            clock = self._tick("inversion", clock)
        self.command_q[w0 : w0 + t.size], self.command_qd[w0 : w0 + t.size] = q, qd
        # a window's last sample is the next one's first, which the next window's join
        # overwrites (to the ulp in q, by its own difference in qd): kept for an exact replay
        self.window_ends.append((w0 + t.size - 1, q[-1].copy(), qd[-1].copy()))
        if self.servo is not None:  # the program streamed through servoj: the arm follows its motion
            q, qd, speed_ratio = self.servo.follow(t, q, qd, commands)
            fault = fault or speed_ratio > 1.0 + 1e-9  # a command over a joint's speed limit: a protective stop
            clock = self._tick("controller", clock)
        record = self.sim.run_window(t, q_ref=q, qd_ref=qd)
        clock = self._tick("simulation", clock)
        events = impacts_of_window(self.sim.model, record)
        clock = self._tick("impacts", clock)
        start = float(t[0])
        duration = float(t[-1] - t[0])
        audio = self._synthesize(i, events, start, duration)
        clock = self._tick("synthesis", clock)
        target = self.context.target
        features = None
        if record.unstable or fault or not np.all(np.isfinite(audio)):
            total, terms = 0.0, {name: 0.0 for name in ("rhythm", "tempo", "timbre", "loudness")}
        else:
            features = target.window_features(i, audio, offset_s=start)
            total, terms = target.score_window_features(i, features)
        self._tick("features", clock)
        self.window += 1
        return WindowResult(total, terms, audio, deviation, unreachable, bool(record.unstable),
                            int(record.n_escaped_seeds), len(events), features,
                            record.max_torque_ratio, record.torque_saturated_fraction, fault)

    def _inverted(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray, share: np.ndarray):
        """The window's commands at the controller's cycles, ``share`` of the way from the
        program's samples to the model inversion's (which previews the window's look-ahead;
        a share outside [0, 1] extrapolates, and the steps are then held to the speed limit:
        the program, not the controller, keeps the commands from a protective stop; a blend
        whose motion would break an acceleration limit is projected onto the limits, the
        commands closest to it whose motion keeps them),
        and the command on the window's samples (q, q̇: the cubic spline through the last
        command sent and these)."""
        from scipy.interpolate import CubicHermiteSpline, CubicSpline

        from percussion_gym.robot.ur3 import MAX_JOINT_SPEED_RAD_S
        from percussion_gym.sim.inversion import LIMIT_MARGIN, invert, motion_within_limits, rate_limited

        t_ahead, q_ahead, qd_ahead = self._ahead if self._ahead is not None else (t, q, qd)
        h = self.servo.params.period_s
        cycles = self.servo.cycles_until(t[-1])
        ahead = self.servo.cycles_until(t_ahead[-1])
        program = CubicHermiteSpline(t_ahead, q_ahead, qd_ahead, axis=0)
        # the motion after each cycle is the reference at the next cycle's start
        inverse = invert(self.servo, program(ahead + h), self.accel_limits_rad_s2, MAX_JOINT_SPEED_RAD_S)
        blend = program(cycles) + share * (inverse[: cycles.size] - program(cycles))
        commands = rate_limited(blend, self.servo.last_command(), LIMIT_MARGIN * np.asarray(MAX_JOINT_SPEED_RAD_S) * h)
        # a blend the arm cannot carry (1 % short of the limit: the replayed form moves by ~3e-5 rad)
        if not motion_within_limits(self.servo, commands, 0.99 * self.accel_limits_rad_s2):
            commands = invert(self.servo, commands, self.accel_limits_rad_s2, MAX_JOINT_SPEED_RAD_S, follow="commands")
        knots = np.concatenate([[cycles[0] - h], cycles])
        spline = CubicSpline(knots, np.vstack([self.servo.last_command(), commands]), axis=0)
        q_command, qd_command = spline(t), spline(t, 1)
        # sent as a replay (and the URScript) streams the program: the Hermite through its samples
        # (within ~3e-5 rad of the QP's commands), so that what is heard again is what was played
        return CubicHermiteSpline(t, q_command, qd_command, axis=0)(cycles), q_command, qd_command

    def _synthesize(self, i: int, events, start: float, duration: float) -> np.ndarray:
        """The window's audio from ``start``, with ``lead_in_s`` of the previous
        window's impacts ringing into it (``EnvConfig.lead_in_s``)."""
        audio_rng = np.random.default_rng([self.state_index, 0xA0D10, i])
        skip = int(round(self.lead_in_s * RATE)) if self._last_events is not None else 0
        lead = skip / RATE
        heard = events if skip == 0 else ImpactEvents.concatenate([self._last_events.since(start - lead), events])
        self._last_events = events
        n = int(round(duration * RATE))
        return synthesize(heard.shifted(lead - start), (skip + n) / RATE, self.context.target.sound, audio_rng)[skip:]


@dataclass(frozen=True)
class Baseline:
    """The zero-action performance of one seed state: per-window results (scores only)
    and the whole clip's similarity."""

    windows: list
    clip_similarity: float
    clip_features: object = None  # AudioFeatures of the whole clip


def baseline(context: DemoContext, model, state_index: int, *, lead_in_s: float, accel_limit_scale: float,
             join: str = "hermite", controller="ideal") -> Baseline:
    """The zero-action performance for a seed state (computed once per model, cached in the context)."""
    return baselines(context, model, [state_index], lead_in_s=lead_in_s, accel_limit_scale=accel_limit_scale,
                     workers=1, join=join, controller=controller)[0]


def baselines(context: DemoContext, model, state_indices, *, lead_in_s: float, accel_limit_scale: float,
              workers: int | None = None, join: str = "hermite", controller="ideal") -> list[Baseline]:
    """:func:`baseline` of each seed state; those not cached yet are played by ``workers``
    processes at once (default one per core, :func:`percussion_gym.parallel.fork_map`:
    each state's episode is its own, so the numbers are the serial loop's)."""
    context.seat(model)  # (the fingerprint is the seated model's)
    fingerprint = model_fingerprint(model)
    keys = [(int(i), float(lead_in_s), float(accel_limit_scale), fingerprint) for i in state_indices]
    if join != "hermite":  # (v0-v6's keys stay as they were)
        keys = [key + (join,) for key in keys]
    if controller != "ideal":  # (v0-v9's keys stay as they were)
        keys = [key + (controller_name(controller),) for key in keys]
    for key in dict.fromkeys(key for key in keys if key not in context.baselines):
        stored = context_store.load_baseline(context.stored_at, key)  # played by an earlier process
        if stored is not None:
            context.baselines[key] = stored
    missing = list(dict.fromkeys(key for key in keys if key not in context.baselines))

    def play(k: int) -> Baseline:
        performance = Performance(context, model, missing[k][0], lead_in_s=lead_in_s,
                                  accel_limit_scale=accel_limit_scale, join=join, controller=controller)
        results = [performance.play_window(i, context.gp) for i in range(context.n_windows)]
        audio = np.concatenate([r.audio for r in results])
        clip = context.target.score(audio)[0]
        clip_features = context.target.features_of(audio)
        for r in results:
            r.audio = r.audio[:0]  # keep the scores and features, not the sound
        return Baseline(results, float(clip), clip_features)

    for key, played in zip(missing, fork_map(play, len(missing), workers)):
        # the next process finds it played; one that published it first wins (the same numbers)
        context.baselines[key] = context_store.store_baseline(context.stored_at, key, played)
    found = []
    for key in keys:
        context.baselines.move_to_end(key)
        found.append(context.baselines[key])
    while len(context.baselines) > MAX_BASELINES:
        context.baselines.popitem(last=False)
    return found


def zero_action_sound(context: DemoContext, model, state_indices, play: dict, *, full: bool, onset_max: float,
                      window_obs: list[np.ndarray], clip_obs: np.ndarray) -> dict:
    """What the zero action plays from ``state_indices`` (their mean), per window (``full``:
    for the clip): its similarities (``windows``, ``clip``) and its sound minus the target's
    as the observation encodes them (``errors``: the first error slice; ``window_obs`` and
    ``clip_obs``: the target's encoded windows and clip). ``play``: the version's
    :meth:`~percussion_gym.envs.versions.EnvConfig.play_kwargs`."""
    runs = baselines(context, model, state_indices, **play)
    if full:
        errors = [[sound_error(r.clip_features, clip_obs, onset_max)] for r in runs]
    else:
        errors = [[sound_error(w.features, window_obs[k], onset_max) for k, w in enumerate(r.windows)] for r in runs]
    return {
        "windows": np.nan_to_num(np.mean([[w.similarity for w in r.windows] for r in runs], axis=0)),
        "clip": float(np.nan_to_num(np.mean([r.clip_similarity for r in runs]))),
        "errors": list(np.mean(errors, axis=0)),
    }
