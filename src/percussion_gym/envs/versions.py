"""Every env version's settings in one place: a frozen :class:`EnvConfig`, the one list
of the settings, each field documented beside it and checked when a config is made; and
one entry per version, written as the changes from the next one, with why it changed
(the Version History: above each entry, what that version brought; measured numbers in docs/results/refinement.md and
refinement_history.md).

:class:`~percussion_gym.envs.caxixi_refine.CaxixiRefineEnv` is built from a config
(``CaxixiRefineEnv(config=V7)``, default the newest), and any field can be overridden by
name (``CaxixiRefineEnv(window_s=2.0)``). The registered ids, the suite ids and the
hyperparameters' lookup are generated from :data:`VERSIONS` (:mod:`percussion_gym.envs`):
a new version is one entry here, its test and its CHANGELOG line.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from percussion_gym.envs.seed_states import SPLITS
from percussion_gym.envs.task import DOFS
from percussion_gym.errors import PercussionGymError
from percussion_gym.sim.controller import RANDOMIZED, RANDOMIZED_POOL, parse_controller

# (this module is imported on ``import percussion_gym`` to register the ids: numpy only, as
# are the modules it imports.
# The two choices owned by heavier modules are copied here, and tests/envs/test_versions.py
# keeps them equal to their owners': reproduction.placement.PLACEMENTS, trajectory.kernels.KERNELS)
PLACEMENTS = ("default", "optimised")
TARGET_KERNELS = ("se", "matern52")
TRACKINGS = ("pd", "feedforward")
CALIBRATION_MODELS = ("plain", "grain")
JOINS = ("hermite", "qp")
BASELINES = ("reference", "state")


def _is_integer(value) -> bool:
    """An int or numpy integer, not a bool (which Python counts as an int)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and np.isfinite(value)


@dataclass(frozen=True)
class EnvConfig:
    """The settings that define an env version: every argument of the env other than
    ``demo``, ``mode``, ``render_mode`` and a recorded target's (``target_audio``,
    ``audio_offset_s``, ``calibration``). A bad value raises ``ValueError`` naming it."""

    # s of music per window (one window-mode step)
    window_s: float = 1.0
    # which inducing-value dofs the action moves: "all" (v7), "position" (x y z; v0-v6) or
    # "orientation" (rotation vector)
    dofs: str = "all"
    # (m, rad) per unit action: v7's smooth bumps reach what v6's limit stage took away
    # from tilt (p95 12 mm, 38 mrad; docs/results/reach.md). v2-v6: v1's 2 mm / 0.01 rad at
    # 0.05 s spacing, scaled by the spacing squared (0.5 mm, 2.5 mrad per inducing point)
    action_scale: tuple[float, float] = (0.004, 0.016)
    # smooth bumps per window that the action weighs (envs.task.smooth_basis, clamped cubic
    # B-splines over the window's inducing points, a partition of unity; full mode K per
    # window of the piece); None (v0-v6): one value per inducing point
    action_basis: int | None = 10
    n_seeds: int = 6  # simulated seeds in the caxixi (sim.scene.DEFAULT_N_SEEDS)
    # the pool of train states of seed_states="pool" (ids 0 ... n-1)
    n_seed_states: int = 8
    # which draw of the target's renders (seed of their states); a list is a pool, one drawn
    # with np_random at every reset, to train against several draws rather than one's chaos
    target_seed: int | tuple[int, ...] = 0
    limit_weight: float = 0.1  # reward: x the RMS change the limit stage made (rad, capped at 1)
    unreachable_weight: float = 0.5  # reward: x the fraction of unreachable samples
    action_weight: float = 0.01  # reward: x mean(a²) of the perturbation the action makes
    # s of the previous window's impacts ringing into each window's audio, so that their
    # resonance (time constants up to ~1.5 ms, audible for ~10 ms) goes on as in the
    # one-piece target render; at 0 (v0) a window without an impact starts with silence
    lead_in_s: float = 0.05
    observe_errors: bool = True  # the observation's two error slices (v0: none)
    # the observation's "controller" slice (v11): per joint, the episode's controller as its
    # response (sim.controller.controller_features); v0-v10 observe none
    observe_controller: bool = False
    # the limit stage's acceleration limits, x ur3.PLAYING_ACCEL_LIMIT_RAD_S2 (a 2x margin
    # below the torque-limited acceleration of each joint alone in our MuJoCo UR3; at 1.5x no
    # joint reaches its torque limit on samba or eighths, docs/results/torque_headroom.md)
    accel_limit_scale: float = 1.5
    inducing_dt_s: float = 0.025  # s between the robot GP's (Matérn 5/2) inducing values
    # the GP that estimates the human's motion for the target (audio.render.TARGET_FIT_MATERN):
    # by default the robot's own fit, so that the gap is what the robot loses
    target_kernel: str = "matern52"
    target_inducing_dt_s: float = 0.025
    # the windows' rhythm term compares onsets at lags within +-this (v3+: 0, the same
    # instants; v2: best lag within +-50 ms per window, which PPO used to align each window on its own)
    window_rhythm_lag_s: float = 0.0
    # where a reset's seed state is drawn from (envs.seed_states): "train" ids for training
    # and searches, "test" for evaluation, "pool" (v0-v4) one of n_seed_states train ids
    seed_states: str = "train"
    # the zero action's error and score in the observation and info: "reference", the mean
    # over n_reference_states fixed train states (once per demonstration); "state", the
    # episode's own state (one more simulated episode per new state, about half the steps/s)
    baseline: str = "reference"
    n_reference_states: int = 8
    # the target is the mean of this many renders of the human's motion (v0-v4: one
    # render, one chaotic sample, which a policy learned to match)
    n_target_renders: int = 8
    # λ of both GPs' prior ridge (the robot's and the target's, trajectory.gp.GAP_PRIOR_WEIGHT):
    # it bridges occlusion gaps; v0-v5's 1e-6 let a long gap swing by up to 27 cm
    gp_prior_weight: float = 1e-4
    # where the performer's frame sits and how the caxixi is mounted (reproduction.placement):
    # "optimised" (v7) chooses both by what the limit stage would cut; "default" (v0-v6)
    # the fixed shoulder at (0, 0, 0.35) m and the handle on the flange's axis
    placement: str = "optimised"
    # how a window joins the joints already played: "qp" (v7) re-solves the limit QP from
    # the played position and speed, so that the whole program meets the limits; "hermite"
    # (v0-v6) blends the window's own solution in over 0.1 s, which can break them
    join: str = "qp"
    # how the simulated UR3 follows the program: "feedforward" (v8) adds the reference's
    # inverse dynamics to the PD servo (sim.feedforward), "pd" (v0-v7) the PD alone, whose
    # 11-32 Hz loop rounded off the strokes' reversals (docs/results/reach.md)
    tracking: str = "feedforward"
    # how a recorded target's calibration="fit" is fitted (audio.recorded_target):
    # "grain" (v9) the many-particle grain, the microphone and room (audio.grain_fit.fit_sound),
    # which reaches real shakers within 2 dB; "plain" (v0-v8) the resonances' scales alone,
    # 13-26 dB off the real recordings (docs/results/real_sound.md). Simulated targets do not use it.
    calibration_model: str = "grain"
    # the UR controller the program meets (sim.controller): "ideal" (v0-v9) the joints follow
    # the program exactly; "servoj:RATE:LOOKAHEAD:GAIN", a dict or a JSON file: the servoj model
    # plays the program as the exported URScript streams it, and the arm follows that motion;
    # "randomized": each episode draws one of sim.controller.RANDOMIZED_POOL (its region held out)
    controller: str | dict = "ideal"
    # with a servoj controller, six more action numbers per window: per joint, a · this is the
    # share of the controller model's inversion (sim.inversion) in the command sent (0 the
    # program itself, 1 the inversion's command); None (v0-v9): the action moves the inducing values alone
    inversion_scale: float | None = None

    def __post_init__(self) -> None:
        for name, low, high in (("window_s", 0.0, None), ("limit_weight", None, None),
                                ("unreachable_weight", None, None), ("action_weight", None, None),
                                ("accel_limit_scale", 0.0, None), ("target_inducing_dt_s", 0.0, None)):
            _check_number(name, getattr(self, name), low, high)
        _check_number("lead_in_s", self.lead_in_s, 0.0, None, low_open=False)
        _check_number("gp_prior_weight", self.gp_prior_weight, 0.0, None, low_open=False)
        _check_number("inducing_dt_s", self.inducing_dt_s, 0.0, self.window_s, units="window_s")
        _check_number("window_rhythm_lag_s", self.window_rhythm_lag_s, 0.0, self.window_s, low_open=False,
                      high_open=True, units="window_s")
        for name in ("n_seeds", "n_seed_states", "n_reference_states", "n_target_renders"):
            value = getattr(self, name)
            if not _is_integer(value) or value < (0 if name == "n_seeds" else 1):
                raise ValueError(f"{name} must be an integer >= {0 if name == 'n_seeds' else 1}, got {value!r}")
        for name, choices in (("dofs", tuple(DOFS)), ("target_kernel", TARGET_KERNELS), ("seed_states", SPLITS),
                              ("baseline", BASELINES), ("placement", PLACEMENTS), ("join", JOINS),
                              ("tracking", TRACKINGS), ("calibration_model", CALIBRATION_MODELS)):
            if getattr(self, name) not in choices:
                raise ValueError(f"{name} must be one of {choices}, got {getattr(self, name)!r}")
        scale = np.broadcast_to(np.asarray(self.action_scale, dtype=np.float64), (2,)) \
            if np.size(self.action_scale) in (1, 2) else None
        if scale is None or not np.all(np.isfinite(scale)) or np.any(scale < 0):
            raise ValueError(f"action_scale must be (m, rad) >= 0, got {self.action_scale!r}")
        if self.action_basis is not None and (not _is_integer(self.action_basis) or self.action_basis < 2):
            raise ValueError(f"action_basis must be None or an integer >= 2, got {self.action_basis!r}")
        target_seeds(self.target_seed)
        try:
            parse_controller(RANDOMIZED_POOL[0] if self.controller == RANDOMIZED else self.controller)
        except PercussionGymError as exc:
            raise ValueError(f"controller: {exc}") from None
        if self.inversion_scale is not None:
            _check_number("inversion_scale", self.inversion_scale, 0.0, None)
            if self.action_basis is None:
                raise ValueError("inversion_scale needs an action_basis (the action's blocks are per window)")
            if self.controller == "ideal":
                raise ValueError("inversion_scale needs a servoj controller (the ideal controller has nothing to invert)")
        for name in ("observe_errors", "observe_controller"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")

    @classmethod
    def setting_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def with_settings(self, **settings) -> EnvConfig:
        """This config with ``settings`` (field name -> value) changed; an unknown name
        raises ``TypeError`` listing the settings."""
        unknown = sorted(set(settings) - set(self.setting_names()))
        if unknown:
            raise TypeError(f"unknown env setting(s) {unknown}; the settings are {list(self.setting_names())}")
        return replace(self, **settings) if settings else self

    def changes_from(self, other: EnvConfig) -> dict:
        """The settings that differ from ``other``'s, as env kwargs."""
        mine, theirs = asdict(self), asdict(other)
        return {name: value for name, value in mine.items() if value != theirs[name]}

    def play_kwargs(self) -> dict:
        """How a performance plays (:class:`~percussion_gym.envs.performance.Performance`,
        :func:`~percussion_gym.envs.performance.baselines`): the lead-in, the limits, the joins."""
        return {"lead_in_s": self.lead_in_s, "accel_limit_scale": self.accel_limit_scale, "join": self.join,
                "controller": self.controller}

    def target_fit(self):
        """The :class:`~percussion_gym.audio.render.TargetFit` of the target's motion."""
        from percussion_gym.audio.render import TargetFit

        return TargetFit(self.target_kernel, self.target_inducing_dt_s, self.gp_prior_weight)

    def context_kwargs(self) -> dict:
        """The :func:`~percussion_gym.envs.performance.demo_context` arguments of this
        version (the target's fit and renders, the robot's GP spacing, the windows): the
        one place the env, ``listen``, ``demo`` and ``refine`` take the sound settings from
        (``target_seed``: the first draw of a pool)."""
        return {"window_s": self.window_s, "inducing_dt_s": self.inducing_dt_s,
                "target_fit": self.target_fit(),
                "robot_prior_weight": self.gp_prior_weight,
                "window_rhythm_lag_s": self.window_rhythm_lag_s, "n_target_renders": self.n_target_renders,
                "n_seeds": self.n_seeds, "target_seed": target_seeds(self.target_seed)[0], "placement": self.placement,
                "accel_limits_rad_s2": tuple(float(a) for a in self.accel_limits_rad_s2),
                "calibration_model": self.calibration_model}

    def reproduction_config(self):
        """The whole-piece :class:`~percussion_gym.reproduction.ReproductionConfig` with this
        version's robot GP (Matérn 5/2 at ``inducing_dt_s``) and limits (``accel_limit_scale``)."""
        from percussion_gym.reproduction import SOUND_BASELINE

        return replace(SOUND_BASELINE, inducing_dt_s=self.inducing_dt_s, prior_weight=self.gp_prior_weight,
                       accel_limit_rad_s2=tuple(float(a) for a in self.accel_limits_rad_s2),
                       placement_search=self.placement)

    def describe(self) -> dict:
        """The sound settings as a report names them (``listen``, ``demo``, ``refine``)."""
        return {"target_fit": {"kernel": self.target_kernel, "inducing_dt_s": self.target_inducing_dt_s,
                               "prior_weight": self.gp_prior_weight},
                "target_renders": self.n_target_renders,
                "robot_gp": {"kernel": "matern52", "inducing_dt_s": self.inducing_dt_s, "prior_weight": self.gp_prior_weight},
                "accel_limits_rad_s2": [float(a) for a in self.accel_limits_rad_s2],
                "accel_limit_scale": self.accel_limit_scale, "window_s": self.window_s, "n_seeds": self.n_seeds,
                "placement": self.placement, "join": self.join, "tracking": self.tracking,
                "calibration_model": self.calibration_model,
                **({} if self.controller == "ideal" else {"controller": controller_name(self.controller)})}

    def robot_model(self):
        """The MuJoCo UR3 scene of this version: its seeds, the caxixi on the flange by
        the mounting of its ``placement`` (:func:`percussion_gym.reproduction.placement.mounting_of`),
        and the torque feedforward motors when ``tracking`` is "feedforward"."""
        from percussion_gym.reproduction.placement import mounting_of
        from percussion_gym.sim.scene import robot_scene

        feedforward = self.tracking == "feedforward"
        if self.placement == "default":
            return robot_scene(n_seeds=self.n_seeds, feedforward=feedforward)
        return robot_scene(n_seeds=self.n_seeds, tool=mounting_of(self.placement).tool, feedforward=feedforward)

    @property
    def accel_limits_rad_s2(self) -> np.ndarray:
        """The limit stage's joint acceleration limits (6,), rad/s²."""
        from percussion_gym.robot import ur3

        return self.accel_limit_scale * np.asarray(ur3.PLAYING_ACCEL_LIMIT_RAD_S2)


def controller_name(spec) -> str:
    """The controller's name as reports give it ("ideal", "servoj:125:0.1:300", "randomized", ...)."""
    if spec == RANDOMIZED:
        return RANDOMIZED
    params = parse_controller(spec)
    return "ideal" if params is None else params.name()


def target_seeds(target_seed) -> list[int]:
    """``target_seed`` (one draw, or a non-empty list: a pool drawn from per episode) as a list of ints >= 0."""
    pool = isinstance(target_seed, (list, tuple))
    choices = list(target_seed) if pool else [target_seed]
    if not choices:
        raise ValueError("target_seed must be an integer >= 0 or a non-empty list of them, got []")
    for k, value in enumerate(choices):
        if not _is_integer(value) or value < 0:
            raise ValueError(f"target_seed{f'[{k}]' if pool else ''} must be an integer >= 0, got {value!r}")
    if len({int(v) for v in choices}) < len(choices):
        raise ValueError(f"target_seed lists a draw twice: {list(choices)!r}")
    return [int(v) for v in choices]


def _check_number(name: str, value, low: float | None, high: float | None, *, low_open: bool = True,
                  high_open: bool = False, units: str | None = None) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number within (low, high] (brackets by the flags)."""
    inside = _is_number(value)
    if inside and low is not None:
        inside = value > low if low_open else value >= low
    if inside and high is not None:
        inside = value < high if high_open else value <= high
    if inside:
        return
    if low is not None and high is not None:
        edge = f"{units} = {high}" if units else high
        where = f"in {'(' if low_open else '['}{low}, {edge}{')' if high_open else ']'}"
    elif low is not None:
        where = f"{'>' if low_open else '>='} {low}"
    else:
        where = "finite"
    raise ValueError(f"{name} must be a number {where}, got {value!r}")


# The Version History: each version as the changes from the next, newest first, with why.
VERSIONS: dict[int, EnvConfig] = {}

# v10: the program meets the UR controller it runs on: the exported URScript streams servoj at
# 125 Hz with lookahead 0.05 s and gain 1000, and the servoj model (sim.controller) plays it so
# (controller; v9 "ideal", the joints followed the program exactly). Under that controller the
# demo's programs keep about a third of their sound (docs/results/controller.md). The action
# gets six numbers per window: each joint's share of the model's inversion in the command
# (inversion_scale; sim.inversion), so that a refinement can lead and amplify the strokes as
# the controller needs; the observation is v9's.
# v11: the observation tells the episode's controller (observe_controller; v10 none): per joint
# its low-frequency delay and its response's gain and phase lag at 2 and 4 Hz, 30 more numbers.
# The share of the inversion that sounds best depends on the controller: on the built-ins
# (performer 1000, train seed states) share 1 is best under the export default, where 1.1
# loses 0.06-0.15 of window similarity, and 1.1-1.3 gains 0.05-0.18 under 0.1 s / 300
# (docs/results/generalist.md); under controller="randomized" a policy could not tell which
# it plays. A user has the response from robot-calibrate's file.
VERSIONS[11] = EnvConfig(controller="servoj:125:0.05:1000", inversion_scale=1.5, observe_controller=True)
VERSIONS[10] = replace(VERSIONS[11], observe_controller=False)
# v9: a recorded target's fitted calibration (calibration="fit") fits the grain, microphone
# and room model of audio.grain_fit to the recording (calibration_model="grain"; v8
# "plain": the resonances' frequency and ring scales, surface gains and noise share of
# audio.plain_fit). On real shaker recordings the plain model stays 13-26 dB off the
# long-term spectrum, the grain model comes within 2 dB, with the real texture
# (docs/results/real_sound.md). A simulated target is heard exactly as in v8.
VERSIONS[9] = replace(VERSIONS[10], controller="ideal", inversion_scale=None)
# v8: the simulated UR3 feeds the program's inverse dynamics forward (tracking="feedforward";
# v7 "pd"): six torque motors beside the PD servos carry M(q) qdd + c(q, qd) + b qd of the
# joint reference (sim.feedforward). With the PD alone (an 11-32 Hz loop) the caxixi left
# the commanded path by 0.4-0.5 mm RMS and lost half its peak acceleration at the
# reversals, where the seeds' impacts are made: on v7 that lag was nearly all of the gap
# between the zero action and the ceiling. The torque limits hold as before (the joints'
# actuatorfrcrange clamps the sum). Measured: docs/results/reach.md.
VERSIONS[8] = replace(VERSIONS[9], calibration_model="plain")
# v7: a robot set up to carry the performer's fastest motion, and an env that plays only
# what a UR3 may play. The performer's frame is placed in the UR3's workspace (a shift and a
# turn about the vertical, per demonstration) and the caxixi mounted on the flange by one
# adapter (reproduction.placement.OPTIMISED_MOUNTING, chosen once over the built-ins and
# train performers), both by what the limit stage would cut (placement="optimised"; v6
# "default"); the instrument's motion relative to gravity, and so the target, is unchanged.
# Each window's limit QP starts from the joints and speed already played (join="qp"; v6
# "hermite", a C1 blend that could break the limits), so every program the env plays meets
# the speed and acceleration limits. The action weighs action_basis = 10 smooth bumps per
# window of all six dofs (60 numbers; full mode 10 per window), action_scale (4 mm, 16 mrad)
# per unit (v6: 120 numbers, 0.5 mm per inducing point, positions only). Measured:
# docs/results/reach.md.
VERSIONS[7] = replace(VERSIONS[8], tracking="pd")
# v6: both GPs (the robot's, the target's) bridge occlusion gaps with a 100x stronger prior
# ridge (gp_prior_weight 1e-4; v5 1e-6). In v5 a gap longer than about two lengthscales was
# nearly unconstrained: the fitted motion swung by up to 27 cm at up to 1,150 m/s² through
# it, and the target's seeds left the basket (4 of 33 suite and built-in performances);
# v6's fits are closer to the built-ins' true motion on every take measured
# (docs/results/gp_gaps.md).
VERSIONS[6] = replace(VERSIONS[7], placement="default", join="hermite", dofs="position",
                      action_scale=(0.0005, 0.0025), action_basis=None)
# v5: a fresh seed state every episode from the "train" or "test" split (v4: a pool of 8
# train states); the observation's zero-action error and info["baseline_similarity"] from
# fixed reference states (baseline="reference"), so that the observation does not tell the
# state; the target the mean of 8 renders (n_target_renders; v4: one render, a single
# chaotic sample a policy could fit). In all versions since: an unstable simulation
# terminates the episode, the full-mode ids end with truncated=False, a similarity term
# whose ceiling is not above chance scores 0 for a sound below chance, and a baseline is
# recomputed when the model changes.
VERSIONS[5] = replace(VERSIONS[6], gp_prior_weight=1e-6)
# v4: the limit stage allows 1.5x the playing acceleration limits (accel_limit_scale; v3:
# 1.0); info reports max_torque_ratio and torque_saturated_fraction (all versions).
VERSIONS[4] = replace(VERSIONS[5], seed_states="pool", baseline="state", n_target_renders=1)
# v3: a window's rhythm term compares the onsets at lag 0 (window_rhythm_lag_s; v2 searched
# +-50 ms in every window, which let a policy align each window on its own).
VERSIONS[3] = replace(VERSIONS[4], accel_limit_scale=1.0)
# v2: the robot and the target both play the Matérn 5/2 GP at 0.025 s (inducing_dt_s,
# target_kernel, target_inducing_dt_s; v1's target came from an SE fit at 1/30 s that sounds
# unlike the performer's true motion). The action doubles (60 -> 120 per window), the
# observation grows (231 -> 351); action_scale (0.002 m, 0.01 rad) -> (0.0005 m, 0.0025 rad),
# the same acceleration change per unit action at half the spacing.
VERSIONS[2] = replace(VERSIONS[3], window_rhythm_lag_s=0.05)
# v1: the error slices in the observation (169 -> 231); each window's audio includes the
# previous window's last 50 ms of impacts (lead_in_s; v0 cut their resonance at window
# starts); action_scale (0.01 m, 0.05 rad) -> (0.002 m, 0.01 rad).
VERSIONS[1] = replace(VERSIONS[2], inducing_dt_s=0.05, target_kernel="se", target_inducing_dt_s=1.0 / 30.0,
                      action_scale=(0.002, 0.01))
# v0: the initial version (no lead-in, no error slices in the observation, 1 cm actions).
VERSIONS[0] = replace(VERSIONS[1], lead_in_s=0.0, observe_errors=False, action_scale=(0.01, 0.05))

LATEST = max(VERSIONS)
NEWEST = VERSIONS[LATEST]
# the suite ids (the window env over a pool of performances, envs.suite_env): CaxixiSuite-v(k)
# draws for window env version k + 5, from v5 (the first with fresh seed states) on
SUITE_FIRST_VERSION = 5
SUITE_VERSIONS = {v - SUITE_FIRST_VERSION: v for v in VERSIONS if v >= SUITE_FIRST_VERSION}
