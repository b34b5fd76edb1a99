"""RayVecEnv: the same numbers as DummyVecEnv, SB3's VecEnv API, clear errors when a worker dies."""

from __future__ import annotations

import sys
import time

import gymnasium as gym
import numpy as np
import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("stable_baselines3")

from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from agents.env_making import env_factory  # noqa: E402
from agents.ray_vec_env import RayVecEnv, RayWorkerError  # noqa: E402


class SlowEnv(gym.Env):
    """A one-number env whose step sleeps (for the timeout)."""

    observation_space = gym.spaces.Box(-1, 1, (1,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    def __init__(self, sleep_s: float = 0.0):
        self.sleep_s = sleep_s

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        time.sleep(self.sleep_s)
        return np.zeros(1, np.float32), 0.0, False, False, {}


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this test module
    ray.init(num_cpus=4, include_dashboard=False, logging_level="ERROR")  # scheduling tokens, not cores
    yield
    ray.shutdown()


def cartpoles(n):
    return [env_factory("CartPole-v1") for _ in range(n)]


def run(venv, steps=60):
    venv.seed(7)
    obs = [venv.reset()]
    rewards, dones, terminal = [], [], []
    rng = np.random.default_rng(0)
    for _ in range(steps):
        o, r, d, infos = venv.step(rng.integers(0, 2, venv.num_envs))
        obs.append(o)
        rewards.append(r)
        dones.append(d)
        terminal += [(k, info["terminal_observation"].tolist(), info["TimeLimit.truncated"])
                     for k, info in enumerate(infos) if "terminal_observation" in info]
    return np.array(obs), np.array(rewards), np.array(dones), terminal


@pytest.mark.parametrize("n_workers", [1, 2])
def test_the_same_numbers_as_dummy_vec_env(n_workers):
    ours = RayVecEnv(cartpoles(3), n_workers)
    try:
        got = run(ours)
    finally:
        ours.close()
    want = run(DummyVecEnv(cartpoles(3)))
    for a, b in zip(got[:3], want[:3]):
        np.testing.assert_array_equal(a, b)
    assert got[3] == want[3] and got[2].any()  # episodes ended: the automatic reset and the terminal observation


def test_the_vec_env_api_and_vec_normalize():
    venv = RayVecEnv([lambda: Monitor(gym.make("CartPole-v1")) for _ in range(2)], 2)
    try:
        assert venv.n_workers == 2 and venv.get_attr("spec")[0].id == "CartPole-v1"
        venv.set_attr("marker", 5, indices=[1])
        assert venv.get_attr("marker", indices=[1]) == [5] and not venv.has_attr("marker")
        assert venv.env_method("get_episode_rewards", indices=0) == [[]]
        assert venv.env_is_wrapped(Monitor) == [True, True]
        normalized = VecNormalize(venv)
        normalized.reset()
        obs, *_ = normalized.step(np.array([0, 1]))
        assert obs.shape == (2, 4) and np.isfinite(obs).all()
    finally:
        venv.close()
    venv.close()  # twice is harmless


def test_a_dead_worker_is_a_clear_error_not_a_hang():
    venv = RayVecEnv(cartpoles(2), 2, timeout_s=60)
    venv.reset()
    ray.kill(venv._workers[1])
    deadline = time.monotonic() + 30.0  # the kill is asynchronous (a call can still be served): wait until it took effect
    while True:
        try:
            ray.get(venv._workers[1].__ray_ready__.remote(), timeout=5)
        except ray.exceptions.RayActorError:
            break
        assert time.monotonic() < deadline, "the killed worker still answers after 30 s"
        time.sleep(0.1)
    with pytest.raises(RayWorkerError, match="died while stepping"):
        venv.step(np.array([0, 1]))
    venv.close()


def test_a_worker_that_does_not_answer_times_out():
    venv = RayVecEnv([lambda: SlowEnv(5.0)], timeout_s=0.5)
    venv.reset()
    with pytest.raises(RayWorkerError, match="did not answer within"):
        venv.step(np.zeros((1, 1), np.float32))
    venv.close()


def test_bad_worker_counts_are_refused():
    with pytest.raises(ValueError, match="n_workers"):
        RayVecEnv(cartpoles(2), 3)
    with pytest.raises(ValueError, match="the Ray cluster has 4"):
        RayVecEnv(cartpoles(5), 5)  # 5 workers of 1 CPU on 4 CPUs would wait for ever
    with pytest.raises(ValueError, match="at least one env"):
        RayVecEnv([])


def _trained_on_each_backend(tmp_path, env_args: list[str], timesteps: int) -> dict:
    """train_ppo on ray and on subproc (2 envs): each run's policy weights."""
    import json

    from stable_baselines3 import PPO

    from agents import train_ppo

    weights = {}
    for backend in ("ray", "subproc"):
        out = tmp_path / backend
        train_ppo.main([*env_args, "--backend", backend, "--n-envs", "2", "--n-timesteps", str(timesteps),
                        "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress", "--out", str(out)])
        run = json.loads((out / "run.json").read_text())
        assert run["args"]["backend"] == backend and run["num_timesteps"] >= timesteps
        weights[backend] = PPO.load(str(out / "model.zip")).policy.state_dict()
    return weights


def test_train_ppo_on_ray_learns_what_subproc_learns_on_cartpole(tmp_path):
    """The command's ray backend, cheaply: the same rollouts, so the same model, on either backend
    (the caxixi env's run: the slow test below)."""
    import torch

    weights = _trained_on_each_backend(tmp_path, ["--env-id", "CartPole-v1"], 128)
    for name, value in weights["ray"].items():
        assert torch.equal(value, weights["subproc"][name]), name


@pytest.mark.slow
def test_train_ppo_on_ray_learns_what_subproc_learns(tmp_path):
    """The Done-when command on a 3 s demo: the same rollouts, so the same model, on either backend."""
    import torch

    from percussion_gym.demo.readers.native import write_npz
    from percussion_gym.demo.synthetic import perform

    demo = write_npz(perform("samba", 0, duration_s=3.0).measured, tmp_path / "short.npz")
    env_args = ["--env-id", "PercussionGym/CaxixiRefine-v5", "--env-kwargs", f"demo={demo}", "n_target_renders=2",
                "n_reference_states=2"]
    weights = _trained_on_each_backend(tmp_path, env_args, 128)
    for name, value in weights["ray"].items():
        assert torch.equal(value, weights["subproc"][name]), name


@pytest.mark.long
def test_cmaes_on_ray_gives_the_serial_search(tmp_path):
    import json

    from agents import cmaes
    from percussion_gym.demo.readers.native import write_npz
    from percussion_gym.demo.synthetic import perform

    demo = write_npz(perform("samba", 0, duration_s=2.0).measured, tmp_path / "short.npz")
    curves = {}
    for backend in ("serial", "ray"):
        out = tmp_path / backend
        cmaes.main(["--env-kwargs", f"demo={demo}", "n_target_renders=2", "n_reference_states=1", "--budget", "6",
                    "--popsize", "3", "--eval-episodes", "2", "--backend", backend, "--workers", "2", "--out", str(out)])
        curves[backend] = (out / "curve.csv").read_text()
        assert json.loads((out / "result.json").read_text())["search"]["backend"] == backend
    assert curves["ray"] == curves["serial"] and len(curves["serial"].splitlines()) > 3


@pytest.mark.parametrize("backend", ["inprocess", pytest.param("ray", marks=pytest.mark.slow)])
def test_the_scaling_benchmark_prints_the_done_when_shape(tmp_path, capsys, backend):
    """The report's shape, in process (fast) and on Ray's workers (slow: a process per env)."""
    import json

    from percussion_gym.demo.readers.native import write_npz
    from percussion_gym.demo.synthetic import perform
    from scripts.benchmarks import bench_scaling

    demo = write_npz(perform("samba", 0, duration_s=2.0).measured, tmp_path / "short.npz")
    bench_scaling.main(["--backend", backend, "--workers", "1", "2", "--steps", "2", "--block", "1", "--demo", str(demo),
                        "--env-kwargs", "n_target_renders=1", "n_reference_states=1", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert report["backend"] == backend and set(report["steps_per_s"]) == {"1", "2"}
    assert all(v > 0 for v in report["steps_per_s"].values()) and report["ratio_2_over_1"] > 0


@pytest.mark.parametrize("backend", ["process", "ray"])
def test_evaluations_in_parallel_give_the_serial_report(tmp_path, backend):
    from agents import evaluate
    from percussion_gym.demo.readers.native import write_npz
    from percussion_gym.demo.synthetic import perform

    demo = write_npz(perform("samba", 0, duration_s=2.0).measured, tmp_path / "short.npz")
    common = ["--env-id", "PercussionGym/CaxixiRefine-v5", "--env-kwargs", f"demo={demo}", "n_target_renders=1",
              "n_reference_states=1", "--episodes", "4", "--targets", "2", "--policies", "zero,random", "--seed", "3"]
    serial = evaluate.main(common)["policies"]
    parallel = evaluate.main([*common, "--backend", backend, "--workers", "2"])["policies"]
    # (this 2 s piece's window ceiling lies under the zero action, so its window G is undefined; the clip's is not)
    assert parallel == serial and serial["random"]["clip_gap_closure"] is not None


def _forked_workers_here() -> int:
    import os

    from percussion_gym import parallel

    os.environ.pop(parallel.WORKERS_VARIABLE, None)  # the test runner's cap, not Ray's grant
    return parallel.default_workers(8)


def test_a_ray_worker_forks_no_more_processes_than_ray_gave_it_cpus():
    from percussion_gym.parallel import available_cpus

    one = ray.remote(num_cpus=1)(_forked_workers_here)
    two = ray.remote(num_cpus=2)(_forked_workers_here)
    assert ray.get(one.remote(), timeout=120) == 1
    assert ray.get(two.remote(), timeout=120) == min(2, available_cpus())
