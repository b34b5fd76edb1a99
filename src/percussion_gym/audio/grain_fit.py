"""The grain model's calibration of the synthesis (the grains, the microphone and the room;
the env's calibration_model "grain"; the plain model: :mod:`percussion_gym.audio.plain_fit`): from a recording
of the instrument alone, with no motion (:func:`calibrate_instrument`), or from a take
along the motion (:func:`fit_sound`).

A recording of the shaker shaken in any way (one hit, a few strokes, a take whose motion
was never captured) cannot be lined up with simulated impacts, but its long-term
spectrum and its texture belong to the instrument and the microphone, not to the motion.
The simulated caxixi is shaken along a generic motion of a hand's size
(:func:`generic_shake_poses`), and the synthesis is fitted to the recording:

* the source, by Nelder-Mead (in logs, within bounds): per surface group a scale of the
  resonance frequencies and of the ring times; the noise share (``noise_mix``); the
  frequency dependence of the ring times (ring time x (f / ``DECAY_REFERENCE_HZ``)^-alpha:
  high modes of a real shell die sooner); the spread of the resonances from grain to
  grain (:class:`~percussion_gym.audio.synthesis.GrainSound`); the search's cost is the
  spectrum error plus ``RIDGE_WEIGHT`` times the gap in ridge height (narrow resonance
  lines are the source's, not the microphone's);
* at every step, every resonance's gain (non-negative least squares on the band powers:
  how strongly a mode rings depends on where the seeds strike) and
  the microphone's colouring (:class:`~percussion_gym.audio.synthesis.MicRoom`: gains at
  ``EQ_NODES_HZ``, half an octave apart, by ridge-regularised least squares on the dB
  residual, within +-``EQ_LIMIT_DB``): both are linear, so they are solved, not searched;
* then the texture, on a small grid and from its best point by Nelder-Mead: grains per
  impact, their spread in time, the room's reverberation and the resonances' spread, the
  point whose texture figures (:mod:`~percussion_gym.audio.texture`) are closest to the
  recording's (:func:`texture_distance`).

The level is the recording's: a take recorded at another gain differs by that gain.

The fit is judged on audio it has not seen: :func:`held_out_split` cuts the recording at a
gap between strokes or hits (or, for a continuous take, in the middle); the synthesis is
fitted to the first part, and ``spectrum_error_db.held_out`` (level-matched:
:func:`predicted_spectrum_error_db`) and ``texture.held_out`` are the second part's. A
recording that cannot be split (a single hit) reports ``held_out: null`` and is fitted whole.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from percussion_gym.audio.plain_fit import GROUPS, MIX_BOUNDS, scaled_source, surface_events
from percussion_gym.audio.sound_calibration import FLOOR_DB, FMAX_HZ, FMIN_HZ, SoundCalibration, band_error_db, spectrum_db
from percussion_gym.audio.synthesis import RATE, GrainSound, MicRoom, ShakerSoundParams, synthesize
from percussion_gym.audio.texture import FIGURES, texture
from percussion_gym.errors import AudioError
from percussion_gym.sim.events import SURFACES, ImpactEvents

SHAKE_S = 2.0  # the generic shake's length, s
SHAKE_HZ = 5.0  # its stroke rate: a brisk hand
SHAKE_AMPLITUDE_M = 0.04  # its stroke amplitude along the basket's axis, m
SHAKE_RAMP_S = 0.25  # it starts from rest over this long; the texture and spectrum skip it
SHAKE_RENDERS = 2  # seed states whose impacts the fit hears
SCALE_BOUNDS = (0.5, 3.0)  # frequency and ring-time scales searched within these
ALPHA_BOUNDS = (-1.0, 2.0)
CONTACT_BOUNDS = (0.2, 2.0)
SPREAD_BOUNDS = (0.0, 0.3)
DECAY_REFERENCE_HZ = 4000.0
EQ_NODES_HZ = tuple(float(f) for f in FMIN_HZ * 2.0 ** (0.5 * np.arange(11)))  # 500 Hz .. 16 kHz
EQ_LIMIT_DB = 20.0
MIN_RECORDING_S = 0.08  # sound-calibrate's shortest recording: one hit and its decay (its spectrum and texture frames)
SPLIT_GAP_DB = 10.0  # a gap between strokes, for the held-out split: this far under the strokes on both sides
SPLIT_LEVEL_DB = 20.0  # the held-out part holds a stroke within this of the take's peak (not only a decay)
BAND_SHARE_DB = 20.0  # a recording with less of its power than this (dB) in the fitted bands is not a shaker
EQ_SMOOTHING = 1.0  # ridge weight on the EQ's second differences (dB per node²)
TEXTURE_GRID = {"grains_per_impact": (4, 16, 48), "spread_s": (1e-3, 2e-3, 4e-3, 8e-3, 16e-3),
                "room": ((0.0, 0.0), (0.1, 0.03), (0.2, 0.05), (0.1, 0.1), (0.15, 0.2), (0.25, 0.3), (0.4, 0.4))}
TEXTURE_SCALES = {"quiet_frame_fraction": 0.1, "grain_rate_hz": 10.0, "ridge_height_db": 1.0}
RIDGE_WEIGHT = 0.5  # dB of spectrum error one dB of ridge-height gap costs in the source's search
FORMAT_SOURCE = "instrument"  # the calibration report's "source": no motion


def generic_shake_poses(duration_s: float = SHAKE_S, frequency_hz: float = SHAKE_HZ,
                        amplitude_m: float = SHAKE_AMPLITUDE_M) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, poses (N, 7) [x y z qw qx qy qz]) of a caxixi shaken upright along its axis at
    ``frequency_hz`` with ``amplitude_m`` (and a third of it sideways, out of phase, as a
    hand does), at the physics rate, rising from rest over ``SHAKE_RAMP_S``."""
    from percussion_gym.sim.scene import DEFAULT_TIMESTEP_S

    t = np.arange(int(round(duration_s / DEFAULT_TIMESTEP_S)) + 1) * DEFAULT_TIMESTEP_S
    stroke = amplitude_m * np.clip(t / SHAKE_RAMP_S, 0.0, 1.0)
    poses = np.zeros((t.size, 7))
    poses[:, 3] = 1.0
    poses[:, 0] = 0.3 + stroke / 3.0 * np.sin(2 * np.pi * frequency_hz * t + 1.0)
    poses[:, 2] = 0.4 + stroke * np.sin(2 * np.pi * frequency_hz * t)
    return t, poses


def shake_impacts(renders: int = SHAKE_RENDERS, seed: int = 0) -> list[ImpactEvents]:
    """The impacts of ``renders`` seed states (from ``default_rng(seed)``) of the generic shake."""
    from percussion_gym.audio.render import render_poses
    from percussion_gym.sim.scene import target_scene

    model = target_scene()
    rng = np.random.default_rng(seed)
    t, poses = generic_shake_poses()
    return [render_poses(t, poses, rng, model=model).events for _ in range(int(renders))]


def after_ramp(audio: np.ndarray) -> np.ndarray:
    """The generic shake's audio after its ramp (what the fit hears of it)."""
    return audio[int(round(SHAKE_RAMP_S * RATE)):]


def _eq_basis(centres_hz: np.ndarray) -> np.ndarray:
    """(bands, nodes): the EQ's dB at each band centre per node (linear in log f, flat beyond)."""
    eye = np.eye(len(EQ_NODES_HZ))
    logs = np.log(EQ_NODES_HZ)
    return np.column_stack([np.interp(np.log(centres_hz), logs, eye[k]) for k in range(len(EQ_NODES_HZ))])


def _solve_eq(residual_db: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """The smooth EQ (dB per node) closest to ``residual_db`` (bands), within +-EQ_LIMIT_DB."""
    k = basis.shape[1]
    second = np.diff(np.eye(k), 2, axis=0)
    lhs = basis.T @ basis + EQ_SMOOTHING * second.T @ second + 1e-3 * np.eye(k)
    return np.clip(np.linalg.solve(lhs, basis.T @ residual_db), -EQ_LIMIT_DB, EQ_LIMIT_DB)


def _source(base: ShakerSoundParams, theta: np.ndarray, groups: list[str], grain: GrainSound) -> ShakerSoundParams:
    """``base`` with theta's scales and mix (:func:`calibration._scaled`), then its contact
    time scale (log), ring-time slope alpha and its grain's resonance spread."""
    scaled = scaled_source(base, theta[:-3], groups)
    contact = float(np.exp(np.clip(theta[-3], *np.log(CONTACT_BOUNDS))))
    alpha = float(np.clip(theta[-2], *ALPHA_BOUNDS))
    surfaces = []
    for s in scaled.surfaces:
        radii = tuple(float(np.clip(1.0 - (1.0 - r) * (f / DECAY_REFERENCE_HZ) ** alpha, 0.5, 0.9995))
                      for f, r in zip(s.frequencies_hz, s.pole_radii))
        surfaces.append(replace(s, pole_radii=radii, contact_time_s=s.contact_time_s * contact))
    spread = float(np.clip(theta[-1], *SPREAD_BOUNDS))
    return replace(scaled, surfaces=tuple(surfaces), grain=replace(grain, resonance_spread=spread))


def _band_share_db(x: np.ndarray) -> float:
    """The power between ``FMIN_HZ`` and ``FMAX_HZ`` relative to the whole recording's, dB."""
    power = np.abs(np.fft.rfft(x.astype(np.float64))) ** 2
    freqs = np.fft.rfftfreq(x.size, 1.0 / RATE)
    inside = power[(freqs >= FMIN_HZ) & (freqs <= FMAX_HZ)].sum()
    return float(10.0 * np.log10(max(inside, 1e-30) / max(power.sum(), 1e-30)))


def _require_band_share(x: np.ndarray, path: str, bands_heard: int | None = None) -> None:
    """An :class:`AudioError` when too little of ``x``'s power lies in the fitted bands (hum,
    rumble), or (``bands_heard``) fewer than 4 of them are heard."""
    share_db = _band_share_db(x)
    if share_db < -BAND_SHARE_DB or (bands_heard is not None and bands_heard < 4):
        heard = "" if bands_heard is None else f" ({bands_heard} bands heard)"
        raise AudioError(f"{path}: only {share_db:.0f} dB of its power lies between {FMIN_HZ:.0f} and {FMAX_HZ:.0f} Hz"
                         f"{heard}: not a shaker recording (a shaker is a broadband grain)")


def _level_matched_error(model_db: np.ndarray, target_db: np.ndarray) -> float:
    """RMS dB difference after the best single gain (the shape's error)."""
    d = model_db - target_db
    return float(np.sqrt(np.mean((d - d.mean()) ** 2)))


def texture_distance(a: dict, b: dict) -> float:
    """Sum over the texture figures of |a - b| / ``TEXTURE_SCALES``."""
    return float(sum(abs(a[f] - b[f]) / TEXTURE_SCALES[f] for f in FIGURES))


def held_out_split(recording: np.ndarray, rate: int = RATE) -> int | None:
    """The sample where ``recording`` is cut into the part a calibration is fitted on and the
    part it is judged on. On its 10 ms envelope: at the gap between strokes or hits nearest
    its middle (a dip ``SPLIT_GAP_DB`` under the loudest frame on either side, with a stroke
    after it within ``SPLIT_LEVEL_DB`` of the take's peak), else (a continuous take) at its
    middle if both halves reach that level. None when there is no such cut, or a part would
    be shorter than ``MIN_RECORDING_S`` (a single hit: what follows it is its decay)."""
    x = np.asarray(recording, dtype=np.float64).reshape(-1)
    hop = int(round(0.01 * rate))
    n = x.size // hop
    if n < 3:
        return None
    env = 10.0 * np.log10(np.maximum(np.mean(x[: n * hop].reshape(n, hop) ** 2, axis=1), 1e-20))
    before, after = np.maximum.accumulate(env), np.maximum.accumulate(env[::-1])[::-1]
    loud = env.max() - SPLIT_LEVEL_DB
    gaps = [k for k in range(1, n - 1) if before[k] - env[k] >= SPLIT_GAP_DB and after[k] - env[k] >= SPLIT_GAP_DB
            and after[k + 1] >= loud and env[k] <= env[k - 1] and env[k] <= env[k + 1]]
    if gaps:
        k = min(gaps, key=lambda g: abs(g - n / 2))
    elif before[n // 2 - 1] >= loud and after[n // 2] >= loud:
        k = n // 2
    else:
        return None
    cut = k * hop + hop // 2
    return cut if min(cut, x.size - cut) >= MIN_RECORDING_S * rate else None


def calibrate_instrument(recording: np.ndarray, rate: int = RATE, *, path: str = "recording", seed: int = 0,
                         max_evaluations: int = 160, base: ShakerSoundParams | None = None,
                         texture_grid: dict | None = None, texture_evaluations: int = 40,
                         source_rate: int | None = None) -> SoundCalibration:
    """Fit the synthesis to ``recording`` (mono, ``rate`` Hz = the synthesis rate; recorded
    at ``source_rate``) of the instrument alone, against the generic shake (module
    docstring; :func:`fit_sound`). Deterministic for a ``seed`` (the generic shake's seed states)."""
    length_s = np.asarray(recording).reshape(-1).size / float(rate)
    if length_s < MIN_RECORDING_S:
        raise AudioError(f"{path}: the recording is {1e3 * length_s:.1f} ms long: too short to calibrate on (at least "
                         f"{1e3 * MIN_RECORDING_S:.0f} ms: a hit and its decay, or a few strokes)")
    from percussion_gym.audio.shaker_check import check_shaker

    x = np.asarray(recording, dtype=np.float32).reshape(-1)
    shaker = None
    if int(rate) == RATE:  # (another rate is refused by the fit, naming the rate)
        _require_band_share(x, path)
        shaker = check_shaker(x, rate, source_rate, path)
    cut = held_out_split(x, rate)
    calibration = fit_sound(x if cut is None else x[:cut], shake_impacts(seed=seed), SHAKE_S, rate,
                            skip_s=SHAKE_RAMP_S, path=path, max_evaluations=max_evaluations, base=base,
                            texture_grid=texture_grid, texture_evaluations=texture_evaluations, source_rate=source_rate)
    report = calibration.report
    if cut is None:
        report["held_out"] = {"split_s": None, "reason": "too short to split: no gap between strokes or hits leaves "
                              f"two parts of {MIN_RECORDING_S:g} s or more, each with a stroke (a single hit?)"}
        report["spectrum_error_db"]["held_out"] = None
        report["texture"]["held_out"] = None
    else:
        report["held_out"] = {"split_s": cut / rate, "fitted_on_s": [0.0, cut / rate],
                              "held_out_s": [cut / rate, x.size / rate]}
        report["spectrum_error_db"]["held_out"] = predicted_spectrum_error_db(calibration.sound, x[cut:], seed)
        report["texture"]["held_out"] = texture(x[cut:], RATE).as_dict()  # the held-out part's, beside "fitted"
    report["shaker_check"] = shaker
    calibration.report.update({"source": FORMAT_SOURCE, "seed": int(seed), "shake": {
        "duration_s": SHAKE_S, "frequency_hz": SHAKE_HZ, "amplitude_m": SHAKE_AMPLITUDE_M, "renders": SHAKE_RENDERS}})
    return calibration


def predicted_spectrum_error_db(sound: ShakerSoundParams, recording: np.ndarray, seed: int = 0) -> float:
    """How far the generic shake synthesised by ``sound`` lies from ``recording``'s long-term
    spectrum, in the bands the recording is heard in (within ``FLOOR_DB`` of its loudest),
    after the best single gain: the error of a calibration on a take it was not fitted to."""
    x = np.asarray(recording, dtype=np.float32).reshape(-1)
    target_db = spectrum_db(x, RATE)
    heard = target_db > target_db.max() - FLOOR_DB
    first = int(round(SHAKE_RAMP_S * RATE))
    renders = [synthesize(e, SHAKE_S, sound, np.random.default_rng(k))[first:]
               for k, e in enumerate(shake_impacts(seed=seed))]
    model_db = 10.0 * np.log10(np.mean([10.0 ** (spectrum_db(a, RATE)[heard] / 10.0) for a in renders], axis=0))
    return _level_matched_error(model_db, target_db[heard])


def fit_sound(recording: np.ndarray, events: list[ImpactEvents], duration_s: float, rate: int = RATE, *,
              skip_s: float = 0.0, path: str = "recording", max_evaluations: int = 160,
              base: ShakerSoundParams | None = None, texture_grid: dict | None = None,
              texture_evaluations: int = 40, source_rate: int | None = None) -> SoundCalibration:
    """Fit the synthesis of ``events`` (one or more renders' impacts over ``duration_s``;
    their audio from ``skip_s`` on is heard) to ``recording`` (mono, at the synthesis rate):
    the long-term spectrum and the texture, module docstring. The report holds
    ``spectrum_error_db`` (``before``: the default synthesis at the recording's level;
    ``source_only``: the fitted source without the microphone's colouring; ``fitted``), the
    texture figures of the recording, the default and the fitted model, and the EQ.
    ``texture_grid``: the texture's grid (default ``TEXTURE_GRID``), from whose best point
    ``texture_evaluations`` steps of Nelder-Mead refine it. ``source_rate``: the rate the
    recording was made at (bands above 0.45 of it are not fitted: the recorder held nothing there)."""
    if int(rate) != RATE:
        raise AudioError(f"{path}: calibrate at the synthesis rate {RATE} Hz (read_recording resamples), got {rate}")
    from percussion_gym.audio.features import compute_features

    x = np.asarray(recording, dtype=np.float32).reshape(-1)
    target_db = spectrum_db(x, RATE)
    centres = compute_features(np.zeros(2048, np.float32), RATE, fmin=FMIN_HZ, fmax=FMAX_HZ, max_lag_s=0.0).mel_centres_hz
    # bands the recorder could hold: below 0.45 of its own rate (a 22.05 kHz take has nothing above 10 kHz)
    recorded = centres < (np.inf if source_rate is None else 0.45 * float(source_rate))
    heard = recorded & (target_db > target_db[recorded].max() - FLOOR_DB)
    _require_band_share(x, path, int(heard.sum()))
    if not events or not any(len(e) for e in events):
        raise AudioError(f"{path}: the simulated renders have no impacts: nothing to calibrate against")
    fit = _Fit(target_db[heard], heard, centres, texture(x, RATE).as_dict(), events, duration_s,
               int(round(skip_s * RATE)), replace(base or ShakerSoundParams(), grain=None, mic=None))
    source, eq_db, theta, evaluations = fit.source(max_evaluations)
    fitted = fit.textured(source, eq_db, TEXTURE_GRID if texture_grid is None else texture_grid, texture_evaluations)
    fitted = fit.levelled(fitted)
    audios = fit.audio(fitted)
    default_audio = fit.audio(fit.base)
    source_only = fit.audio(replace(fitted, mic=replace(fitted.mic, eq_db=tuple(0.0 for _ in fitted.mic.eq_db))))
    fitted_texture, fitted_sd = _texture_stats(audios)
    report = {
        "source": "motion", "recording": path,
        "spectrum_error_db": {"before": _level_matched_error(fit.mean_db(default_audio), fit.target_db),
                              "source_only": _level_matched_error(fit.mean_db(source_only), fit.target_db),
                              "fitted": band_error_db(10.0 ** ((fit.mean_db(audios) - fit.target_db) / 10.0))},
        "texture": {"recording": fit.target_texture, "before": _texture_stats(default_audio)[0],
                    "fitted": fitted_texture, "fitted_sd": fitted_sd},
        "eq": {"hz": list(EQ_NODES_HZ), "db": list(fitted.mic.eq_db)},
        "grain": {"grains_per_impact": fitted.grain.grains_per_impact, "spread_s": fitted.grain.spread_s,
                  "resonance_spread": fitted.grain.resonance_spread},
        "room": {"rt60_s": fitted.mic.rt60_s, "wet": fitted.mic.wet},
        "decay_slope_alpha": float(theta[-2]), "contact_time_scale": float(np.exp(theta[-3])),
        "source_rate_hz": source_rate,
        "evaluations": evaluations, "surfaces_heard": [SURFACES[c] for c in fit.codes],
        "bands_fitted": int(heard.sum()), "bands": int(heard.size), "renders": len(events),
    }
    scales = {name: {"frequency": float(np.exp(theta[2 * g])), "decay": float(np.exp(theta[2 * g + 1]))}
              for g, name in enumerate(fit.groups)}
    return SoundCalibration(fitted, scales, float(fitted.surfaces[0].noise_mix), report)


def _texture_stats(audios: list[np.ndarray]) -> tuple[dict, dict]:
    """(mean of every texture figure and the span, SD of every figure) over ``audios``."""
    found = [texture(a, RATE).as_dict() for a in audios]
    mean = {f: float(np.mean([t[f] for t in found])) for f in (*FIGURES, "span_s")}
    sd = {f: float(np.std([t[f] for t in found], ddof=1)) for f in FIGURES} if len(found) > 1 else \
        {f: float("nan") for f in FIGURES}
    return mean, sd


class _Fit:
    """One fit of :func:`fit_sound`: the recording's bands and texture, the renders' impacts
    and what is heard of them, and the stages (source, texture, level)."""

    def __init__(self, target_db: np.ndarray, heard: np.ndarray, centres_hz: np.ndarray, target_texture: dict,
                 events: list[ImpactEvents], duration_s: float, first: int, base: ShakerSoundParams):
        self.target_db, self.heard, self.target_texture = target_db, heard, target_texture
        self.events, self.duration_s, self.first, self.base = events, duration_s, first, base
        self.codes = [c for c in range(len(SURFACES)) if any(len(surface_events(e, c)) for e in events)]
        self.groups = [name for name, members in GROUPS.items() if any(c in self.codes for c in members)]
        self.parts = {c: [surface_events(e, c) for e in events] for c in self.codes}
        self.columns = [(c, j) for c in self.codes for j in range(len(base.surfaces[c].frequencies_hz))]
        self.basis = _eq_basis(centres_hz[heard])

    def audio(self, params: ShakerSoundParams, events: list[ImpactEvents] | None = None) -> list[np.ndarray]:
        """The renders (``events``, default all of them) synthesised by ``params``, the heard part."""
        return [synthesize(e, self.duration_s, params, np.random.default_rng(k))[self.first:]
                for k, e in enumerate(self.events if events is None else events)]

    def mean_db(self, audios: list[np.ndarray]) -> np.ndarray:
        """The renders' mean long-term band power in the fitted bands, dB."""
        return 10.0 * np.log10(np.mean([10.0 ** (spectrum_db(a, RATE)[self.heard] / 10.0) for a in audios], axis=0))

    def _solve(self, params: ShakerSoundParams) -> tuple[float, np.ndarray, np.ndarray, float]:
        """(spectrum error dB, resonance power weights, EQ dB, ridge height dB) of a source:
        NNLS and the EQ, alternated; the ridge of the renders as weighted and coloured.
        Every resonance of a surface rings with the same texture noise, so that their
        weighted sum is the surface's sound."""
        from scipy.optimize import nnls

        audio = [self.audio(_one_mode(params, c, j), self.parts[c]) for c, j in self.columns]
        bands = np.column_stack([np.mean([10.0 ** (spectrum_db(a, RATE)[self.heard] / 10.0) for a in per], axis=0)
                                 for per in audio])
        eq = np.zeros(self.basis.shape[1])
        for _ in range(3):
            goal = 10.0 ** ((self.target_db - self.basis @ eq) / 10.0)
            weights, _ = nnls(bands / goal[:, None], np.ones(goal.size))
            model_db = 10.0 * np.log10(np.maximum(bands @ weights, 1e-30))
            eq = _solve_eq(self.target_db - model_db, self.basis)
        mic = MicRoom(EQ_NODES_HZ, tuple(float(g) for g in eq))
        mixes = [mic.apply(sum(np.sqrt(w) * per[k] for w, per in zip(weights, audio)), RATE)
                 for k in range(len(self.events))]
        ridge = float(np.mean([texture(m, RATE).ridge_height_db for m in mixes]))
        return band_error_db(10.0 ** ((model_db + self.basis @ eq - self.target_db) / 10.0)), weights, eq, ridge

    def source(self, max_evaluations: int) -> tuple[ShakerSoundParams, tuple[float, ...], np.ndarray, int]:
        """(the fitted source with its resonances' gains, its EQ dB, theta, evaluations): Nelder-Mead
        on the spectrum error plus ``RIDGE_WEIGHT`` times the ridge-height gap."""
        from scipy.optimize import minimize

        grain0 = GrainSound()
        lo, hi = np.log(SCALE_BOUNDS[0]), np.log(SCALE_BOUNDS[1])
        n_scales = 2 * len(self.groups)

        def clipped(theta: np.ndarray) -> np.ndarray:
            out = theta.copy()
            out[:n_scales] = np.clip(theta[:n_scales], lo, hi)
            out[-3] = np.clip(theta[-3], *np.log(CONTACT_BOUNDS))
            out[-2] = np.clip(theta[-2], *ALPHA_BOUNDS)
            out[-1] = np.clip(theta[-1], *SPREAD_BOUNDS)
            return out

        def cost(theta: np.ndarray) -> float:
            inside = clipped(theta)
            error_db, _, _, ridge_db = self._solve(_source(self.base, inside, self.groups, grain0))
            ridge_gap = abs(ridge_db - self.target_texture["ridge_height_db"]) / TEXTURE_SCALES["ridge_height_db"]
            return error_db + RIDGE_WEIGHT * ridge_gap + 10.0 * float(np.sum((theta - inside) ** 2))

        mix = float(np.mean([s.noise_mix for s in self.base.surfaces]))
        p = (mix - MIX_BOUNDS[0]) / (MIX_BOUNDS[1] - MIX_BOUNDS[0])
        start = np.concatenate([np.zeros(n_scales), [np.log(p / (1.0 - p)), 0.0, 0.0, grain0.resonance_spread]])
        steps = np.concatenate([np.full(n_scales, 0.3), [0.5, 0.4, 0.5, 0.08]])
        result = minimize(cost, start, method="Nelder-Mead", options={
            "maxfev": int(max_evaluations), "xatol": 1e-3, "fatol": 1e-3, "initial_simplex": _simplex(start, steps)})
        theta = clipped(result.x)
        source = _source(self.base, theta, self.groups, grain0)
        _, weights, eq, _ = self._solve(source)
        surfaces = list(source.surfaces)
        for (c, j), w in zip(self.columns, weights):
            gains = list(surfaces[c].gains)
            gains[j] *= float(np.sqrt(max(w, 1e-12)))
            surfaces[c] = replace(surfaces[c], gains=tuple(gains))
        return replace(source, surfaces=tuple(surfaces)), tuple(float(g) for g in eq), theta, int(result.nfev)

    def textured(self, source: ShakerSoundParams, eq_db: tuple[float, ...], grid: dict,
                 evaluations: int) -> ShakerSoundParams:
        """``source`` with the grain and room whose texture is closest to the recording's:
        the grid's best point, then Nelder-Mead from it."""
        from scipy.optimize import minimize

        def distance(params: ShakerSoundParams) -> float:
            return texture_distance(_texture_stats(self.audio(params))[0], self.target_texture)

        best = None
        for grains in grid["grains_per_impact"]:
            for spread_s in grid["spread_s"]:
                for rt60_s, wet in grid["room"]:
                    params = replace(source, grain=replace(source.grain, grains_per_impact=grains, spread_s=spread_s),
                                     mic=MicRoom(EQ_NODES_HZ, eq_db, rt60_s, wet))
                    d = distance(params)
                    if best is None or d < best[0]:
                        best = (d, params)
        d0, start = best

        def moved(x: np.ndarray) -> ShakerSoundParams:
            """``start`` with x = (log grains, log spread s, room RT60 s, wet, resonance spread)."""
            grain = replace(start.grain, grains_per_impact=int(np.clip(round(np.exp(x[0])), 1, 256)),
                            spread_s=float(np.clip(np.exp(x[1]), 2e-4, 0.05)),
                            resonance_spread=float(np.clip(x[4], *SPREAD_BOUNDS)))
            room = replace(start.mic, rt60_s=float(np.clip(x[2], 0.0, 0.6)), wet=float(np.clip(x[3], 0.0, 0.6)))
            return replace(start, grain=grain, mic=room)

        x0 = np.array([np.log(start.grain.grains_per_impact), np.log(start.grain.spread_s), start.mic.rt60_s,
                       start.mic.wet, start.grain.resonance_spread])
        local = minimize(lambda x: distance(moved(x)), x0, method="Nelder-Mead", options={
            "maxfev": int(evaluations), "xatol": 1e-3, "fatol": 1e-3,
            "initial_simplex": _simplex(x0, np.array([0.7, 0.5, 0.05, 0.05, 0.03]))})
        return moved(local.x) if local.fun < d0 else start

    def levelled(self, fitted: ShakerSoundParams) -> ShakerSoundParams:
        """``fitted`` with its EQ and level solved again on its texture (the grain and room
        move them a little)."""
        residual = self.target_db - self.mean_db(self.audio(fitted))
        eq_db = tuple(float(g) for g in np.clip(np.asarray(fitted.mic.eq_db)
                                                + _solve_eq(residual - residual.mean(), self.basis),
                                                -EQ_LIMIT_DB, EQ_LIMIT_DB))
        fitted = replace(fitted, mic=replace(fitted.mic, eq_db=eq_db))
        gain_db = float(np.mean(self.target_db - self.mean_db(self.audio(fitted))))
        return replace(fitted, level=fitted.level * 10.0 ** (gain_db / 20.0))


def _one_mode(params: ShakerSoundParams, c: int, j: int) -> ShakerSoundParams:
    """``params`` with surface ``c`` ringing its resonance ``j`` alone."""
    s = params.surfaces[c]
    single = replace(s, frequencies_hz=s.frequencies_hz[j:j + 1], pole_radii=s.pole_radii[j:j + 1],
                     gains=s.gains[j:j + 1])
    return replace(params, surfaces=tuple(single if k == c else t for k, t in enumerate(params.surfaces)))


def _simplex(start: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Nelder-Mead's first simplex: ``start`` and one step along each axis."""
    return np.vstack([start] + [start + steps[i] * np.eye(start.size)[i] for i in range(start.size)])
