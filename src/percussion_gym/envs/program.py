"""The robot program an episode played, and that program replayed from other seed states.

A refinement ends as a program for the real robot: the joint reference the env played,
window joins included (:class:`PlayedProgram`, taken from a finished
:class:`~percussion_gym.envs.performance.Performance`). Its joints do not depend on the
seed state (only a closed-loop policy's actions do), so the program is one fixed thing
a UR3 can play. Whether it sounds better must then be heard over the seeds' chaos:
:func:`replay` plays exactly those joints on the same scene from any seed state, with
the env's own simulation, lead-in and synthesis, and scores the clip against the target.
Replaying the zero action's program on a state gives the env's zero-action episode on
that state, sample for sample.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from percussion_gym.audio.features import audio_slice
from percussion_gym.envs.performance import Performance
from percussion_gym.errors import PercussionGymError
from percussion_gym.trajectory.gp import GPTrajectory


@dataclass(frozen=True)
class PlayedProgram:
    """A joint reference as the env played it, and the inducing values it came from."""

    t_s: np.ndarray  # (N,) the demonstration's grid, s
    q_rad: np.ndarray  # (N, 6) joint reference, rad, UR order
    qd_rad_s: np.ndarray  # (N, 6) the reference velocities the simulation was given, rad/s
    inducing_values: np.ndarray  # (M, 6) the GP's inducing values (prior mean included)
    q_start_rad: np.ndarray  # (6,) where the simulation started, at rest
    # (n_windows, 6) q and qd at each window's last sample as that window played them; the
    # sample is the next window's first, whose join gives it its own qd (and q to the ulp)
    window_end_q_rad: np.ndarray
    window_end_qd_rad_s: np.ndarray
    window_end_index: np.ndarray  # (n_windows,) the sample index of each window's last sample

    def with_joints(self, q_rad: np.ndarray) -> PlayedProgram:
        """The same program with other joints on the same grid (e.g. limited afterwards),
        velocities by central differences, no window seams."""
        q = np.asarray(q_rad, dtype=np.float64)
        if q.shape != self.q_rad.shape:
            raise PercussionGymError(f"joints of shape {self.q_rad.shape} expected, got {q.shape}")
        qd = np.gradient(q, self.t_s, axis=0)
        i = self.window_end_index
        return replace(self, q_rad=q, qd_rad_s=qd, window_end_q_rad=q[i], window_end_qd_rad_s=qd[i])

    def gp(self, fitted: GPTrajectory) -> GPTrajectory:
        """``fitted`` (the context's GP) with this program's inducing values."""
        return fitted.with_values(self.inducing_values, keep_prior_mean=True)


def program_of(performance, inducing_values: np.ndarray) -> PlayedProgram:
    """The program a finished ``performance`` played (every window, in order)."""
    n = performance.context.n_windows
    if performance.window < n:
        raise PercussionGymError(f"the performance stopped after {performance.window} of {n} windows "
                                 "(an unstable simulation?); it played no whole program")
    played = np.isfinite(performance.command_q).all(axis=1)
    last = int(np.flatnonzero(played)[-1]) + 1
    if not played[:last].all():
        raise PercussionGymError("the performance left samples unplayed inside the piece")
    index, ends_q, ends_qd = (np.array([end[k] for end in performance.window_ends]) for k in (0, 1, 2))
    return PlayedProgram(performance.t[:last].copy(), performance.command_q[:last].copy(),
                         performance.command_qd[:last].copy(), np.array(inducing_values, dtype=np.float64),
                         np.array(performance.q_start, dtype=np.float64), ends_q, ends_qd, index)


@dataclass(frozen=True)
class ProgramSound:
    """A program heard from one seed state."""

    audio: np.ndarray  # float32, the whole clip
    clip_similarity: float
    clip_terms: dict
    window_similarity: float  # mean over the windows (the env's per-step scale)
    unstable: bool
    max_torque_ratio: float
    n_events: int  # impacts heard


def _hear(performance, gp: GPTrajectory) -> ProgramSound:
    """Play every window of ``performance`` following ``gp`` (until the simulation fails),
    scored as one clip against its target (0 when the simulation went unstable)."""
    context = performance.context
    results = []
    for i in range(context.n_windows):
        results.append(performance.play_window(i, gp))
        if results[-1].failed:
            break
    unstable = any(r.failed for r in results)
    audio = np.concatenate([r.audio for r in results]).astype(np.float32)
    target = context.target
    if unstable:
        clip, terms = 0.0, {}
    else:
        clip, terms = target.score(audio_slice(audio, 0.0, target.duration_s))
    return ProgramSound(audio, float(clip), dict(terms), float(np.mean([r.similarity for r in results])),
                        bool(unstable), float(max(r.max_torque_ratio for r in results)),
                        int(sum(r.n_events for r in results)))


def play(context, model, gp: GPTrajectory, state_index: int, *, lead_in_s: float,
         accel_limit_scale: float, join: str = "hermite", controller="ideal") -> tuple[PlayedProgram | None, ProgramSound]:
    """The whole piece played from ``gp``'s inducing values as the env plays it, from seed
    state ``state_index``: the program (None if the simulation failed) and its sound."""
    performance = Performance(context, model, state_index, lead_in_s=lead_in_s, accel_limit_scale=accel_limit_scale,
                              join=join, controller=controller)
    sound = _hear(performance, gp)
    program = None if sound.unstable else program_of(performance, gp.inducing_values_)
    return program, sound


def replay(context, model, program: PlayedProgram, state_index: int, *, lead_in_s: float,
           accel_limit_scale: float, join: str = "hermite", controller="ideal") -> ProgramSound:
    """``program`` played from seed state ``state_index`` (:class:`FixedProgramPerformance`;
    ``join`` names the env's, the joints being the program's own), scored as one clip
    against the context's target (0 when the simulation went unstable)."""
    performance = FixedProgramPerformance(context, model, state_index, program, lead_in_s=lead_in_s,
                                          accel_limit_scale=accel_limit_scale, join=join, controller=controller)
    return _hear(performance, context.gp)


class FixedProgramPerformance(Performance):
    """A :class:`Performance` whose windows play a given program's joints instead of
    solving them from inducing values (the start, simulation, lead-in and synthesis
    are the parent's)."""

    def __init__(self, context, model, state_index: int, program: PlayedProgram, **kwargs):
        super().__init__(context, model, state_index, **kwargs)
        if program.t_s.size > self.t.size or not np.array_equal(program.t_s, self.t[: program.t_s.size]):
            raise PercussionGymError(f"the program's time grid ({program.t_s.size} samples) is not this "
                                     f"demonstration's ({self.t.size} samples)")
        if not np.allclose(program.q_start_rad, self.q_start):
            raise PercussionGymError("the program starts from other joints than this demonstration's baseline")
        self.program = program

    def joint_reference(self, i: int, gp):
        lo, hi = self.context.target.edges_s[i], self.context.target.edges_s[i + 1]
        w0 = int(np.searchsorted(self.t, lo - 1e-9))
        w1 = min(int(np.searchsorted(self.t, hi - 1e-9)) + 1, self.program.t_s.size)
        q, qd = self.program.q_rad[w0:w1].copy(), self.program.qd_rad_s[w0:w1].copy()
        q[-1], qd[-1] = self.program.window_end_q_rad[i], self.program.window_end_qd_rad_s[i]
        return self.t[w0:w1], q, qd, 0.0, 0.0
