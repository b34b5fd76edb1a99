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

SHORT = perform("samba", 0, duration_s=3.0).measured
QUICK = {"demo": SHORT, "n_reference_states": 1, "n_target_renders": 2}


def _episode(env, state=3):
    env.reset(seed=0, options={"seed_state": state})
    infos, terminated = [], False
    while not terminated:
        _, _, terminated, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
        infos.append(info)
    return infos


def test_ideal_is_the_default_and_servoj_loses_sound_to_the_lag():
    ideal = _episode(CaxixiRefineEnv(**QUICK))
    assert _episode(CaxixiRefineEnv(controller="ideal", **QUICK)) == ideal and "controller_fault" not in ideal[-1]
    slow = CaxixiRefineEnv(controller="servoj:125:0.1:300", **QUICK)
    lagged = _episode(slow)
    assert lagged[-1]["controller_fault"] is False and not lagged[-1]["sim_unstable"]
    assert lagged[-1]["clip_similarity"] < ideal[-1]["clip_similarity"] - 0.2  # URScript's default smooths the shake
    # the zero action's baseline is the controller's own (not the ideal one's, cached on the same context)
    assert lagged[-1]["clip_baseline_similarity"] < ideal[-1]["clip_baseline_similarity"] - 0.2
    assert slow.config.describe()["controller"] == "servoj:125:0.1:300" and "controller" not in VERSIONS[9].describe()


def test_a_command_over_a_joint_speed_limit_ends_the_episode_as_a_fault(monkeypatch):
    from percussion_gym.robot import ur3

    monkeypatch.setattr(ur3, "MAX_JOINT_SPEED_RAD_S", tuple(1e-3 for _ in range(6)))  # every command is too fast
    infos = _episode(CaxixiRefineEnv(controller="servoj:500:0.03:2000", **QUICK))
    assert len(infos) == 1 and infos[0]["controller_fault"] is True and not infos[0]["sim_unstable"]
    assert infos[0]["similarity"] == 0.0 and infos[0]["clip_similarity"] == 0.0


def test_a_bad_controller_is_refused_by_the_config():
    for spec, match in (("servoj:200:0.1:300", "rate_hz"), ("fast", "expected 'ideal'")):
        with pytest.raises(ValueError, match=f"controller.*{match}"):
            VERSIONS[9].with_settings(controller=spec)
