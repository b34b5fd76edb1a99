"""Gymnasium environment: refine the robot's shaker performance by ear."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.envs import seed_states as states
from percussion_gym.envs.performance import Performance, demo_context, recorded_target, zero_action_sound
from percussion_gym.envs.task import N_SOUND_FEATURES, TERMS, RefineTask, action_basis, encode_sound, sound_error
from percussion_gym.envs.versions import NEWEST, EnvConfig, controller_name, target_seeds
from percussion_gym.sim.controller import RANDOMIZED, RANDOMIZED_POOL, controller_features, parse_controller


class CaxixiRefineEnv(gym.Env, EzPickle):
    """
    ## Description
    A UR3 plays a caxixi (a basket shaker with seeds) along the Gaussian-process
    trajectory fitted to a human's demonstration (Matérn 5/2 kernel, inducing values
    every ``inducing_dt_s``: 0.025 s). MuJoCo simulates the seeds; their impacts become
    audio. The agent perturbs the inducing values so that the robot's sound comes closer
    to the human's (the same caxixi carried along the human's motion as the GP
    ``target_kernel`` / ``target_inducing_dt_s`` estimates it from the recording; by
    default the robot's own fit, so that the gap is what the robot loses). The paper's stages run inside the env:
    prediction → IK → joint limits (QP) → simulation → impacts → synthesis → features.

    ## Action Space
    ``Box(-1, 1, (K·D,), float32)``. Window mode: K = ``action_basis`` (v7: 10 smooth
    bumps per window), or without a basis the inducing points per window (``window_s`` /
    ``inducing_dt_s``, 40), D = 6 (``dofs="all"``, v7), 3 (``"position"``, x y z; v0-v6) or
    3 (``"orientation"``, rotation vector), ordered point-major ([p0x p0y p0z p1x ...]).
    Full mode: K per window of the piece (without a basis: every inducing point). A value a
    adds ``a · action_scale`` (m for positions, rad for rotations) to the inducing values it
    weighs. With ``inversion_scale`` (v10) each window's block ends with 6 more values, one
    per joint: ``a · inversion_scale`` is that joint's share of the controller model's
    inversion in the commands (0 the program, 1 the inversion: ``sim.inversion``), so a window
    is K·D + 6 values (v10: 66) and full mode window-major blocks of them.
    Out-of-range actions are clipped to [-1, 1]; NaN/inf raise ``ValueError``.

    ## Observation Space
    ``Box(-inf, inf, (31 + 6K + 18 + 62,), float32)`` (351 with the default K = 40;
    231 in v1, K = 20; without ``observe_errors``, as in v0: 169), for the upcoming
    window (full mode: the whole clip's target features, the first window's inducing
    values). With B = 31 + 6K:

    | slice | name | what |
    |---|---|---|
    | 0:31 | ``target_sound`` | the target window's sound (see below) |
    | 31:B | ``inducing_values`` | the inducing values minus the prior mean, K × 6 (x y z m / 0.05, rotvec rad / 0.5) |
    | B:B+6 | ``joint_angles`` | robot joint angles at the window start, rad / π |
    | B+6:B+12 | ``joint_velocities`` | robot joint velocities, rad/s / π |
    | B+12 | ``progress`` | windows played / windows |
    | B+13:B+17 | ``last_terms`` | last window's similarity terms (rhythm, tempo, timbre, loudness; 0 at reset) |
    | B+17 | ``last_similarity`` | last window's similarity |
    | B+18:B+49 | ``zero_action_error`` | the zero action's sound on the upcoming window minus the target's |
    | B+49:B+80 | ``last_error`` | the robot's error on the last window, encoded the same way (0 at reset) |
    | B+80:B+110 | ``controller`` | v11: the episode's controller, 5 per joint (below) |

    A sound is 31 numbers: the onset envelope in 20 bins (/ the clip's onset maximum),
    the long-term mel spectrum in 10 bands (dB minus its mean, / 20) and the RMS level
    ((dB + 60) / 60). The zero action's error is by ``baseline``. With ``observe_controller``
    (v11; 381 numbers) the controller this episode plays (under ``"randomized"``, the one
    drawn) is told as its response, per joint: the low-frequency delay / 0.1 s, and the gain
    and phase lag (cycles) at 2 and 4 Hz (:func:`~percussion_gym.sim.controller.controller_features`;
    the ideal controller: 0, 1, 0, 1, 0), because the best share of the inversion depends on it.
    ``env.unwrapped.observation_slices`` maps each name to its slice.

    The error slices tell what is wrong with the sound where, so that a policy can learn
    corrections that carry over to another performance.

    ## Rewards
    ``reward = similarity − limit_penalty − unreachable_penalty − action_penalty``:
    the window's (full mode: the clip's) normalised sound similarity in [0, 1] (a
    window's rhythm term compares the onsets at lags within ±``window_rhythm_lag_s``:
    0, the same instants; the clip's allows one offset within ±50 ms); minus
    ``limit_weight`` × the RMS change the limit stage made (rad, capped at 1 rad);
    ``unreachable_weight`` × the fraction of unreachable samples; ``action_weight`` ×
    mean(a²). Every term is in ``info`` (``reward_similarity``, ``reward_limit``,
    ``reward_unreachable``, ``reward_action``; they sum to the reward), with
    ``similarity``, ``terms``, ``baseline_similarity`` (the zero action's score for the
    same window, by ``baseline``; a paired gap closure plays the zero action on the same
    states, as agents/evaluate.py does) and ``ceiling_similarity`` (a third target render's
    score: the best to expect). The last step's ``info`` also scores
    the episode's audio as one clip: ``clip_similarity``, ``clip_baseline_similarity``
    and ``clip_ceiling_similarity`` (the scale of full mode, for comparing the two).
    ``max_torque_ratio`` (max |torque| / the torque limit over the step) and
    ``torque_saturated_fraction`` (the share of physics steps with a joint at its limit)
    show how hard the motors work: reported, not penalised.

    ## Starting State
    The baseline reproduction's first joints, at rest; the seeds settled from a fresh
    state id drawn with ``np_random`` from the ``seed_states`` split
    (:mod:`percussion_gym.envs.seed_states`: train and test ids never meet).
    ``reset(options={"seed_state": id})`` pins the state (an id of the split);
    ``info["seed_state"]`` names it. The seeds are chaotic: the same motion sounds
    different from every state, and a refinement is worth having only in expectation
    over states it never heard.

    ## Episode End
    Terminated after the last window (full mode: after the one step; the full-mode ids
    have no TimeLimit, so ``truncated`` stays False). An unstable simulation, escaped seeds
    (``info["sim_unstable"]``) or, with a servoj ``controller``, a command over a joint's
    speed limit (a real UR's protective stop) or an inversion the solver could not make
    (``info["controller_fault"]``) end the episode
    as a failure: terminated, similarity and ``clip_similarity`` 0. Truncated only by the TimeLimit.

    ## Arguments
    ``demo`` ("builtin:NAME", a path, or a Demonstration; a list of them: one is drawn
    with ``np_random`` at every reset, to train on several performances; they must
    give the same spaces; ``reset(options={"demo": ...})`` switches for that episode),
    ``mode`` ("window" or "full"), ``config`` (an
    :class:`~percussion_gym.envs.versions.EnvConfig`, default the newest version's),
    ``render_mode`` (None or "rgb_array"; ``metadata["render_fps"]`` is one frame per
    step: 1 / ``window_s``, full mode 1 / the piece's duration), and any setting of the
    config by name, which overrides it (``CaxixiRefineEnv(window_s=2.0)``,
    ``gymnasium.make(id, n_seeds=4)``). Every setting is documented once, beside its field
    in :mod:`percussion_gym.envs.versions`; ``env.unwrapped.config`` is the one in use.
    ``env.unwrapped.context.placement_report`` says how the placement was chosen.

    A recording of the performance as the target (any id takes it): ``target_audio`` (a
    WAV / FLAC / OGG / MP3 file), ``audio_offset_s`` (audio time − motion time of the same
    event; None: estimated from the onsets) and ``calibration`` ("fit", the synthesis fitted
    to the recording; a :class:`~percussion_gym.audio.sound_calibration.SoundCalibration`
    JSON; "none"): how it is aligned, checked, calibrated and scored, and which takes are
    refused, is :mod:`percussion_gym.audio.recorded_target`'s. A window (or, with the
    offset given, the clip) with no defined term counts 0 in the reward, ``info``'s
    similarities and the observation, with ``info["similarity_undefined"]`` True (the key
    is there with a recorded target only).

    ## Version History
    One entry per version in :mod:`percussion_gym.envs.versions`, each with what that
    version changed and why (v11: the observation tells the controller; v10: the servoj
    controller and the inversion's shares; v9: a recorded target's calibration fits the grain model;
    v8: the torque feedforward; v7: the optimised placement, QP joins and smooth-bump
    actions; v0-v6 before); measured results: docs/results/refinement.md and
    refinement_history.md.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, demo: str | Demonstration | list = "builtin:samba", mode: str = "window",
                 config: EnvConfig | None = None, render_mode: str | None = None, target_audio: str | None = None,
                 audio_offset_s: float | None = None, calibration: str | None = "fit", **settings):
        config = (NEWEST if config is None else config).with_settings(**settings)  # ValueError / TypeError: named
        EzPickle.__init__(self, demo=demo, mode=mode, config=config, render_mode=render_mode, target_audio=target_audio,
                          audio_offset_s=audio_offset_s, calibration=calibration)
        if mode not in ("window", "full"):
            raise ValueError(f"mode must be 'window' or 'full', got {mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if target_audio is not None and isinstance(demo, (list, tuple)) and len(demo) > 1:
            raise ValueError("target_audio is the recording of one performance: give one demo, not a list")
        self.config, self.mode, self.render_mode = config, mode, render_mode
        self.task = RefineTask(dofs=config.dofs, action_scale=config.action_scale, limit_weight=config.limit_weight,
                               unreachable_weight=config.unreachable_weight, action_weight=config.action_weight,
                               observe_errors=config.observe_errors, observe_controller=config.observe_controller)
        self._target_choices = target_seeds(config.target_seed)
        self.target_seed = self._target_choices[0]
        self._recording = recorded_target(target_audio, audio_offset_s, calibration)  # AudioError: a ValueError
        self.model = config.robot_model()
        self._renderer = None
        self.last_audio = np.zeros(0, dtype=np.float32)
        self.last_window_similarities = np.zeros(0)
        self._demo_choices = list(demo) if isinstance(demo, (list, tuple)) else [demo]
        if not self._demo_choices:
            raise ValueError("demo must be a demonstration or a non-empty list of them")
        self._loaded: dict[str, Demonstration] = {}
        self._prepared: dict[tuple[int, int], dict[str, Any]] = {}  # (demo choice, target draw) -> _prepare's
        self._default = self._prepare(self._demo_choices[0])
        self._prepared[(0, self.target_seed)] = self._default
        self._apply(self._default)
        self._performance: Performance | None = None

    # ------------------------------------------------------------ setup
    def _prepare(self, demo, target_seed: int | None = None) -> dict[str, Any]:
        """Everything a demonstration (heard against the target draw ``target_seed``,
        default the first) sets in the env (context, spaces, target slices), without
        changing the env: a demo that fails or does not fit raises and leaves it as it was."""
        from percussion_gym.demo.loading import load_demonstration

        if not isinstance(demo, Demonstration):
            if str(demo) not in self._loaded:
                self._loaded[str(demo)] = load_demonstration(demo)
            demo = self._loaded[str(demo)]
        target_seed = self.target_seed if target_seed is None else target_seed
        context = demo_context(demo, **{**self.config.context_kwargs(), "target_seed": target_seed}, **self._recording)
        per_step = context.gp.inducing_times_.size if self.mode == "full" else context.per_window
        basis = None
        if self.config.action_basis is not None:
            basis = action_basis(self.config.action_basis, context.per_window, context.window_inducing,
                                 context.gp.inducing_times_.size, full=self.mode == "full")
        shape = self.task.action_shape(per_step if basis is None else basis.shape[1])
        if self.config.inversion_scale is not None:  # + per window, the joints' shares of the inversion
            shape = (shape[0] + 6 * (context.n_windows if self.mode == "full" else 1),)
        if getattr(self, "action_space", None) is not None and self.action_space.shape != shape:
            raise ValueError(f"demo {demo.name!r} needs actions of shape {shape}, this env has {self.action_space.shape}")
        n_obs = self.task.n_obs(context.per_window)
        if getattr(self, "observation_space", None) is not None and self.observation_space.shape != (n_obs,):
            raise ValueError(f"demo {demo.name!r} needs observations of shape {(n_obs,)}, "
                             f"this env has {self.observation_space.shape}")
        onset_max = max(float(context.target.features.onset.max()), 1e-9)
        return {"demo": demo, "context": context, "action_shape": shape, "n_obs": n_obs, "onset_max": onset_max,
                "target_seed": int(target_seed), "basis": basis,
                "target_obs": [encode_sound(w.features, onset_max) for w in context.target.windows],
                "whole_obs": encode_sound(context.target.features, onset_max)}

    def _apply(self, prepared: dict[str, Any]) -> None:
        """Switch the env to ``prepared`` (assignments only: nothing here can fail halfway)."""
        self.demo, self.context = prepared["demo"], prepared["context"]
        self.episode_target_seed = prepared["target_seed"]  # the target draw this episode is heard against
        self.action_space = spaces.Box(-1.0, 1.0, prepared["action_shape"], dtype=np.float32)
        self._basis = prepared["basis"]  # (points, action_basis) or None: one action per inducing point
        self.observation_space = spaces.Box(-np.inf, np.inf, (prepared["n_obs"],), dtype=np.float32)
        self._onset_max = prepared["onset_max"]
        self._target_obs, self._whole_obs = prepared["target_obs"], prepared["whole_obs"]
        # one step plays window_s of music (full mode: the whole piece): a video of the
        # rendered frames at this rate runs in real time
        step_s = self.context.target.duration_s if self.mode == "full" else self.config.window_s
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / step_s}

    @property
    def observation_slices(self) -> dict[str, slice]:
        """Name -> slice of the observation (the table in the class docstring)."""
        return self.task.slices(self.context.per_window)

    def played_program(self):
        """The robot program the finished episode played (:func:`percussion_gym.envs.program.program_of`):
        the joints as simulated, window joins included, and the inducing values they came from."""
        from percussion_gym.envs.program import program_of

        if self._performance is None:
            raise RuntimeError("call reset() and play an episode before played_program()")
        return program_of(self._performance, self._gamma)

    @property
    def n_steps(self) -> int:
        return 1 if self.mode == "full" else self.context.n_windows

    @property
    def n_windows(self) -> int:
        """The windows of the demonstration (a full-mode step plays them all)."""
        return self.context.n_windows

    # ------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """``options``: ``{"demo": ...}`` plays another demonstration for this episode
        only (it must give the same spaces); ``{"seed_state": id}`` pins the seeds'
        starting state (an id of this env's ``seed_states`` split). A bad option raises
        ``ValueError`` and leaves the env as it was."""
        options = dict(options or {})
        unknown = set(options) - {"demo", "seed_state"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: ['demo', 'seed_state']")
        prepared = self._prepare(options["demo"]) if "demo" in options else None
        pinned = None
        if "seed_state" in options:
            pinned = states.check_state(options["seed_state"], self.config.seed_states, self.config.n_seed_states)
        super().reset(seed=seed)
        if prepared is None and (len(self._demo_choices) > 1 or len(self._target_choices) > 1):
            prepared = self._drawn_choice()  # one of several performances or target draws, per episode
        prepared = prepared or self._default
        drawn = states.draw_state(self.np_random, self.config.seed_states, self.config.n_seed_states)
        state_index = drawn if pinned is None else pinned
        play = self.config.play_kwargs()
        if self.config.controller == RANDOMIZED:  # this episode's controller, from the pool
            play["controller"] = RANDOMIZED_POOL[int(self.np_random.integers(len(RANDOMIZED_POOL)))]
        # built first, assigned after: an error or Ctrl-C while the baselines play leaves the env as it was
        try:
            performance = Performance(prepared["context"], self.model, state_index, **play)
            baseline = self._zero_action_baseline(prepared, state_index, play)
        except BaseException:
            self.context.seat(self.model)  # the robot back where the env's own performance plays it
            raise
        if prepared["context"] is not self.context or prepared["demo"] is not self.demo:
            self._apply(prepared)
        self.state_index, self._performance, self._baseline = state_index, performance, baseline
        self.episode_controller = controller_name(play["controller"])  # the one this episode plays
        if self.config.observe_controller:  # v11: what the observation tells of this episode's controller
            self._controller_obs = controller_features(parse_controller(play["controller"])).reshape(-1)
        self._gamma = np.array(self.context.gp.inducing_values_, dtype=np.float64)
        self._last_terms = np.zeros(5)
        self._last_error = np.zeros(N_SOUND_FEATURES)
        self.last_audio = np.zeros(0, dtype=np.float32)
        self._episode_audio: list[np.ndarray] = []
        info = {"seed_state": self.state_index, "split": self.config.seed_states,
                **({} if self.config.controller == "ideal" else {"controller": self.episode_controller}),
                "n_windows": self.n_steps, "demo": self.demo.name, "target_seed": self.episode_target_seed}
        return self._observation(), info

    def _drawn_choice(self) -> dict[str, Any]:
        """A performance and a target draw from ``np_random`` (each only when there are
        several), prepared once per pair and kept, so that a pool never rebuilds a target."""
        demo_index = int(self.np_random.integers(len(self._demo_choices))) if len(self._demo_choices) > 1 else 0
        target = self._target_choices[int(self.np_random.integers(len(self._target_choices)))] \
            if len(self._target_choices) > 1 else self.target_seed
        key = (demo_index, target)
        if key not in self._prepared:
            self._prepared[key] = self._prepare(self._demo_choices[demo_index], target)
        return self._prepared[key]

    def _zero_action_baseline(self, prepared: dict[str, Any], state_index: int, play: dict) -> dict[str, Any]:
        """The zero action's scores and sound errors (:func:`~percussion_gym.envs.performance.zero_action_sound`):
        ``baseline="state"`` on this episode's seed state, ``"reference"`` the mean over the
        fixed reference states, the same for every episode, so that the observation does not tell the state."""
        ids = [state_index] if self.config.baseline == "state" else states.reference_states(self.config.n_reference_states)
        return zero_action_sound(prepared["context"], self.model, ids, play, full=self.mode == "full",
                                 onset_max=prepared["onset_max"], window_obs=prepared["target_obs"],
                                 clip_obs=prepared["whole_obs"])

    def step(self, action):
        if self._performance is None:
            raise RuntimeError("call reset() before step()")
        a = self.task.checked_action(action, self.action_space.shape)
        inversions, share_actions = [None] * self.context.n_windows, np.zeros(0)
        if self.config.inversion_scale is not None:  # the last 6 of each window's block: the inversion's shares
            blocks = a.reshape(self.context.n_windows if self.mode == "full" else 1, -1)
            a, share_actions = blocks[:, :-6].reshape(-1), blocks[:, -6:].reshape(-1)
            shares = blocks[:, -6:] * self.config.inversion_scale
            inversions = list(shares) if self.mode == "full" else [None] * self._performance.window + [shares[0]]
        if self._basis is not None:  # basis coefficients -> one perturbation per inducing point
            a = (self._basis @ a.reshape(self._basis.shape[1], -1)).reshape(-1)
        perf = self._performance
        window = perf.window
        rows = np.arange(self._gamma.shape[0]) if self.mode == "full" else self.context.window_inducing[window]
        self.task.perturb(self._gamma, rows, a)
        gp = self.context.gp.with_values(self._gamma, keep_prior_mean=True)
        windows = range(self.context.n_windows) if self.mode == "full" else [window]
        results = []
        for i in windows:
            results.append(perf.play_window(i, gp, inversions[i]))
            if results[-1].failed:
                break
        self.last_audio = np.concatenate([r.audio for r in results])
        self._episode_audio.append(self.last_audio)
        # each played window's own similarity (0 for those a failure cut off): per-window credit for a search
        self.last_window_similarities = np.nan_to_num([0.0 if r.failed else r.similarity
                                                      for r in results] + [0.0] * (len(windows) - len(results)))
        unstable = any(r.failed for r in results)  # unstable, escaped seeds or a controller fault: the episode failed
        if self.mode == "full":
            similarity, terms = (0.0, {t: 0.0 for t in TERMS}) if unstable else self.context.target.score(self.last_audio)
            baseline = self._baseline["clip"]
            ceiling = self.context.target.ceiling_similarity
        else:
            similarity, terms = results[0].similarity, results[0].terms
            baseline = float(self._baseline["windows"][window])
            ceiling = self.context.target.windows[window].ceiling_similarity
        similarity_undefined = bool(np.isnan(similarity))  # a recorded target's, no term defined: counts 0
        similarity = 0.0 if similarity_undefined else similarity
        deviation = float(np.mean([r.limit_deviation_rad for r in results]))
        unreachable = float(np.mean([r.unreachable_fraction for r in results]))
        reward_terms = self.task.reward_terms(similarity, deviation, unreachable, np.concatenate([a, share_actions]))
        reward = float(sum(reward_terms.values()))
        self._last_terms = np.nan_to_num([terms[t] for t in TERMS] + [similarity])  # undefined terms: 0
        if self.mode == "window":
            played = results[0].features
            self._last_error = sound_error(played, self._target_obs[window], self._onset_max)
        finished = (not unstable) and perf.window >= self.context.n_windows
        terminated = finished or unstable  # an unstable simulation cannot go on: the episode failed
        info = {
            **reward_terms,
            "similarity": float(similarity),
            "terms": dict(terms),
            "baseline_similarity": float(baseline),
            "ceiling_similarity": float(np.nan_to_num(ceiling)),
            **({"similarity_undefined": similarity_undefined} if self._recording or similarity_undefined else {}),
            "window": int(window),
            "limit_deviation_rad": deviation,
            "unreachable_fraction": unreachable,
            "n_impacts": int(sum(r.n_events for r in results)),
            "max_torque_ratio": float(max(r.max_torque_ratio for r in results)),
            "torque_saturated_fraction": float(np.mean([r.torque_saturated_fraction for r in results])),
            "sim_unstable": bool(any(r.unstable or r.n_escaped_seeds for r in results)),
            **({} if self.config.controller == "ideal" else
               {"controller_fault": bool(any(r.controller_fault for r in results))}),
        }
        if terminated:  # score the episode as one clip (0 if the simulation failed)
            if unstable:
                clip = 0.0
            else:
                clip = similarity if self.mode == "full" else self.context.target.score(np.concatenate(self._episode_audio))[0]
                clip = float(np.nan_to_num(clip))
            info.update(clip_similarity=float(clip), clip_baseline_similarity=self._baseline["clip"],
                        clip_ceiling_similarity=float(np.nan_to_num(self.context.target.ceiling_similarity)))
        return self._observation(), reward, terminated, False, info

    def _observation(self) -> np.ndarray:
        perf = self._performance
        i = min(perf.window, self.context.n_windows - 1)
        rows = self.context.window_inducing[i]
        state = perf.sim.state()
        qpos = state[1 : 1 + self.model.nq]
        qvel = state[1 + self.model.nq : 1 + self.model.nq + self.model.nv]
        joints = perf.sim._qadr
        per_window = self.context.per_window
        parts = {
            "target_sound": self._whole_obs if self.mode == "full" else self._target_obs[i],
            "inducing_values": self.task.encode_inducing(self._gamma[rows] - self.context.gp.prior_mean_, per_window),
            "joint_angles": qpos[joints] / np.pi,
            "joint_velocities": qvel[joints] / np.pi,
            "progress": perf.window / self.context.n_windows,
            "last_terms": self._last_terms[:4],
            "last_similarity": self._last_terms[4],
        }
        if self.config.observe_errors:
            parts["zero_action_error"] = self._baseline["errors"][0 if self.mode == "full" else i]
            parts["last_error"] = self._last_error
        if self.config.observe_controller:
            parts["controller"] = self._controller_obs
        return self.task.observation(per_window, parts)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from percussion_gym.sim.camera import SceneCamera

        if self._renderer is None:
            self._renderer = SceneCamera(self.model)
        return self._renderer.frame(self._performance.sim.state() if self._performance else None)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
