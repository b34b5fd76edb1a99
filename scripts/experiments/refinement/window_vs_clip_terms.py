"""Why a window-mean gain need not show on the whole clip: raw rhythm and tempo terms
of a listen_policy.py output (target.wav, baseline.wav, refined.wav), per 1 s window
(mean) and over the whole clip, with the rhythm term's lag search on (±50 ms, v2's
window term) and off (lag 0, v3's). A per-window lag lets every window align itself
on its own; the whole clip gets one lag.

Run:  .venv/bin/python scripts/experiments/refinement/window_vs_clip_terms.py docs/results/listen_refined
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from percussion_gym.audio.features import compute_features
from percussion_gym.audio.similarity import rhythm_term, tempo_term
from percussion_gym.audio.synthesis import RATE, read_wav

CLIPS = ("baseline", "refined")


def window_and_clip(term, target: np.ndarray, audio: np.ndarray, window_s: float = 1.0, **kw) -> tuple[float, float]:
    """(mean of ``term`` over whole windows, ``term`` over the whole common length)."""
    n = min(target.size, audio.size)
    w = int(round(window_s * RATE))
    per_window = [term(compute_features(target[i:i + w], RATE), compute_features(audio[i:i + w], RATE), **kw)
                  for i in range(0, n - w + 1, w)]
    return float(np.mean(per_window)), term(compute_features(target[:n], RATE), compute_features(audio[:n], RATE), **kw)


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("listen_dir", type=Path, help="output directory of agents/listen_policy.py")
    args = p.parse_args(argv)
    clips = {}
    for name in ("target", *CLIPS):
        path = args.listen_dir / f"{name}.wav"
        if not path.is_file():
            raise SystemExit(f"{path} not found: run agents/listen_policy.py --out {args.listen_dir} first")
        clips[name] = read_wav(path)[0]
    rows = ["| raw term | " + " | ".join(f"{c}: window mean | {c}: whole clip" for c in CLIPS) + " |",
            "|---|" + "---:|" * (2 * len(CLIPS))]
    for label, term, kw in (("rhythm, lag ±50 ms (v2's window term)", rhythm_term, {}),
                            ("rhythm, lag 0 (v3's window term)", rhythm_term, {"max_lag_s": 0.0}),
                            ("tempo", tempo_term, {})):
        cells = [f"{v:.3f}" for c in CLIPS for v in window_and_clip(term, clips["target"], clips[c], **kw)]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    table = "\n".join(rows)
    print(table)
    return table


if __name__ == "__main__":
    main()
