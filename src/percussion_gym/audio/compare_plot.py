"""PNG comparing two renders: spectrograms and onset envelopes, target above robot."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from percussion_gym.audio.features import AudioFeatures
from percussion_gym.fileio import atomic_output


def plot_comparison(
    clips: dict[str, tuple[np.ndarray, AudioFeatures]], path: str | os.PathLike, rate: int = 44100
) -> Path:
    """Write a PNG with one spectrogram (dB) and one onset envelope per clip."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(clips) + 1, 1, figsize=(13, 2.6 * (len(clips) + 1)), constrained_layout=True)
    # silent stretches have zero power: -inf dB, drawn black (not left blank)
    cmap = plt.get_cmap("magma").with_extremes(bad="black")
    for ax, (label, (audio, _)) in zip(axes, clips.items()):
        with np.errstate(divide="ignore"):
            ax.specgram(audio.astype(np.float64), NFFT=1024, Fs=rate, noverlap=512, cmap=cmap, vmin=-160)
        ax.set_ylabel("Hz")
        ax.set_title(f"{label}: spectrogram")
    onset_ax = axes[-1]
    for label, (_, features) in clips.items():
        onset_ax.plot(features.frame_times_s, features.onset / max(features.onset.max(), 1e-12), lw=0.8, label=label)
    onset_ax.set_xlabel("time (s)")
    onset_ax.set_ylabel("onset (norm.)")
    onset_ax.legend(loc="upper right")
    path = Path(path)
    with atomic_output(path) as handle:
        figure.savefig(handle, format="png", dpi=90)
    plt.close(figure)
    return path
