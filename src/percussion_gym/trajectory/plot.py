"""Figure-5-style PNG: measured poses vs the GP and the GMM over an excerpt, the six
components (position in cm, rotation vector relative to the GP's reference in deg)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.fileio import atomic_output
from percussion_gym.trajectory.rotations import relative_rotvec

LABELS = ("x (cm)", "y (cm)", "z (cm)", "rot x (deg)", "rot y (deg)", "rot z (deg)")


def _six(position: np.ndarray, rotation: Rotation, reference: Rotation) -> np.ndarray:
    return np.hstack([100.0 * position, np.degrees(relative_rotvec(rotation, reference))])


def plot_fit(
    demo: Demonstration,
    models: dict,
    path: str | os.PathLike,
    *,
    start_s: float = 5.0,
    duration_s: float = 2.0,
) -> Path:
    """Write the comparison of ``models`` (label -> fitted model with ``predict``) to
    the measurements of ``demo`` between ``start_s`` and ``start_s + duration_s``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    start_s = min(start_s, max(demo.duration_s - duration_s, 0.0))
    window = (demo.t >= start_s) & (demo.t <= start_s + duration_s)
    t = demo.t[window]
    ok = demo.valid[window]
    first = next(iter(models.values()))
    reference = first.reference_
    measured = _six(demo.position[window][ok], demo.rotation[np.flatnonzero(window)[ok]], reference)
    figure, axes = plt.subplots(3, 2, figsize=(13, 8), sharex=True, constrained_layout=True)
    styles = ["tab:blue", "tab:red", "tab:green", "tab:purple"]
    predictions = {label: _six(*model.predict(t), reference) for label, model in models.items()}
    for k, ax in enumerate(axes.T.ravel()):
        ax.plot(t[ok], measured[:, k], ".", ms=2, color="0.55", label="measured")
        for (label, values), colour in zip(predictions.items(), styles):
            ax.plot(t, values[:, k], lw=1.2, color=colour, label=label)
        ax.set_ylabel(LABELS[k])
        if k in (2, 5):
            ax.set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    figure.suptitle(f"{demo.name}: measured vs fitted trajectories, {t[0]:.1f}-{t[-1]:.1f} s")
    path = Path(path)
    with atomic_output(path) as handle:
        figure.savefig(handle, format="png", dpi=110)
    plt.close(figure)
    return path
