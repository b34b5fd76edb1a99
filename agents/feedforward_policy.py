"""A linear feedforward policy: each window's correction computed from that window's own
motion, with three gains that know no performance.

The window env observes the upcoming window's inducing values x (K points; the
``dofs`` columns, m or rad). The policy perturbs them by

    Δ = amp · (x − the window's mean x) + lead_s · dx/dt + sharp · d²x/dk²

(``numpy.gradient``: central differences inside the window, one-sided at its ends), as
the action Δ / ``action_scale`` clipped to [-1, 1] (on an env whose action weighs smooth
bumps, ``action_basis``: the bumps' least-squares fit to it, clipped):

* ``amp`` scales the strokes (fraction of their size),
* ``lead_s`` plays the motion that many seconds earlier (to first order),
* ``sharp`` emphasises the accelerations (the impacts' cause).

What a policy that knows no performance can learn is what carries over to one it never
heard; these three gains are the smallest such policy (docs/results/generalist.md,
"A correction that carries over"). ``agents/train_feedforward.py`` learns them with
CMA-ES on a pool of performances; ``agents/evaluate.py --feedforward FILE.json`` plays
them under the evaluation protocol.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from percussion_gym.envs.task import POSITION_SCALE_M, ROTATION_SCALE_RAD

# a gain's typical size: each gives an action of RMS about 0.5 on the built-ins at the
# default action scale (0.5 mm); the search works in these units
GAIN_UNITS = {"amp": 0.03, "lead_s": 0.0015, "sharp": 0.15}
FILE_KIND = "percussion_gym.feedforward"


class UnitGains:
    """A policy's gains as a frozen dataclass with search units (``UNITS``: name -> unit),
    shared by the gain policies (this one, agents/generalist_policy.py)."""

    UNITS: dict[str, float] = {}
    KIND = ""

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not np.isfinite(value):
                raise ValueError(f"{type(self).__name__} gain {name} must be a finite number, got {value!r}")

    @classmethod
    def from_units(cls, z):
        """Gains from their values in ``UNITS`` (the search's coordinates)."""
        z = np.asarray(z, dtype=np.float64).reshape(-1)
        if z.shape != (len(cls.UNITS),):
            raise ValueError(f"expected {len(cls.UNITS)} gains ({', '.join(cls.UNITS)}), got shape {z.shape}")
        return cls(**{name: float(v * unit) for (name, unit), v in zip(cls.UNITS.items(), z)})

    def in_units(self) -> np.ndarray:
        return np.array([getattr(self, name) / unit for name, unit in self.UNITS.items()])


@dataclass(frozen=True)
class FeedforwardGains(UnitGains):
    """The policy's three gains (module docstring)."""

    UNITS = GAIN_UNITS
    KIND = FILE_KIND

    amp: float = 0.0
    lead_s: float = 0.0
    sharp: float = 0.0


def window_correction(x: np.ndarray, gains: FeedforwardGains, dt_s: float) -> np.ndarray:
    """Δ (K, D) for one window's inducing values ``x`` (K, D) spaced ``dt_s`` apart."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] < 3:  # too few points for the differences: leave the window alone
        return np.zeros_like(x)
    return (gains.amp * (x - x.mean(axis=0)) + gains.lead_s * np.gradient(x, dt_s, axis=0)
            + gains.sharp * np.gradient(np.gradient(x, axis=0), axis=0))


def feedforward_policy(env, gains: FeedforwardGains):
    """``obs -> action`` on a window env (its observation layout, dofs and action scale; on
    v10+ the inversion's six shares at 0: the correction on the program itself)."""
    core = env.unwrapped
    if getattr(core, "mode", "window") != "window":
        raise ValueError("the feedforward policy plays window-mode envs")
    basis = getattr(core, "_basis", None)  # (points, bumps) or None: one action per inducing point
    fit = None if basis is None else np.linalg.pinv(basis)  # bumps <- per-point perturbation, least squares
    rows = core.observation_slices["inducing_values"]
    dofs = core.task.dof_slice
    units = np.array([POSITION_SCALE_M] * 3 + [ROTATION_SCALE_RAD] * 3)[dofs]  # observation -> m, rad
    scale = core.task.action_scale
    dt_s = float(core.config.inducing_dt_s)
    # v10+: the window's last six values are the inversion's shares, left at 0 (the program itself)
    shares = np.zeros(6 if getattr(core.config, "inversion_scale", None) is not None else 0, np.float32)

    def policy(obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs[rows], dtype=np.float64).reshape(-1, 6)[:, dofs] * units
        per_point = window_correction(x, gains, dt_s) / scale
        bumps = np.clip(per_point if fit is None else fit @ per_point, -1.0, 1.0).reshape(-1).astype(np.float32)
        return np.concatenate([bumps, shares])

    return policy


def save_gains(path: Path, gains: UnitGains, **run_info: Any) -> None:
    """Write the gains and what trained them (env id, kwargs, performers, budget) as JSON."""
    path = Path(path)
    payload = {"kind": gains.KIND, "gains": asdict(gains), **run_info}
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(payload, indent=1) + "\n")
    tmp.replace(path)  # never a half-written file


def load_gains(path: Path, cls: type = FeedforwardGains) -> tuple[Any, dict[str, Any]]:
    """The ``cls`` gains in ``path`` and the file's other entries; a clear error for any other file."""
    path = Path(path)
    what = "feedforward policy" if cls is FeedforwardGains else "generalist"
    try:
        payload = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read a {what} ({exc})") from None
    if not isinstance(payload, dict) or payload.get("kind") != cls.KIND:
        raise ValueError(f"{path}: not a {what} file (expected \"kind\": \"{cls.KIND}\")")
    raw = payload.get("gains")
    if not isinstance(raw, dict) or set(raw) != set(cls.UNITS):
        raise ValueError(f"{path}: \"gains\" must name exactly {', '.join(cls.UNITS)}, got {raw!r}")
    try:
        gains = cls(**{k: float(v) for k, v in raw.items()})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None
    return gains, {k: v for k, v in payload.items() if k not in ("kind", "gains")}
