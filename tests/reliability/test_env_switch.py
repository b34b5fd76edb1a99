"""An env switched to another demonstration is switched whole or not at all: an error or
Ctrl-C while the new performance's baselines play leaves it on the one it had."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.envs import performance  # noqa: E402
from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv  # noqa: E402

SHORT = perform("samba", 0, duration_s=3.0).measured
OTHER = perform("samba", 1, duration_s=3.0).measured
SETTINGS = {"n_seed_states": 2, "n_reference_states": 1, "n_target_renders": 1}


def test_an_interrupted_switch_leaves_the_env_on_its_demonstration(monkeypatch):
    env = CaxixiRefineEnv(demo=SHORT, **SETTINGS)
    env.reset(seed=0)
    before = (env.demo, env.context, env._performance, env._baseline, env.state_index, env._target_obs)
    real = performance.baselines

    def interrupted(context, *args, **kwargs):
        if context is not before[1]:
            raise KeyboardInterrupt  # Ctrl-C while the new performance's baselines play
        return real(context, *args, **kwargs)

    monkeypatch.setattr(performance, "baselines", interrupted)
    with pytest.raises(KeyboardInterrupt):
        env.reset(seed=1, options={"demo": OTHER})
    after = (env.demo, env.context, env._performance, env._baseline, env.state_index, env._target_obs)
    assert all(a is b for a, b in zip(after, before))
    monkeypatch.undo()
    # it plays on as an env that was never interrupted
    zero = np.zeros(env.action_space.shape, np.float32)
    played = env.step(zero)[1]
    fresh = CaxixiRefineEnv(demo=SHORT, **SETTINGS)
    fresh.reset(seed=0)
    assert fresh.step(zero)[1] == played
    # and the switch, asked again, happens whole
    _, info = env.reset(seed=1, options={"demo": OTHER})
    assert env.demo is not before[0] and info["demo"] == OTHER.name and env._performance.context is env.context
