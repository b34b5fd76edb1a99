"""A suite of performances for training one policy on many: styles × performers × variations.

A suite performance is a built-in style played by a synthetic performer (the seed of
:func:`~percussion_gym.demo.synthetic.perform`: timing, amplitude and drift jitter, the
measurement noise) with controlled variations of the style, drawn from the performer's
seed within what a percussionist plays: tempo ×0.85–1.15, stroke amplitude ×0.8–1.25,
the hold tilt ±0.08 rad, and one of the style's accent patterns. ``suite:STYLE/PERFORMER``
names one (``load_demonstration`` reads it).

Split by performer: **train** performers are 0–999, **test** performers 1000 and up; no
test performer is used in training, tuning or model selection. The test set of the
generalist issue is the plain built-ins of test performers, ``builtin:STYLE/SEED`` with
SEED >= 1000 (no variation), so that a held-out performance is exactly what a user's
``builtin:`` spec gives.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass, replace

import numpy as np

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.errors import DemonstrationError

SUITE_PREFIX = "suite:"
TRAIN_PERFORMERS = range(0, 1000)
FIRST_TEST_PERFORMER = 1000
SPLITS = ("train", "test")
TEMPO_SCALE = (0.85, 1.15)
AMPLITUDE_SCALE = (0.8, 1.25)
TILT_CHANGE_RAD = 0.08
# accent patterns per style, one per stroke of a bar (the style's own first)
ACCENTS = {
    "samba": ("X..xX...X..xX...", "X...X...X...X...", "X..xX..xX..xX..x", "X.x.X...X.x.X..."),
    "eighths": ("X.x.X.x.", "X...X...", "X.X.X.X.", "X..xX..x"),
    "tilt": ("X...x...X...x...", "X...X...X...X...", "X..xX...X..xX..."),
}


@dataclass(frozen=True)
class SuitePerformance:
    """One performance of the suite (module docstring)."""

    style: str
    performer: int
    tempo_scale: float = 1.0
    amplitude_scale: float = 1.0
    tilt_change_rad: float = 0.0
    accent_pattern: str | None = None  # None: the style's

    @property
    def spec(self) -> str:
        return f"{SUITE_PREFIX}{self.style}/{self.performer}"

    @property
    def split(self) -> str:
        return "train" if self.performer < FIRST_TEST_PERFORMER else "test"

    def demonstration(self, duration_s: float = 20.0, truth: bool = False) -> Demonstration:
        """The performance as the mocap measured it (``truth``: the noise-free motion)."""
        from percussion_gym.demo.synthetic import BUILTIN_STYLES, perform

        base = BUILTIN_STYLES[self.style]
        style = replace(base, tempo_bpm=base.tempo_bpm * self.tempo_scale,
                        stroke_amplitude_m=base.stroke_amplitude_m * self.amplitude_scale,
                        hold_tilt_rad=base.hold_tilt_rad + self.tilt_change_rad,
                        accent_pattern=self.accent_pattern or base.accent_pattern)
        performance = perform(style, self.performer, duration_s=duration_s)
        demo = performance.truth if truth else performance.measured
        return demo.replace(name=f"{self.spec} ({'truth' if truth else 'measured'})",
                            metadata={**demo.metadata, "suite": self.as_dict()})

    def as_dict(self) -> dict:
        return {"style": self.style, "performer": self.performer, "tempo_scale": self.tempo_scale,
                "amplitude_scale": self.amplitude_scale, "tilt_change_rad": self.tilt_change_rad,
                "accent_pattern": self.accent_pattern, "split": self.split}


def suite_performance(style: str, performer: int) -> SuitePerformance:
    """The suite's performance of ``style`` by ``performer``: its variations drawn from them alone."""
    from percussion_gym.demo.synthetic import BUILTIN_STYLES

    if style not in BUILTIN_STYLES:
        raise DemonstrationError(f"unknown suite style {style!r}; expected one of {sorted(BUILTIN_STYLES)}")
    if isinstance(performer, bool) or not isinstance(performer, (int, np.integer)) or performer < 0:
        raise DemonstrationError(f"a performer is a non-negative integer, got {performer!r}")
    rng = np.random.default_rng([zlib.crc32(b"suite"), zlib.crc32(style.encode()), int(performer)])
    patterns = ACCENTS.get(style, (BUILTIN_STYLES[style].accent_pattern,))
    return SuitePerformance(style, int(performer), float(rng.uniform(*TEMPO_SCALE)),
                            float(rng.uniform(*AMPLITUDE_SCALE)), float(rng.uniform(-TILT_CHANGE_RAD, TILT_CHANGE_RAD)),
                            patterns[int(rng.integers(len(patterns)))])


def draw_performances(n: int, split: str = "train", seed: int = 0, styles: tuple[str, ...] | None = None
                      ) -> list[SuitePerformance]:
    """``n`` distinct performances of ``split``, styles in turn, performers drawn from ``seed``."""
    from percussion_gym.demo.synthetic import BUILTIN_STYLES

    if split not in SPLITS:
        raise DemonstrationError(f"split must be one of {SPLITS}, got {split!r}")
    styles = tuple(sorted(BUILTIN_STYLES)) if styles is None else tuple(styles)
    if int(n) < 1:
        raise DemonstrationError(f"a suite needs at least one performance, got n={n}")
    rng = np.random.default_rng([zlib.crc32(b"draw"), int(seed), SPLITS.index(split)])
    low, high = (TRAIN_PERFORMERS.start, TRAIN_PERFORMERS.stop) if split == "train" else \
        (FIRST_TEST_PERFORMER, FIRST_TEST_PERFORMER + 1000)
    performers = rng.choice(np.arange(low, high), size=int(n), replace=int(n) > high - low)
    return [suite_performance(styles[k % len(styles)], int(p)) for k, p in enumerate(performers)]


def load_suite(spec: str, *, truth: bool = False, duration_s: float = 20.0) -> Demonstration:
    """The demonstration of ``suite:STYLE/PERFORMER``."""
    match = re.fullmatch(rf"{SUITE_PREFIX}([a-z0-9_]+)/([0-9]+)", str(spec))
    if not match:
        raise DemonstrationError(f"{spec!r}: expected {SUITE_PREFIX}STYLE/PERFORMER, e.g. {SUITE_PREFIX}samba/17")
    return suite_performance(match.group(1), int(match.group(2))).demonstration(duration_s, truth)
