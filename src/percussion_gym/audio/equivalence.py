"""Is a cheaper physics the same sound? Render one motion with the current and a
candidate scene over many seed states and compare the two distributions.

The seeds are chaotic: two renders of one motion from two seed states never sound the
same, so a candidate cannot be asked to reproduce a render. It is asked to sound like
the current physics as much as the current physics sounds like itself. For each term
(the similarity's rhythm, tempo, timbre and loudness, and the impact rate):

* **render to render**: the mean of the term over pairs of distinct current renders
  (i ≠ j);
* **across**: the mean over current render i against candidate render j (i ≠ j; the same
  index may start from the same seed places).

The candidate passes a term when the 95 % interval of across − render to render (a
bootstrap over the seed states of both sides) reaches 0: it is not measurably further
from the current physics than that is from itself (an interval above 0 passes too). It
passes the test when it passes every term and no seed left its basket in any candidate
render (sample by sample, the runner's bounding cylinder) and no render went unstable.
A null candidate, the current physics from other seed states, fails a term about one
time in 40 by chance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from percussion_gym.audio.features import compute_features
from percussion_gym.audio.similarity import TERMS, raw_terms
from percussion_gym.audio.synthesis import RATE, ShakerSoundParams, synthesize
from percussion_gym.errors import AudioError
from percussion_gym.sim.impacts import simulate_impacts
from percussion_gym.sim.scene import scene_info

EQUIVALENCE_TERMS = (*TERMS, "impact_rate")
N_BOOTSTRAP = 2000


@dataclass(frozen=True)
class PhysicsRenders:
    """Renders of one motion by one scene: per seed state its features, impact rate and health."""

    features: list
    impacts_per_s: np.ndarray  # (n,) extracted impacts per second
    # (n,) the seeds' momentum exchange beyond gravity, sum of m |dv| over steps and seeds per
    # second (N): the physics' own measure, before any extraction of impacts
    exchange_n: np.ndarray
    n_outside_samples: np.ndarray  # (n,) seed-samples outside the basket
    unstable: np.ndarray  # (n,) bool
    wall_s: float  # physics wall time of all renders


@dataclass(frozen=True)
class TermComparison:
    within_mean: float  # current vs current, i != j
    across_mean: float  # current i vs candidate j, i != j
    difference_ci: tuple[float, float]  # 95 % bootstrap interval of across - within
    candidate_within_mean: float  # candidate vs candidate, i != j (reported, not tested)

    @property
    def passed(self) -> bool:
        return bool(self.difference_ci[1] >= 0.0)


@dataclass(frozen=True)
class Equivalence:
    terms: dict  # name -> TermComparison
    n_states: int
    candidate_outside_samples: int
    candidate_unstable: int
    speedup: float  # current physics wall time / candidate's
    impacts_per_s: tuple[float, float]  # mean over states: current, candidate
    exchange_n: tuple[float, float]  # the seeds' momentum exchange per second, mean: current, candidate

    @property
    def passed(self) -> bool:
        return (all(c.passed for c in self.terms.values()) and self.candidate_outside_samples == 0
                and self.candidate_unstable == 0)

    def as_dict(self) -> dict:
        return {"passed": self.passed, "n_states": self.n_states, "speedup": self.speedup,
                "candidate_outside_samples": self.candidate_outside_samples,
                "candidate_unstable": self.candidate_unstable, "impacts_per_s": list(self.impacts_per_s),
                "exchange_n": list(self.exchange_n),
                "terms": {name: {"within_mean": c.within_mean, "across_mean": c.across_mean,
                                 "difference_ci": list(c.difference_ci), "candidate_within_mean": c.candidate_within_mean,
                                 "passed": c.passed} for name, c in self.terms.items()}}


def render_states(model, t_s: np.ndarray, seeds: list[int], *, poses=None, q_ref=None,
                  sound: ShakerSoundParams | None = None) -> PhysicsRenders:
    """One render of the reference (``poses`` on a target scene, ``q_ref`` on a robot
    scene) per seed in ``seeds`` (each render's generator: ``default_rng([seed, 0xE0])``)."""
    t = np.asarray(t_s, dtype=np.float64) - float(t_s[0])
    features, rates, exchange, outside, unstable, wall = [], [], [], [], [], 0.0
    info = scene_info(model)
    mass = float(model.body_mass[info.seed_body[0]]) if info.n_seeds else 0.0
    for seed in seeds:
        rng = np.random.default_rng([int(seed), 0xE0])
        record, events = simulate_impacts(model, rng, t, poses=None if q_ref is not None else poses, q_ref=q_ref)
        wall += record.wall_time_s
        audio = synthesize(events, float(t[-1]), sound, rng)
        features.append(compute_features(audio, RATE))
        rates.append(len(events) / float(t[-1]))
        dv = np.diff(record.seed_vel_m_s, axis=0) - model.opt.gravity * record.dt_s
        exchange.append(mass * float(np.linalg.norm(dv, axis=-1).sum()) / float(t[-1]))
        outside.append(record.n_outside_samples)
        unstable.append(record.unstable)
    return PhysicsRenders(features, np.array(rates), np.array(exchange), np.array(outside),
                          np.array(unstable, dtype=bool), wall)


def _pair_terms(a: PhysicsRenders, b: PhysicsRenders) -> dict[str, np.ndarray]:
    """(n, n) matrices of every term of render j of ``b`` against render i of ``a``."""
    n = len(a.features)
    out = {name: np.full((n, n), np.nan) for name in EQUIVALENCE_TERMS}
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            terms = raw_terms(a.features[i], b.features[j], rhythm_max_lag_s=0.0)
            for name in TERMS:
                out[name][i, j] = terms[name]
            ra, rb = a.impacts_per_s[i], b.impacts_per_s[j]
            out["impact_rate"][i, j] = min(ra, rb) / max(ra, rb) if max(ra, rb) > 0 else 1.0
    return out


def _distinct_mean(m: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> float:
    """Mean of m[rows_i, cols_j] over pairs whose original states differ."""
    return float(np.mean(m[np.ix_(rows, cols)][rows[:, None] != cols[None, :]]))


def compare(current: PhysicsRenders, candidate: PhysicsRenders, rng: np.random.Generator,
            n_bootstrap: int = N_BOOTSTRAP) -> Equivalence:
    """The test of the module docstring on renders of the same seed states."""
    n = len(current.features)
    if n < 3 or len(candidate.features) != n:
        raise AudioError(f"the equivalence test needs the same >= 3 seed states from both physics, got {n} and "
                         f"{len(candidate.features)}")
    within, across, cand = _pair_terms(current, current), _pair_terms(current, candidate), _pair_terms(candidate, candidate)
    everyone = np.arange(n)
    draws = [(a, b) for a, b in rng.integers(0, n, size=(n_bootstrap, 2, n)) if np.unique(a).size > 1]
    terms = {}
    for name in EQUIVALENCE_TERMS:
        diff = [_distinct_mean(across[name], a, b) - _distinct_mean(within[name], a, a) for a, b in draws]
        lo, hi = np.percentile(diff, [2.5, 97.5])
        terms[name] = TermComparison(_distinct_mean(within[name], everyone, everyone),
                                     _distinct_mean(across[name], everyone, everyone), (float(lo), float(hi)),
                                     _distinct_mean(cand[name], everyone, everyone))
    return Equivalence(terms, n, int(candidate.n_outside_samples.sum()), int(candidate.unstable.sum()),
                       current.wall_s / candidate.wall_s if candidate.wall_s > 0 else float("inf"),
                       (float(current.impacts_per_s.mean()), float(candidate.impacts_per_s.mean())),
                       (float(current.exchange_n.mean()), float(candidate.exchange_n.mean())))
