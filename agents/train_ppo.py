"""Train a Stable-Baselines3 agent (PPO by default) on a percussion_gym refinement env.

Hyperparameters come from ``agents/hyperparams/ppo.yml`` (rl-zoo3 format, keyed
by env id, with a ``default`` entry); ``--timesteps`` and ``--n-envs`` override
the file. The run directory gets::

    DIR/model.zip, DIR/vecnormalize.pkl    final policy + normalisation stats
    DIR/checkpoints/ppo_<N>_steps.zip (+ ppo_vecnormalize_<N>_steps.pkl)
    DIR/best/best_model.zip (+ vecnormalize.pkl)   best EvalCallback policy
    DIR/tb/                                 TensorBoard logs
    DIR/run.json                            args, env kwargs, hyperparameters, seed, timings

``--algo sac|tqc|crossq`` trains an off-policy learner instead (SB3's SAC, sb3-contrib's
TQC and CrossQ: a replay buffer reuses every simulated window), with
``agents/hyperparams/off_policy.yml``; its checkpoints are ``<algo>_<N>_steps.zip`` with
the replay buffer beside them, and ``DIR/replay_buffer.pkl`` goes with the final model, so
that ``--resume`` continues with the samples already paid for. ``run.json`` names the
``algo``; evaluate.py and refine load a model by it.

``--resume`` loads the newest model in DIR (final or checkpoint, whichever has
more steps) with its VecNormalize stats and trains ``--timesteps`` *more* steps,
keeping the step counter (``reset_num_timesteps=False``). The entry's training
hyperparameters (learning rate, entropy coefficient, rollout size, discount, …) apply
to the resumed model, as in rl-zoo3, so a run can be continued with changed ones; the
network (``policy``, ``policy_kwargs``) is the saved model's. Its envs are seeded past the
steps already taken, so that it draws fresh episodes rather than the first run's again;
``run.json`` carries ``total_wall_time_s`` over the resumed runs. A suite run
(``PercussionGym/CaxixiSuite-v1``, ``-v0``) also lists its train performances (``trained_on``).

``--init-from MODEL`` starts a new run in DIR from another run's model (and stats), with
this run's env kwargs and a step counter from 0: fine-tuning a generalist on one
performance (``--env-kwargs demo=builtin:samba/1000``).

Usage::

    python agents/train_ppo.py --env-id PercussionGym/CaxixiRefine-v4 \\
        --env-kwargs demo=builtin:samba window_s=1.0 \\
        --timesteps 20000 --n-envs 2 --seed 0 --out runs/ppo_samba
    python agents/train_ppo.py --env-id PercussionGym/CaxixiRefine-v4 --out runs/ppo_samba \\
        --timesteps 10000 --resume
"""

from __future__ import annotations

import argparse
import ast
import json
import platform
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.env_making import env_factory, lookup_id, parse_env_kwargs
from agents.run_dirs import claim_run_dir, out_dir, remove_artefacts
from percussion_gym.envs import WINDOW_ID, is_suite_id
from percussion_gym.fileio import atomic_files, write_text_atomic

HERE = Path(__file__).resolve().parent
DEFAULT_HYPERPARAMS = HERE / "hyperparams" / "ppo.yml"
OFF_POLICY_HYPERPARAMS = HERE / "hyperparams" / "off_policy.yml"  # SAC, TQC and CrossQ
SCRIPT_KEYS = ("n_timesteps", "policy", "n_envs", "normalize", "normalize_kwargs")
ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU")
# the learners: SB3's PPO and SAC, sb3-contrib's TQC and CrossQ (off-policy, more sample-efficient)
ALGORITHMS = ("ppo", "sac", "tqc", "crossq")
CHECKPOINT_RE = re.compile(r"(?:ppo|sac|tqc|crossq)_(\d+)_steps\.zip$")
# what a training run writes into --out: a fresh run refuses a folder holding any of them
RUN_ARTEFACTS = ("run.json", "model.zip", "vecnormalize.pkl", "replay_buffer.pkl", "curve.csv", "checkpoints",
                 "best", "eval", "tb")


def algorithm_class(name: str):
    """The Stable-Baselines3 (or sb3-contrib) class of ``name`` (one of ``ALGORITHMS``)."""
    if name not in ALGORITHMS:
        raise SystemExit(f"--algo must be one of {ALGORITHMS}, got {name!r}")
    if name in ("ppo", "sac"):
        import stable_baselines3

        return getattr(stable_baselines3, name.upper())
    try:
        import sb3_contrib
    except ImportError:
        raise SystemExit(f"--algo {name} needs sb3-contrib: pip install 'percussion-gym[rl]'") from None
    return {"tqc": sb3_contrib.TQC, "crossq": sb3_contrib.CrossQ}[name]


def algorithm_of(model_path: Path) -> str:
    """The learner that saved ``model_path``: the ``algo`` of the run.json beside it (or of
    the run a checkpoint or best model belongs to); "ppo" for runs from before --algo."""
    for folder in (model_path.parent, model_path.parent.parent):
        run_json = folder / "run.json"
        if run_json.is_file():
            return str(json.loads(run_json.read_text()).get("algo", "ppo"))
    m = re.match(r"(ppo|sac|tqc|crossq)_", model_path.name)
    return m.group(1) if m else "ppo"


def load_model(model_path: Path, **kwargs):
    """A saved model, loaded by the class of the learner that saved it."""
    return algorithm_class(algorithm_of(model_path)).load(str(model_path), **kwargs)


# ------------------------------------------------------------ safe parsing
def _literal(node: ast.AST, where: str) -> Any:
    """Evaluate a whitelisted expression node: literals, lists, dicts, dict(...), nn.<Activation>."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_literal(e, where) for e in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        return {_literal(k, where): _literal(v, where) for k, v in zip(node.keys, node.values)}
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_literal(node.operand, where)
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args:
            raise SystemExit(f"{where}: dict(...) takes keyword arguments only")
        return {kw.arg: _literal(kw.value, where) for kw in node.keywords}
    if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
            and node.value.id in ("nn", "th", "torch") and node.attr in ACTIVATIONS):
        import torch.nn

        return getattr(torch.nn, node.attr)
    raise SystemExit(f"{where}: unsupported expression {ast.unparse(node)!r}")


def parse_kwargs_string(value: Any, where: str) -> Any:
    """Parse rl-zoo3 strings like ``"dict(net_arch=[64, 64])"`` without eval; dicts pass through."""
    if not isinstance(value, str):
        return value
    try:
        tree = ast.parse(value, mode="eval")
    except SyntaxError as exc:
        raise SystemExit(f"{where}: cannot parse {value!r}: {exc}") from exc
    return _literal(tree.body, where)


def linear_schedule(initial: float):
    """Learning rate decaying linearly from ``initial`` to 0 over training."""
    return lambda progress_remaining: progress_remaining * initial


def resolve_learning_rate(value: Any) -> Any:
    """Accept floats and rl-zoo3's ``"lin_3e-4"`` linear schedules."""
    if isinstance(value, str) and value.startswith("lin_"):
        return linear_schedule(float(value[4:]))
    return float(value) if isinstance(value, str) else value


# ------------------------------------------------------------ hyperparameters
def load_hyperparams(path: Path, env_id: str) -> tuple[dict[str, Any], str]:
    """The YAML entry for ``env_id`` and which key was used, by one rule: the id's own
    entry; for an id of this project's families (CaxixiRefine, CaxixiRefineFull,
    CaxixiSuite) without one, the entry of its family's nearest older version, named
    "OLD (inherited by ID)", and none at all is an error; any other id takes ``default``
    (or SB3's defaults, "sb3-defaults", when the file has no ``default``)."""
    from percussion_gym.envs import FULL, SUITE, WINDOW, id_version, versioned_id

    if not path.is_file():
        raise SystemExit(f"--hyperparams {path}: file not found")
    with path.open() as fh:
        table = yaml.safe_load(fh) or {}
    if not isinstance(table, dict):
        raise SystemExit(f"--hyperparams {path}: expected a mapping of env id -> hyperparameters")
    bare = lookup_id(env_id)
    for key in (env_id, bare):
        if key in table:
            return dict(table[key] or {}), key
    family = next((name for name in (WINDOW, FULL, SUITE) if id_version(bare, name) is not None), None)
    if family is None:
        return (dict(table["default"] or {}), "default") if "default" in table else ({}, "sb3-defaults")
    for older in range(id_version(bare, family) - 1, -1, -1):
        key = versioned_id(family, older)
        if key in table:
            return dict(table[key] or {}), f"{key} (inherited by {bare})"
    raise SystemExit(f"--hyperparams {path}: no entry for {bare} nor for an older {family} version; "
                     f"add one (a project id never falls back to 'default')")


def normalize_settings(hp: dict[str, Any]) -> dict[str, Any] | None:
    """VecNormalize kwargs from the ``normalize`` key (bool, dict or dict-string); None = off."""
    value = parse_kwargs_string(hp.get("normalize", False), "hyperparams normalize")
    if value is False or value is None:
        return None
    settings = {"norm_obs": True, "norm_reward": True}
    if isinstance(value, dict):
        settings.update(value)
    elif value is not True:
        raise SystemExit(f"hyperparams normalize: expected bool or dict, got {value!r}")
    settings.update(parse_kwargs_string(hp.get("normalize_kwargs", {}), "hyperparams normalize_kwargs"))
    return settings


def policy_class(name: str):
    """SB3's policy alias (``MlpPolicy``) as it is, or the class a dotted name
    (``agents.local_policy.LocalConvPolicy``) imports."""
    if "." not in str(name):
        return name
    import importlib

    module, _, attribute = str(name).rpartition(".")
    try:
        return getattr(importlib.import_module(module), attribute)
    except (ImportError, AttributeError) as exc:
        raise SystemExit(f"hyperparameter policy: cannot import {name!r} ({exc})") from None


def ppo_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    """The learner's constructor kwargs: everything in the entry except script-level keys."""
    kwargs = {k: v for k, v in hp.items() if k not in SCRIPT_KEYS}
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = parse_kwargs_string(kwargs["policy_kwargs"], "hyperparams policy_kwargs")
    if "learning_rate" in kwargs:
        kwargs["learning_rate"] = resolve_learning_rate(kwargs["learning_rate"])
    for key in ("clip_range", "clip_range_vf"):
        if isinstance(kwargs.get(key), str) and kwargs[key].startswith("lin_"):
            kwargs[key] = linear_schedule(float(kwargs[key][4:]))
    return kwargs


def resume_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """The PPO kwargs a resumed model takes over: all but the network's shape, which
    the saved weights fix (SB3 refuses a changed ``policy_kwargs``)."""
    return {k: v for k, v in kwargs.items() if k != "policy_kwargs"}


# ------------------------------------------------------------ vec envs
BACKENDS = ("auto", "dummy", "subproc", "ray")


def make_vec(env_id: str, env_kwargs: dict, n_envs: int, seed: int, normalize: dict | None,
             gamma: float, training: bool, stats_path: Path | None = None, backend: str = "auto",
             address: str | None = None):
    """The envs (``backend``: ``dummy`` in this process, ``subproc`` SubprocVecEnv, ``ray``
    :class:`agents.ray_vec_env.RayVecEnv` on a local Ray or the cluster at ``address``;
    ``auto``: dummy for 1 env, else subproc), VecMonitor, then VecNormalize (loaded or new)."""
    from stable_baselines3.common.vec_env import (
        DummyVecEnv,
        SubprocVecEnv,
        VecMonitor,
        VecNormalize,
    )

    if backend not in BACKENDS:
        raise SystemExit(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    fns = [env_factory(env_id, env_kwargs) for _ in range(n_envs)]
    if backend == "auto":
        backend = "subproc" if n_envs > 1 else "dummy"
    if backend == "ray":
        try:
            from agents.ray_vec_env import RayVecEnv
        except ImportError as exc:
            raise SystemExit(f"--backend ray needs the ray extra (pip install 'percussion-gym[ray]'): {exc}") from None
        venv = RayVecEnv(fns, address=address)
    else:
        venv = SubprocVecEnv(fns) if backend == "subproc" else DummyVecEnv(fns)
    venv.seed(seed)  # env i is reset with seed + i on its first reset
    venv = VecMonitor(venv)
    if stats_path is not None:
        venv = VecNormalize.load(str(stats_path), venv)
    elif normalize is not None:
        venv = VecNormalize(venv, gamma=gamma, **normalize)
    if isinstance(venv, VecNormalize):
        venv.training = training
        if not training:
            venv.norm_reward = False
    return venv


# ------------------------------------------------------------ resuming
def _saved_with(model_path: Path, kind: str) -> Path | None:
    """The ``kind`` file ("vecnormalize", "replay_buffer") saved with a model: the
    checkpoint's twin ``<algo>_<kind>_<N>_steps.pkl``, or ``<kind>.pkl`` beside a final model."""
    m = CHECKPOINT_RE.search(model_path.name)
    prefix = model_path.name.split("_", 1)[0]
    twin = model_path.with_name(f"{prefix}_{kind}_{m.group(1)}_steps.pkl") if m else None
    for candidate in (twin, model_path.with_name(f"{kind}.pkl")):
        if candidate is not None and candidate.is_file():
            return candidate
    return None


def vecnormalize_for(model_path: Path) -> Path | None:
    """The VecNormalize stats saved with a model: ``vecnormalize.pkl`` or the checkpoint twin."""
    return _saved_with(model_path, "vecnormalize")


def initial_model(path: Path) -> Path:
    """The model ``--init-from`` names: a .zip, or a run directory's newest model."""
    path = Path(path)
    if path.is_dir():
        return latest_model(path)[0]
    if not path.is_file():
        raise SystemExit(f"--init-from: {path} is neither a model .zip nor a run directory")
    return path


def saved_steps(model_path: Path) -> int | None:
    """The step count a saved model holds (``num_timesteps`` in its zip's ``data``), or
    None when the file is not a whole SB3 model (cut off mid-write, or another file)."""
    import zipfile

    try:
        with zipfile.ZipFile(model_path) as archive:
            if archive.testzip() is not None:
                return None
            return int(json.loads(archive.read("data"))["num_timesteps"])
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, TypeError):
        return None


def latest_model(out: Path) -> tuple[Path, int]:
    """The newest whole model in ``out`` (final ``model.zip`` or a checkpoint) and its
    step count, read from the model itself. A damaged one (cut off mid-write) is skipped
    with a warning; so is a checkpoint whose count disagrees with its name."""
    import warnings

    candidates: list[tuple[int, Path]] = []
    paths = [p for p in (out / "checkpoints").glob("*_steps.zip") if CHECKPOINT_RE.search(p.name)]
    paths += [out / "model.zip"] if (out / "model.zip").is_file() else []
    for path in paths:
        steps = saved_steps(path)
        named = CHECKPOINT_RE.search(path.name)
        if steps is None or (named and int(named.group(1)) != steps):
            warnings.warn(f"{path}: a damaged or mislabelled model (cut off mid-write?); skipped", stacklevel=2)
            continue
        candidates.append((steps, path))
    if not candidates:
        raise SystemExit(f"--resume: no whole model.zip or checkpoints/ppo_*_steps.zip in {out}")
    steps, path = max(candidates, key=lambda c: (c[0], c[1].name == "model.zip"))
    return path, steps


def check_resume_matches(out: Path, env_id: str, env_kwargs: dict[str, Any], algo: str) -> dict | None:
    """The run.json of the run ``--resume`` continues (None for a run that wrote none),
    after checking that it trained the same env id, env kwargs and learner: a clear
    error on a mismatch (continuing another demonstration's run is --init-from's job)."""
    path = out / "run.json"
    if not path.is_file():
        return None
    try:
        previous = json.loads(path.read_text())
    except ValueError as exc:
        raise SystemExit(f"--resume: {path} cannot be read ({exc})") from None
    mismatched = [f"{name} {was!r} (asked: {now!r})" for name, was, now in (
        ("env id", lookup_id(str(previous.get("env_id", env_id))), lookup_id(env_id)),
        ("env kwargs", previous.get("env_kwargs", env_kwargs), env_kwargs),
        ("algo", previous.get("algo", "ppo"), algo)) if was != now]
    if mismatched:
        raise SystemExit(f"--resume: the run in {out} was trained with another " + "; ".join(mismatched)
                         + ". Resume with its own settings, or start a new run from it with --init-from")
    return previous


# ------------------------------------------------------------ saving
def save_run_files(model, folder: Path, names: dict[str, str]) -> Path:
    """The model and what goes with it into ``folder`` as one consistent set
    (:func:`~percussion_gym.fileio.atomic_files`: all files or none). ``names`` maps
    "model", "vecnormalize", "replay_buffer" to file names; the last two are written only
    when the model has them. Returns the model's path."""
    venv = model.get_vec_normalize_env()
    with atomic_files(folder) as stage:
        if venv is not None:
            venv.save(str(stage(names["vecnormalize"])))
        if "replay_buffer" in names and getattr(model, "replay_buffer", None) is not None:
            model.save_replay_buffer(str(stage(names["replay_buffer"])))
        model.save(str(stage(names["model"])))  # renamed last: a model on disk has its twins
    return folder / names["model"]


def save_checkpoint(model, folder: Path, prefix: str, steps: int, replay_buffer: bool) -> Path:
    """SB3's checkpoint names: ``<prefix>_<steps>_steps.zip`` and its
    ``<prefix>_vecnormalize_…`` (and ``_replay_buffer_…``) twins, as one set."""
    names = {"model": f"{prefix}_{steps}_steps.zip", "vecnormalize": f"{prefix}_vecnormalize_{steps}_steps.pkl"}
    if replay_buffer:
        names["replay_buffer"] = f"{prefix}_replay_buffer_{steps}_steps.pkl"
    return save_run_files(model, folder, names)


def save_final(model, out: Path, algo: str) -> None:
    """The final model, its statistics (and replay buffer: what --resume continues from)
    into ``out`` as one set; run.json, written after, names its step count."""
    names = {"model": "model.zip", "vecnormalize": "vecnormalize.pkl"}
    if algo != "ppo":
        names["replay_buffer"] = "replay_buffer.pkl"
    save_run_files(model, out, names)


# ------------------------------------------------------------ callbacks
def build_callbacks(args, out: Path, eval_env, n_envs: int):
    """Checkpoints (model + VecNormalize) and an EvalCallback saving the best model with its stats."""
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CheckpointCallback,
        EvalCallback,
    )

    class SaveBestStats(BaseCallback):
        """On a new best eval, store the training VecNormalize stats beside best_model.zip."""

        def _on_step(self) -> bool:
            venv = self.model.get_vec_normalize_env()
            if venv is not None:
                venv.save(str(out / "best" / "vecnormalize.pkl"))
            return True

    class SimilarityCurve(BaseCallback):
        """Append one row per rollout to ``DIR/curve.csv``: env steps so far and the mean
        of ``info["similarity"]`` / ``info["baseline_similarity"]`` over the rollout's
        steps (the training policy's learning curve; envs without them log nothing)."""

        def _on_training_start(self) -> None:
            self.sims, self.bases = [], []
            self.path = out / "curve.csv"
            rows = self.path.read_text().splitlines()[1:] if self.path.exists() else []
            # the curve goes on from the model's step count (0 for a new run): rows past it
            # (logged after the checkpoint a run resumes from) are not this model's history
            kept = [r for r in rows if r.strip() and int(r.split(",")[0]) <= self.num_timesteps]
            write_text_atomic(self.path, "env_steps,similarity,baseline_similarity,n\n" + "".join(r + "\n" for r in kept))

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                if "similarity" in info:
                    self.sims.append(float(info["similarity"]))
                    self.bases.append(float(info.get("baseline_similarity", float("nan"))))
            return True

        def _on_rollout_end(self) -> None:
            if self.sims:
                with self.path.open("a") as f:
                    f.write(f"{self.num_timesteps},{np.mean(self.sims):.6f},{np.mean(self.bases):.6f},{len(self.sims)}\n")
            self.sims, self.bases = [], []

    class AtomicCheckpoint(CheckpointCallback):
        """SB3's checkpoints (same names), each file written beside and renamed into place,
        the model last: a checkpoint whose zip is there is whole, statistics included."""

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                save_checkpoint(self.model, Path(self.save_path), self.name_prefix, self.num_timesteps,
                                self.save_replay_buffer)
            return True

    callbacks = [SimilarityCurve()]
    if args.checkpoint_freq > 0:
        callbacks.append(AtomicCheckpoint(
            save_freq=max(1, args.checkpoint_freq // n_envs), save_path=str(out / "checkpoints"),
            name_prefix=getattr(args, "algo", "ppo"), save_vecnormalize=True,
            save_replay_buffer=getattr(args, "algo", "ppo") != "ppo",
        ))
    if args.eval_freq > 0 and eval_env is not None:
        callbacks.append(EvalCallback(
            eval_env, callback_on_new_best=SaveBestStats(), n_eval_episodes=args.eval_episodes,
            eval_freq=max(1, args.eval_freq // n_envs), best_model_save_path=str(out / "best"),
            log_path=str(out / "eval"), deterministic=True, verbose=0,
        ))
    return callbacks


# ------------------------------------------------------------ main
def library_versions() -> dict[str, str]:
    """Versions that matter for reproducing a run."""
    import gymnasium
    import stable_baselines3
    import torch

    return {"python": sys.version.split()[0], "gymnasium": gymnasium.__version__,
            "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__}


def trained_on(env_id: str, env_kwargs: dict[str, Any]) -> list[dict] | None:
    """The suite env's train performances (style, performer, variations), from its kwargs."""
    if not is_suite_id(env_id) or "demo" in env_kwargs:
        return None
    from percussion_gym.envs.suite_env import suite_pool

    names = ("n_performances", "split", "suite_seed", "styles")
    return [p.as_dict() for p in suite_pool(**{k: env_kwargs[k] for k in names if k in env_kwargs})]


def _previous_wall_s(resumed_from: dict | None) -> float:
    """The training wall time of the runs a resumed run continues (0 for a fresh run)."""
    previous = (resumed_from or {}).get("previous_run") or {}
    return float(previous.get("total_wall_time_s", previous.get("wall_time_s", 0.0)))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env-id", default=WINDOW_ID, help=f"default {WINDOW_ID}")
    p.add_argument("--algo", choices=ALGORITHMS, default="ppo",
                   help="the learner (default ppo); sac/tqc/crossq are off-policy (replay buffer, more sample-efficient)")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument("--timesteps", "--n-timesteps", dest="timesteps", type=int,
                   help="steps to train (more steps with --resume); default: YAML n_timesteps")
    p.add_argument("--n-envs", type=int, help="parallel envs (SubprocVecEnv if > 1); default: YAML n_envs")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="where the envs run: auto (dummy for 1 env, else subproc), dummy, subproc, ray")
    p.add_argument("--address", help="--backend ray: the Ray cluster to join (ray start --head prints it); "
                                     "default: a local Ray")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="run directory")
    p.add_argument("--resume", action="store_true",
                   help="continue the newest model in --out (the same env id, env kwargs and --algo)")
    p.add_argument("--overwrite", action="store_true", help="replace the run --out holds (else a fresh run refuses it)")
    p.add_argument("--init-from", type=Path, metavar="MODEL",
                   help="start from this trained model (run directory or .zip, with its normalisation stats) in a "
                        "new run, e.g. to fine-tune a generalist on one performance; its steps count from 0")
    p.add_argument("--checkpoint-freq", type=int, default=10000, help="env steps between checkpoints (0: off)")
    p.add_argument("--eval-freq", type=int, default=5000, help="env steps between evaluations (0: off)")
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--hyperparams", type=Path, default=None,
                   help="YAML of hyperparameters per env id (default: hyperparams/ppo.yml; off_policy.yml for "
                        "sac/tqc/crossq)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument("--device", default="cpu")
    return p


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Train (or resume) and write the run directory; returns the run.json content."""
    args = build_parser().parse_args(argv)
    if args.hyperparams is None:
        args.hyperparams = DEFAULT_HYPERPARAMS if args.algo == "ppo" else OFF_POLICY_HYPERPARAMS
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    hp, hp_key = load_hyperparams(args.hyperparams, args.env_id)
    n_envs = int(args.n_envs or hp.get("n_envs", 1))
    timesteps = int(args.timesteps or hp.get("n_timesteps", 100_000))
    if n_envs < 1 or timesteps < 1:
        raise SystemExit("--n-envs and --timesteps must be >= 1")
    policy = policy_class(hp.get("policy", "MlpPolicy"))
    normalize = normalize_settings(hp)
    kwargs = ppo_kwargs(hp)
    gamma = float(kwargs.get("gamma", 0.99))

    from stable_baselines3.common.utils import set_random_seed

    learner = algorithm_class(args.algo)

    set_random_seed(args.seed)
    out: Path = out_dir(args.out)
    resumed_from = initialised_from = previous = None
    env_seed = args.seed
    start = time.time()
    if args.resume and args.init_from:
        raise SystemExit("--resume continues --out's own model; --init-from starts a new run from another: pick one")
    source = initial_model(args.init_from) if args.init_from else None
    replaced = claim_run_dir(out, RUN_ARTEFACTS, resume=args.resume, overwrite=args.overwrite, what="training run")
    if args.resume:
        previous = check_resume_matches(out, args.env_id, env_kwargs, args.algo)
    if args.resume or args.init_from:
        model_path = latest_model(out)[0] if args.resume else source
        flag = "--resume" if args.resume else "--init-from"
        stats = vecnormalize_for(model_path)
        if normalize is not None and stats is None:
            raise SystemExit(f"{flag}: {model_path} has no VecNormalize stats beside it")
        env = make_vec(args.env_id, env_kwargs, n_envs, args.seed, normalize, gamma, True, stats, args.backend,
                       args.address)
        if algorithm_of(model_path) != args.algo:
            raise SystemExit(f"{flag}: {model_path} was trained by {algorithm_of(model_path)}, not --algo {args.algo}")
        model = learner.load(str(model_path), env=env, device=args.device,
                             tensorboard_log=str(out / "tb"), **resume_kwargs(kwargs))
        model.set_random_seed(args.seed)
        if args.resume:
            env_seed = args.seed + int(model.num_timesteps)  # fresh draws, not the first run's again
            env.seed(env_seed)
            buffer = _saved_with(model_path, "replay_buffer")
            if args.algo != "ppo" and buffer is not None:
                model.load_replay_buffer(str(buffer))
            resumed_from = {"model": str(model_path), "num_timesteps": int(model.num_timesteps)}
            if previous is not None:
                resumed_from["previous_run"] = previous
        else:  # a fine-tuning run: the steps count from 0, its own samples only
            initialised_from = {"model": str(model_path), "num_timesteps": int(model.num_timesteps)}
    else:
        env = make_vec(args.env_id, env_kwargs, n_envs, args.seed, normalize, gamma, True, backend=args.backend,
                       address=args.address)
        model = learner(policy, env, seed=args.seed, device=args.device,
                        tensorboard_log=str(out / "tb"), verbose=0, **kwargs)

    eval_env = None
    if args.eval_freq > 0:
        # own process-free copy; EvalCallback syncs its obs stats from the training env
        eval_env = make_vec(args.env_id, env_kwargs, 1, args.seed + 10_000, normalize, gamma, False)

    def record_of(status: str) -> dict[str, Any]:
        """run.json: what trained this run and how far (``status`` "training" while it runs)."""
        return {
            "status": status,
            "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
            "algo": args.algo,
            "env_id": args.env_id,
            "env_kwargs": env_kwargs,
            "hyperparams_file": str(args.hyperparams),
            "hyperparams_key": hp_key,
            "hyperparams": {**hp, "n_envs": n_envs, "n_timesteps": timesteps},
            "normalize": normalize,
            "seed": args.seed,
            "env_seeds": {"train": [env_seed + i for i in range(n_envs)], "eval": args.seed + 10_000},
            "trained_on": trained_on(args.env_id, env_kwargs),
            "timesteps_this_run": timesteps,
            "num_timesteps": int(model.num_timesteps),
            "resumed_from": resumed_from,
            "initialised_from": initialised_from,
            "wall_time_s": round(time.time() - start, 3),
            "total_wall_time_s": round(time.time() - start + _previous_wall_s(resumed_from), 3),
            "versions": library_versions(),
            "platform": platform.platform(),
        }

    try:
        remove_artefacts(replaced)  # --overwrite: the old run goes once the new one is ready to write
        # written first, so that a run killed before its end can still be resumed and checked
        write_text_atomic(out / "run.json", json.dumps(record_of("training"), indent=2, default=str))
        model.learn(total_timesteps=timesteps, callback=build_callbacks(args, out, eval_env, n_envs),
                    progress_bar=args.progress, reset_num_timesteps=not args.resume,
                    tb_log_name=args.algo.upper())
        save_final(model, out, args.algo)
    finally:
        env.close()
        if eval_env is not None:
            eval_env.close()
    record = record_of("complete")
    write_text_atomic(out / "run.json", json.dumps(record, indent=2, default=str))
    print(f"saved {out / 'model.zip'} after {model.num_timesteps} steps "
          f"({record['wall_time_s']:.1f} s)", file=sys.stderr)
    return record


if __name__ == "__main__":
    main()
