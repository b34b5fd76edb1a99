"""Unit conversion at the readers: everything inside is metres and radians."""

from __future__ import annotations

import numpy as np

from percussion_gym.errors import DemonstrationError

LENGTH_TO_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "um": 1e-6, "µm": 1e-6, "in": 0.0254, "ft": 0.3048}
LENGTH_ALIASES = {"metre": "m", "meter": "m", "metres": "m", "meters": "m", "millimetre": "mm",
                  "millimeter": "mm", "millimetres": "mm", "millimeters": "mm", "centimetre": "cm",
                  "centimeter": "cm", "centimetres": "cm", "centimeters": "cm", "inch": "in", "inches": "in"}
# samples/s of every audio signal inside: recordings are resampled to it (demo.recording),
# the synthesis renders at it (audio.synthesis.RATE)
AUDIO_RATE_HZ = 44100
ANGLE_TO_RAD = {"rad": 1.0, "deg": np.pi / 180.0, "°": np.pi / 180.0}


def length_factor(unit: str, where: str) -> float:
    """Metres per ``unit`` (``mm`` -> 0.001); ``where`` names the file/column for errors."""
    key = unit.strip().lower()
    key = LENGTH_ALIASES.get(key, key)
    if key not in LENGTH_TO_M:
        raise DemonstrationError(
            f"{where}: unknown length unit {unit!r}; expected one of {sorted(LENGTH_TO_M)}"
        )
    return LENGTH_TO_M[key]


def angle_factor(unit: str, where: str) -> float:
    """Radians per ``unit`` (``deg`` -> pi/180)."""
    key = unit.strip().lower()
    if key in ("degree", "degrees"):
        key = "deg"
    if key in ("radian", "radians"):
        key = "rad"
    if key not in ANGLE_TO_RAD:
        raise DemonstrationError(
            f"{where}: unknown angle unit {unit!r}; expected one of {sorted(ANGLE_TO_RAD)}"
        )
    return float(ANGLE_TO_RAD[key])
