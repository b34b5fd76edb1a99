"""A normalised similarity between a target sound and a candidate sound.

Raw terms (each 1 for identical features; see the functions):

rhythm: maximum over lags within +-``max_lag_s`` (``RHYTHM_MAX_LAG_S``, 50 ms; the
    callers' ``rhythm_max_lag_s``) of the normalised cross-correlation of the
    mean-removed onset envelopes. 0 compares the onsets at the same instants.
tempo: Pearson correlation of the onset autocorrelations over lags from
    ``min_lag_s`` (50 ms, shorter lags only describe the burst shape) to 2 s.
timbre: exp(-d / ``scale_db``), d the RMS difference in dB of the long-term mel
    spectra after removing each spectrum's mean level (shape only: loudness is a
    separate term).
loudness: exp(-|difference of RMS levels in dB| / ``scale_db``).

Every raw term is in [0, 1]: the correlations (rhythm, tempo) are clipped at 0,
an anti-correlated rhythm being no closer than an unrelated one. Features of
different durations are compared over the common length.

A :class:`Normaliser` maps each raw term onto [0, 1]: 0 at a "chance" level (what
silence or random motion scores against the target), 1 at a "ceiling" (what a
second render of the target, with other seed states, scores against the target),
``(raw - chance) / (ceiling - chance)`` clipped to [0, 1]. The clip at 1 is
deliberate: a candidate cannot be "closer than the target is to itself" in any
meaningful sense, and the identical render (raw above the ceiling) scores 1. The
clip at 0 makes everything no better than chance equally bad.

A term whose ceiling is not above its chance level says nothing about closeness. By
default (``undefined_below=None``, every simulated target) it normalises to 1 if the raw
value reaches both levels, 0 otherwise. A strict normaliser (``undefined_below``, e.g.
``UNDEFINED_SPAN``, a recorded target's) calls a term whose ceiling − chance is below
that margin undefined: it normalises to NaN, never 1, and :func:`similarity` averages
the defined terms only (NaN when no weighted term is defined).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from percussion_gym.audio.features import AudioFeatures
from percussion_gym.errors import AudioError

TERMS = ("rhythm", "tempo", "timbre", "loudness")
RHYTHM_MAX_LAG_S = 0.05  # the rhythm term's default lag search, +- s
# A strict normaliser's margin on ceiling − chance (raw terms, in [0, 1]), measured on the
# built-ins' recorded targets (8 renders, the Matérn target fit, stand-ins by audio.standin).
# Each built-in heard by its own motion's stand-in: the smallest whole-clip span 0.27
# (timbre; rhythm 0.67-0.78, tempo 0.75-0.99), 1-3 of the 80 window terms below 0.1.
# Each motion heard by another's stand-in, another samba take's or a tiled FluidR3 maracas
# hit (12 pairs): rhythm spans 0.009-0.053. The margin is about twice the largest of these.
UNDEFINED_SPAN = 0.1


def _check_compatible(a: AudioFeatures, b: AudioFeatures) -> None:
    if a.rate != b.rate or abs(a.hop_s - b.hop_s) > 1e-12 or a.mel_db.shape != b.mel_db.shape:
        raise AudioError(
            f"features not comparable: rate {a.rate}/{b.rate}, hop {a.hop_s}/{b.hop_s}, mel bands {a.mel_db.size}/{b.mel_db.size}"
        )


def rhythm_term(a: AudioFeatures, b: AudioFeatures, max_lag_s: float = RHYTHM_MAX_LAG_S) -> float:
    """max over |lag| <= max_lag_s of sum x[n] y[n+lag] / (|x| |y|), x, y the
    mean-removed onset envelopes over their common length, clipped at 0; 0 if
    either is flat."""
    _check_compatible(a, b)
    n = min(a.onset.size, b.onset.size)
    x = a.onset[:n] - a.onset[:n].mean() if n else a.onset[:0]
    y = b.onset[:n] - b.onset[:n].mean() if n else b.onset[:0]
    nx, ny = np.linalg.norm(x), np.linalg.norm(y)
    if n == 0 or nx <= 1e-12 or ny <= 1e-12:
        return 0.0
    max_lag = min(int(round(max_lag_s / a.hop_s)), n - 1)
    best = -1.0
    for lag in range(-max_lag, max_lag + 1):
        if lag >= 0:
            c = float(np.dot(x[: n - lag], y[lag:]))
        else:
            c = float(np.dot(x[-lag:], y[: n + lag]))
        best = max(best, c)
    return float(max(0.0, best / (nx * ny)))


def _pearson(x: np.ndarray, y: np.ndarray) -> float:
    x = x - x.mean()
    y = y - y.mean()
    nx, ny = np.linalg.norm(x), np.linalg.norm(y)
    if nx <= 1e-12 or ny <= 1e-12:
        return 0.0
    return float(np.dot(x, y) / (nx * ny))


def tempo_term(a: AudioFeatures, b: AudioFeatures, min_lag_s: float = 0.05) -> float:
    """Pearson correlation of the onset autocorrelations at lags >= min_lag_s
    (common lag range), clipped at 0; 0 if either is flat or the range has < 3 lags."""
    _check_compatible(a, b)
    n = min(a.onset_autocorr.size, b.onset_autocorr.size)
    k0 = int(round(min_lag_s / a.hop_s))
    if n - k0 < 3:
        return 0.0
    return max(0.0, _pearson(a.onset_autocorr[k0:n], b.onset_autocorr[k0:n]))


def timbre_term(a: AudioFeatures, b: AudioFeatures, scale_db: float = 6.0) -> float:
    """exp(-RMS dB difference of the mean-removed long-term mel spectra / scale_db)."""
    _check_compatible(a, b)
    da = a.mel_db - a.mel_db.mean()
    db = b.mel_db - b.mel_db.mean()
    return float(np.exp(-np.sqrt(np.mean((da - db) ** 2)) / scale_db))


def loudness_term(a: AudioFeatures, b: AudioFeatures, scale_db: float = 6.0) -> float:
    """exp(-|RMS level difference in dB| / scale_db): 6 dB apart -> 0.37."""
    return float(np.exp(-abs(a.rms_db - b.rms_db) / scale_db))


_TERM_FUNCTIONS = {"rhythm": rhythm_term, "tempo": tempo_term, "timbre": timbre_term, "loudness": loudness_term}


def raw_terms(target: AudioFeatures, candidate: AudioFeatures,
              rhythm_max_lag_s: float = RHYTHM_MAX_LAG_S) -> dict[str, float]:
    """Every raw term of ``candidate`` against ``target`` (the rhythm term searching
    lags within +-``rhythm_max_lag_s``)."""
    if not (np.isfinite(rhythm_max_lag_s) and rhythm_max_lag_s >= 0):
        raise AudioError(f"rhythm_max_lag_s must be a number >= 0 (s), got {rhythm_max_lag_s!r}")
    out = {name: fn(target, candidate) for name, fn in _TERM_FUNCTIONS.items() if name != "rhythm"}
    return {"rhythm": rhythm_term(target, candidate, rhythm_max_lag_s), **out}


@dataclass(frozen=True)
class Normaliser:
    """Per-term chance and ceiling levels (raw term values). A term whose ceiling
    is not above its chance level (span < ``min_span``) carries no information
    about closeness; it normalises to 1 if the raw value reaches both the ceiling
    and the chance level, 0 otherwise, so that a sound no better than chance never
    gets full credit (:func:`fit_normaliser` warns about such terms). With
    ``undefined_below`` (strict) a term whose span is below it is NaN instead
    (module docstring)."""

    chance: Mapping[str, float]
    ceiling: Mapping[str, float]
    min_span: float = 1e-6
    undefined_below: float | None = None

    def undefined_terms(self) -> list[str]:
        """The terms that normalise to NaN (none unless strict)."""
        if self.undefined_below is None:
            return []
        return [t for t in self.ceiling if self.ceiling[t] - self.chance[t] < self.undefined_below]

    def normalise(self, raw: Mapping[str, float]) -> dict[str, float]:
        out = {}
        undefined = self.undefined_terms()
        for name, value in raw.items():
            c, u = self.chance[name], self.ceiling[name]
            if name in undefined:
                out[name] = float("nan")
            elif u - c < self.min_span:
                out[name] = 1.0 if value >= max(u, c) else 0.0
            else:
                out[name] = float(np.clip((value - c) / (u - c), 0.0, 1.0))
        return out

    @classmethod
    def identity(cls) -> Normaliser:
        """chance 0, ceiling 1 for every term: normalised = clipped raw terms."""
        return cls({t: 0.0 for t in TERMS}, {t: 1.0 for t in TERMS})


def fit_normaliser(
    target: AudioFeatures,
    second_render: AudioFeatures | Sequence[AudioFeatures],
    chance_candidates: Sequence[AudioFeatures],
    reduce: str = "mean",
    rhythm_max_lag_s: float = RHYTHM_MAX_LAG_S,
    undefined_below: float | None = None,
) -> Normaliser:
    """Ceiling = raw terms of ``second_render`` (or the mean over several renders)
    against ``target``; chance = ``reduce`` ("mean" or "max") over the chance
    candidates (e.g. silence, random motion, the target's events shuffled in time).

    "mean" is the default because a single kind of chance candidate is often at
    the ceiling for some term (shuffled target events have the target's loudness
    and timbre; silence has none of them); "max" is the stricter choice when every
    candidate is a fair chance level for every term. ``rhythm_max_lag_s``: as in
    :func:`raw_terms`; score candidates with the same value. ``undefined_below``: as in
    :class:`Normaliser` (None: the default rule)."""
    renders = [second_render] if isinstance(second_render, AudioFeatures) else list(second_render)
    if not renders or not chance_candidates:
        raise AudioError("fit_normaliser needs at least one second render and one chance candidate")
    if reduce not in ("mean", "max"):
        raise AudioError(f"reduce must be 'mean' or 'max', got {reduce!r}")
    ceil_raw = [raw_terms(target, r, rhythm_max_lag_s) for r in renders]
    chance_raw = [raw_terms(target, c, rhythm_max_lag_s) for c in chance_candidates]
    agg = np.mean if reduce == "mean" else np.max
    ceiling = {t: float(np.mean([r[t] for r in ceil_raw])) for t in TERMS}
    chance = {t: float(agg([r[t] for r in chance_raw])) for t in TERMS}
    normaliser = Normaliser(chance, ceiling, undefined_below=undefined_below)
    margin = normaliser.min_span if undefined_below is None else undefined_below
    bad = [t for t in TERMS if ceiling[t] - chance[t] < margin]
    if bad:
        meaning = "they only tell 'at the ceiling or not'" if undefined_below is None else "they are undefined (NaN)"
        warnings.warn(
            f"similarity terms {bad} have a ceiling not above their chance level "
            f"(chance {[chance[t] for t in bad]}, ceiling {[ceiling[t] for t in bad]}): {meaning}",
            stacklevel=2,
        )
    return normaliser


DEFAULT_WEIGHTS = {"rhythm": 0.4, "tempo": 0.2, "timbre": 0.2, "loudness": 0.2}


def similarity(
    target_features: AudioFeatures,
    candidate_features: AudioFeatures,
    normaliser: Normaliser | None = None,
    weights: Mapping[str, float] | None = None,
    rhythm_max_lag_s: float = RHYTHM_MAX_LAG_S,
) -> tuple[float, dict[str, float]]:
    """(weighted mean of the normalised terms in [0, 1], {term: normalised value}).
    Without a normaliser the raw terms are clipped to [0, 1]. Terms with weight 0
    or missing from ``weights`` do not count, nor do undefined (NaN) terms, the
    weights of the others renormalised; NaN if no weighted term is defined.
    ``rhythm_max_lag_s``: as in :func:`raw_terms` (the normaliser must have been
    fitted with the same value)."""
    normaliser = normaliser or Normaliser.identity()
    weights = dict(DEFAULT_WEIGHTS if weights is None else weights)
    unknown = set(weights) - set(TERMS)
    if unknown:
        raise AudioError(f"unknown similarity terms {sorted(unknown)}; known: {TERMS}")
    if any(w < 0 for w in weights.values()) or sum(weights.values()) <= 0:
        raise AudioError(f"weights must be non-negative with a positive sum, got {weights}")
    terms = normaliser.normalise(raw_terms(target_features, candidate_features, rhythm_max_lag_s))
    counted = {t: w for t, w in weights.items() if not np.isnan(terms[t])}
    if sum(counted.values()) <= 0:
        return float("nan"), terms
    total = sum(counted[t] * terms[t] for t in TERMS if t in counted) / sum(counted.values())
    return float(total), terms


def quiet_normaliser(target: AudioFeatures, second, chance: list[AudioFeatures],
                     rhythm_max_lag_s: float, undefined_below: float | None) -> Normaliser:
    """:func:`fit_normaliser` without its warning about terms whose ceiling is not above chance."""
    # quiet windows (the lead-in) have terms whose ceiling is not above chance:
    # expected there, and handled by Normaliser; no warning per window
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fit_normaliser(target, second, chance, rhythm_max_lag_s=rhythm_max_lag_s,
                              undefined_below=undefined_below)
