"""Fingerprint what users see, to check that a refactor changes no number.

Records, for every registered env id, two seeded rollouts (reset seed + fixed actions →
observations, rewards, terminated/truncated, every ``info`` value) and the CLI's JSON
outputs and exported files on the built-in demo, as SHA-256 digests of their exact bytes.

    python scripts/check_behaviour.py --out runs/behaviour_before.json   # before the change
    python scripts/check_behaviour.py --check runs/behaviour_before.json # after it

``--check`` exits 1 and names every entry that differs. Digests depend on the machine's
floating-point path (BLAS kernels, CPU), so compare on one machine with the same thread
count (the script pins BLAS to one thread). Wall-clock fields (``*realtime*``, ``*_s_per_*``)
and the commit stamp are left out of the JSON digests; the output folder and the repo's
own path are replaced by ``OUT`` and ``REPO``, so that a worktree of another commit compares.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import hashlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

WALL_CLOCK_KEYS = ("realtime", "_s_per_", "seconds", "elapsed", "wall_time", "fit_time")
PROVENANCE_KEYS = ("commit",)  # the code's version stamp, which a change changes by definition
REPO = str(Path(__file__).resolve().parents[1])  # where the code runs from, replaced by "REPO"
N_ACTIONS = 4  # more than the short demo's 3 windows: the episode ends on its own


def _digest_value(value, h) -> None:
    """Feed ``value`` (nested dicts/lists/arrays/numbers/strings) into ``h``, types included."""
    if isinstance(value, dict):
        h.update(b"{")
        for key in sorted(value):
            h.update(str(key).encode() + b":")
            _digest_value(value[key], h)
        h.update(b"}")
    elif isinstance(value, (list, tuple)):
        h.update(b"[")
        for item in value:
            _digest_value(item, h)
        h.update(b"]")
    elif isinstance(value, np.ndarray):
        h.update(f"{value.dtype}{value.shape}".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (bool, np.bool_)):
        h.update(b"T" if value else b"F")
    elif isinstance(value, (int, np.integer)):
        h.update(f"i{int(value)}".encode())
    elif isinstance(value, (float, np.floating)):
        h.update(b"f" + np.float64(value).tobytes())
    elif value is None:
        h.update(b"N")
    else:
        h.update(f"s{value}".encode())


def digest(value) -> str:
    h = hashlib.sha256()
    _digest_value(value, h)
    return h.hexdigest()


def _without_wall_clock(value):
    if isinstance(value, dict):
        return {k: _without_wall_clock(v) for k, v in value.items()
                if not any(w in str(k) for w in WALL_CLOCK_KEYS) and str(k) not in PROVENANCE_KEYS}
    if isinstance(value, list):
        return [_without_wall_clock(v) for v in value]
    return value


def env_rollouts() -> dict[str, str]:
    """Two episodes per registered id on a 3 s samba (seeded reset, then an unseeded one)."""
    import gymnasium

    import percussion_gym  # noqa: F401  (registers the ids)
    from percussion_gym.demo.synthetic import perform

    short = perform("samba", 0, duration_s=3.0).measured
    ids = sorted(i for i in gymnasium.registry if i.startswith("PercussionGym/"))
    out = {}
    for env_id in ids:
        kwargs = {"demo": short}
        if env_id.endswith("-v5"):  # keep the newest ids quick: their counts are kwargs
            kwargs.update(n_reference_states=2, n_target_renders=2)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            env = gymnasium.make(env_id, **kwargs)
        rng = np.random.default_rng(1)
        record = []
        for reset_seed in (0, None):
            obs, info = env.reset(seed=reset_seed)
            record.append({"obs": obs, "info": info})
            for _ in range(N_ACTIONS):
                action = (0.5 * rng.uniform(-1, 1, env.action_space.shape)).astype(np.float32)
                obs, reward, terminated, truncated, info = env.step(action)
                record.append({"obs": obs, "reward": reward, "terminated": terminated, "truncated": truncated,
                               "info": info})
                if terminated or truncated:
                    break
        env.close()
        out[env_id] = digest(record)
        print(f"  {env_id}: {out[env_id][:16]}", file=sys.stderr, flush=True)
    return out


def _cli_json(argv: list[str]) -> dict:
    from percussion_gym.cli import main

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        code = main(argv)
    if code != 0:
        raise SystemExit(f"percussion-gym {' '.join(argv)} exited with {code}")
    return json.loads(buffer.getvalue())


def _replace_paths(value, root: str):
    if isinstance(value, dict):
        return {k: _replace_paths(v, root) for k, v in value.items()}
    if isinstance(value, list):
        return [_replace_paths(v, root) for v in value]
    return value.replace(root, "OUT").replace(REPO, "REPO") if isinstance(value, str) else value


def cli_outputs() -> dict[str, str]:
    """The CLI's JSON reports (and the files they and the main job write) on builtin:samba."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs = {
            "inspect": ["inspect", "builtin:samba", "--json"],
            "fit": ["fit", "builtin:samba", "--json"],
            **{f"reproduce-{limits}": ["reproduce", "builtin:samba", "--out", f"{tmp}/rep-{limits}", "--limits", limits, "--json"]
               for limits in ("qp", "paper", "timescale")},
            "listen": ["listen", "builtin:samba", "--out", f"{tmp}/listen", "--json"],
        }
        for name, argv in runs.items():
            report = _replace_paths(_without_wall_clock(_cli_json(argv)), tmp)
            out[name] = digest(report)
            print(f"  cli {name}: {out[name][:16]}", file=sys.stderr, flush=True)
        from percussion_gym.cli import main as cli_main

        with contextlib.redirect_stdout(io.StringIO()):  # the main job prints text; its report.json is digested below
            if cli_main(["demo", "--out", f"{tmp}/demo"]) != 0:
                raise SystemExit("percussion-gym demo failed")
        for path in sorted(Path(tmp).rglob("*")):
            if path.is_file() and path.suffix in (".csv", ".json", ".script", ".wav"):
                data = path.read_bytes().replace(tmp.encode(), b"OUT").replace(REPO.encode(), b"REPO")
                if path.suffix == ".wav":  # the samples: libsndfile stamps float WAVs' PEAK chunk with the time
                    from percussion_gym.audio.synthesis import read_wav

                    audio, rate = read_wav(path)
                    data = f"{rate}".encode() + audio.tobytes()
                elif path.suffix == ".json":
                    data = json.dumps(_without_wall_clock(json.loads(data)), sort_keys=True).encode()
                out[f"file {path.relative_to(tmp)}"] = hashlib.sha256(data).hexdigest()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--out", type=Path, help="write the fingerprint here")
    group.add_argument("--check", type=Path, help="compare with this fingerprint")
    args = parser.parse_args(argv)
    now = {**env_rollouts(), **cli_outputs()}
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(now, indent=2, sort_keys=True) + "\n")
        print(f"{len(now)} digests written to {args.out}")
        return 0
    before = json.loads(args.check.read_text())
    differ = sorted(k for k in before.keys() | now.keys() if before.get(k) != now.get(k))
    for key in differ:
        print(f"DIFFERS: {key} (before {str(before.get(key))[:12]}, now {str(now.get(key))[:12]})")
    print(f"{len(now) - len(differ)}/{len(before.keys() | now.keys())} digests identical")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
