"""Every env version's settings in one place: a frozen :class:`EnvConfig` per version,
each written as the changes from the next one (Gymnasium's Version History lists why;
the measured numbers are in docs/results/refinement.md).

:class:`~percussion_gym.envs.caxixi_refine.CaxixiRefineEnv`'s defaults are the newest
version's; an older id passes what differs as kwargs (``gymnasium.spec(id).kwargs``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

# (this module is imported on ``import percussion_gym`` to register the ids: numpy only)

TRACKINGS = ("pd", "feedforward")
CALIBRATION_MODELS = ("plain", "grain")


@dataclass(frozen=True)
class EnvConfig:
    """The settings that define an env version (the env's kwargs other than ``demo``,
    ``mode`` and ``render_mode``; see the env's docstring for each)."""

    window_s: float = 1.0
    dofs: str = "all"
    # (m, rad) per unit action: v7's smooth bumps reach what v6's limit stage took away
    # from tilt (p95 12 mm, 38 mrad; docs/results/reach.md). v2-v6: v1's 2 mm / 0.01 rad at
    # 0.05 s spacing, scaled by the spacing squared (0.5 mm, 2.5 mrad per inducing point)
    action_scale: tuple[float, float] = (0.004, 0.016)
    # smooth bumps per window that the action weighs (envs.task.smooth_basis, a partition
    # of unity over the window's inducing points); None (v0-v6): one value per point
    action_basis: int | None = 10
    n_seeds: int = 6  # simulated seeds in the caxixi (sim.scene.DEFAULT_N_SEEDS)
    n_seed_states: int = 8
    target_seed: int = 0
    limit_weight: float = 0.1
    unreachable_weight: float = 0.5
    action_weight: float = 0.01
    # s of the previous window's impacts ringing into each window's audio, so that their
    # resonance (time constants up to ~1.5 ms, audible for ~10 ms) goes on as in the
    # one-piece target render; at 0 (v0) a window without an impact starts with silence
    lead_in_s: float = 0.05
    observe_errors: bool = True
    # the limit stage's acceleration limits, x ur3.PLAYING_ACCEL_LIMIT_RAD_S2
    accel_limit_scale: float = 1.5
    inducing_dt_s: float = 0.025  # s, the robot's GP (Matérn 5/2): the target's fit
    # the GP that estimates the human's motion for the target (audio.render.TARGET_FIT_MATERN)
    target_kernel: str = "matern52"
    target_inducing_dt_s: float = 0.025
    # the windows' rhythm term compares onsets at the same instants (v2: best lag within
    # +-50 ms per window, which PPO used to align each window on its own)
    window_rhythm_lag_s: float = 0.0
    seed_states: str = "train"
    baseline: str = "reference"
    n_reference_states: int = 8  # fixed train states whose mean zero-action sound the observation reports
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
    # how a recorded target's calibration="fit" is fitted (audio.target.TargetSound.from_recording):
    # "grain" (v9) the many-particle grain, the microphone and room (audio.instrument.fit_sound),
    # which reaches real shakers within 2 dB; "plain" (v0-v8) the resonances' scales alone,
    # 13-26 dB off the real recordings (docs/results/real_sound.md). Simulated targets do not use it.
    calibration_model: str = "grain"

    def changes_from(self, other: EnvConfig) -> dict:
        """The settings that differ from ``other``'s, as env kwargs."""
        mine, theirs = asdict(self), asdict(other)
        return {name: value for name, value in mine.items() if value != theirs[name]}

    def context_kwargs(self) -> dict:
        """The :func:`~percussion_gym.envs.performance.demo_context` arguments of this
        version (the target's fit and renders, the robot's GP spacing, the windows): the
        one place ``listen``, ``demo`` and ``refine`` take the env's sound settings from."""
        from percussion_gym.audio.render import TargetFit

        return {"window_s": self.window_s, "inducing_dt_s": self.inducing_dt_s,
                "target_fit": TargetFit(self.target_kernel, self.target_inducing_dt_s, self.gp_prior_weight),
                "robot_prior_weight": self.gp_prior_weight,
                "window_rhythm_lag_s": self.window_rhythm_lag_s, "n_target_renders": self.n_target_renders,
                "n_seeds": self.n_seeds, "target_seed": self.target_seed, "placement": self.placement,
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
                "calibration_model": self.calibration_model}

    def robot_model(self):
        """The MuJoCo UR3 scene of this version: its seeds, the caxixi on the flange by
        the mounting of its ``placement`` (:func:`percussion_gym.reproduction.placement.mounting_of`),
        and the torque feedforward motors when ``tracking`` is "feedforward"."""
        from percussion_gym.reproduction.placement import mounting_of
        from percussion_gym.sim.scene import robot_scene

        if self.tracking not in TRACKINGS:
            raise ValueError(f"tracking must be one of {TRACKINGS}, got {self.tracking!r}")
        feedforward = self.tracking == "feedforward"
        if self.placement == "default":
            return robot_scene(n_seeds=self.n_seeds, feedforward=feedforward)
        return robot_scene(n_seeds=self.n_seeds, tool=mounting_of(self.placement).tool, feedforward=feedforward)

    @property
    def accel_limits_rad_s2(self) -> np.ndarray:
        """The limit stage's joint acceleration limits (6,), rad/s²."""
        from percussion_gym.robot import ur3

        return self.accel_limit_scale * np.asarray(ur3.PLAYING_ACCEL_LIMIT_RAD_S2)


# v9: a recorded target's calibration fits the grain, microphone and room model (the plain
# model could not reach a real shaker's spectrum); simulated targets as in v8
V9 = EnvConfig()
# v8: the simulated UR3 feeds the program's inverse dynamics forward (the PD alone lagged
# the strokes' reversals: on samba that was the whole gap to the ceiling)
V8 = replace(V9, calibration_model="plain")
# v7: the performer's frame and the caxixi's mounting chosen by what the limit stage would
# cut, windows joined within the limits (a QP from the played state)
V7 = replace(V8, tracking="pd")
# v6: both GPs bridge occlusion gaps with a 100x stronger prior ridge (v5's let the
# human's fitted motion swing through long gaps, and the target's seeds out of the basket)
V6 = replace(V7, placement="default", join="hermite", dofs="position", action_scale=(0.0005, 0.0025), action_basis=None)
# v5: fresh seed states from the train/test splits, the observation's zero-action error
# from fixed reference states, the target the mean of 8 renders
V5 = replace(V6, gp_prior_weight=1e-6)
# v4: a pool of n_seed_states train states; the zero action's error (and info's
# baseline) from the episode's own state; the target one render
V4 = replace(V5, seed_states="pool", baseline="state", n_target_renders=1)
# v3: the limit stage at the playing acceleration limits themselves (v4: 1.5x)
V3 = replace(V4, accel_limit_scale=1.0)
# v2: each window's rhythm term searched lags within +-50 ms
V2 = replace(V3, window_rhythm_lag_s=0.05)
# v1: the robot's GP every 0.05 s, the target's motion from the SE fit at 1/30 s, 2 mm actions
V1 = replace(V2, inducing_dt_s=0.05, target_kernel="se", target_inducing_dt_s=1.0 / 30.0, action_scale=(0.002, 0.01))
# v0: no lead-in, no error slices in the observation, 1 cm actions
V0 = replace(V1, lead_in_s=0.0, observe_errors=False, action_scale=(0.01, 0.05))

VERSIONS: dict[int, EnvConfig] = {0: V0, 1: V1, 2: V2, 3: V3, 4: V4, 5: V5, 6: V6, 7: V7, 8: V8, 9: V9}
LATEST = max(VERSIONS)
