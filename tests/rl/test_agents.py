"""Plumbing tests for the agent scripts in agents/ on a cheap contract env.

The programs are imported from the ``agents`` package and run in-process through
their ``main(argv)``. Envs are named
``agent_contract_env:<id>`` so SubprocVecEnv workers import and register them.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("cma")

import agent_contract_env  # noqa: E402  (beside this file: pytest puts tests/ on the path)

from agents import cmaes, env_making, episodes, evaluate, policies, reporting, scores, train_ppo  # noqa: E402
from percussion_gym.envs.seed_states import evaluation_target_seeds

agent_contract_env.register_envs()
agent_contract_env.register_envs()  # double registration is a no-op

WINDOW = "agent_contract_env:" + agent_contract_env.WINDOW_ID
ONE_STEP = "agent_contract_env:" + agent_contract_env.ONE_STEP_ID
ONE_STEP_WINDOWS = "agent_contract_env:" + agent_contract_env.ONE_STEP_WINDOWS_ID

TEST_HYPERPARAMS = """
AgentContract/Window-v0:
  policy: MlpPolicy
  n_envs: 2
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 64
  batch_size: 64
  gamma: 0.9
  n_epochs: 10
  learning_rate: 1.0e-3
  policy_kwargs: "dict(net_arch=[32, 32])"
"""


# ------------------------------------------------------------------ common
def test_parse_env_kwargs_types_and_errors():
    kw = env_making.parse_env_kwargs(["demo=builtin:samba", "window_s=1.0", "n=3", "flag=true",
                                  "xs=[1, 2]", "name=a=b", "empty="])
    assert kw == {"demo": "builtin:samba", "window_s": 1.0, "n": 3, "flag": True,
                  "xs": [1, 2], "name": "a=b", "empty": ""}
    assert env_making.parse_env_kwargs(None) == {}
    for bad in (["novalue"], ["=3"]):
        with pytest.raises(SystemExit, match="--env-kwargs"):
            env_making.parse_env_kwargs(bad)


def test_gap_closure_edge_cases():
    assert scores.gap_closure(0.75, 0.5, 1.0) == (0.5, None)
    assert scores.gap_closure(0.5, 0.5, 1.0)[0] == 0.0
    assert scores.gap_closure(1.0, 0.5, 1.0)[0] == 1.0
    assert scores.gap_closure(0.25, 0.5, 1.0)[0] == -0.5  # worse than the demonstration
    g, note = scores.gap_closure(0.6, 0.5, 0.5)
    assert math.isnan(g) and note == scores.CEILING_EQUALS_BASELINE
    g, note = scores.gap_closure(0.4, 0.8, 0.6)  # a ceiling under the zero action: no sign flip into a "gain"
    assert math.isnan(g) and note == scores.CEILING_BELOW_BASELINE
    assert scores.paired_gap_closure([0.4, 0.45], [0.8, 0.8], [0.6, 0.55]) == (None, None)
    g, ci = scores.paired_gap_closure([0.6, 0.7, 0.5], [0.5, 0.5, 0.5], [1.0, 1.0, 0.3])
    assert g == pytest.approx(0.1 / (0.8 / 3)) and ci is not None  # one state without a gap: G of the means
    # resamples drawing only that state have no G: left out of the interval, and counted
    _, _, dropped = scores.paired_gap_closure_counted([0.6, 0.7, 0.5], [0.5, 0.5, 0.5], [1.0, 1.0, 0.3])
    assert 0 < dropped < scores.N_BOOTSTRAP
    assert scores.paired_gap_closure_counted([0.6, 0.7, 0.5], [0.5, 0.5, 0.5], [1.0, 1.0, 1.0])[2] == 0
    g, note = scores.gap_closure(float("nan"), 0.5, 1.0)
    assert math.isnan(g) and "non-finite" in note
    entry = scores.summarise([{"similarity": 0.5, "baseline_similarity": 0.5,
                               "ceiling_similarity": 0.5, "steps": 2, "unstable_steps": 0}])
    assert entry["gap_closure"] is None and entry["gap_closure_note"] == scores.CEILING_EQUALS_BASELINE
    assert "note: ceiling equals baseline" in reporting.format_table(reporting.report("x", {}, 1, {"p": entry}))
    json.dumps(entry, allow_nan=False)  # the report stays strict JSON


def test_make_env_errors_name_the_flag():
    with pytest.raises(SystemExit, match="--env-id"):
        env_making.make_env("AgentContract/NoSuchEnv-v0")
    with pytest.raises(SystemExit, match="--env-kwargs"):
        env_making.make_env(agent_contract_env.ONE_STEP_ID, {"no_such_kwarg": 1})


def test_run_episodes_pairs_seeds_and_reads_contract():
    env = env_making.make_env(WINDOW)
    zero = episodes.run_episodes(env, policies.zero_policy(env), 3, seed=7)
    again = episodes.run_episodes(env, policies.zero_policy(env), 3, seed=7)
    assert [e["steps"] for e in zero] == [5, 5, 5]
    assert zero == again  # same seeds, same seed states
    assert all(e["similarity"] == pytest.approx(e["baseline_similarity"]) for e in zero)
    rand = scores.summarise(episodes.run_episodes(env, policies.random_policy(env, 7), 3, seed=7))
    assert rand["baseline_similarity"] == pytest.approx(scores.summarise(zero)["baseline_similarity"])
    assert rand["env_steps"] == 15 and rand["ceiling_similarity"] == 1.0


# ------------------------------------------------------------------ hyperparams
def test_policy_kwargs_parsed_safely():
    parse = train_ppo.parse_kwargs_string
    assert parse("dict(net_arch=[64, 64])", "x") == {"net_arch": [64, 64]}
    assert parse("dict(net_arch=dict(pi=[8], vf=[8]), log_std_init=-1.0)", "x") == {
        "net_arch": {"pi": [8], "vf": [8]}, "log_std_init": -1.0}
    import torch.nn

    assert parse("dict(activation_fn=nn.Tanh)", "x") == {"activation_fn": torch.nn.Tanh}
    assert parse({"a": 1}, "x") == {"a": 1}
    for evil in ("__import__('os').system('true')", "dict(a=open('f'))", "nn.Module"):
        with pytest.raises(SystemExit, match="unsupported"):
            parse(evil, "hyperparams policy_kwargs")


def test_repo_hyperparams_have_entries_and_fallback(tmp_path):
    path = train_ppo.DEFAULT_HYPERPARAMS
    window, key = train_ppo.load_hyperparams(path, "PercussionGym/CaxixiRefine-v0")
    full, _ = train_ppo.load_hyperparams(path, "percussion_gym:PercussionGym/CaxixiRefineFull-v0")
    assert key == "PercussionGym/CaxixiRefine-v0" and 0.9 <= window["gamma"] <= 0.95
    assert full["gamma"] == 0
    other, key = train_ppo.load_hyperparams(path, "Pendulum-v1")
    assert key == "default" and other["policy"] == "MlpPolicy"
    assert train_ppo.normalize_settings(window) == {"norm_obs": True, "norm_reward": True}
    for hp in (window, full, other):
        train_ppo.ppo_kwargs(hp)  # every entry parses
    empty = tmp_path / "empty.yml"
    empty.write_text("{}\n")
    assert train_ppo.load_hyperparams(empty, "X-v0") == ({}, "sb3-defaults")
    with pytest.raises(SystemExit, match="no entry for PercussionGym/CaxixiRefine-v9"):
        train_ppo.load_hyperparams(empty, "PercussionGym/CaxixiRefine-v9")  # a project id never falls back


def test_a_new_version_inherits_its_familys_nearest_older_entry(tmp_path):
    path = tmp_path / "ppo.yml"
    path.write_text("PercussionGym/CaxixiRefine-v7: {gamma: 0.5}\nPercussionGym/CaxixiRefine-v4: {gamma: 0.1}\n"
                    "PercussionGym/CaxixiSuite-v2: {gamma: 0.2}\ndefault: {gamma: 0.9}\n")
    hp, key = train_ppo.load_hyperparams(path, "PercussionGym/CaxixiRefine-v10")
    assert hp == {"gamma": 0.5} and key == "PercussionGym/CaxixiRefine-v7 (inherited by PercussionGym/CaxixiRefine-v10)"
    assert train_ppo.load_hyperparams(path, "PercussionGym/CaxixiRefine-v6")[0] == {"gamma": 0.1}
    assert train_ppo.load_hyperparams(path, "percussion_gym:PercussionGym/CaxixiSuite-v5")[0] == {"gamma": 0.2}
    with pytest.raises(SystemExit, match="CaxixiRefineFull"):
        train_ppo.load_hyperparams(path, "PercussionGym/CaxixiRefineFull-v9")
    assert train_ppo.load_hyperparams(path, "Pendulum-v1") == ({"gamma": 0.9}, "default")


def test_every_registered_id_resolves_in_the_repo_hyperparams():
    import gymnasium

    ids = [i for i in gymnasium.registry if i.startswith("PercussionGym/")]
    keys = [train_ppo.load_hyperparams(train_ppo.DEFAULT_HYPERPARAMS, i)[1] for i in ids]
    assert len(ids) >= 25 and "default" not in keys


# ------------------------------------------------------------------ PPO
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One short PPO run with 2 SubprocVecEnv workers, then a resumed run (1 env) whose
    hyperparameters file changes the entropy coefficient and the epochs."""
    base = tmp_path_factory.mktemp("ppo")
    hp = base / "ppo.yml"
    hp.write_text(TEST_HYPERPARAMS)
    hp_resume = base / "ppo_resume.yml"
    hp_resume.write_text(TEST_HYPERPARAMS.replace("n_epochs: 10", "n_epochs: 5\n  ent_coef: 0.005"))
    out = base / "run"
    common_args = ["--env-id", WINDOW, "--env-kwargs", "jitter=0.05", "--seed", "3", "--out", str(out),
                   "--checkpoint-freq", "128", "--eval-freq", "256", "--eval-episodes", "2", "--no-progress"]
    first = train_ppo.main([*common_args, "--hyperparams", str(hp), "--timesteps", "768"])
    files_after_first = sorted(p.name for p in (out / "checkpoints").iterdir())
    with (out / "curve.csv").open("a") as f:  # as if the run had gone on past the model it resumes from
        f.write("900,0.5,0.5,64\n")
    second = train_ppo.main([*common_args, "--hyperparams", str(hp_resume), "--timesteps", "256",
                             "--n-envs", "1", "--resume"])
    return out, first, second, files_after_first


def test_train_writes_run_directory(trained):
    out, first, _, ckpts = trained
    assert first["num_timesteps"] == 768 and first["hyperparams"]["n_envs"] == 2
    assert first["hyperparams_key"] == "AgentContract/Window-v0"
    assert first["env_kwargs"] == {"jitter": 0.05} and first["seed"] == 3
    assert "ppo_128_steps.zip" in ckpts and "ppo_vecnormalize_128_steps.pkl" in ckpts
    for name in ("model.zip", "vecnormalize.pkl", "run.json", "best/best_model.zip",
                 "best/vecnormalize.pkl"):
        assert (out / name).is_file(), name
    assert list((out / "tb").rglob("events.out.tfevents.*"))


def test_resume_continues_step_count(trained):
    out, first, second, _ = trained
    assert second["resumed_from"]["num_timesteps"] == first["num_timesteps"]
    assert second["num_timesteps"] == first["num_timesteps"] + 256
    assert json.loads((out / "run.json").read_text())["num_timesteps"] == 1024
    # the resumed run's envs draw fresh episodes (seeded past the steps already taken)
    assert first["env_seeds"]["train"] == [first["seed"], first["seed"] + 1]
    assert second["env_seeds"]["train"] == [first["seed"] + first["num_timesteps"]]
    assert second["total_wall_time_s"] == pytest.approx(first["wall_time_s"] + second["wall_time_s"], abs=1e-2)
    assert (out / "checkpoints" / "ppo_1024_steps.zip").is_file()
    _, steps = train_ppo.latest_model(out)
    assert steps == 1024


def test_run_json_names_a_suite_runs_train_performances():
    from percussion_gym.demo.suite import draw_performances

    pool = train_ppo.trained_on("PercussionGym/CaxixiSuite-v0", {"n_performances": 4, "suite_seed": 3})
    assert pool == [p.as_dict() for p in draw_performances(4, "train", 3)]
    assert all(p["split"] == "train" and p["performer"] < 1000 for p in pool)
    assert len(train_ppo.trained_on("PercussionGym/CaxixiSuite-v0", {})) == 24  # the env's default pool
    assert train_ppo.trained_on("PercussionGym/CaxixiSuite-v0", {"demo": "builtin:samba"}) is None
    assert train_ppo.trained_on(WINDOW, {}) is None


def test_resume_curve_goes_on_from_the_models_steps(trained):
    out, first, _, _ = trained
    steps = [int(line.split(",")[0]) for line in (out / "curve.csv").read_text().splitlines()[1:]]
    assert steps == sorted(set(steps)) and 900 not in steps  # the row past the resumed model is gone
    assert first["num_timesteps"] in steps and steps[-1] == 1024


def test_resume_applies_the_files_hyperparameters(trained):
    from stable_baselines3 import PPO

    out, first, second, _ = trained
    before = PPO.load(str(out / "checkpoints" / "ppo_768_steps.zip"), device="cpu")
    after = PPO.load(str(out / "model.zip"), device="cpu")
    assert (before.ent_coef, before.n_epochs) == (0.0, 10)
    assert (after.ent_coef, after.n_epochs) == (0.005, 5)  # the resume file's, not the saved model's
    assert second["hyperparams"]["ent_coef"] == 0.005 and "ent_coef" not in first["hyperparams"]
    assert after.policy.mlp_extractor.policy_net[0].out_features == 32  # the saved network


def test_init_from_starts_a_new_run_from_a_trained_model(trained, tmp_path):
    """Fine-tuning: the source model's weights and stats, this run's env kwargs, steps from 0."""
    import torch
    from stable_baselines3 import PPO

    source, first, second, _ = trained
    hp = tmp_path / "frozen.yml"  # learning rate 0: the fine-tuned weights must be the source's
    hp.write_text(TEST_HYPERPARAMS.replace("learning_rate: 1.0e-3", "learning_rate: 0.0"))
    out = tmp_path / "tuned"
    args = ["--env-id", WINDOW, "--env-kwargs", "jitter=0.2", "--seed", "5", "--out", str(out), "--hyperparams",
            str(hp), "--n-envs", "1", "--timesteps", "64", "--checkpoint-freq", "0", "--eval-freq", "0",
            "--no-progress"]
    tuned = train_ppo.main([*args, "--init-from", str(source)])
    assert tuned["num_timesteps"] == 64 and tuned["resumed_from"] is None
    assert tuned["initialised_from"] == {"model": str(source / "model.zip"), "num_timesteps": second["num_timesteps"]}
    assert tuned["env_kwargs"] == {"jitter": 0.2}
    a = PPO.load(str(source / "model.zip"), device="cpu").policy.state_dict()
    b = PPO.load(str(out / "model.zip"), device="cpu").policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(SystemExit, match="pick one"):
        train_ppo.main([*args, "--init-from", str(source), "--resume"])
    with pytest.raises(SystemExit, match="neither a model"):
        train_ppo.main([*args, "--init-from", str(tmp_path / "nothing.zip")])


def test_trained_kwargs_keep_the_task_and_leave_the_pool(trained, tmp_path):
    out, _, _, _ = trained
    assert evaluate.trained_kwargs(out) == {"jitter": 0.05}
    run = tmp_path / "suite_run"
    run.mkdir()
    (run / "model.zip").write_bytes(b"")
    (run / "run.json").write_text(json.dumps({"env_kwargs": {
        "n_performances": 24, "suite_seed": 1, "demo": "builtin:samba", "target_seed": [0, 1], "action_basis": 8}}))
    assert evaluate.trained_kwargs(run) == {"action_basis": 8}  # the spaces' setting, not the pieces'


def test_resume_without_model_fails(tmp_path):
    with pytest.raises(SystemExit, match="--resume"):
        train_ppo.main(["--env-id", WINDOW, "--out", str(tmp_path), "--resume", "--timesteps", "10",
                        "--no-progress"])


def test_evaluate_trained_model_json(trained, capsys):
    out, *_ = trained
    capsys.readouterr()
    evaluate.main(["--model", str(out), "--episodes", "16", "--seed", "11", "--json"])
    result = json.loads(capsys.readouterr().out)
    assert result["env_id"] == WINDOW  # from run.json, on the test split
    assert result["env_kwargs"] == {"jitter": 0.05, "seed_states": "test"}
    assert result["episodes"] == 16 and set(result["policies"]) == {"zero", "random", "ppo"}
    assert result["split"] == "test"
    states = result["seed_states"]
    assert len(set(states)) == 16 and all(s >= 2**62 for s in states)  # distinct test states
    pol = result["policies"]
    assert pol["zero"]["gap_closure"] == pytest.approx(0.0, abs=1e-9)
    base = {p["baseline_similarity"] for p in pol.values()}
    assert max(base) - min(base) < 1e-12  # paired with the zero action on the same states
    for p in pol.values():
        assert p["env_steps"] == 80 and math.isfinite(p["gap_closure"])
        assert 0.0 <= p["similarity"] <= 1.0
    lo, hi = pol["ppo"]["gap_closure_ci95"]
    assert lo <= pol["ppo"]["gap_closure"] <= hi and hi - lo > 0
    assert pol["ppo"]["similarity"] > pol["random"]["similarity"]  # it learnt something
    from stable_baselines3 import PPO

    log_std = PPO.load(str(out / "model.zip"), device="cpu").policy.log_std.detach().numpy()
    assert pol["ppo"]["exploration_std"] == pytest.approx(float(np.exp(log_std).mean()))
    assert "exploration_std" not in pol["zero"]


def test_evaluate_spreads_states_over_fresh_target_draws(trained):
    out, *_ = trained
    args = ["--model", str(out), "--episodes", "6", "--seed", "2", "--policies", "zero,ppo"]
    result = evaluate.main(args + ["--targets", "3"])
    draws = result["target_seeds"]
    assert len(set(draws)) == 3 and 0 not in draws  # fresh draws, not the trained target
    assert result["policies"]["ppo"]["interval"] == "target draws, then states within each"
    same = evaluate.main(args + ["--same-target"])
    assert "target_seeds" not in same and same["policies"]["ppo"]["interval"] == "states"
    assert same["seed_states"] == result["seed_states"]
    # the same states against other target draws: other scores
    assert same["policies"]["zero"]["similarity"] != result["policies"]["zero"]["similarity"]
    assert evaluate.main(args[:4] + ["--episodes", "2"])["target_seeds"] == evaluation_target_seeds(2, 0)
    with pytest.raises(SystemExit, match="more target draws"):
        evaluate.main(args + ["--targets", "7"])
    with pytest.raises(SystemExit, match="--same-target"):
        evaluate.main(args + ["--env-kwargs", "target_seed=5"])
    fixed = evaluate.main(args + ["--env-kwargs", "target_seed=5", "--same-target"])
    assert fixed["env_kwargs"]["target_seed"] == 5


def test_evaluate_plays_fixed_actions_under_the_protocol(tmp_path):
    np.save(tmp_path / "half.npy", np.full(8, 0.5, dtype=np.float32))
    args = ["--env-id", ONE_STEP, "--env-kwargs", "action_dim=8", "--episodes", "4", "--policies", "zero"]
    result = evaluate.main(args + ["--action", str(tmp_path / "half.npy")])
    assert list(result["policies"]) == ["zero", "half"]
    half = result["policies"]["half"]
    assert half["action_file"] == str(tmp_path / "half.npy") and half["similarity"] != result["policies"]["zero"]["similarity"]
    assert half["interval"] == "target draws, then states within each"
    np.save(tmp_path / "wrong.npy", np.zeros(3))
    with pytest.raises(SystemExit, match=r"shape \(3,\)"):
        evaluate.main(args + ["--action", str(tmp_path / "wrong.npy")])
    np.save(tmp_path / "zero.npy", np.zeros(8))
    with pytest.raises(SystemExit, match="taken"):
        evaluate.main(args + ["--action", str(tmp_path / "zero.npy")])
    (tmp_path / "junk.npy").write_text("not an array")
    with pytest.raises(SystemExit, match="cannot read"):
        evaluate.main(args + ["--action", str(tmp_path / "junk.npy")])


def test_evaluate_zip_and_policy_selection(trained, capsys):
    out, *_ = trained
    result = evaluate.main(["--env-id", WINDOW, "--env-kwargs", "jitter=0.05", "--episodes", "1",
                            "--model", str(out / "checkpoints" / "ppo_256_steps.zip"),
                            "--policies", "ppo,zero"])
    assert list(result["policies"]) == ["zero", "ppo"]  # the zero action first: G is paired with it
    result = evaluate.main(["--env-id", WINDOW, "--env-kwargs", "jitter=0.05", "--episodes", "2",
                            "--model", str(out / "checkpoints" / "ppo_256_steps.zip"), "--policies", "ppo"])
    assert list(result["policies"]) == ["zero", "ppo"]
    assert "policy" in capsys.readouterr().out  # the table
    with pytest.raises(SystemExit, match="--policies"):
        evaluate.main(["--env-id", WINDOW, "--policies", "ppo"])
    with pytest.raises(SystemExit, match="--policies"):
        evaluate.main(["--env-id", WINDOW, "--policies", "zero,greedy"])


def test_evaluate_pretrained_missing_is_clear(tmp_path, monkeypatch):
    monkeypatch.setattr(evaluate, "PRETRAINED_DIR", tmp_path)
    with pytest.raises(SystemExit, match="--pretrained ppo_samba"):
        evaluate.main(["--env-id", WINDOW, "--pretrained"])
    with pytest.raises(SystemExit, match="--model"):
        evaluate.main(["--env-id", WINDOW, "--model", str(tmp_path / "nothing")])


# ------------------------------------------------------------------ CMA-ES
def _cmaes(out: Path, seed: int, budget: int = 120, dim: int = 8) -> dict:
    return cmaes.main(["--env-id", ONE_STEP, "--env-kwargs", f"action_dim={dim}", "--budget", str(budget),
                       "--seed", str(seed), "--eval-episodes", "5", "--out", str(out)])


def test_cmaes_improves_on_zero_and_writes_outputs(tmp_path, capsys):
    result = _cmaes(tmp_path, seed=0)
    pol = result["policies"]
    assert set(pol) == {"zero", "cmaes", "random_search"}
    assert pol["cmaes"]["similarity"] > pol["zero"]["similarity"] + 0.05
    assert pol["cmaes"]["gap_closure"] > 0.3
    assert pol["cmaes"]["optimisation_env_steps"] == 120 == pol["random_search"]["optimisation_env_steps"]
    best = np.load(tmp_path / "best_action.npy")
    assert best.shape == (8,) and np.all(np.abs(best) <= 1.0)
    with (tmp_path / "curve.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    cm = [r for r in rows if r["method"] == "cmaes"]
    assert int(cm[-1]["env_steps"]) == 120
    bests = [float(r["best_similarity"]) for r in cm]
    assert bests == sorted(bests)  # best-so-far never decreases
    saved = json.loads((tmp_path / "result.json").read_text())
    assert saved["policies"].keys() == pol.keys()
    assert "cmaes" in capsys.readouterr().out


def test_reports_record_the_float_path(monkeypatch):
    """A chaotic figure names what it ran on: the commit, the BLAS thread settings, the versions."""
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    record = reporting.report("env", {}, 1, {})["provenance"]
    assert record["blas_threads"]["OPENBLAS_NUM_THREADS"] == "3" and record["blas_threads"]["MKL_NUM_THREADS"] is None
    assert record["versions"]["numpy"] == np.__version__
    commit = record["commit"]
    assert commit is None or len(commit.removesuffix("+dirty")) >= 7  # None outside a git checkout


def test_cmaes_beats_random_search_more_often_than_not(tmp_path):
    wins = 0
    for seed in range(3):
        pol = _cmaes(tmp_path / str(seed), seed=seed)["policies"]
        wins += pol["cmaes"]["similarity"] >= pol["random_search"]["similarity"]
    assert wins >= 2


def test_cmaes_methods_run_alone_with_the_same_numbers(tmp_path):
    both = _cmaes(tmp_path / "both", seed=1)["policies"]
    alone = cmaes.main(["--env-id", ONE_STEP, "--env-kwargs", "action_dim=8", "--budget", "120", "--seed", "1",
                        "--eval-episodes", "5", "--methods", "random_search", "--out", str(tmp_path / "rs")])
    assert set(alone["policies"]) == {"zero", "random_search"}
    assert alone["policies"]["random_search"]["similarity"] == both["random_search"]["similarity"]
    assert alone["search"]["methods"] == ["random_search"]
    assert list(alone["search"]["answers"]) == ["random_search"]  # no CMA-ES answer claimed
    assert not (tmp_path / "rs" / "best_action.npy").exists()
    assert (tmp_path / "rs" / "random_best_action.npy").is_file()
    with pytest.raises(SystemExit, match="--methods: unknown"):
        cmaes.main(["--env-id", ONE_STEP, "--methods", "cmaes,grid", "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit, match="no method"):
        cmaes.main(["--env-id", ONE_STEP, "--methods", "random_search", "--no-random-search",
                    "--out", str(tmp_path / "x")])


def test_cmaes_resumes_with_the_numbers_of_an_uninterrupted_run(tmp_path):
    def run(out, budget, *extra):
        return cmaes.main(["--env-id", ONE_STEP, "--env-kwargs", "action_dim=8", "--budget", str(budget), "--seed", "2",
                           "--eval-episodes", "3", "--snapshots", "40,90", "--out", str(tmp_path / out), *extra])

    straight = run("straight", 120)
    first = run("resumed", 65)  # popsize 10: 6 generations saved, the 7th (5 evaluations) replayed on resume
    assert first["search"]["resumed"] is False and "cmaes@90" not in first["policies"]
    resumed = run("resumed", 120, "--resume")
    assert resumed["search"]["resumed"] is True
    assert set(resumed["policies"]) == set(straight["policies"])
    for name, summary in straight["policies"].items():
        assert resumed["policies"][name]["similarity"] == summary["similarity"], name
    for f in ("curve.csv", "best_action.npy", "cmaes_mean_90.npy", "random_best_action.npy"):
        assert (tmp_path / "resumed" / f).read_bytes() == (tmp_path / "straight" / f).read_bytes(), f
    with pytest.raises(SystemExit, match=r"other arguments \(sigma0\)"):
        run("resumed", 130, "--resume", "--sigma0", "0.5")
    with pytest.raises(SystemExit, match="no search state"):
        run("empty", 20, "--resume")


def _windowed(out: Path, seed: int, *extra: str, budget: int = 120) -> dict:
    return cmaes.main(["--env-id", ONE_STEP_WINDOWS, "--env-kwargs", "action_dim=8", "--budget", str(budget),
                       "--seed", str(seed), "--eval-episodes", "5", "--no-random-search", "--out", str(out), *extra])


def test_a_search_per_window_beats_one_search_over_all_windows_at_the_same_budget(tmp_path):
    """5 windows of 8 values: five 8-dim searches, each told its own window's similarity, get
    further in 120 episodes than one 40-dim search told only the mean."""
    wins = 0
    for seed in range(3):
        joint = _windowed(tmp_path / f"joint{seed}", seed)["policies"]["cmaes"]
        split = _windowed(tmp_path / f"split{seed}", seed, "--per-window")
        assert split["search"]["per_window"] is True and split["search"]["popsize"] == 10  # 4 + 3 ln 8
        wins += split["policies"]["cmaes"]["gap_closure"] > joint["gap_closure"] + 0.2  # measured: 0.89-0.93 against 0.46-0.56
    assert wins == 3


def test_a_per_window_search_resumes_with_the_numbers_of_an_uninterrupted_run(tmp_path):
    straight = _windowed(tmp_path / "straight", 4, "--per-window", budget=60)
    _windowed(tmp_path / "resumed", 4, "--per-window", budget=25)
    resumed = _windowed(tmp_path / "resumed", 4, "--per-window", "--resume", budget=60)
    assert resumed["policies"]["cmaes"]["similarity"] == straight["policies"]["cmaes"]["similarity"]
    assert (tmp_path / "resumed" / "best_action.npy").read_bytes() == \
        (tmp_path / "straight" / "best_action.npy").read_bytes()
    with pytest.raises(SystemExit, match=r"other arguments \(per_window\)"):
        _windowed(tmp_path / "resumed", 4, "--resume", budget=70)


def test_a_per_window_search_needs_an_action_that_splits_into_the_windows(tmp_path):
    with pytest.raises(SystemExit, match="do not split into"):
        cmaes.run_windowed_cmaes(cmaes.Evaluator(env_making.make_env(ONE_STEP_WINDOWS, {"action_dim": 3}), 0), 4, 10,
                                 0.3, None, 0)


def test_a_shared_state_search_ranks_each_generation_on_one_fresh_state():
    seen = []

    class Pool:
        def map(self, seeds, actions, per_window=False):
            seen.append(list(seeds))
            return [0.0] * len(actions)

    env = env_making.make_env(ONE_STEP, {"action_dim": 2})
    shared = cmaes.Evaluator(env, 0, Pool(), shared_state=True)
    shared.many([np.zeros(2)] * 4)
    shared.many([np.zeros(2)] * 4)
    assert len(set(seen[0])) == 1 and len(set(seen[1])) == 1 and seen[0][0] != seen[1][0]
    cmaes.Evaluator(env, 0, Pool()).many([np.zeros(2)] * 4)
    assert len(set(seen[2])) == 4 and seen[2][0] == seen[0][0]  # the same stream, one seed per episode


def test_cmaes_refuses_multi_step_env(tmp_path):
    with pytest.raises(SystemExit, match="more than one step"):
        cmaes.main(["--env-id", WINDOW, "--budget", "10", "--out", str(tmp_path)])
    with pytest.raises(SystemExit, match="--budget"):
        cmaes.main(["--env-id", ONE_STEP, "--budget", "0", "--out", str(tmp_path)])


def test_training_is_deterministic_given_seed(tmp_path):
    hp = tmp_path / "ppo.yml"
    hp.write_text("default:\n  n_envs: 1\n  n_steps: 32\n  batch_size: 32\n  normalize: true\n")
    params = []
    for run in ("a", "b"):
        train_ppo.main(["--env-id", ONE_STEP, "--timesteps", "64", "--seed", "5", "--out", str(tmp_path / run),
                        "--hyperparams", str(hp), "--checkpoint-freq", "0", "--eval-freq", "0",
                        "--no-progress"])
        from stable_baselines3 import PPO

        model = PPO.load(str(tmp_path / run / "model.zip"), device="cpu")
        params.append({k: v.clone() for k, v in model.policy.state_dict().items()})
    assert params[0].keys() == params[1].keys()
    assert all((params[0][k] == params[1][k]).all() for k in params[0])


def test_summarise_reports_the_whole_clip_scale_when_every_episode_has_it():
    base = {"similarity": 0.7, "baseline_similarity": 0.6, "ceiling_similarity": 1.0, "steps": 20, "unstable_steps": 0}
    clip = {"clip_similarity": 0.8, "clip_baseline_similarity": 0.6, "clip_ceiling_similarity": 1.0}
    entry = scores.summarise([{**base, **clip}, {**base, **clip, "clip_similarity": 0.6}])
    assert entry["clip_similarity"] == pytest.approx(0.7) and entry["clip_gap_closure"] == pytest.approx(0.25)
    assert "clip_gap_closure" not in scores.summarise([{**base, **clip}, base])  # one episode lacks it
    assert "0.250" in reporting.format_table(reporting.report("x", {}, 2, {"p": entry}))


# ------------------------------------------------------------------ the evaluation protocol
def test_paired_gap_closure_keeps_each_states_scores_together():
    """Between-state spread cancels in a paired comparison: the policy gains 0.1 on every
    state, while the states' similarities spread by 0.3; the interval is tight around
    G = 0.1 / 0.2 = 0.5. Resampling the policy and the zero action independently would
    give an interval many times wider."""
    rng = np.random.default_rng(0)
    zero = 0.5 + 0.3 * rng.standard_normal(16)
    policy, ceiling = zero + 0.1, zero + 0.2
    g, (lo, hi) = scores.paired_gap_closure(policy, zero, ceiling, seed=0)
    assert g == pytest.approx(0.5) and lo == pytest.approx(0.5) and hi == pytest.approx(0.5)
    noisy = policy + 0.05 * rng.standard_normal(16)
    g, (lo, hi) = scores.paired_gap_closure(noisy, zero, ceiling, seed=0)
    assert lo < g < hi and 0.05 < hi - lo < 0.5
    assert scores.paired_gap_closure(noisy, zero, ceiling, seed=0) == scores.paired_gap_closure(noisy, zero, ceiling, seed=0)
    assert scores.paired_gap_closure([0.6], [0.5], [0.5]) == (None, None)  # nothing to close
    with pytest.raises(ValueError, match="same states"):
        scores.paired_gap_closure([0.6, 0.7], [0.5], [1.0])


def test_two_level_bootstrap_resamples_draws_then_states_within_them():
    groups = np.repeat([10, 20, 30, 40], 4)
    for i in scores.bootstrap_indices(16, seed=0, groups=groups)[:50]:
        assert i.size == 16
        drawn = groups[i].reshape(4, 4)  # four blocks, each from one drawn group
        assert all(len(set(block)) == 1 for block in drawn)
    one = scores.bootstrap_indices(16, seed=3, groups=np.zeros(16))
    assert all((a == b).all() for a, b in zip(one, scores.bootstrap_indices(16, seed=3)))  # one draw: plain


def test_interval_over_target_draws_covers_a_shift_the_states_alone_miss():
    """Each target draw shifts every state's gain by the same amount (what another
    machine's draw does): resampling the states alone gives an interval much narrower
    than the spread of the draws; the two-level interval is as wide as that spread."""
    rng = np.random.default_rng(1)
    draws = np.repeat(np.arange(4), 8)
    zero = 0.6 + 0.02 * rng.standard_normal(32)
    policy = zero + 0.1 + np.array([-0.03, 0.03, -0.01, 0.01])[draws] + 0.005 * rng.standard_normal(32)
    ceiling = zero + 0.2
    _, (lo1, hi1) = scores.paired_gap_closure(policy, zero, ceiling, seed=0)
    _, (lo2, hi2) = scores.paired_gap_closure(policy, zero, ceiling, seed=0, groups=draws)
    assert hi2 - lo2 > 2 * (hi1 - lo1)
    assert lo2 < 0.45 and hi2 > 0.55  # the draws' G span 0.35 ... 0.65
    records = [dict(_record(p, k), target_seed=int(d)) for k, (p, d) in enumerate(zip(policy, draws))]
    zeros = [dict(_record(z, k), target_seed=int(d)) for k, (z, d) in enumerate(zip(zero, draws))]
    for r, c in zip(records, ceiling):
        r["ceiling_similarity"] = c
    entry = scores.paired_summary(records, zeros)
    assert entry["interval"] == "target draws, then states within each"
    assert entry["gap_closure_ci95"] == pytest.approx([lo2, hi2])
    assert [round(v, 6) for v in entry["gap_closure_by_target"].values()] == pytest.approx(
        [0.35, 0.65, 0.45, 0.55], abs=0.05)  # each draw's own G: its shift of ±0.03 or ±0.01 over 0.2
    with pytest.raises(ValueError, match="target draws"):
        scores.paired_summary(records, [dict(z, target_seed=0) for z in zeros])


def _record(sim, state, saturated=0.0):
    return {"similarity": sim, "baseline_similarity": 0.5, "ceiling_similarity": 1.0, "steps": 1,
            "unstable_steps": 0, "seed_state": state, "max_torque_ratio": 0.5, "torque_saturated_fraction": saturated}


def test_paired_summary_flags_saturation_and_refuses_unpaired_states():
    zero = [_record(0.5, 1), _record(0.6, 2)]
    entry = scores.paired_summary([_record(0.75, 1, 0.01), _record(0.8, 2)], zero)
    assert entry["gap_closure"] == pytest.approx((0.775 - 0.55) / 0.45)
    assert entry["baseline_similarity"] == pytest.approx(0.55) and entry["saturates_more_than_zero"]
    assert "saturates the motors" in reporting.format_table(reporting.report("x", {}, 2, {"p": entry}, "test", [1, 2]))
    assert not scores.paired_summary(zero, zero)["saturates_more_than_zero"]
    with pytest.raises(ValueError, match="different seed states"):
        scores.paired_summary([_record(0.75, 3), _record(0.8, 2)], zero)


def test_evaluation_states_differ_by_seed_and_split():
    from percussion_gym.envs.seed_states import (
        TEST_RANGE,
        TRAIN_RANGE,
        evaluation_states,
    )

    a, b = evaluation_states(16, 0), evaluation_states(16, 1)
    assert a == evaluation_states(16, 0) and not set(a) & set(b)
    assert all(TEST_RANGE[0] <= s < TEST_RANGE[1] for s in a)
    assert all(TRAIN_RANGE[0] <= s < TRAIN_RANGE[1] for s in evaluation_states(16, 0, "train"))
    env = env_making.make_env(WINDOW, {"seed_states": "test"})
    with pytest.raises(ValueError, match="not a 'test' state id"):
        env.reset(options={"seed_state": 5})


# ------------------------------------------------------------------ off-policy learners
OFF_POLICY_TEST = """
default:
  n_envs: 1
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_starts: 100
  buffer_size: 5000
  batch_size: 64
  gamma: 0.0
  learning_rate: 1.0e-3
  policy_kwargs: "dict(net_arch=[32, 32])"
"""


@pytest.mark.parametrize("algo", ["sac", "tqc", "crossq"])
def test_an_off_policy_learner_trains_resumes_with_its_buffer_and_evaluates(tmp_path, algo, capsys):
    pytest.importorskip("sb3_contrib")
    hp = tmp_path / "off.yml"
    hp.write_text(OFF_POLICY_TEST)
    out = tmp_path / "run"
    args = ["--env-id", WINDOW, "--algo", algo, "--hyperparams", str(hp), "--seed", "1", "--out", str(out),
            "--checkpoint-freq", "0", "--eval-freq", "0", "--no-progress"]
    first = train_ppo.main([*args, "--timesteps", "300"])
    assert first["algo"] == algo and first["num_timesteps"] == 300
    assert (out / "replay_buffer.pkl").is_file() and train_ppo.algorithm_of(out / "model.zip") == algo
    assert type(train_ppo.load_model(out / "model.zip")).__name__.lower() == algo
    second = train_ppo.main([*args, "--timesteps", "100", "--resume"])
    assert second["num_timesteps"] == 400 and second["resumed_from"]["num_timesteps"] == 300
    with pytest.raises(SystemExit, match="trained with another algo"):
        other = "sac" if algo != "sac" else "tqc"
        train_ppo.main([*args[:2], "--algo", other, *args[4:], "--timesteps", "10", "--resume"])
    capsys.readouterr()
    evaluate.main(["--model", str(out), "--episodes", "4", "--policies", "zero,ppo", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert np.isfinite(report["policies"]["ppo"]["similarity"])  # the trained policy, loaded as its learner

