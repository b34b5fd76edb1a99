"""The env's ``controller`` setting: the program streamed through the servoj model before
the arm follows it (issue #49); "ideal" is the v0-v9 simulation itself."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv  # noqa: E402
from percussion_gym.envs.versions import VERSIONS  # noqa: E402
from percussion_gym.errors import PercussionGymError  # noqa: E402

SHORT = perform("samba", 0, duration_s=3.0).measured
QUICK = {"demo": SHORT, "n_reference_states": 1, "n_target_renders": 2}


def _episode(env, state=3):
    env.reset(seed=0, options={"seed_state": state})
    infos, terminated = [], False
    while not terminated:
        _, _, terminated, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
        infos.append(info)
    return infos


def test_ideal_is_v9s_and_servoj_loses_sound_to_the_lag():
    ideal = _episode(CaxixiRefineEnv(config=VERSIONS[9], **QUICK))
    assert _episode(CaxixiRefineEnv(config=VERSIONS[10], controller="ideal", inversion_scale=None, **QUICK)) == ideal
    assert "controller_fault" not in ideal[-1]
    slow = CaxixiRefineEnv(config=VERSIONS[9], controller="servoj:125:0.1:300", **QUICK)
    lagged = _episode(slow)
    assert lagged[-1]["controller_fault"] is False and not lagged[-1]["sim_unstable"]
    assert lagged[-1]["clip_similarity"] < ideal[-1]["clip_similarity"] - 0.2  # URScript's default smooths the shake
    # the zero action's baseline is the controller's own (not the ideal one's, cached on the same context)
    assert lagged[-1]["clip_baseline_similarity"] < ideal[-1]["clip_baseline_similarity"] - 0.2
    assert slow.config.describe()["controller"] == "servoj:125:0.1:300" and "controller" not in VERSIONS[9].describe()


def test_a_command_over_a_joint_speed_limit_ends_the_episode_as_a_fault(monkeypatch):
    from percussion_gym.robot import ur3

    monkeypatch.setattr(ur3, "MAX_JOINT_SPEED_RAD_S", tuple(1e-3 for _ in range(6)))  # every command is too fast
    infos = _episode(CaxixiRefineEnv(config=VERSIONS[9], controller="servoj:500:0.03:2000", **QUICK))
    assert len(infos) == 1 and infos[0]["controller_fault"] is True and not infos[0]["sim_unstable"]
    assert infos[0]["similarity"] == 0.0 and infos[0]["clip_similarity"] == 0.0


def test_a_bad_controller_is_refused_by_the_config():
    for spec, match in (("servoj:200:0.1:300", "rate_hz"), ("fast", "expected 'ideal'")):
        with pytest.raises(ValueError, match=f"controller.*{match}"):
            VERSIONS[9].with_settings(controller=spec)


def _shares_episode(env, shares: float, state=3, window_blocks=None):
    """One episode with each window's inversion shares at ``shares`` (full mode: in the
    blocks ``window_blocks`` only); the infos and the played program."""
    env.reset(seed=0, options={"seed_state": state})
    action = np.zeros(env.action_space.shape, np.float32)
    blocks = action.reshape(env.unwrapped.n_windows if env.unwrapped.mode == "full" else 1, -1)
    blocks[window_blocks if window_blocks is not None else slice(None), -6:] = shares
    infos, terminated = [], False
    while not terminated:
        _, _, terminated, _, info = env.step(action)
        infos.append(info)
    return infos, env.unwrapped.played_program()


def test_v10_plays_the_export_default_and_its_action_can_invert_the_controller():
    env = CaxixiRefineEnv(config=VERSIONS[10], **QUICK)
    v9 = CaxixiRefineEnv(config=VERSIONS[9], controller="servoj:125:0.05:1000", **QUICK)
    assert env.config == VERSIONS[10].with_settings(n_reference_states=1, n_target_renders=2)
    assert env.action_space.shape == (v9.action_space.shape[0] + 6,)
    assert env.observation_space == v9.observation_space  # v10 observes what v9 does
    zero, zero_program = _shares_episode(env, 0.0)
    assert zero == _episode(v9)  # the zero action: v9's program through the export default
    inverted, program = _shares_episode(env, 1.0 / env.config.inversion_scale)
    assert not any(i["controller_fault"] or i["sim_unstable"] for i in inverted)
    assert inverted[-1]["clip_similarity"] > zero[-1]["clip_similarity"] + 0.2  # the lag and smoothing undone
    assert np.mean([i["similarity"] for i in inverted]) > np.mean([i["similarity"] for i in zero]) + 0.2
    # the program handed over is the commands: they lead the baseline's joints, which the motion then follows
    assert not np.allclose(program.q_rad, zero_program.q_rad, atol=1e-3)
    assert inverted[-1]["reward_action"] < zero[-1]["reward_action"] == 0.0  # the shares are penalised as actions


def test_v11_observes_the_episodes_controller_as_its_response():
    from percussion_gym.sim.controller import RANDOMIZED_POOL, controller_features, parse_controller

    v10 = CaxixiRefineEnv(config=VERSIONS[10], **QUICK)
    env = CaxixiRefineEnv(controller="randomized", **QUICK)  # the newest: v11
    assert env.config == VERSIONS[11].with_settings(controller="randomized", n_reference_states=1, n_target_renders=2)
    assert env.action_space == v10.action_space and env.observation_space.shape == (v10.observation_space.shape[0] + 30,)
    assert list(env.observation_slices)[:-1] == list(v10.observation_slices)  # v10's layout, then the controller
    seen = set()
    for seed in range(6):  # each episode tells the controller it drew
        obs, info = env.reset(seed=seed)
        expected = controller_features(parse_controller(info["controller"])).reshape(-1)
        np.testing.assert_allclose(obs[env.observation_slices["controller"]], expected, rtol=1e-6)
        seen.add(info["controller"])
    assert len(seen) > 1 and seen <= set(RANDOMIZED_POOL)
    v10_obs, _ = v10.reset(seed=0, options={"seed_state": 3})
    obs, _ = CaxixiRefineEnv(**QUICK).reset(seed=0, options={"seed_state": 3})
    np.testing.assert_array_equal(obs[: v10_obs.size], v10_obs)  # the rest is v10's observation


def test_full_mode_blocks_are_per_window_and_a_replay_sends_the_same_commands(monkeypatch):
    from percussion_gym.envs.program import replay
    from percussion_gym.sim.controller import ServojController

    full = CaxixiRefineEnv(mode="full", **QUICK)
    n = full.n_windows
    assert n >= 2 and full.action_space.shape == (n * (60 + 6),)
    zero = _shares_episode(full, 0.0)[1]
    from scipy.interpolate import CubicHermiteSpline

    sent = []
    original = ServojController.follow

    def recording(self, t, q, qd, commands=None):  # what each window streams: given, or the program's samples
        sent.append(CubicHermiteSpline(t, q, qd, axis=0)(self.cycles_until(t[-1])) if commands is None else commands)
        return original(self, t, q, qd, commands)

    monkeypatch.setattr(ServojController, "follow", recording)
    _, second_only = _shares_episode(full, 0.5, window_blocks=[1])
    ends = second_only.window_end_index
    np.testing.assert_array_equal(second_only.q_rad[: ends[0]], zero.q_rad[: ends[0]])  # window 0 untouched
    assert not np.allclose(second_only.q_rad[ends[0] + 1 : ends[1]], zero.q_rad[ends[0] + 1 : ends[1]], atol=1e-4)
    streamed, sent[:] = np.vstack(sent), []
    raw = full.unwrapped
    replay(raw.context, raw.model, second_only, 3, **raw.config.play_kwargs())
    np.testing.assert_allclose(np.vstack(sent), streamed, atol=1e-9)  # the exported program is what was streamed


def test_bad_inversion_settings_are_refused():
    for settings, match in (({"controller": "ideal"}, "needs a servoj controller"),
                            ({"action_basis": None}, "needs an action_basis"), ({"inversion_scale": -1.0}, "inversion_scale")):
        with pytest.raises(ValueError, match=match):
            VERSIONS[10].with_settings(**settings)
    assert VERSIONS[10].with_settings(controller="cb3").describe()["controller"] == "servoj:125:0.05:1000"


def test_randomized_draws_a_pool_controller_per_episode_outside_the_held_out_region():
    from percussion_gym.sim import controller as c

    for spec in c.RANDOMIZED_POOL + c.RANDOMIZED_HELD_OUT:
        params = c.parse_controller(spec)
        assert params.rate_hz == 125.0 and not c.vibrates(params)
        (t_lo, t_hi), (g_lo, g_hi) = c.HELD_OUT_REGION["lookahead_s"], c.HELD_OUT_REGION["gain"]
        inside = t_lo <= params.lookahead_s[0] <= t_hi and g_lo <= params.gain[0] <= g_hi
        assert inside == (spec in c.RANDOMIZED_HELD_OUT)
    env = CaxixiRefineEnv(controller="randomized", **QUICK)
    drawn = [env.reset(seed=seed)[1]["controller"] for seed in range(12)]
    assert set(drawn) <= set(c.RANDOMIZED_POOL) and len(set(drawn)) >= 3
    assert [env.reset(seed=seed)[1]["controller"] for seed in range(12)] == drawn  # from the seed alone
    # each episode's baseline is its own controller's: the slowest setting's below the fastest's
    baselines = {}
    for seed in range(100):
        name = env.reset(seed=seed)[1]["controller"]
        if name in ("servoj:125:0.2:300", "servoj:125:0.05:1500"):
            baselines[name] = env.unwrapped._baseline["clip"]
        if len(baselines) == 2:
            break
    assert baselines["servoj:125:0.2:300"] < baselines["servoj:125:0.05:1500"]
    with pytest.raises(PercussionGymError, match="pool of controllers"):
        c.parse_controller("randomized")


def test_random_v10_actions_send_commands_within_the_speed_limit():
    """Shares anywhere in [-1.5, 1.5] (extrapolated blends included) never make a protective
    stop nor break the motion's limits: the program holds each command step within the speed
    limit, and a blend whose motion breaks an acceleration limit is projected onto them."""
    from agents.refine import _limit_check

    env = CaxixiRefineEnv(**QUICK)
    rng = np.random.default_rng(5)
    for _ in range(2):
        env.reset(seed=0, options={"seed_state": 4})
        terminated = False
        while not terminated:
            _, _, terminated, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            assert not info["controller_fault"] and not info["sim_unstable"]
        checks = _limit_check(env.played_program(), env.config.accel_limits_rad_s2, True, "feedforward", env.config.controller)
        assert checks["max_velocity_ratio"] <= 1.0 and checks["max_acceleration_ratio"] <= 1.0  # command / motion side
        assert checks["torque_saturated_fraction"] == 0.0
