"""The generalist (agents/generalist_policy.py): the inversion's shares by the observed
controller, its file, its search, and its place in agents/evaluate.py and refine."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("cma")

from agents import evaluate, train_feedforward  # noqa: E402
from agents.feedforward_policy import FeedforwardGains, feedforward_policy, save_gains  # noqa: E402
from agents.generalist_policy import (  # noqa: E402
    GAIN_UNITS,
    GeneralistGains,
    generalist_file,
    generalist_policy,
    load_generalist,
    window_env_id,
)
from agents.refine import inversion_action  # noqa: E402
from percussion_gym.demo.readers.native import write_npz  # noqa: E402
from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv  # noqa: E402
from percussion_gym.envs.versions import VERSIONS  # noqa: E402
from percussion_gym.sim.controller import controller_features, parse_controller  # noqa: E402

SHORT = perform("samba", 0, duration_s=3.0).measured  # 3 windows of 1 s
QUICK = {"n_reference_states": 1, "n_target_renders": 2}


@pytest.fixture(scope="module")
def env():
    return CaxixiRefineEnv(demo=SHORT, **QUICK)  # the newest: v11


def _controller_obs(spec):
    return controller_features(parse_controller(spec)).reshape(-1)


def test_the_shares_are_one_plus_the_gains_on_each_joints_delay_and_gain_loss():
    fast, slow = _controller_obs("servoj:125:0.05:1000"), _controller_obs("servoj:125:0.1:300")
    np.testing.assert_array_equal(GeneralistGains().shares(slow), np.ones(6))  # no gains: the inversion itself
    gains = GeneralistGains(share=0.02, per_delay=0.1, per_gain_loss=0.5)
    for obs in (fast, slow):
        f = obs.reshape(6, -1)
        np.testing.assert_allclose(gains.shares(obs), 1.02 + 0.1 * f[:, 0] + 0.5 * (1.0 - f[:, 3]))
    assert np.all(gains.shares(slow) > gains.shares(fast))  # the slower controller gets more of its inversion
    assert GeneralistGains.from_units([1, 0, 0, -2]) == GeneralistGains(share=GAIN_UNITS["share"], amp=-2 * GAIN_UNITS["amp"])
    np.testing.assert_allclose(GeneralistGains.from_units([1, 2, 3, 4]).in_units(), [1, 2, 3, 4])
    with pytest.raises(ValueError, match="expected 4 gains"):
        GeneralistGains.from_units([1.0])
    with pytest.raises(ValueError, match="per_delay must be a finite number"):
        GeneralistGains(per_delay=float("inf"))


def test_with_no_gains_it_plays_the_inversion_and_with_gains_the_observed_controllers_shares(env):
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(generalist_policy(env, GeneralistGains())(obs), inversion_action(env))
    gains = GeneralistGains(share=0.05, per_delay=0.1, amp=0.03)
    action = generalist_policy(env, gains)(obs)
    scale = env.config.inversion_scale
    np.testing.assert_allclose(action[-6:], gains.shares(_controller_obs(env.episode_controller)) / scale, rtol=1e-6)
    strokes = feedforward_policy(env, FeedforwardGains(amp=0.03))(obs)
    np.testing.assert_array_equal(action[:-6], strokes[:-6])  # the bumps: the feedforward policy's stroke scaling
    assert strokes.shape == action.shape and np.all(strokes[-6:] == 0)  # which alone leaves the program uninverted
    assert np.abs(action[:-6]).max() > 0


def test_it_refuses_an_env_that_does_not_tell_or_invert_the_controller():
    for config in (VERSIONS[10], VERSIONS[9]):
        with pytest.raises(ValueError, match="CaxixiRefine-v11 or newer"):
            generalist_policy(CaxixiRefineEnv(demo=SHORT, config=config, **QUICK), GeneralistGains())


def test_its_file_round_trips_is_found_in_its_folder_and_other_files_are_named(tmp_path):
    path = tmp_path / "generalist.json"
    save_gains(path, GeneralistGains(0.1, -0.2, 0.3, 0.0), env_id="PercussionGym/CaxixiSuite-v6")
    gains, info = load_generalist(path)
    assert gains == GeneralistGains(0.1, -0.2, 0.3, 0.0) and info == {"env_id": "PercussionGym/CaxixiSuite-v6"}
    assert generalist_file(tmp_path) == path == generalist_file(path)
    other = tmp_path / "other"
    other.mkdir()
    save_gains(other / "feedforward.json", FeedforwardGains(0.01))
    assert generalist_file(other) is None and generalist_file(other / "feedforward.json") is None
    with pytest.raises(ValueError, match="feedforward.json: not a generalist file"):
        load_generalist(other / "feedforward.json")
    assert window_env_id("PercussionGym/CaxixiSuite-v6") == "PercussionGym/CaxixiRefine-v11"  # suite k: window k + 5


def test_the_search_learns_the_generalists_four_gains():
    search = train_feedforward.Search(seed=0, sigma0=0.5, popsize=6, bound=4.0, family="generalist")
    assert search.es.result.xfavorite.shape == (4,)
    best = np.array([1.0, -1.0, 2.0, 0.0])

    class Pool:  # an episode's similarity peaks at ``best`` (in units)
        def map(self, _fn, tasks):
            return [{"similarity": 0.5 if z is None else 0.5 + 0.4 * np.exp(-np.sum((np.asarray(z) - best) ** 2) / 4),
                     "ceiling_similarity": 0.95, "demo": "d"} for z, _ in tasks]

    rows = [train_feedforward.run_generation(search, Pool(), batch=2) for _ in range(40)]
    np.testing.assert_allclose(search.es.result.xfavorite, best, atol=0.3)
    assert {"mean_share", "mean_per_delay", "mean_per_gain_loss", "mean_amp"} <= set(rows[-1])


def test_evaluate_plays_a_generalist_folder_as_its_own_column(tmp_path, capsys):
    demo = write_npz(SHORT, tmp_path / "short.npz")
    folder = tmp_path / "generalist"
    folder.mkdir()
    save_gains(folder / "generalist.json", GeneralistGains(share=0.1), env_id="PercussionGym/CaxixiSuite-v6")
    report = evaluate.main(["--model", str(folder), "--env-kwargs", f"demo={demo}", "controller=servoj:125:0.1:300",
                            *[f"{k}={v}" for k, v in QUICK.items()], "--episodes", "2", "--same-target",
                            "--policies", "zero,ppo", "--json"])
    assert report["env_id"] == "PercussionGym/CaxixiRefine-v11"  # the window env of the suite it was trained on
    assert set(report["policies"]) == {"zero", "generalist"}
    entry = report["policies"]["generalist"]
    assert entry["gains"]["share"] == 0.1 and np.isfinite(entry["gap_closure"]) and entry["gap_closure"] > 0.2
    assert json.loads(capsys.readouterr().out)["policies"]["generalist"]["gains"] == entry["gains"]


def test_refine_plays_a_generalist_as_its_policy_on_the_version_it_was_trained_for(tmp_path):
    from agents import refine as refine_module

    folder = tmp_path / "generalist"
    folder.mkdir()
    save_gains(folder / "generalist.json", GeneralistGains(share=0.05), env_id="PercussionGym/CaxixiSuite-v6")
    assert refine_module.played_version(folder, "policy") == 11
    assert refine_module.default_method(folder, None, SHORT) == "policy"  # named: it plays any performance
    assert refine_module.default_method(None, None, SHORT) == "inversion"  # the shipped v7 samba policy does not fit
    report = refine_module.refine(SHORT, tmp_path / "out", policy=folder, n_states=2,
                                  env_overrides=QUICK, say=lambda text: None, show_progress=False)
    assert report["method"] == "policy" and report["settings"]["env_id"] == "PercussionGym/CaxixiRefine-v11"
    assert report["method_details"]["kind"] == "generalist" and report["method_details"]["policy"].endswith("generalist.json")
    assert report["window_similarity_after"] > report["window_similarity_before"] + 0.1  # the inversion, amplified


def test_the_shipped_generalist_names_its_env_pool_and_budget_and_its_search_resumes():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "agents"
    gains, info = load_generalist(root / "pretrained" / "generalist" / "generalist.json")
    assert generalist_file(root / "pretrained" / "generalist") is not None
    assert info["env_id"] == "PercussionGym/CaxixiSuite-v6" and info["env_kwargs"]["controller"] == "randomized"
    assert info["learner"] == "cmaes" and info["family"] == "generalist"
    performers = [p["performer"] for p in info["trained_on"]]
    assert len(performers) == 24 and max(performers) < 1000  # train performers only: none of the test set
    budget = info["budget"]
    assert budget["episodes"] == budget["generations"] * budget["batch"] * (budget["popsize"] + 1)
    assert np.all(np.abs(gains.in_units()) <= 6.0)  # within the search's bound
    checkpoint = root / "checkpoints" / "generalist_v11"
    assert load_generalist(checkpoint / "generalist.json")[0] == gains and (checkpoint / "search_state.pkl").is_file()
