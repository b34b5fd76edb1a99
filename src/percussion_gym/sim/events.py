"""Impact events: what the simulation hands to the sound synthesis."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SURFACES = ("wall", "bottom", "top", "seed")  # surface class codes 0..3
WALL, BOTTOM, TOP, SEED = range(4)


@dataclass(frozen=True)
class ImpactEvents:
    """Impacts of seeds, one entry per event, sorted by time.

    time_s: (E,) simulation time of the impact, s
    impulse_ns: (E,) impulse magnitude |m Δv| (beyond gravity), N·s
    normal_speed_m_s: (E,) approach speed along the contact normal before impact, m/s
    surface: (E,) int, index into SURFACES
    seed: (E,) int, which seed
    """

    time_s: np.ndarray
    impulse_ns: np.ndarray
    normal_speed_m_s: np.ndarray
    surface: np.ndarray
    seed: np.ndarray

    def __post_init__(self) -> None:
        n = np.shape(self.time_s)[0]
        for name in ("impulse_ns", "normal_speed_m_s", "surface", "seed"):
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(f"ImpactEvents.{name} must have shape ({n},), got {np.shape(getattr(self, name))}")

    def __len__(self) -> int:
        return int(np.shape(self.time_s)[0])

    @classmethod
    def empty(cls) -> ImpactEvents:
        z = np.zeros(0)
        return cls(z, z, z, np.zeros(0, dtype=int), np.zeros(0, dtype=int))

    def shifted(self, offset_s: float) -> ImpactEvents:
        """The same events ``offset_s`` later (for concatenating windows)."""
        return ImpactEvents(self.time_s + offset_s, self.impulse_ns, self.normal_speed_m_s, self.surface, self.seed)

    def since(self, start_s: float) -> ImpactEvents:
        """The events at or after ``start_s``."""
        keep = self.time_s >= start_s
        return ImpactEvents(*(getattr(self, f)[keep] for f in ("time_s", "impulse_ns", "normal_speed_m_s", "surface", "seed")))

    @staticmethod
    def concatenate(parts: list[ImpactEvents]) -> ImpactEvents:
        if not parts:
            return ImpactEvents.empty()
        names = ("time_s", "impulse_ns", "normal_speed_m_s", "surface", "seed")
        fields = [np.concatenate([getattr(p, f) for p in parts]) for f in names]
        order = np.argsort(fields[0], kind="stable")
        return ImpactEvents(*(f[order] for f in fields))
