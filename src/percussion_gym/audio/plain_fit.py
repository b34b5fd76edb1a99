"""The plain model's calibration of the synthesis to a recording along the motion (the env's calibration_model "plain").

The simulated impacts along the recorded motion are synthesised again and again with
other parameters until their long-term mel spectrum matches the recording's (the motion
segment, above ``FMIN_HZ`` so that hum and rumble do not count) in shape and level:

* per surface group (the woven wall and top; the bottom; seed-on-seed clicks), a scale
  of every resonance frequency and of every ring time constant (the resonators' pole
  radii and the noise bursts' decay: the decay shows in the spectrum as the width of
  the resonance peaks);
* the noise colour: the share of noise bursts against clicks (``noise_mix``), shared;
* per surface, a gain, by non-negative least squares on the band powers relative to the
  recording's, which sets the balance between surfaces and the overall level.

Nelder-Mead searches the scales and the mix (in logs, within bounds); the gains are
solved at every step. The result is a :class:`~percussion_gym.audio.sound_calibration.SoundCalibration`: the fitted
:class:`~percussion_gym.audio.synthesis.ShakerSoundParams` with the gaps it closed,
saved and loaded as JSON. The microphone's colouring is absorbed into the fit, which
is what a comparison against that recording wants.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from percussion_gym.audio.sound_calibration import FLOOR_DB, SoundCalibration, band_error_db, spectrum_db
from percussion_gym.audio.synthesis import RATE, ShakerSoundParams, synthesize
from percussion_gym.errors import AudioError
from percussion_gym.sim.events import BOTTOM, SEED, SURFACES, TOP, WALL, ImpactEvents

GROUPS = {"woven": (WALL, TOP), "bottom": (BOTTOM,), "seed": (SEED,)}
SCALE_BOUNDS = (0.5, 2.0)  # frequency and decay scales searched within these
MIX_BOUNDS = (0.05, 0.98)


def scaled_source(base: ShakerSoundParams, theta: np.ndarray, groups: list[str]) -> ShakerSoundParams:
    """``base`` with each group's frequency and decay scale and the shared noise mix of ``theta``."""
    surfaces = list(base.surfaces)
    for g, name in enumerate(groups):
        f_scale, d_scale = np.exp(theta[2 * g]), np.exp(theta[2 * g + 1])
        for code in GROUPS[name]:
            s = surfaces[code]
            freqs = tuple(float(min(f * f_scale, 0.45 * base.rate)) for f in s.frequencies_hz)
            radii = tuple(float(np.clip(1.0 - (1.0 - r) / d_scale, 0.5, 0.9995)) for r in s.pole_radii)
            surfaces[code] = replace(s, frequencies_hz=freqs, pole_radii=radii, noise_decay_s=s.noise_decay_s * d_scale)
    mix = float(MIX_BOUNDS[0] + (MIX_BOUNDS[1] - MIX_BOUNDS[0]) / (1.0 + np.exp(-theta[-1])))
    surfaces = [replace(s, noise_mix=mix) for s in surfaces]
    return replace(base, surfaces=tuple(surfaces))


def surface_events(events: ImpactEvents, code: int) -> ImpactEvents:
    keep = np.asarray(events.surface) == code
    return ImpactEvents(*(np.asarray(getattr(events, f))[keep]
                          for f in ("time_s", "impulse_ns", "normal_speed_m_s", "surface", "seed")))


def fit_calibration(recording: np.ndarray, events: list[ImpactEvents], duration_s: float, *,
                    base: ShakerSoundParams | None = None, max_evaluations: int = 150,
                    rate: int = RATE) -> SoundCalibration:
    """Fit the synthesis to ``recording`` (the motion segment: mono, ``rate`` Hz, from motion
    time 0) given the impacts simulated along that motion (``events``: one or more renders'),
    module docstring. Deterministic."""
    from scipy.optimize import minimize, nnls

    base = base or ShakerSoundParams()
    if not events:
        raise AudioError("calibrating the synthesis needs the impacts of at least one render of the motion")
    target_db = spectrum_db(recording, rate)
    heard = target_db > target_db.max() - FLOOR_DB
    target_db = target_db[heard]
    target_power = 10.0 ** (target_db / 10.0)
    codes = [c for c in range(len(SURFACES)) if any(len(surface_events(e, c)) for e in events)]
    if not codes:
        raise AudioError("the simulated renders have no impacts: nothing to calibrate against")
    groups = [name for name, members in GROUPS.items() if any(c in codes for c in members)]
    parts = {c: [surface_events(e, c) for e in events] for c in codes}

    def band_powers(params: ShakerSoundParams) -> np.ndarray:
        """(bands, surfaces) long-term band power of each surface's impacts alone, relative to the recording."""
        columns = []
        for c in codes:
            powers = [10.0 ** (spectrum_db(synthesize(e, duration_s, params, np.random.default_rng(0)), rate)[heard] / 10.0)
                      for e in parts[c]]
            columns.append(np.mean(powers, axis=0) / target_power)
        return np.column_stack(columns)

    def solve(theta: np.ndarray) -> tuple[float, np.ndarray]:
        relative = band_powers(scaled_source(base, theta, groups))
        weights, _ = nnls(relative, np.ones(relative.shape[0]))
        return band_error_db(relative @ weights), weights

    lo, hi = np.log(SCALE_BOUNDS[0]), np.log(SCALE_BOUNDS[1])

    def cost(theta: np.ndarray) -> float:
        inside = np.concatenate([np.clip(theta[:-1], lo, hi), theta[-1:]])
        return solve(inside)[0] + 10.0 * float(np.sum((theta[:-1] - inside[:-1]) ** 2))

    default_mix = float(np.mean([s.noise_mix for s in base.surfaces]))
    p = (default_mix - MIX_BOUNDS[0]) / (MIX_BOUNDS[1] - MIX_BOUNDS[0])
    start = np.concatenate([np.zeros(2 * len(groups)), [np.log(p / (1.0 - p))]])
    before_db, _ = solve(start)
    result = minimize(cost, start, method="Nelder-Mead",
                      options={"maxfev": int(max_evaluations), "xatol": 1e-3, "fatol": 1e-3,
                               "initial_simplex": np.vstack([start] + [start + 0.15 * np.eye(start.size)[i]
                                                                       for i in range(start.size)])})
    theta = np.concatenate([np.clip(result.x[:-1], lo, hi), result.x[-1:]])
    after_db, weights = solve(theta)
    fitted = scaled_source(base, theta, groups)
    surfaces = list(fitted.surfaces)
    for c, w in zip(codes, weights):
        gain = float(np.sqrt(max(w, 1e-12)))
        surfaces[c] = replace(surfaces[c], gains=tuple(g * gain for g in surfaces[c].gains))
    fitted = replace(fitted, surfaces=tuple(surfaces))
    scales = {name: {"frequency": float(np.exp(theta[2 * g])), "decay": float(np.exp(theta[2 * g + 1]))}
              for g, name in enumerate(groups)}
    default = np.mean([10.0 ** (spectrum_db(synthesize(e, duration_s, base, np.random.default_rng(0)), rate)[heard] / 10.0)
                       for e in events], axis=0)  # every surface at once, as the default synthesis sounds
    report = {"spectrum_error_db": {"before_gains": band_error_db(default / target_power), "start": before_db,
                                    "fitted": after_db},
              "evaluations": int(result.nfev), "surfaces_heard": [SURFACES[c] for c in codes],
              "bands_fitted": int(heard.sum()), "bands": int(heard.size),
              "surface_power_weights": {SURFACES[c]: float(w) for c, w in zip(codes, weights)}}
    return SoundCalibration(fitted, scales, float(fitted.surfaces[0].noise_mix), report)
