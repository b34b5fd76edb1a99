"""The plain model (v0-v8's calibration: resonance scales, surface gains, noise share;
audio.plain_fit.fit_calibration) fitted to each shipped real recording against the same
generic shake sound-calibrate uses: how far the old model gets (issue #36).

    python scripts/experiments/real_sound/plain_model.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
DATA = ROOT / "tests" / "data" / "real_shakers"


def main() -> int:
    import numpy as np

    from percussion_gym.audio.grain_fit import SHAKE_RAMP_S, SHAKE_S, shake_impacts
    from percussion_gym.audio.plain_fit import fit_calibration
    from percussion_gym.demo.recording import read_recording

    events = [e.since(SHAKE_RAMP_S).shifted(-SHAKE_RAMP_S) for e in shake_impacts()]  # the part the new fit hears
    for entry in json.loads((DATA / "manifest.json").read_text())["recordings"]:
        recording = read_recording(DATA / entry["file"])
        report = fit_calibration(np.asarray(recording.samples), events, SHAKE_S - SHAKE_RAMP_S).report
        error = report["spectrum_error_db"]
        print(f"{entry['file']:28s} {entry['split']:9s} plain model: {error['before_gains']:.1f} dB (default, "
              f"absolute level) -> {error['start']:.1f} (gains) -> {error['fitted']:.2f} dB fitted", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
