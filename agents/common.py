"""Helpers shared by the agent scripts (train_ppo, evaluate, cmaes).

The scripts rely only on the environment's *info contract*: every step's
``info`` carries ``similarity``, ``baseline_similarity``, ``ceiling_similarity``
and ``sim_unstable``. This module turns those into episode scores
(S = mean over the episode's steps), the gap closure
G = (S_policy - S_baseline) / (S_ceiling - S_baseline), and a shared
table / JSON report.

Usage (from another script in this folder)::

    from common import make_env, parse_env_kwargs, run_episodes, summarise
    env = make_env("PercussionGym/CaxixiRefine-v4", parse_env_kwargs(["demo=builtin:samba"]))
    episodes = run_episodes(env, lambda obs: env.action_space.sample() * 0, episodes=3, seed=0)
    print(summarise(episodes))
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

INFO_KEYS = ("similarity", "baseline_similarity", "ceiling_similarity", "sim_unstable")
# optional, on an episode's last step: the whole piece scored as one clip (full mode's scale)
CLIP_KEYS = ("clip_similarity", "clip_baseline_similarity", "clip_ceiling_similarity")
PERCUSSION_PREFIX = "PercussionGym/"
CEILING_EQUALS_BASELINE = "ceiling equals baseline: gap closure undefined"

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


def run_episode(env: gym.Env, policy: Policy, seed: int | None) -> dict[str, float]:
    """One episode from ``reset(seed=seed)``: step-mean similarity, baseline, ceiling."""
    obs, _ = env.reset(seed=seed)
    sims, bases, ceils, unstable = [], [], [], 0
    done = False
    while not done:
        obs, _reward, terminated, truncated, info = env.step(policy(obs))
        sims.append(float(contract_value(info, "similarity")))
        bases.append(float(contract_value(info, "baseline_similarity")))
        ceils.append(float(contract_value(info, "ceiling_similarity")))
        unstable += bool(contract_value(info, "sim_unstable"))
        done = terminated or truncated
    record = {
        "similarity": float(np.mean(sims)),
        "baseline_similarity": float(np.mean(bases)),
        "ceiling_similarity": float(np.mean(ceils)),
        "steps": len(sims),
        "unstable_steps": unstable,
        "seed": seed,
    }
    record.update({key: float(info[key]) for key in CLIP_KEYS if key in info})  # optional: whole-clip scores
    return record


def run_episodes(env: gym.Env, policy: Policy, episodes: int, seed: int) -> list[dict[str, float]]:
    """``episodes`` episodes; episode i resets with seed ``seed + i``.

    Every policy evaluated with the same ``seed`` hears the same seed states,
    so their scores are paired.
    """
    return [run_episode(env, policy, seed + i) for i in range(episodes)]


# ----------------------------------------------------------------- reporting
def gap_closure(s: float, baseline: float, ceiling: float) -> tuple[float, str | None]:
    """G = (S - S_baseline) / (S_ceiling - S_baseline), with a note when undefined.

    Returns ``(nan, note)`` when the ceiling equals the baseline (nothing to
    close) or any input is not finite; ``(G, None)`` otherwise.
    """
    values = (s, baseline, ceiling)
    if not all(math.isfinite(v) for v in values):
        return math.nan, "non-finite similarity: gap closure undefined"
    span = ceiling - baseline
    if abs(span) <= 1e-12:
        return math.nan, CEILING_EQUALS_BASELINE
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
    if all(key in e for e in episodes for key in CLIP_KEYS):
        clip = [float(np.mean([e[key] for e in episodes])) for key in CLIP_KEYS]
        g_clip, _ = gap_closure(*clip)
        entry.update(clip_similarity=clip[0], clip_baseline_similarity=clip[1], clip_ceiling_similarity=clip[2],
                     clip_gap_closure=None if math.isnan(g_clip) else g_clip)
    entry.update(extra)
    return entry


def report(env_id: str, env_kwargs: dict[str, Any], episodes: int, policies: dict[str, dict]) -> dict:
    """The JSON shape shared by evaluate.py and cmaes.py."""
    return {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "episodes": episodes,
        "policies": policies,
    }


def _fmt(value: float | None, digits: int = 4) -> str:
    return "nan" if value is None else f"{value:.{digits}f}"


def format_table(result: dict) -> str:
    """A plain-text table: policy, similarity ± std, baseline, ceiling, G, env steps."""
    header = ("policy", "similarity", "baseline", "ceiling", "G", "env steps", "G whole clip")
    rows = [header]
    for name, p in result["policies"].items():
        rows.append((
            name,
            f"{p['similarity']:.4f} ± {p['similarity_std']:.4f}",
            _fmt(p["baseline_similarity"]),
            _fmt(p["ceiling_similarity"]),
            _fmt(p["gap_closure"], 3),
            str(p["env_steps"]),
            _fmt(p["clip_gap_closure"], 3) if "clip_gap_closure" in p else "-",
        ))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    notes = {p["gap_closure_note"] for p in result["policies"].values() if "gap_closure_note" in p}
    lines += [f"note: {n}" for n in sorted(notes)]
    title = f"{result['env_id']}  {result['env_kwargs']}  episodes={result['episodes']}"
    return "\n".join([title, *lines])


def emit(result: dict, as_json: bool) -> None:
    """Print the JSON report (stdout) or the table (stdout); with JSON the table goes to stderr."""
    if as_json:
        print(format_table(result), file=sys.stderr)
        print(json.dumps(result, indent=2))
    else:
        print(format_table(result))
