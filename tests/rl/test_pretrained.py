"""Every shipped policy loads under the installed libraries (it was saved under others:
a Gymnasium or SB3 release that changed a space's pickle would break it here, in CI, not
in a user's refine), with statistics and a step count that agree with its run.json."""

from __future__ import annotations

import json
import pickle
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.evaluate import resolve_model  # noqa: E402
from agents.train_ppo import load_model, saved_steps  # noqa: E402

PRETRAINED = Path(__file__).resolve().parents[2] / "agents" / "pretrained"
SHIPPED = sorted(p.name for p in PRETRAINED.iterdir() if (p / "model.zip").is_file()) if PRETRAINED.is_dir() else []


def test_the_main_job_has_a_shipped_policy():
    assert {"ppo_samba", "ppo_samba_v7"} <= set(SHIPPED)  # the v5 policy stays, for the figures measured with it


@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_policy_loads_and_acts_under_the_installed_libraries(name):
    zip_path, stats, run_json = resolve_model(PRETRAINED / name)
    run = json.loads(run_json.read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a version mismatch that only warns is caught too
        model = load_model(zip_path, device="cpu")
        with stats.open("rb") as handle:
            normaliser = pickle.load(handle)
    assert saved_steps(zip_path) == model.num_timesteps == run["num_timesteps"]
    assert normaliser.obs_rms.mean.shape == model.observation_space.shape
    obs = normaliser.normalize_obs(np.zeros(model.observation_space.shape, np.float32))
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == model.action_space.shape and np.all(np.isfinite(action))
