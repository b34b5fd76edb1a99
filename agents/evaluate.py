"""Evaluate policies on a refinement env: zero action, random actions, a trained PPO.

The protocol (docs/results/refinement.md, "How the figures are measured"): every
policy plays the same ``--episodes`` distinct seed states of the ``--split`` (``test``
by default: states no training ever drew), drawn from ``--seed``; episode i resets
with seed ``--seed + i`` on state i. The zero action always plays them too, and each
policy's gap closure is paired with it state by state:
G = (mean S_policy − mean S_zero) / (mean S_ceiling − mean S_zero), S = mean of
``info["similarity"]`` over an episode's steps, with a 95 % bootstrap interval over
the states (``gap_closure_ci95``; likewise for the whole clip, ``clip_gap_closure``).

The target sound is one draw of the seeds' chaos too (the mean of a few renders), and
another machine's float path hears another draw. So the states are spread over
``--targets`` fresh target draws (default 4, at most ``--episodes``; env kwarg ``target_seed``, drawn from
``--seed``; state i against draw i mod N), and the interval is a two-level bootstrap:
draws resampled, then states within each. ``--same-target`` hears every state against
the env's own target (the one a policy trained against): the interval then covers
the robot's chaos only.
Torque use per policy (``max_torque_ratio``, ``torque_saturated_fraction``) is reported,
and a policy that saturates the motors more often than the zero action is flagged.

``--model`` takes a run directory (``model.zip`` + ``vecnormalize.pkl``) or a
``.zip`` (its VecNormalize stats are looked up beside it); observations are
normalised with the saved stats (training=False). ``--pretrained [NAME]`` is
``--model agents/pretrained/NAME`` (default ``ppo_samba_v7``). When ``--env-id`` is
omitted it is read from the model's ``run.json``. A generalist (``--pretrained generalist``,
or ``--model`` a folder or file holding a ``generalist.json``: agents/generalist_policy.py)
plays as the policy column ``generalist`` (``--policies ...,ppo`` selects it too), by
default on the window env of the version it was trained on, with that env's defaults
unless ``--env-kwargs`` say otherwise (``controller=SPEC`` overrides its training's pool).
``--action FILE.npy`` (repeatable) also plays a fixed action every step, e.g. a CMA-ES
answer (``cmaes.py``'s ``best_action.npy``) on a full-mode env, under the same protocol as
the policies.

Usage::

    python agents/evaluate.py --env-id PercussionGym/CaxixiRefine-v5 \\
        --env-kwargs demo=builtin:samba --episodes 16 --seed 0 --model runs/ppo_samba --json
    python agents/evaluate.py --pretrained --episodes 16 --seed 0 --policies zero,ppo --json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from agents.env_making import make_env, parse_env_kwargs
from agents.episodes import run_episode
from agents.policies import constant_policy, random_policy, zero_policy
from agents.reporting import emit, report
from agents.scores import paired_summary
from percussion_gym.envs.seed_states import evaluation_states, evaluation_target_seeds
from percussion_gym.progress import progress

HERE = Path(__file__).resolve().parent
PRETRAINED_DIR = HERE / "pretrained"
KNOWN_POLICIES = ("zero", "random", "ppo", "generalist")
DEFAULT_TARGETS = 4  # fresh target draws per evaluation: enough to see the target's chaos


def resolve_model(path: Path) -> tuple[Path, Path | None, Path | None]:
    """(model zip, VecNormalize stats or None, run.json or None) for a run dir or zip."""
    if path.is_dir():
        for name in ("model.zip", "best_model.zip"):
            if (path / name).is_file():
                zip_path = path / name
                break
        else:
            raise SystemExit(f"--model {path}: no model.zip in this directory")
    elif path.is_file() or path.with_suffix(".zip").is_file():
        zip_path = path if path.is_file() else path.with_suffix(".zip")
    else:
        raise SystemExit(f"--model {path}: no such file or directory")
    from agents.train_ppo import vecnormalize_for

    stats = vecnormalize_for(zip_path)
    run_json = next((p / "run.json" for p in (zip_path.parent, zip_path.parent.parent)
                     if (p / "run.json").is_file()), None)
    run = json.loads(run_json.read_text()) if run_json is not None else {}
    if zip_path.name == "model.zip" and run_json is not None and run_json.parent == zip_path.parent \
            and run.get("status", "complete") == "complete" and "num_timesteps" in run:
        from agents.train_ppo import saved_steps

        held = saved_steps(zip_path)
        if held != int(run["num_timesteps"]):
            raise SystemExit(f"--model {zip_path}: the model holds {held} steps but its run.json says "
                             f"{run['num_timesteps']}: not one run's set (a copy mixed from two runs?)")
    if stats is None and run.get("normalize"):
        raise SystemExit(f"--model {zip_path}: its run ({run_json}) normalised the observations, but the "
                         "statistics saved with the model (vecnormalize.pkl or the checkpoint's "
                         "*_vecnormalize_*_steps.pkl) are missing: it cannot be played as trained")
    return zip_path, stats, run_json


POOL_KWARGS = ("demo", "n_performances", "suite_seed", "styles", "target_seed")  # what chose the training pieces


def task_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Training env kwargs without those that chose the pieces and targets (``POOL_KWARGS``)."""
    return {k: v for k, v in env_kwargs.items() if k not in POOL_KWARGS}


def trained_kwargs(model_path: Path) -> dict[str, Any]:
    """The env kwargs a model trained with that shape its spaces and task (action_basis, dofs, …),
    without those that chose its pieces and targets (``POOL_KWARGS``): to play it on another demo."""
    _, _, run_json = resolve_model(Path(model_path))
    return task_kwargs(json.loads(run_json.read_text()).get("env_kwargs", {}) if run_json else {})


def ppo_policy(env, zip_path: Path, stats: Path | None, device: str):
    """A deterministic policy (PPO, or the learner its run names), observations
    normalised with the saved stats."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from agents.train_ppo import load_model

    model = load_model(Path(zip_path), device=device)
    if model.observation_space.shape != env.observation_space.shape:
        raise SystemExit(f"--model {zip_path}: observation shape {model.observation_space.shape} "
                         f"does not match the env's {env.observation_space.shape}")
    norm = None
    if stats is not None:
        norm = VecNormalize.load(str(stats), DummyVecEnv([lambda: env]))
        norm.training = False
        norm.norm_reward = False
    else:
        print(f"note: no VecNormalize stats beside {zip_path}; using raw observations", file=sys.stderr)

    def act(obs):
        if norm is not None:
            obs = norm.normalize_obs(obs)
        action, _ = model.predict(obs, deterministic=True)
        return action

    # the training rollouts' Gaussian std (mean over action dims): evaluation acts on the mean,
    # but a std that grew during training means the rollouts heard noisier actions
    log_std = getattr(model.policy, "log_std", None)
    act.report = {"model": str(zip_path),
                  "exploration_std": None if log_std is None else float(log_std.detach().exp().mean())}
    return act


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env-id", help="default: the env id in the model's run.json")
    p.add_argument("--env-kwargs", nargs="*", default=None, metavar="KEY=VALUE",
                   help="default: the model's run.json env kwargs (or none)")
    p.add_argument("--episodes", type=int, default=16, help="distinct seed states (one episode each)")
    p.add_argument("--seed", type=int, default=0, help="draws the seed states and seeds the episodes")
    p.add_argument("--split", choices=("test", "train"), default="test",
                   help="where the seed states come from (default test: never seen in training)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--model", type=Path, help="run directory or model .zip")
    src.add_argument("--pretrained", nargs="?", const="ppo_samba_v7", metavar="NAME",
                     help="agents/pretrained/NAME (default ppo_samba_v7; ppo_samba: the v5 policy)")
    p.add_argument("--targets", type=int,
                   help="fresh target draws (env kwarg target_seed) the states are spread over "
                        f"(default {DEFAULT_TARGETS}, at most --episodes)")
    p.add_argument("--same-target", action="store_true",
                   help="hear every state against the env's own target (its configured target_seed)")
    p.add_argument("--policies", help=f"comma list of {','.join(KNOWN_POLICIES)}; default: all available")
    p.add_argument("--action", type=Path, action="append", default=[], metavar="FILE.npy",
                   help="also play this fixed action every step (e.g. a CMA-ES answer for a full-mode "
                        "env), named by the file's stem; repeatable")
    p.add_argument("--feedforward", type=Path, action="append", default=[], metavar="FILE.json",
                   help="also play this feedforward policy (agents/train_feedforward.py's feedforward.json), "
                        "named by the file's stem; repeatable")
    p.add_argument("--backend", choices=("serial", "process", "ray"), default="serial",
                   help="play the target draws (and parts of them) in parallel: spawned processes or Ray tasks")
    p.add_argument("--workers", type=int, default=2, help="--backend process / ray: parallel jobs (default 2)")
    p.add_argument("--address", help="--backend ray: the Ray cluster to join (default: a local Ray)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", action="store_true", help="print the JSON report (table to stderr)")
    return p


def choose_policies(text: str | None, have_model: bool, model_name: str = "ppo") -> list[str]:
    """Validate ``--policies``; default zero, random, and the model's column (``model_name``:
    ppo, or generalist for a generalist) when a model is given; ``ppo`` and ``generalist`` both
    name the model's column. The zero action is always played (first), since every gap
    closure is paired with it."""
    if text is None:
        return ["zero", "random", *([model_name] if have_model else [])]
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in KNOWN_POLICIES]
    if bad or not names:
        raise SystemExit(f"--policies: unknown {bad or text!r}; choose from {','.join(KNOWN_POLICIES)}")
    wanted = [n for n in names if n in ("ppo", "generalist")]
    if wanted and not have_model:
        raise SystemExit(f"--policies {wanted[0]} needs --model DIR_or_zip or --pretrained")
    names = [model_name if n in ("ppo", "generalist") else n for n in names]
    return ["zero", *[n for n in dict.fromkeys(names) if n != "zero"]]


def load_actions(paths: list[Path], taken: list[str]) -> dict[str, tuple[Path, np.ndarray]]:
    """``--action`` files by name (the file's stem), refusing unreadable files and clashing names."""
    actions: dict[str, tuple[Path, np.ndarray]] = {}
    for path in paths:
        name = path.stem
        if name in taken or name in actions or name in KNOWN_POLICIES:
            raise SystemExit(f"--action {path}: the name {name!r} is taken; rename the file")
        try:
            action = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise SystemExit(f"--action {path}: cannot read a NumPy array ({exc})") from None
        actions[name] = (path, np.asarray(action, dtype=np.float32))
    return actions


def load_feedforwards(paths: list[Path], taken: list[str]) -> dict[str, tuple[Path, Any, dict]]:
    """``--feedforward`` files by name (the file's stem): gains and the file's run info."""
    from agents.feedforward_policy import load_gains

    loaded: dict[str, tuple[Path, Any, dict]] = {}
    for path in paths:
        name = path.stem
        if name in taken or name in loaded or name in KNOWN_POLICIES:
            raise SystemExit(f"--feedforward {path}: the name {name!r} is taken; rename the file")
        try:
            gains, info = load_gains(path)
        except ValueError as exc:
            raise SystemExit(f"--feedforward {exc}") from None
        loaded[name] = (path, gains, info)
    return loaded


def gains_maker(path: Path, gains, flag: str = "--feedforward"):
    """A maker for a gain policy (the feedforward policy, or the generalist: by the gains'
    kind) with ``gains``, reported beside its scores; ``flag`` names the file's option in errors."""
    from dataclasses import asdict

    from agents.feedforward_policy import FeedforwardGains, feedforward_policy
    from agents.generalist_policy import generalist_policy

    feedforward = isinstance(gains, FeedforwardGains)
    make_policy = feedforward_policy if feedforward else generalist_policy

    def make(env):
        try:
            policy = make_policy(env, gains)
        except ValueError as exc:
            raise SystemExit(f"{flag} {path}: {exc}") from None
        policy.report = {"feedforward_file" if feedforward else "generalist_file": str(path), "gains": asdict(gains)}
        return policy
    return make


def action_policy(path: Path, action: np.ndarray):
    """A maker for a fixed action, checked against the env's action space."""
    def make(env):
        if action.shape != env.action_space.shape:
            raise SystemExit(f"--action {path}: shape {action.shape} does not match the env's action space "
                             f"{env.action_space.shape}")
        policy = constant_policy(action)
        policy.report = {"action_file": str(path)}
        return policy
    return make


def play_job(env_id: str, env_kwargs: dict, makers: dict, names: list[str], jobs: list[tuple[int, int, int]],
             target: int | None, show_progress: bool = False) -> tuple[dict[str, dict[int, dict]], dict[str, dict]]:
    """One env (heard against ``target``), every named policy on ``jobs`` (index, reset seed,
    seed state): the episode records by policy and index, and each policy's report."""
    env = make_env(env_id, env_kwargs if target is None else {**env_kwargs, "target_seed": target})
    records: dict[str, dict[int, dict]] = {name: {} for name in names}
    extras: dict[str, dict] = {}
    try:
        for name in names:
            policy = makers[name](env)
            label = f"{name} on target draw {target}" if target is not None else name
            for i, reset_seed, state in progress(jobs, len(jobs), f"evaluating {label}", enabled=show_progress):
                records[name][i] = run_episode(env, policy, reset_seed, state)
                if target is not None:
                    records[name][i]["target_seed"] = target
            extras[name] = getattr(policy, "report", {})
    finally:
        env.close()
    return records, extras


def _play_pickled(job: bytes):
    """:func:`play_job` from a cloudpickled argument tuple (the makers are closures)."""
    import cloudpickle

    return play_job(*cloudpickle.loads(job))


def evaluate_policies(env_id: str, env_kwargs: dict, makers: dict, names: list[str], states: list[int],
                      seed: int, target_seeds: list[int] | None = None,
                      show_progress: bool = False, backend: str = "serial", workers: int = 1,
                      address: str | None = None) -> dict[str, dict]:
    """Every named policy on the same ``states``, each paired with the zero action.

    With ``target_seeds``, state i is heard against the target draw
    ``target_seeds[i % len(target_seeds)]`` (one env per draw, the env kwarg
    ``target_seed``); without, every state against the env's own target.
    ``makers[name](env)`` builds a policy for one env; ``show_progress``: a bar (or lines) per policy.

    ``backend`` ``process`` (spawned processes) or ``ray`` (Ray tasks, ``address``: a cluster)
    plays the target draws in parallel over ``workers``, each draw's states split into more jobs
    when there are more workers than draws. The numbers are the serial ones, except the
    ``random`` policy's when a draw is split: its stream then restarts in each job.
    """
    draws = [None] if target_seeds is None else list(target_seeds)
    jobs = []
    for w, target in enumerate(draws):
        mine = [(i, seed + i, states[i]) for i in range(w, len(states), len(draws))]
        split = 1 if backend == "serial" else max(1, min(len(mine), workers // len(draws)))
        jobs += [(target, mine[k::split]) for k in range(split)]
    if backend == "serial":
        results = [play_job(env_id, env_kwargs, makers, names, part, target, show_progress) for target, part in jobs]
    else:
        results = _run_parallel(backend, workers, address,
                                [(env_id, env_kwargs, makers, names, part, target) for target, part in jobs])
    runs: dict[str, list] = {name: [None] * len(states) for name in names}
    extras: dict[str, dict] = {}
    for records, reports in results:
        for name in names:
            for i, record in records[name].items():
                runs[name][i] = record
            extras[name] = reports[name]
    return {name: paired_summary(runs[name], runs["zero"], seed, **extras[name]) for name in names}


def _run_parallel(backend: str, workers: int, address: str | None, job_args: list[tuple]) -> list:
    """:func:`play_job` over ``job_args`` on spawned processes or Ray tasks, in order."""
    import cloudpickle

    if backend == "process":
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            return list(pool.map(_play_pickled, [cloudpickle.dumps(a) for a in job_args]))
    if backend != "ray":
        raise SystemExit(f"--backend must be serial, process or ray, got {backend!r}")
    import ray

    from agents.ray_vec_env import DEFAULT_TIMEOUT_S, connect

    connect(address)
    task = ray.remote(num_cpus=1)(play_job)
    return ray.get([task.remote(*a) for a in job_args], timeout=DEFAULT_TIMEOUT_S * max(1, len(job_args)))


def choose_target_seeds(args, env_kwargs: dict, explicit_kwargs: bool) -> list[int] | None:
    """The target draws to spread the states over (None: the env's own target)."""
    if args.same_target:
        return None
    n = min(DEFAULT_TARGETS, args.episodes) if args.targets is None else args.targets
    if n < 1:
        raise SystemExit("--targets must be >= 1 (or pass --same-target)")
    if n > args.episodes:
        raise SystemExit(f"--targets {n}: more target draws than --episodes {args.episodes}")
    if explicit_kwargs and "target_seed" in env_kwargs:
        raise SystemExit(f"--env-kwargs target_seed={env_kwargs['target_seed']} fixes one target draw; "
                         "add --same-target to evaluate on it alone")
    return evaluation_target_seeds(n, args.seed)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the chosen policies, print the table (or JSON) and return the report."""
    args = build_parser().parse_args(argv)
    if args.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    model_path = args.model
    if args.pretrained is not None:
        model_path = PRETRAINED_DIR / args.pretrained
        if not model_path.exists():
            raise SystemExit(f"--pretrained {args.pretrained}: {model_path} not found "
                             "(train one with agents/train_ppo.py or pass --model)")
    generalist = None  # (file, gains, its run info): a generalist rather than an SB3 run
    if model_path is not None:
        from agents.generalist_policy import generalist_file, load_generalist, window_env_id

        found = generalist_file(model_path)
        if found is not None:
            try:
                gains, info = load_generalist(found)
            except ValueError as exc:
                raise SystemExit(f"--model {exc}") from None
            generalist, model_path = (found, gains, {**info, "env_id": window_env_id(info.get("env_id", ""))}), None
    names = choose_policies(args.policies, model_path is not None or generalist is not None,
                            "generalist" if generalist is not None else "ppo")
    actions = load_actions(args.action, names)
    names += list(actions)
    feedforwards = load_feedforwards(args.feedforward, names)
    names += list(feedforwards)

    zip_path = stats = run_info = None
    if model_path is not None:
        zip_path, stats, run_json = resolve_model(model_path)
        run_info = json.loads(run_json.read_text()) if run_json else None
    if generalist is not None:  # its window env, with that env's defaults (not its training pool's kwargs)
        run_info = {"env_id": generalist[2]["env_id"], "env_kwargs": {}}
    env_id = args.env_id or (run_info or {}).get("env_id") or \
        next((info.get("env_id") for _, _, info in feedforwards.values() if info.get("env_id")), None)
    if not env_id:
        raise SystemExit("--env-id is required (no run.json or feedforward file with an env id)")
    if args.env_kwargs is not None:
        env_kwargs = parse_env_kwargs(args.env_kwargs)
    else:
        env_kwargs = dict((run_info or {}).get("env_kwargs", {})) if env_id == (run_info or {}).get("env_id") else {}
    if env_kwargs.get("seed_states", args.split) != args.split:
        raise SystemExit(f"--env-kwargs seed_states={env_kwargs['seed_states']} contradicts --split {args.split}")
    env_kwargs = {**env_kwargs, "seed_states": args.split}
    states = evaluation_states(args.episodes, args.seed, args.split)
    target_seeds = choose_target_seeds(args, env_kwargs, args.env_kwargs is not None)
    if target_seeds is not None:
        env_kwargs.pop("target_seed", None)  # a training run's own draw gives way to fresh ones

    makers = {
        "zero": zero_policy,
        "random": lambda env: random_policy(env, args.seed),
        "ppo": lambda env: ppo_policy(env, zip_path, stats, args.device),
        **{name: action_policy(path, action) for name, (path, action) in actions.items()},
        **{name: gains_maker(path, gains) for name, (path, gains, _) in feedforwards.items()},
        **({"generalist": gains_maker(generalist[0], generalist[1], "--model")} if generalist is not None else {}),
    }
    if args.workers < 1:
        raise SystemExit("--workers must be >= 1")
    results = evaluate_policies(env_id, env_kwargs, makers, names, states, args.seed, target_seeds,
                                show_progress=args.backend == "serial", backend=args.backend, workers=args.workers,
                                address=args.address)
    result = report(env_id, env_kwargs, args.episodes, results, split=args.split, seed_states=states,
                    target_seeds=target_seeds)
    emit(result, args.json)
    return result


if __name__ == "__main__":
    main()
