"""Sound of a motion: simulate the caxixi along it, extract the impacts, synthesise.

* target: the human's motion carried by a free-flying caxixi (no robot). The motion
  is the demonstration through a GP (:class:`TargetFit`): it fills the occlusion gaps
  and removes the mocap noise (whose 1 mm at 300 Hz would shake the seeds with
  hundreds of m/s²). Staying within ~1 mm of the true motion is not enough for the
  sound. On the synthetic built-ins, whose noise-free motion is known, the caxixi along
  the true motion scores only 0.58 / 0.46 / 0.46 (samba / tilt / eighths) against the
  SE fit at 1/30 s (``TARGET_FIT_SE``), and 0.91 / 0.86 / 0.84 against the Matérn 5/2
  fit at 0.025 s (``TARGET_FIT_MATERN``); the
  two fits' acceleration errors have about the same RMS (docs/results/sound_gap.md).
* robot: the UR3 holding the caxixi plays a joint reference (the reproduction).
"""

from __future__ import annotations

import sys
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from percussion_gym.audio.synthesis import ShakerSoundParams, synthesize
from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.errors import AudioError
from percussion_gym.parallel import default_workers, fork_map
from percussion_gym.progress import progress
from percussion_gym.sim.events import BOTTOM, TOP, WALL, ImpactEvents
from percussion_gym.sim.impacts import simulate_impacts
from percussion_gym.sim.scene import DEFAULT_N_SEEDS, DEFAULT_TIMESTEP_S, robot_scene, target_scene
from percussion_gym.trajectory.gp import DEFAULT_PRIOR_WEIGHT, GAP_PRIOR_WEIGHT

TARGET_POSE_RATE_HZ = 1.0 / DEFAULT_TIMESTEP_S  # the physics rate
RANDOM_MOTION_BAND_HZ = (0.5, 6.0)  # a hand's range of shaking frequencies


@dataclass(frozen=True)
class TargetFit:
    """How the target's motion is estimated from the recording: the GP's kernel,
    inducing spacing (s) and prior ridge (``trajectory.gp.GAP_PRIOR_WEIGHT`` bridges
    occlusion gaps; the env's early versions used the default 1e-6); the lengthscale
    is chosen automatically."""

    kernel: str
    inducing_dt_s: float
    prior_weight: float = DEFAULT_PRIOR_WEIGHT

    def __post_init__(self) -> None:
        from percussion_gym.trajectory.kernels import KERNELS

        if self.kernel not in KERNELS:
            raise AudioError(f"target fit kernel must be one of {KERNELS}, got {self.kernel!r}")
        if not (np.isfinite(self.inducing_dt_s) and self.inducing_dt_s > 0):
            raise AudioError(f"target fit inducing_dt_s must be a number > 0 (s), got {self.inducing_dt_s!r}")
        if not (np.isfinite(self.prior_weight) and self.prior_weight >= 0):
            raise AudioError(f"target fit prior_weight must be a number >= 0, got {self.prior_weight!r}")


TARGET_FIT_SE = TargetFit("se", 1.0 / 30.0)  # the paper's kernel at the mocap rate; the listen job
TARGET_FIT_MATERN = TargetFit("matern52", 0.025, GAP_PRIOR_WEIGHT)  # the closest to the true motion's sound


@dataclass(frozen=True)
class Render:
    """One simulated performance: its impacts, its audio (float32, 44.1 kHz) and
    the simulation's health."""

    events: ImpactEvents
    audio: np.ndarray
    duration_s: float
    realtime_factor: float
    unstable: bool
    n_escaped_seeds: int

    @property
    def events_per_s(self) -> float:
        return len(self.events) / self.duration_s


def target_poses(demo: Demonstration, rate_hz: float = TARGET_POSE_RATE_HZ,
                 fit: TargetFit = TARGET_FIT_SE) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, poses (N, 7) as [x y z qw qx qy qz]) of the demonstration's instrument,
    smoothed and gap-filled by the GP ``fit`` and sampled at ``rate_hz``; the shoulder
    frame is the world frame. The weld follows the mocap's piecewise-linear path, so
    a coarse grid (the recording's 300 Hz) would kick the basket at every corner."""
    from percussion_gym.trajectory.gp import GPTrajectory

    gp = GPTrajectory(fit.inducing_dt_s, kernel=fit.kernel, prior_weight=fit.prior_weight).fit(demo)
    t = np.arange(int(np.floor(demo.duration_s * rate_hz)) + 1) / rate_hz
    position, rotation = gp.predict(t)
    quat_xyzw = rotation.as_quat()
    return t, np.column_stack([position, quat_xyzw[:, 3], quat_xyzw[:, :3]])


def random_motion_poses(t_s: np.ndarray, poses: np.ndarray, rng: np.random.Generator,
                        band_hz: tuple[float, float] = RANDOM_MOTION_BAND_HZ) -> np.ndarray:
    """A random smooth motion of the same size as ``poses`` (N, 7) [x y z qw qx qy qz]
    at times ``t_s``: per axis, band-passed Gaussian noise (zero-phase Butterworth)
    scaled to the standard deviation of the reference's positions and of its rotation
    vector about the mean rotation, around the same mean. The chance level of the
    similarity: a caxixi shaken about as hard, with no rhythm in common."""
    from scipy.signal import butter, sosfiltfilt
    from scipy.spatial.transform import Rotation

    t = np.asarray(t_s, dtype=float)
    rate = 1.0 / float(np.median(np.diff(t)))
    sos = butter(2, band_hz, btype="bandpass", fs=rate, output="sos")
    rotation = Rotation.from_quat(np.column_stack([poses[:, 4:], poses[:, 3]]))
    mean_rotation = rotation.mean()
    reference = np.column_stack([poses[:, :3], (mean_rotation.inv() * rotation).as_rotvec()])
    noise = sosfiltfilt(sos, rng.standard_normal(reference.shape), axis=0)
    noise *= reference.std(axis=0) / np.maximum(noise.std(axis=0), 1e-12)
    xyzw = (mean_rotation * Rotation.from_rotvec(noise[:, 3:])).as_quat()
    return np.column_stack([reference[:, :3].mean(axis=0) + noise[:, :3], xyzw[:, 3], xyzw[:, :3]])


def _finish(record, events: ImpactEvents, duration_s: float, sound: ShakerSoundParams | None,
            rng: np.random.Generator) -> Render:
    audio = synthesize(events, duration_s, sound, rng)
    return Render(events, audio, duration_s, record.realtime_factor, bool(record.unstable), int(record.n_escaped_seeds))


def render_target(
    demo: Demonstration,
    rng: np.random.Generator,
    *,
    n_seeds: int = DEFAULT_N_SEEDS,
    sound: ShakerSoundParams | None = None,
    model=None,
    random_motion: bool = False,
    fit: TargetFit = TARGET_FIT_SE,
    poses: tuple[np.ndarray, np.ndarray] | None = None,
) -> Render:
    """The target sound: the caxixi carried along the human's motion as ``fit``
    estimates it (or, with ``random_motion``, along a random motion as large: the
    chance level). ``poses``: ``target_poses(demo, fit=fit)`` computed beforehand,
    so that many renders of one demonstration fit its GP once (it has no randomness)."""
    t, poses = target_poses(demo, fit=fit) if poses is None else poses
    if random_motion:
        poses = random_motion_poses(t, poses, rng)
    return render_poses(t, poses, rng, n_seeds=n_seeds, sound=sound, model=model)


def render_poses(
    t_s: np.ndarray,
    poses: np.ndarray,
    rng: np.random.Generator,
    *,
    n_seeds: int = DEFAULT_N_SEEDS,
    sound: ShakerSoundParams | None = None,
    model=None,
) -> Render:
    """The sound of a free caxixi carried along ``poses`` (N, 7) [x y z qw qx qy qz]
    at times ``t_s`` (from 0, at the physics rate: see :func:`target_poses`)."""
    model = model or target_scene(n_seeds=n_seeds)
    record, events = simulate_impacts(model, rng, t_s, poses=poses)
    return _finish(record, events, float(t_s[-1]), sound, rng)


def skip_render_draws(rng: np.random.Generator, t_s: np.ndarray, *, model, sounding: Collection[int],
                      sound: ShakerSoundParams | None = None, random_motion: bool = False) -> None:
    """Draw from ``rng`` what :func:`render_target` (or its random motion) along times
    ``t_s`` would draw, without simulating: the random motion's noise, the seeds'
    rejection-sampled places, and the synthesis's texture noise of each surface class
    in ``sounding`` (the codes of ``sim.events.SURFACES`` that the render is guessed to
    hit). It must mirror those functions' draws: a parallel build starts render k + 1
    from the state this leaves and checks the guess against the state render k left
    (:func:`render_in_order`)."""
    from percussion_gym.sim.scene import sample_seed_positions, scene_info

    t = np.asarray(t_s, dtype=float)
    if random_motion:
        rng.standard_normal((t.size, 6))
    sample_seed_positions(scene_info(model), rng)
    params = sound or ShakerSoundParams()
    n = int(round(float(t[-1]) * params.rate))
    for code in range(len(params.surfaces)):
        if code in sounding and n > 0:
            rng.random(n, dtype=np.float32)
            if params.grain is not None:  # the seed of the surface's grains (synthesis.synthesize)
                rng.integers(2**63)


def render_random_motion(demo: Demonstration, rng: np.random.Generator, **options) -> Render:
    """The chance level: :func:`render_target` with ``random_motion=True``."""
    return render_target(demo, rng, random_motion=True, **options)


def render_robot(
    t_s: np.ndarray,
    q_ref: np.ndarray,
    rng: np.random.Generator,
    *,
    n_seeds: int = DEFAULT_N_SEEDS,
    sound: ShakerSoundParams | None = None,
    model=None,
) -> Render:
    """The robot's sound: the UR3 with the caxixi playing ``q_ref(t_s)``."""
    t = np.asarray(t_s, dtype=np.float64) - float(t_s[0])
    model = model or robot_scene(n_seeds=n_seeds)
    record, events = simulate_impacts(model, rng, t, q_ref=q_ref)
    return _finish(record, events, float(t[-1]), sound, rng)


# the surface classes (sim.events codes) a render is first guessed to hit: seeds rolling on
# the bottom into the wall along a human's motion; the random shake, as hard but with no
# rhythm, throws them at the top too. A wrong guess costs time, never numbers.
_FIRST_GUESS = {False: frozenset({WALL, BOTTOM}), True: frozenset({WALL, BOTTOM, TOP})}


def render_in_order(demo: Demonstration, rng: np.random.Generator, random_motion: list[bool], options: dict,
                workers: int | None, show_progress: bool, guess: dict | None = None) -> list[Render]:
    """The renders (``random_motion[k]``: render k is the random shake), each drawing from
    ``rng`` where the previous one stopped, as one serial loop would, with ``workers``
    processes. Render k + 1's start is predicted by drawing what render k draws without
    simulating it (:func:`~percussion_gym.audio.render.skip_render_draws`), on a guess of
    the surface classes it hits (``guess`` by kind; the last render's of that kind once
    seen). Each render reports the generator state it ended at; from the first one that
    ended elsewhere than predicted, the rest is rendered again from the true state. The
    result, and ``rng`` afterwards, are the serial loop's."""
    n = len(random_motion)
    workers = default_workers(n) if workers is None else int(workers)
    description = f"rendering the target of {demo.name}"
    if workers <= 1 or n <= 1:
        jobs = progress(random_motion, n, description, enabled=show_progress)
        return [render_target(demo, rng, random_motion=shake, **options) for shake in jobs]
    guess = dict(_FIRST_GUESS if guess is None else guess)
    probe = _copy(rng)
    starts = []
    for shake in random_motion:
        starts.append(probe.bit_generator.state)
        skip_render_draws(probe, options["poses"][0], model=options["model"], sound=options["sound"],
                          sounding=guess[shake], random_motion=shake)

    def render(k: int) -> tuple[Render, dict]:
        own = _copy(rng)
        own.bit_generator.state = starts[k]
        return render_target(demo, own, random_motion=random_motion[k], **options), own.bit_generator.state

    if show_progress:
        print(f"  {description}: {n} renders on {min(workers, n)} processes", file=sys.stderr, flush=True)
    done = fork_map(render, n, workers)
    for k, (result, end) in enumerate(done):
        rng.bit_generator.state = end
        if k + 1 < n and end != starts[k + 1]:  # guessed wrong: the rest again, from the true state
            guess[random_motion[k]] = frozenset(int(c) for c in np.unique(np.asarray(result.events.surface)))
            rest = render_in_order(demo, rng, random_motion[k + 1 :], options, workers, show_progress, guess)
            return [r for r, _ in done[: k + 1]] + rest
    return [r for r, _ in done]


def _copy(rng: np.random.Generator) -> np.random.Generator:
    """A generator of the same kind in the same state."""
    copy = np.random.Generator(type(rng.bit_generator)(0))
    copy.bit_generator.state = rng.bit_generator.state
    return copy
