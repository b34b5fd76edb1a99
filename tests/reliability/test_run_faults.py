"""Runs and searches survive mistakes and crashes: a fresh run refuses a folder that
holds one (every file left byte-identical), ``--resume`` refuses another run's settings,
a write cut off midway leaves the previous state, which still loads and resumes."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("cma")

import agent_contract_env  # noqa: E402  (tests/ is on the path)

from agents import cmaes, evaluate, train_ppo  # noqa: E402

WINDOW = "agent_contract_env:" + agent_contract_env.WINDOW_ID
ONE_STEP = "agent_contract_env:" + agent_contract_env.ONE_STEP_ID
HYPERPARAMS = """
default:
  policy: MlpPolicy
  n_envs: 1
  normalize: true
  n_steps: 32
  batch_size: 32
  n_epochs: 2
  policy_kwargs: "dict(net_arch=[16])"
"""
TESTS = Path(__file__).resolve().parents[1]
ROOT = TESTS.parent


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` and the hash of its bytes."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def train(out: Path, hp: Path, *extra: str, kwargs: str = "jitter=0.1") -> dict:
    return train_ppo.main(["--env-id", WINDOW, "--env-kwargs", kwargs, "--hyperparams", str(hp), "--seed", "1",
                           "--out", str(out), "--checkpoint-freq", "32", "--eval-freq", "0", "--no-progress", *extra])


@pytest.fixture()
def run(tmp_path):
    """A finished 64-step run (checkpoints at 32 and 64) and its hyperparameters file."""
    hp = tmp_path / "hp.yml"
    hp.write_text(HYPERPARAMS)
    out = tmp_path / "run"
    train(out, hp, "--timesteps", "64")
    return out, hp


def test_a_fresh_run_refuses_a_run_folder_and_leaves_every_file_as_it_was(run):
    out, hp = run
    before = snapshot(out)
    with pytest.raises(SystemExit, match=r"already holds a training run \(run.json, model.zip.*--resume.*--overwrite"):
        train(out, hp, "--timesteps", "32")
    with pytest.raises(SystemExit, match="already holds a training run"):
        train(out, hp, "--timesteps", "32", "--init-from", str(out / "model.zip"))
    with pytest.raises(SystemExit, match="pick one"):
        train(out, hp, "--timesteps", "32", "--resume", "--overwrite")
    assert snapshot(out) == before


def test_the_script_exits_non_zero_before_any_work(run):
    """As a user runs it: ``python -m agents.train_ppo --out D`` into a run folder."""
    out, hp = run
    before = snapshot(out)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "agents.train_ppo", "--env-id", WINDOW, "--hyperparams", str(hp),
                           "--out", str(out), "--timesteps", "32", "--no-progress"],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0 and "already holds a training run" in done.stderr
    assert snapshot(out) == before


def test_overwrite_replaces_the_run_and_its_checkpoints(run):
    out, hp = run
    record = train(out, hp, "--timesteps", "32", "--overwrite", kwargs="jitter=0.2")
    assert record["num_timesteps"] == 32 and record["status"] == "complete"
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["ppo_32_steps.zip",
                                                                      "ppo_vecnormalize_32_steps.pkl"]
    assert train_ppo.latest_model(out) == (out / "model.zip", 32)  # no old 64-step checkpoint to prefer


def test_resume_refuses_another_runs_settings(run):
    out, hp = run
    before = snapshot(out)
    with pytest.raises(SystemExit, match=r"another env kwargs \{'jitter': 0.1\} \(asked: \{'jitter': 0.3\}\).*--init-from"):
        train(out, hp, "--timesteps", "32", "--resume", kwargs="jitter=0.3")
    with pytest.raises(SystemExit, match="another env id"):
        train_ppo.main(["--env-id", ONE_STEP, "--env-kwargs", "jitter=0.1", "--hyperparams", str(hp), "--out", str(out),
                        "--timesteps", "32", "--resume", "--no-progress"])
    assert snapshot(out) == before
    assert train(out, hp, "--timesteps", "32", "--resume")["num_timesteps"] == 96  # its own settings resume


def test_a_checkpoint_cut_off_mid_write_is_skipped_with_a_warning(run):
    out, hp = run
    (out / "model.zip").unlink()  # as if the run had been killed before its final save
    newest = out / "checkpoints" / "ppo_64_steps.zip"
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
    with pytest.warns(UserWarning, match="ppo_64_steps.zip: a damaged"):
        assert train_ppo.latest_model(out) == (out / "checkpoints" / "ppo_32_steps.zip", 32)
    with pytest.warns(UserWarning, match="damaged"):
        assert train(out, hp, "--timesteps", "32", "--resume")["resumed_from"]["num_timesteps"] == 32


def test_a_run_killed_before_its_end_is_resumed_and_checked_by_its_first_run_json(tmp_path):
    """run.json is written when training starts, so a run that never reached its final
    save still names its settings: --resume checks them and goes on from a checkpoint."""
    hp = tmp_path / "hp.yml"
    hp.write_text(HYPERPARAMS)
    out = tmp_path / "run"

    class Killed(BaseException):
        pass

    original = train_ppo.save_final

    def killed(*args, **kwargs):
        raise Killed

    train_ppo.save_final = killed
    try:
        with pytest.raises(Killed):
            train(out, hp, "--timesteps", "64")
    finally:
        train_ppo.save_final = original
    started = json.loads((out / "run.json").read_text())
    assert started["status"] == "training" and started["env_kwargs"] == {"jitter": 0.1}
    assert not (out / "model.zip").exists()
    with pytest.raises(SystemExit, match="another env kwargs"):
        train(out, hp, "--timesteps", "32", "--resume", kwargs="jitter=0.5")
    record = train(out, hp, "--timesteps", "32", "--resume")
    assert record["resumed_from"]["num_timesteps"] == 64 and record["num_timesteps"] == 96


def test_a_final_save_that_fails_midway_leaves_the_previous_model(run, monkeypatch):
    out, hp = run
    before = snapshot(out)
    from stable_baselines3 import PPO

    def half_written(self, path, *args, **kwargs):
        Path(path).write_bytes(b"PK\x03\x04 half a model")
        raise OSError("disk full")

    monkeypatch.setattr(PPO, "save", half_written)
    with pytest.raises(OSError, match="disk full"):
        train(out, hp, "--timesteps", "32", "--resume", "--checkpoint-freq", "0")
    monkeypatch.undo()
    after = snapshot(out)
    # the set is whole: neither the model nor its statistics moved (the logs went on)
    logs = ("run.json", "curve.csv", "tb/")
    assert {k: v for k, v in after.items() if not k.startswith(logs)} == \
        {k: v for k, v in before.items() if not k.startswith(logs)}
    assert not [p for p in out.rglob("*") if ".tmp" in p.name or p.name.startswith(".")]  # no litter
    assert train_ppo.latest_model(out) == (out / "model.zip", 64)


def test_a_model_that_is_not_its_run_jsons_is_refused(run, tmp_path):
    out, hp = run
    other = tmp_path / "other"
    train(other, hp, "--timesteps", "32")
    (out / "model.zip").write_bytes((other / "model.zip").read_bytes())  # a set mixed from two runs
    with pytest.raises(SystemExit, match="holds 32 steps but its run.json says 64"):
        evaluate.resolve_model(out)


def test_a_normalised_run_without_its_statistics_is_refused(run, capsys):
    out, _ = run
    (out / "vecnormalize.pkl").unlink()
    with pytest.raises(SystemExit, match="normalised the observations.*missing"):
        evaluate.main(["--env-id", WINDOW, "--env-kwargs", "jitter=0.1", "--model", str(out), "--episodes", "2"])


# ------------------------------------------------------------------ searches
def search(out: Path, budget: int, *extra: str) -> dict:
    return cmaes.main(["--env-id", ONE_STEP, "--env-kwargs", "action_dim=4", "--budget", str(budget), "--seed", "3",
                       "--eval-episodes", "2", "--out", str(out), *extra])


def test_a_fresh_search_refuses_a_search_folder(tmp_path):
    out = tmp_path / "search"
    search(out, 24)
    before = snapshot(out)
    with pytest.raises(SystemExit, match=r"already holds a search \(search_state.pkl, result.json"):
        search(out, 24)
    assert snapshot(out) == before
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "agents.cmaes", "--env-id", ONE_STEP, "--budget", "8", "--out",
                           str(out)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0 and "already holds a search" in done.stderr
    assert snapshot(out) == before
    replaced = search(out, 16, "--overwrite", "--snapshots", "8")
    assert replaced["search"]["budget"] == 16 and (out / "cmaes_mean_8.npy").is_file()


def test_a_search_state_write_cut_off_midway_leaves_the_previous_state(tmp_path, monkeypatch):
    """Killed while saving a generation: the state on disk is the generation before, and
    resuming from it gives the numbers of a run never interrupted."""
    straight = search(tmp_path / "straight", 40, "--methods", "cmaes")
    out = tmp_path / "cut"
    saves = {"n": 0}
    real_dump = cmaes.pickle.dump

    def dump(obj, handle, *args, **kwargs):
        saves["n"] += 1
        if saves["n"] == 3:  # the third generation's save dies halfway through the file
            handle.write(b"\x80\x05 half a state")
            raise KeyboardInterrupt
        return real_dump(obj, handle, *args, **kwargs)

    monkeypatch.setattr(cmaes.pickle, "dump", dump)
    with pytest.raises(KeyboardInterrupt):
        search(out, 40, "--methods", "cmaes")
    monkeypatch.undo()
    assert [p.name for p in out.iterdir()] == ["search_state.pkl"]  # no temporary file left
    resumed = search(out, 40, "--methods", "cmaes", "--resume")
    assert resumed["policies"]["cmaes"]["similarity"] == straight["policies"]["cmaes"]["similarity"]
    assert np.array_equal(np.load(out / "best_action.npy"), np.load(tmp_path / "straight" / "best_action.npy"))
