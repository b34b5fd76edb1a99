"""Episode scores summarised: the gap closure G = (S_policy - S_baseline) / (S_ceiling -
S_baseline), paired with the zero action on the same states, with 95 % bootstrap
intervals."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from agents.episodes import CLIP_KEYS

CEILING_EQUALS_BASELINE = "ceiling equals baseline: gap closure undefined"


# a ceiling under the zero action (e.g. a ceiling render that lost seeds and fell silent):
# G's sign would flip, a loss would read as a gain
CEILING_BELOW_BASELINE = "ceiling below baseline: gap closure undefined"


def gap_closure(s: float, baseline: float, ceiling: float) -> tuple[float, str | None]:
    """G = (S - S_baseline) / (S_ceiling - S_baseline), with a note when undefined.

    Returns ``(nan, note)`` when the ceiling equals the baseline (nothing to
    close) or lies below it (G's sign would flip), or any input is not finite;
    ``(G, None)`` otherwise.
    """
    values = (s, baseline, ceiling)
    if not all(math.isfinite(v) for v in values):
        return math.nan, "non-finite similarity: gap closure undefined"
    span = ceiling - baseline
    if abs(span) <= 1e-12:
        return math.nan, CEILING_EQUALS_BASELINE
    if span < 0:
        return math.nan, CEILING_BELOW_BASELINE
    return (s - baseline) / span, None


def summarise(episodes: Sequence[dict[str, float]], **extra: Any) -> dict[str, Any]:
    """One policy's report entry from its per-episode records (JSON-ready)."""
    sims = np.array([e["similarity"] for e in episodes], dtype=float)
    base = float(np.mean([e["baseline_similarity"] for e in episodes]))
    ceil = float(np.mean([e["ceiling_similarity"] for e in episodes]))
    s = float(np.mean(sims))
    g, note = gap_closure(s, base, ceil)
    entry: dict[str, Any] = {
        "similarity": s,
        "similarity_std": float(np.std(sims)),
        "baseline_similarity": base,
        "ceiling_similarity": ceil,
        "gap_closure": None if math.isnan(g) else g,
        "env_steps": int(sum(e["steps"] for e in episodes)),
        "unstable_steps": int(sum(e["unstable_steps"] for e in episodes)),
    }
    if note:
        entry["gap_closure_note"] = note
    if all("max_torque_ratio" in e for e in episodes):
        entry.update(max_torque_ratio=float(np.max([e["max_torque_ratio"] for e in episodes])),
                     torque_saturated_fraction=float(np.mean([e["torque_saturated_fraction"] for e in episodes])))
    if all(key in e for e in episodes for key in CLIP_KEYS):
        clip = [float(np.mean([e[key] for e in episodes])) for key in CLIP_KEYS]
        g_clip, _ = gap_closure(*clip)
        entry.update(clip_similarity=clip[0], clip_baseline_similarity=clip[1], clip_ceiling_similarity=clip[2],
                     clip_gap_closure=None if math.isnan(g_clip) else g_clip)
    entry.update(extra)
    return entry


N_BOOTSTRAP = 2000  # resamples for the 95 % intervals


def bootstrap_indices(n: int, seed: int = 0, groups: Sequence[Any] | None = None) -> list[np.ndarray]:
    """``N_BOOTSTRAP`` resamples of the indices 0 … n−1 (``default_rng(seed)``).

    Without ``groups`` (or with one group) the states are resampled with replacement.
    With ``groups`` (index i: the target draw state i was heard against) it is a
    two-level bootstrap: the groups are resampled with replacement, then the states
    within each drawn group, so the interval covers the target's chaos (another
    machine's draw) as well as the robot's.
    """
    rng = np.random.default_rng(seed)
    labels = np.zeros(n, dtype=int) if groups is None else np.unique(np.asarray(groups), return_inverse=True)[1]
    if labels.size != n:
        raise ValueError(f"{n} scores need as many group labels, got {labels.size}")
    members = [np.flatnonzero(labels == g) for g in range(int(labels.max()) + 1)] if n else []
    if len(members) <= 1:
        return list(rng.integers(0, n, size=(N_BOOTSTRAP, n)))
    resamples = []
    for _ in range(N_BOOTSTRAP):
        picked = rng.integers(0, len(members), size=len(members))
        resamples.append(np.concatenate([rng.choice(members[g], size=members[g].size) for g in picked]))
    return resamples


def _interval(values: np.ndarray) -> list[float]:
    lo, hi = np.percentile(values, [2.5, 97.5])
    return [float(lo), float(hi)]


def paired_gap_closure_counted(policy: Sequence[float], zero: Sequence[float], ceiling: Sequence[float],
                       seed: int = 0, groups: Sequence[Any] | None = None) -> tuple[float | None, list[float] | None]:
    """G = (mean S_policy − mean S_zero) / (mean S_ceiling − mean S_zero) over the same
    states (index i is one state for all three), and its 95 % bootstrap interval
    (:func:`bootstrap_indices`: states resampled, within resampled ``groups`` when
    given), keeping each state's three scores together, and how many resamples had no G
    (their ceiling at or below the zero action: left out of the interval, counted here).
    ``(None, None, 0)`` when G is undefined."""
    p, z, c = (np.asarray(x, dtype=float) for x in (policy, zero, ceiling))
    if not (p.size == z.size == c.size) or p.size == 0:
        raise ValueError(f"paired scores need the same states: {p.size}, {z.size}, {c.size}")
    g, _ = gap_closure(float(p.mean()), float(z.mean()), float(c.mean()))
    if math.isnan(g):
        return None, None, 0
    if p.size == 1:
        return g, None, 0
    resamples = bootstrap_indices(p.size, seed, groups)
    gain = np.array([(p[i] - z[i]).mean() for i in resamples])
    span = np.array([(c[i] - z[i]).mean() for i in resamples])
    ok = span > 1e-12  # resamples whose ceiling lies at or below the zero action have no G
    dropped = int((~ok).sum())
    if not ok.any():
        return g, None, dropped
    return g, _interval(gain[ok] / span[ok]), dropped


def paired_gap_closure(policy: Sequence[float], zero: Sequence[float], ceiling: Sequence[float],
                       seed: int = 0, groups: Sequence[Any] | None = None) -> tuple[float | None, list[float] | None]:
    """G and its 95 % interval (:func:`paired_gap_closure_counted` without the count)."""
    return paired_gap_closure_counted(policy, zero, ceiling, seed, groups)[:2]


def paired_difference(a: Sequence[float], b: Sequence[float], seed: int = 0,
                      groups: Sequence[Any] | None = None) -> tuple[float, list[float] | None]:
    """mean(a − b) over the same states and its 95 % bootstrap interval (as :func:`paired_gap_closure`)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if d.size < 2:
        return float(d.mean()), None
    return float(d.mean()), _interval(np.array([d[i].mean() for i in bootstrap_indices(d.size, seed, groups)]))


def paired_summary(episodes: Sequence[dict[str, float]], zero: Sequence[dict[str, float]],
                   seed: int = 0, **extra: Any) -> dict[str, Any]:
    """:func:`summarise` with the gap closure paired against the zero action on the same
    states (``zero[i]`` played the state of ``episodes[i]``): ``gap_closure`` and
    ``clip_gap_closure`` with their ``_ci95`` intervals (two-level when the episodes
    were heard against several target draws, ``target_seed``), the zero action's similarity as
    the baseline, and a flag when the policy saturates the motors more than the zero action."""
    states = [e.get("seed_state") for e in episodes]
    if states != [e.get("seed_state") for e in zero] or \
            [e.get("target_seed") for e in episodes] != [e.get("target_seed") for e in zero]:
        raise ValueError("paired_summary: the policy and the zero action played different seed states or target draws")
    targets = [e.get("target_seed") for e in episodes]
    groups = targets if len(set(targets)) > 1 and None not in targets else None
    entry = summarise(episodes, **extra)
    g, ci, dropped = paired_gap_closure_counted([e["similarity"] for e in episodes], [e["similarity"] for e in zero],
                                               [e["ceiling_similarity"] for e in episodes], seed, groups)
    entry.update(baseline_similarity=float(np.mean([e["similarity"] for e in zero])), gap_closure=g,
                 gap_closure_ci95=ci, gap_closure_ci95_dropped=dropped, paired_with="zero",
                 interval="target draws, then states within each" if groups else "states")
    if groups:  # how far one target draw alone would have put G
        entry["gap_closure_by_target"] = {
            str(t): paired_gap_closure([e["similarity"] for e in episodes if e["target_seed"] == t],
                                       [e["similarity"] for e in zero if e["target_seed"] == t],
                                       [e["ceiling_similarity"] for e in episodes if e["target_seed"] == t])[0]
            for t in dict.fromkeys(targets)}
    if g is not None:
        entry.pop("gap_closure_note", None)
    if all(key in e for e in list(episodes) + list(zero) for key in CLIP_KEYS):
        g_clip, ci_clip, dropped_clip = paired_gap_closure_counted(
            [e["clip_similarity"] for e in episodes], [e["clip_similarity"] for e in zero],
            [e["clip_ceiling_similarity"] for e in episodes], seed + 1, groups)
        entry.update(clip_baseline_similarity=float(np.mean([e["clip_similarity"] for e in zero])),
                     clip_gap_closure=g_clip, clip_gap_closure_ci95=ci_clip, clip_gap_closure_ci95_dropped=dropped_clip)
    if "torque_saturated_fraction" in entry and all("torque_saturated_fraction" in e for e in zero):
        zero_saturated = float(np.mean([e["torque_saturated_fraction"] for e in zero]))
        entry["saturates_more_than_zero"] = bool(entry["torque_saturated_fraction"] > zero_saturated + 1e-9)
    return entry
