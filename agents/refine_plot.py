"""The before/after figure of ``percussion-gym refine``: what changed in the sound, and on how many states."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from percussion_gym.fileio import atomic_output

ZOOM_S = 3.0  # the stretch of onset envelopes shown


def plot_before_after(result: dict, onsets: dict, path: Path, method: str) -> Path:
    """A PNG: the onset envelopes of target, baseline and refined over the ``ZOOM_S`` where the
    refined program gains most (first test state); the whole-clip similarity per test state
    before and after (paired lines, the ceiling dashed); the similarity terms before and after.
    ``onsets``: name -> (frame times s, onset envelope) for ``target``, ``baseline``, ``refined``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure = plt.figure(figsize=(13, 7.5), constrained_layout=True)
    grid = figure.add_gridspec(2, 2, height_ratios=[1.1, 1])
    ax = figure.add_subplot(grid[0, :])
    t, target = onsets["target"]
    gain = np.abs(onsets["baseline"][1] - target) - np.abs(onsets["refined"][1] - target)
    step = float(t[1] - t[0])
    width = max(1, int(ZOOM_S / step))
    start = int(np.argmax(np.convolve(gain, np.ones(width), mode="valid"))) if gain.size > width else 0
    shown = slice(start, start + width)
    scale = max(float(target.max()), 1e-12)
    for name, colour in (("target", "black"), ("baseline", "tab:orange"), ("refined", "tab:green")):
        label = {"target": "target (human motion)", "baseline": "baseline (zero action)", "refined": f"refined ({method})"}
        ax.plot(onsets[name][0][shown], onsets[name][1][shown] / scale, lw=1.0, color=colour, label=label[name])
    ax.set_xlabel("time (s)")
    ax.set_ylabel("onset (/ target max)")
    ax.set_title(f"onset envelopes where the refined program gains most ({ZOOM_S:g} s, first test state)")
    ax.legend(loc="upper right")

    ax = figure.add_subplot(grid[1, 0])
    before, after = (np.asarray(result["similarity_per_state"][k]) for k in ("before", "after"))
    for b, a in zip(before, after):
        ax.plot([0, 1], [b, a], color="tab:green" if a > b else "tab:red", alpha=0.6, marker="o")
    ax.axhline(result["ceiling_similarity"], color="grey", ls="--", lw=1, label="ceiling (a third target render)")
    ci = result["gap_closure_ci95"]
    interval = f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else ""
    ax.set_xticks([0, 1], ["baseline", "refined"])
    ax.set_xlim(-0.3, 1.3)
    ax.set_ylabel("whole-clip similarity")
    ax.set_title(f"{len(before)} held-out seed states: G {result['gap_closure']:.2f}{interval}, "
                 f"better on {result['after_better_on']}")
    ax.legend(loc="lower right")

    ax = figure.add_subplot(grid[1, 1])
    terms = list(result["terms_before"])
    x = np.arange(len(terms))
    ax.bar(x - 0.2, [result["terms_before"][k] for k in terms], 0.4, color="tab:orange", label="baseline")
    ax.bar(x + 0.2, [result["terms_after"][k] for k in terms], 0.4, color="tab:green", label="refined")
    ax.set_xticks(x, terms)
    ax.set_ylim(0, 1.25)
    ax.set_ylabel("term (mean over the states)")
    ax.set_title("similarity terms")
    ax.legend(loc="upper center", ncol=2)
    path = Path(path)
    with atomic_output(path) as handle:
        figure.savefig(handle, format="png", dpi=90)
    plt.close(figure)
    return path
