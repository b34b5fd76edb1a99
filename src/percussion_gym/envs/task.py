"""The refinement task: what an action does to the inducing values, what the agent
observes (named slices) and what it is rewarded for. The env
(:class:`~percussion_gym.envs.caxixi_refine.CaxixiRefineEnv`) is the Gymnasium
bookkeeping around it: episodes, seed states, performances, ``info``.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from percussion_gym.sim.controller import N_CONTROLLER_FEATURES, N_JOINTS

TERMS = ("rhythm", "tempo", "timbre", "loudness")
N_ONSET_BINS = 20
N_MEL_BINS = 10
N_SOUND_FEATURES = N_ONSET_BINS + N_MEL_BINS + 1  # one window's sound in the observation
POSITION_SCALE_M = 0.05  # observation scale of inducing position deviations
ROTATION_SCALE_RAD = 0.5  # ... and of rotation-vector deviations
DOFS = {"position": slice(0, 3), "orientation": slice(3, 6), "all": slice(0, 6)}


def observation_slices(per_window: int, observe_errors: bool = True, observe_controller: bool = False) -> dict[str, slice]:
    """Name -> slice of the observation vector (the table in the env's docstring)."""
    return dict(_layout(int(per_window), bool(observe_errors), bool(observe_controller)))


@cache
def _layout(per_window: int, observe_errors: bool, observe_controller: bool = False) -> dict[str, slice]:
    """The layout, built once per shape: the env reads it at every step (callers must not mutate it)."""
    sizes = [
        ("target_sound", N_SOUND_FEATURES),  # the upcoming window's target (full mode: the clip's)
        ("inducing_values", 6 * per_window),  # minus the prior mean, scaled
        ("joint_angles", 6),  # rad / pi, at the window start
        ("joint_velocities", 6),  # rad/s / pi
        ("progress", 1),  # windows played / windows
        ("last_terms", len(TERMS)),  # the last window's similarity terms
        ("last_similarity", 1),
    ]
    if observe_errors:
        sizes += [("zero_action_error", N_SOUND_FEATURES), ("last_error", N_SOUND_FEATURES)]
    if observe_controller:  # v11: the episode's controller, per joint (sim.controller.controller_features)
        sizes += [("controller", N_JOINTS * N_CONTROLLER_FEATURES)]
    out, start = {}, 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    return out


def encode_sound(features, onset_max: float) -> np.ndarray:
    """One window's (or the clip's) sound as N_SOUND_FEATURES observation numbers: the
    onset envelope in 20 bins / the clip's onset maximum, the long-term mel spectrum in
    10 bands (dB minus its mean, / 20), the RMS level ((dB + 60) / 60)."""
    onset = np.array([b.mean() if b.size else 0.0 for b in np.array_split(features.onset, N_ONSET_BINS)]) / onset_max
    mel = np.array([b.mean() for b in np.array_split(features.mel_db, N_MEL_BINS)])
    return np.concatenate([onset, (mel - mel.mean()) / 20.0, [(features.rms_db + 60.0) / 60.0]])


class RefineTask:
    """Action mapping, observation and reward of the refinement env.

    An action ``a`` in [-1, 1]^(K·D) adds ``a · action_scale`` (m for positions, rad for
    rotations) to the ``dofs`` of K inducing values; the reward is the similarity minus
    the limit, unreachable and action penalties."""

    def __init__(self, *, dofs: str, action_scale, limit_weight: float, unreachable_weight: float, action_weight: float,
                 observe_errors: bool, observe_controller: bool = False):
        if dofs not in DOFS:
            raise ValueError(f"dofs must be one of {sorted(DOFS)}, got {dofs!r}")
        scale = np.broadcast_to(np.asarray(action_scale, dtype=np.float64), (2,))
        if not np.all(np.isfinite(scale)) or np.any(scale < 0):
            raise ValueError(f"action_scale must be (m, rad) >= 0, got {action_scale!r}")
        self.dofs = dofs
        self.dof_slice = DOFS[dofs]
        self.action_scale = np.concatenate([np.full(3, scale[0]), np.full(3, scale[1])])[self.dof_slice]
        self.weights = {"limit": float(limit_weight), "unreachable": float(unreachable_weight), "action": float(action_weight)}
        self.observe_errors = bool(observe_errors)
        self.observe_controller = bool(observe_controller)

    def slices(self, per_window: int) -> dict[str, slice]:
        """Name -> slice of the observation (:func:`observation_slices`)."""
        return observation_slices(per_window, self.observe_errors, self.observe_controller)

    # ------------------------------------------------------------ actions
    def action_shape(self, n_points: int) -> tuple[int]:
        """The action shape that perturbs ``n_points`` inducing values."""
        return (n_points * self.action_scale.size,)

    def checked_action(self, action, shape: tuple[int, ...]) -> np.ndarray:
        """``action`` as float64 of ``shape``, clipped to [-1, 1]; NaN/inf raise ``ValueError``."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape}, got {np.shape(action)}")
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ValueError(f"action[{bad[0]}] is {a[bad[0]]}: actions must be finite")
        return np.clip(a, -1.0, 1.0)

    def perturb(self, gamma: np.ndarray, rows: np.ndarray, a: np.ndarray) -> None:
        """Add the (checked) action to the inducing values ``gamma[rows]``, in place."""
        gamma[rows, self.dof_slice] += a.reshape(-1, self.action_scale.size)[: rows.size] * self.action_scale

    # ------------------------------------------------------------ observation
    def n_obs(self, per_window: int) -> int:
        return list(_layout(per_window, self.observe_errors, self.observe_controller).values())[-1].stop

    @staticmethod
    def encode_inducing(values: np.ndarray, per_window: int) -> np.ndarray:
        """A window's inducing values minus the prior mean (n <= per_window, 6), scaled
        and zero-padded to per_window points."""
        out = np.zeros((per_window, 6))
        out[: len(values)] = values
        out[:, :3] /= POSITION_SCALE_M
        out[:, 3:] /= ROTATION_SCALE_RAD
        return out.reshape(-1)

    def observation(self, per_window: int, parts: dict[str, np.ndarray]) -> np.ndarray:
        """The float32 observation from its named parts (see :func:`observation_slices`)."""
        layout = _layout(per_window, self.observe_errors, self.observe_controller)
        if parts.keys() != layout.keys():
            raise ValueError(f"observation parts {sorted(parts)} do not match the layout {sorted(layout)}")
        pieces = [np.atleast_1d(np.asarray(parts[name], dtype=np.float64)) for name in layout]
        return np.concatenate(pieces).astype(np.float32)

    # ------------------------------------------------------------ reward
    def reward_terms(self, similarity: float, limit_deviation_rad: float, unreachable_fraction: float,
                     a: np.ndarray) -> dict[str, float]:
        """The reward's terms (they sum to the reward): the similarity, minus
        ``limit_weight`` × the limit stage's RMS change (rad, capped at 1),
        ``unreachable_weight`` × the unreachable fraction, ``action_weight`` × mean(a²)."""
        return {
            "reward_similarity": float(similarity),
            "reward_limit": -self.weights["limit"] * min(limit_deviation_rad, 1.0),
            "reward_unreachable": -self.weights["unreachable"] * unreachable_fraction,
            "reward_action": -self.weights["action"] * float(np.mean(a**2)),
        }


def smooth_basis(n_points: int, n_basis: int) -> np.ndarray:
    """(n_points, n_basis): clamped cubic B-splines over the points, a partition of unity
    (every row sums to 1, so basis coefficients in [-1, 1] give a perturbation in [-1, 1]):
    a few smooth bumps per window in place of one value per inducing point."""
    from scipy.interpolate import BSpline

    n_points, n_basis = int(n_points), int(n_basis)
    if not 2 <= n_basis <= n_points:
        raise ValueError(f"action_basis must be an integer in [2, {n_points}] (the inducing points it spans), "
                         f"got {n_basis}")
    degree = min(3, n_basis - 1)
    inner = np.linspace(0.0, 1.0, n_basis - degree + 1)
    knots = np.concatenate([np.zeros(degree), inner, np.ones(degree)])
    x = np.linspace(0.0, 1.0, n_points)
    return BSpline.design_matrix(x, knots, degree).toarray()


def action_basis(n_basis: int, per_window: int, window_inducing: list[np.ndarray], n_points: int,
                 full: bool = False) -> np.ndarray:
    """(points, coefficients): ``n_basis`` smooth bumps over each window's ``per_window``
    inducing points (:func:`smooth_basis`); in full mode one block per window over all
    ``n_points`` (``window_inducing``: each window's point indices), so that a coefficient
    moves one window's motion as it does in window mode."""
    window = smooth_basis(per_window, n_basis)
    if not full:
        return window
    basis = np.zeros((n_points, n_basis * len(window_inducing)))
    for i, rows in enumerate(window_inducing):
        basis[rows, i * n_basis : (i + 1) * n_basis] = window[: rows.size]
    return basis


def sound_error(features, target: np.ndarray, onset_max: float) -> np.ndarray:
    """A sound's observation numbers (:func:`encode_sound` with ``onset_max``) minus the
    target's ``target``; zeros if it was not heard (``features`` None: unstable)."""
    if features is None:
        return np.zeros(N_SOUND_FEATURES)
    return encode_sound(features, onset_max) - target
