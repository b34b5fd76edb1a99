"""Helpers shared by the agent scripts (train_ppo, evaluate, cmaes).

The scripts rely only on the environment's *info contract*: every step's
``info`` carries ``similarity``, ``baseline_similarity``, ``ceiling_similarity``
and ``sim_unstable``. This module turns those into episode scores
(S = mean over the episode's steps), the gap closure
G = (S_policy - S_baseline) / (S_ceiling - S_baseline), and a shared
table / JSON report.

Usage::

    from agents.common import make_env, parse_env_kwargs, run_episodes, summarise
    env = make_env("PercussionGym/CaxixiRefine-v4", parse_env_kwargs(["demo=builtin:samba"]))
    episodes = run_episodes(env, lambda obs: env.action_space.sample() * 0, episodes=3, seed=0)
    print(summarise(episodes))
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

INFO_KEYS = ("similarity", "baseline_similarity", "ceiling_similarity", "sim_unstable")
# optional, on an episode's last step: the whole piece scored as one clip (full mode's scale)
CLIP_KEYS = ("clip_similarity", "clip_baseline_similarity", "clip_ceiling_similarity")
PERCUSSION_PREFIX = "PercussionGym/"
CEILING_EQUALS_BASELINE = "ceiling equals baseline: gap closure undefined"
# a ceiling under the zero action (e.g. a ceiling render that lost seeds and fell silent):
# G's sign would flip, a loss would read as a gain
CEILING_BELOW_BASELINE = "ceiling below baseline: gap closure undefined"

Policy = Callable[[np.ndarray], np.ndarray]


# ----------------------------------------------------------------- env kwargs
def parse_value(text: str) -> Any:
    """Parse one ``--env-kwargs`` value: JSON when it parses, else the raw string."""
    try:
        return json.loads(text)
    except (json.JSONDecodeError, ValueError):
        return text


def parse_env_kwargs(pairs: Iterable[str] | None, flag: str = "--env-kwargs") -> dict[str, Any]:
    """Turn ``["key=value", ...]`` into a dict (values JSON-parsed when possible).

    ``window_s=1.0`` gives a float, ``demo=builtin:samba`` a string,
    ``flags=[1,2]`` a list. A pair without ``=`` or with an empty key is an error.
    """
    kwargs: dict[str, Any] = {}
    for pair in pairs or ():
        key, sep, value = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SystemExit(f"{flag}: expected key=value, got {pair!r}")
        kwargs[key] = parse_value(value)
    return kwargs


def out_dir(path: Path, flag: str = "--out", overwrite: bool | None = None) -> Path:
    """The scripts' output folder, made now: an existing file or an unwritable folder
    there (and with ``overwrite=False`` a folder holding files) stops the script before
    any work (``percussion_gym.fileio.prepare_out_dir``)."""
    from percussion_gym.errors import PercussionGymError
    from percussion_gym.fileio import prepare_out_dir

    try:
        return prepare_out_dir(path, flag, overwrite)
    except PercussionGymError as exc:
        raise SystemExit(str(exc)) from None


def claim_run_dir(out: Path, artefacts: Sequence[str], *, resume: bool, overwrite: bool, what: str) -> list[Path]:
    """Refuse, before any work, a fresh ``what`` (a training run, a search) into ``out``
    when it already holds one: any of ``artefacts`` (file names, or folders that are not
    empty) there. ``resume`` continues it; ``overwrite`` replaces it. Returns what
    ``overwrite`` is to remove (:func:`remove_artefacts`, once the new work is ready to
    write), else []."""
    if resume and overwrite:
        raise SystemExit("--resume continues what --out holds and --overwrite replaces it: pick one")
    found = [out / name for name in artefacts
             if (out / name).is_file() or ((out / name).is_dir() and any((out / name).iterdir()))]
    if found and not (resume or overwrite):
        names = ", ".join(p.name + ("/" if p.is_dir() else "") for p in found)
        raise SystemExit(f"--out {out} already holds a {what} ({names}): --resume continues it, --overwrite "
                         "replaces it, or choose another folder")
    return found if overwrite else []


def remove_artefacts(paths: Iterable[Path]) -> None:
    """Delete the files and folders of a replaced run (``--overwrite``)."""
    import shutil

    for path in paths:
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


# ----------------------------------------------------------------- env making
def ensure_registered(env_id: str) -> None:
    """Import ``percussion_gym`` so its ids register; required for PercussionGym ids.

    Other ids (tests, Gymnasium's own, ``module:Id`` forms) tolerate the
    package being absent.
    """
    try:
        import percussion_gym  # noqa: F401  (import registers the environments)
    except ImportError as exc:
        if env_id.split(":")[-1].startswith(PERCUSSION_PREFIX):
            raise SystemExit(
                f"--env-id {env_id}: cannot import percussion_gym ({exc}); "
                "install it with `pip install -e .[rl]`"
            ) from exc


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None) -> gym.Env:
    """``gym.make(env_id, **env_kwargs)`` with registration attempted and clear errors."""
    ensure_registered(env_id)
    try:
        return gym.make(env_id, **(env_kwargs or {}))
    except gym.error.Error as exc:
        raise SystemExit(f"--env-id {env_id}: {exc}") from exc
    except TypeError as exc:
        raise SystemExit(f"--env-kwargs {env_kwargs}: rejected by {env_id}: {exc}") from exc


def env_factory(env_id: str, env_kwargs: dict[str, Any] | None = None) -> Callable[[], gym.Env]:
    """A picklable zero-argument env constructor (for DummyVecEnv/SubprocVecEnv)."""
    kwargs = dict(env_kwargs or {})

    def _make() -> gym.Env:
        return make_env(env_id, kwargs)

    return _make


def lookup_id(env_id: str) -> str:
    """The registry id without an optional ``module:`` prefix (for YAML lookups)."""
    return env_id.split(":", 1)[1] if ":" in env_id else env_id


# ------------------------------------------------------------------- policies
def zero_policy(env: gym.Env) -> Policy:
    """The zero action: the unrefined demonstration, i.e. the baseline itself."""
    zeros = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    return lambda obs: zeros


def random_policy(env: gym.Env, seed: int) -> Policy:
    """Uniform actions from a private, seeded copy of the env's action space."""
    space = gym.spaces.Box(
        low=env.action_space.low, high=env.action_space.high, dtype=env.action_space.dtype
    )
    space.seed(seed)
    return lambda obs: space.sample()


def constant_policy(action: np.ndarray) -> Policy:
    """Always the same action (used to re-evaluate an optimised full-mode action)."""
    fixed = np.asarray(action, dtype=np.float32)
    return lambda obs: fixed


# ------------------------------------------------------------------- episodes
def contract_value(info: dict[str, Any], key: str) -> Any:
    """Read one info-contract key, failing clearly if the env does not provide it."""
    if key not in info:
        raise SystemExit(f"env info lacks {key!r}: the agents need {', '.join(INFO_KEYS)}")
    return info[key]


def run_episode(env: gym.Env, policy: Policy, seed: int | None, seed_state: int | None = None) -> dict[str, float]:
    """One episode from ``reset(seed=seed)`` (on the seeds' starting state ``seed_state``
    when given): step-mean similarity, baseline, ceiling, torque use."""
    options = None if seed_state is None else {"seed_state": int(seed_state)}
    obs, _ = env.reset(seed=seed, options=options)
    sims, bases, ceils, unstable = [], [], [], 0
    torque, saturated = [], []
    done = False
    while not done:
        obs, _reward, terminated, truncated, info = env.step(policy(obs))
        sims.append(float(contract_value(info, "similarity")))
        bases.append(float(contract_value(info, "baseline_similarity")))
        ceils.append(float(contract_value(info, "ceiling_similarity")))
        unstable += bool(contract_value(info, "sim_unstable"))
        torque.append(float(info.get("max_torque_ratio", math.nan)))
        saturated.append(float(info.get("torque_saturated_fraction", math.nan)))
        done = terminated or truncated
    record = {
        "similarity": float(np.mean(sims)),
        "baseline_similarity": float(np.mean(bases)),
        "ceiling_similarity": float(np.mean(ceils)),
        "steps": len(sims),
        "unstable_steps": unstable,
        "seed": seed,
        "seed_state": seed_state,
    }
    if all(math.isfinite(v) for v in torque + saturated):  # optional: how hard the motors worked
        record.update(max_torque_ratio=float(np.max(torque)), torque_saturated_fraction=float(np.mean(saturated)))
    record.update({key: float(info[key]) for key in CLIP_KEYS if key in info})  # optional: whole-clip scores
    return record


def run_episodes(env: gym.Env, policy: Policy, episodes: int, seed: int,
                 seed_states: Sequence[int] | None = None) -> list[dict[str, float]]:
    """``episodes`` episodes; episode i resets with seed ``seed + i`` (and, when given,
    on the seeds' starting state ``seed_states[i]``).

    Every policy evaluated with the same ``seed`` and ``seed_states`` hears the same
    seed states, so their scores are paired.
    """
    if seed_states is not None and len(seed_states) < episodes:
        raise ValueError(f"{episodes} episodes need as many seed states, got {len(seed_states)}")
    return [run_episode(env, policy, seed + i, None if seed_states is None else seed_states[i])
            for i in range(episodes)]


# ----------------------------------------------------------------- reporting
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


def provenance() -> dict[str, Any]:
    """What a chaotic figure depends on besides its seeds: the checkout's commit (with
    ``+dirty`` for uncommitted changes; None outside a git checkout), the BLAS/OpenMP
    thread settings (None: the library's default, all cores), the library versions
    and the platform, so that a rerun can say whether it ran the same float path."""
    import mujoco
    import scipy

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True, text=True,
                                  timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "--short", "HEAD")
    if commit and git("status", "--porcelain", "--untracked-files=no"):
        commit += "+dirty"
    return {
        "commit": commit,
        "blas_threads": {name: os.environ.get(name) for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")},
        "versions": {"python": sys.version.split()[0], "numpy": np.__version__, "scipy": scipy.__version__,
                     "mujoco": mujoco.__version__, "gymnasium": gym.__version__},
        "platform": platform.platform(),
    }


def report(env_id: str, env_kwargs: dict[str, Any], episodes: int, policies: dict[str, dict],
           split: str | None = None, seed_states: Sequence[int] | None = None,
           target_seeds: Sequence[int] | None = None) -> dict:
    """The JSON shape shared by evaluate.py and cmaes.py (``target_seeds``: the target
    draws the states were spread over; absent when every state heard the env's own;
    ``provenance``: :func:`provenance`)."""
    out = {"env_id": env_id, "env_kwargs": env_kwargs, "episodes": episodes}
    if split is not None:
        out["split"] = split
    if seed_states is not None:
        out["seed_states"] = [int(s) for s in seed_states]
    if target_seeds is not None:
        out["target_seeds"] = [int(t) for t in target_seeds]
    out["policies"] = policies
    out["provenance"] = provenance()
    return out


def _fmt(value: float | None, digits: int = 4) -> str:
    return "nan" if value is None else f"{value:.{digits}f}"


def _fmt_g(p: dict, key: str) -> str:
    """G, with its 95 % interval when the report has one."""
    if key not in p:
        return "-"
    ci = p.get(f"{key}_ci95")
    return _fmt(p[key], 3) + ("" if not ci else f" [{ci[0]:.2f}, {ci[1]:.2f}]")


def format_table(result: dict) -> str:
    """A plain-text table: policy, similarity ± std, baseline, ceiling, G [95 % CI], env steps."""
    header = ("policy", "similarity", "baseline", "ceiling", "G", "env steps", "G whole clip")
    rows = [header]
    for name, p in result["policies"].items():
        rows.append((
            name,
            f"{p['similarity']:.4f} ± {p['similarity_std']:.4f}",
            _fmt(p["baseline_similarity"]),
            _fmt(p["ceiling_similarity"]),
            _fmt_g(p, "gap_closure"),
            str(p["env_steps"]),
            _fmt_g(p, "clip_gap_closure"),
        ))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    notes = {p["gap_closure_note"] for p in result["policies"].values() if "gap_closure_note" in p}
    notes |= {f"{name} saturates the motors more often than the zero action"
              for name, p in result["policies"].items() if p.get("saturates_more_than_zero")}
    lines += [f"note: {n}" for n in sorted(notes)]
    title = f"{result['env_id']}  {result['env_kwargs']}  episodes={result['episodes']}"
    if "split" in result:
        title += f"  split={result['split']} ({len(set(result.get('seed_states', [])))} distinct seed states)"
    if "target_seeds" in result:
        title += f"  over {len(result['target_seeds'])} target draws"
    return "\n".join([title, *lines])


def emit(result: dict, as_json: bool) -> None:
    """Print the JSON report (stdout) or the table (stdout); with JSON the table goes to stderr."""
    if as_json:
        print(format_table(result), file=sys.stderr)
        print(json.dumps(result, indent=2))
    else:
        print(format_table(result))
