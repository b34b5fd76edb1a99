"""The feedforward policy (three gains on the window's own motion), its file, its CMA-ES
trainer and its place in agents/evaluate.py."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("cma")

from agents import evaluate, train_feedforward  # noqa: E402
from agents.feedforward_policy import (  # noqa: E402
    GAIN_UNITS,
    FeedforwardGains,
    feedforward_policy,
    load_gains,
    save_gains,
    window_correction,
)
from percussion_gym.demo.readers.native import write_npz  # noqa: E402
from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv  # noqa: E402
from percussion_gym.envs.versions import VERSIONS  # noqa: E402

SHORT = perform("samba", 0, duration_s=3.0).measured  # 3 windows of 1 s
QUICK = {"n_seed_states": 2, "n_reference_states": 1, "n_target_renders": 2}  # the v6 ids' settings for the command
PLAIN = {"action_basis": None, "dofs": "position"}  # v9 (the newest with the ideal controller), one action per inducing position


@pytest.fixture(scope="module")
def env():
    return CaxixiRefineEnv(demo=SHORT, config=VERSIONS[9], **QUICK, **PLAIN)


def test_window_correction_is_each_gain_times_its_feature():
    dt = 0.025
    t = np.arange(10)[:, None] * dt
    ramp = np.hstack([2.0 * t, -t])  # m: constant velocity (2, -1) m/s
    np.testing.assert_allclose(window_correction(ramp, FeedforwardGains(lead_s=0.001), dt),
                               np.tile([0.002, -0.001], (10, 1)), atol=1e-12)
    np.testing.assert_allclose(window_correction(ramp, FeedforwardGains(amp=0.5), dt), 0.5 * (ramp - ramp.mean(0)))
    parabola = (np.arange(10.0) ** 2)[:, None]  # second differences 2 inside (one-sided near the ends)
    sharp = window_correction(parabola, FeedforwardGains(sharp=0.1), dt)
    np.testing.assert_allclose(sharp[2:-2], 0.2)
    assert np.all(window_correction(ramp[:2], FeedforwardGains(1.0, 1.0, 1.0), dt) == 0)  # too short to differentiate


def test_gains_convert_to_and_from_search_units():
    gains = FeedforwardGains.from_units([1.0, -2.0, 0.5])
    assert gains == FeedforwardGains(GAIN_UNITS["amp"], -2 * GAIN_UNITS["lead_s"], 0.5 * GAIN_UNITS["sharp"])
    np.testing.assert_allclose(gains.in_units(), [1.0, -2.0, 0.5])
    with pytest.raises(ValueError, match="expected 3 gains"):
        FeedforwardGains.from_units([1.0, 2.0])
    with pytest.raises(ValueError, match="lead_s must be a finite number"):
        FeedforwardGains(lead_s=float("nan"))


def test_policy_plays_the_windows_correction_on_its_inducing_values(env):
    gains = FeedforwardGains(amp=0.02, lead_s=0.001, sharp=0.1)
    policy = feedforward_policy(env, gains)
    obs, _ = env.reset(seed=0)
    rows = env.context.window_inducing[0]
    before = env._gamma[rows, :3].copy()
    action = policy(obs)
    expected = np.clip(window_correction(before, gains, env.config.inducing_dt_s) / env.task.action_scale, -1, 1)
    np.testing.assert_allclose(action.reshape(-1, 3), expected, rtol=1e-5, atol=1e-6)
    assert 0 < np.abs(action).max() <= 1
    env.step(action)
    np.testing.assert_allclose(env._gamma[rows, :3] - before, expected * env.task.action_scale, atol=1e-9)


def test_policy_refuses_envs_it_cannot_play():
    with pytest.raises(ValueError, match="window-mode"):
        feedforward_policy(CaxixiRefineEnv(demo=SHORT, mode="full", config=VERSIONS[9], **QUICK), FeedforwardGains())


def test_policy_on_smooth_bumps_plays_their_least_squares_fit_to_the_correction():
    """With ``action_basis`` (v7 on), the bumps' perturbation is the closest the bumps come
    to the per-point correction: the residual is orthogonal to every bump."""
    env = CaxixiRefineEnv(demo=SHORT, config=VERSIONS[9], **QUICK, dofs="position", action_basis=4)
    gains = FeedforwardGains(amp=0.02, lead_s=0.001, sharp=0.1)
    obs, _ = env.reset(seed=0)
    rows = env.context.window_inducing[0]
    before = env._gamma[rows, :3].copy()
    action = feedforward_policy(env, gains)(obs)
    assert action.shape == env.action_space.shape == (4 * 3,)
    assert 0 < np.abs(action).max() < 1  # not clipped: the fit itself
    env.step(action)
    applied = env._gamma[rows, :3] - before
    wanted = window_correction(before, gains, env.config.inducing_dt_s)
    basis = env._basis[: rows.size]
    np.testing.assert_allclose(basis.T @ ((wanted - applied) / env.task.action_scale), 0.0, atol=1e-5)
    assert np.linalg.norm(wanted - applied) < np.linalg.norm(wanted)


def test_gains_file_round_trips_and_bad_files_are_named(tmp_path):
    path = tmp_path / "feedforward.json"
    save_gains(path, FeedforwardGains(0.01, 0.002, -0.1), env_id="PercussionGym/CaxixiSuite-v1")
    gains, info = load_gains(path)
    assert gains == FeedforwardGains(0.01, 0.002, -0.1) and info == {"env_id": "PercussionGym/CaxixiSuite-v1"}
    assert not list(tmp_path.glob("*.tmp"))
    bad = tmp_path / "bad.json"
    for text, message in [("{", "cannot read"), ('{"kind": "x"}', "not a feedforward policy"),
                          ('{"kind": "percussion_gym.feedforward", "gains": {"amp": 1}}', "must name exactly"),
                          ('{"kind": "percussion_gym.feedforward", "gains": {"amp": 0, "lead_s": "x", "sharp": 0}}',
                           "could not convert")]:
        bad.write_text(text)
        with pytest.raises(ValueError, match=message) as err:
            load_gains(bad)
        assert "bad.json" in str(err.value)


def test_episode_gap_closure_pairs_and_floors_the_gap():
    zero = {"similarity": 0.8, "ceiling_similarity": 0.9}
    assert train_feedforward.episode_gap_closure({"similarity": 0.85}, zero) == pytest.approx(0.5)
    tiny = {"similarity": 0.8, "ceiling_similarity": 0.801}  # a gap below MIN_GAP is noise
    assert train_feedforward.episode_gap_closure({"similarity": 0.81}, tiny) == pytest.approx(0.01 / 0.02)


class _AnalyticPool:
    """Stands in for the worker pool: an episode's similarity peaks at gains ``best`` (in
    units), with a little noise per reset seed, so the search has something to find."""

    best = np.array([1.0, -1.5, 0.5])

    def map(self, _fn, tasks):
        out = []
        for z, seed in tasks:
            noise = np.random.default_rng(seed).normal(0, 0.002)
            score = 0.8 if z is None else 0.8 + 0.1 * np.exp(-np.sum((np.asarray(z) - self.best) ** 2)) - 0.1 * np.exp(
                -np.sum(self.best**2))
            out.append({"similarity": score + noise, "ceiling_similarity": 0.95, "demo": f"d{seed % 3}"})
        return out


def test_search_finds_the_gains_that_close_the_gap():
    search = train_feedforward.Search(seed=0, sigma0=0.5, popsize=8, bound=4.0)
    rows = [train_feedforward.run_generation(search, _AnalyticPool(), batch=4) for _ in range(30)]
    assert rows[-1]["mean_fitness"] > rows[0]["mean_fitness"] + 0.1
    np.testing.assert_allclose(search.es.result.xfavorite, _AnalyticPool.best, atol=0.15)
    assert rows[-1]["episodes"] == 30 * 4 * 9 and rows[-1]["performances"] >= 1


@pytest.mark.long
def test_train_resumes_with_the_numbers_of_an_uninterrupted_run_and_evaluates(tmp_path, capsys):
    demo = write_npz(SHORT, tmp_path / "short.npz")
    common = ["--env-id", "PercussionGym/CaxixiRefine-v6", "--env-kwargs", f"demo={demo}",
              *[f"{k}={v}" for k, v in QUICK.items()], "--batch", "2", "--popsize", "3", "--workers", "1"]
    train_feedforward.main([*common, "--generations", "2", "--out", str(tmp_path / "whole")])
    train_feedforward.main([*common, "--generations", "1", "--out", str(tmp_path / "split")])
    with pytest.raises(SystemExit, match="holds a search already"):
        train_feedforward.main([*common, "--generations", "2", "--out", str(tmp_path / "split")])
    with pytest.raises(SystemExit, match="pass the same arguments"):
        train_feedforward.main([*common[:-2], "--workers", "1", "--seed", "3", "--generations", "2",
                                "--out", str(tmp_path / "split"), "--resume"])
    result = train_feedforward.main([*common, "--generations", "2", "--out", str(tmp_path / "split"), "--resume"])

    def curve(name):
        with (tmp_path / name / "curve.csv").open() as f:
            return list(csv.DictReader(f))

    assert curve("whole") == curve("split") and len(curve("split")) == 2
    saved = json.loads((tmp_path / "whole" / "feedforward.json").read_text())
    assert saved["gains"] == result["gains"] and saved["budget"]["episodes"] == 2 * 2 * 4
    assert saved["env_kwargs"]["seed_states"] == "train"

    start = tmp_path / "start.json"
    save_gains(start, FeedforwardGains.from_units([2.0, -1.0, 0.0]))
    tuned = train_feedforward.main([*common, "--generations", "1", "--sigma0", "1e-4", "--init-gains", str(start),
                                    "--out", str(tmp_path / "tuned")])
    np.testing.assert_allclose(FeedforwardGains(**tuned["gains"]).in_units(), [2.0, -1.0, 0.0], atol=1e-3)
    assert tuned["initialised_from"] == str(start)

    capsys.readouterr()
    report = evaluate.main(["--env-kwargs", f"demo={demo}", *[f"{k}={v}" for k, v in QUICK.items()],
                            "--episodes", "2", "--policies", "zero", "--same-target",
                            "--feedforward", str(tmp_path / "whole" / "feedforward.json"), "--json"])
    entry = report["policies"]["feedforward"]
    assert entry["gains"] == saved["gains"] and np.isfinite(entry["gap_closure"])
    assert report["env_id"] == "PercussionGym/CaxixiRefine-v6"  # read from the file


def test_evaluate_names_a_bad_feedforward_file(tmp_path):
    bad = tmp_path / "gains.json"
    bad.write_text('{"kind": "other"}')
    with pytest.raises(SystemExit, match="gains.json: not a feedforward policy"):
        evaluate.main(["--env-id", "PercussionGym/CaxixiRefine-v6", "--feedforward", str(bad), "--episodes", "1"])


@pytest.mark.parametrize("folder, env_id", [("generalist_feedforward", "PercussionGym/CaxixiSuite-v1"),
                                            ("generalist_feedforward_v9", "PercussionGym/CaxixiSuite-v4")])
def test_committed_generalist_names_its_env_pool_and_budget(folder, env_id):
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "agents" / "checkpoints" / folder / "feedforward.json"
    gains, info = load_gains(path)
    assert info["env_id"] == env_id and info["learner"] == "cmaes"
    performers = [p["performer"] for p in info["trained_on"]]
    assert len(performers) == 24 and max(performers) < 1000  # train performers only: none of the test set
    assert info["budget"]["episodes"] == info["budget"]["generations"] * info["budget"]["batch"] * 8
    assert np.all(np.abs(gains.in_units()) <= 4.0)
