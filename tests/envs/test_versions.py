"""One config per env version: the registered ids, the class defaults and the lower
layers' constants agree with envs/versions.py."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

from percussion_gym.envs.versions import LATEST, V1, V2, V3, V4, V5, V6, V7, V8, V9, VERSIONS, EnvConfig  # noqa: E402


def test_the_class_defaults_are_the_newest_version():
    from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv

    params = inspect.signature(CaxixiRefineEnv.__init__).parameters
    for field in dataclasses.fields(EnvConfig):
        assert params[field.name].default == getattr(VERSIONS[LATEST], field.name), field.name


def test_every_id_registers_its_version_as_the_changes_from_the_newest():
    import percussion_gym  # noqa: F401

    for version, config in VERSIONS.items():
        for name, mode in (("CaxixiRefine", "window"), ("CaxixiRefineFull", "full")):
            kwargs = gym.spec(f"PercussionGym/{name}-v{version}").kwargs
            assert kwargs == {"mode": mode, **config.changes_from(VERSIONS[LATEST])}
            assert dataclasses.replace(VERSIONS[LATEST], **{k: v for k, v in kwargs.items() if k != "mode"}) == config


def test_each_suite_id_is_its_window_version_over_a_pool():
    import percussion_gym  # noqa: F401

    assert gym.spec("PercussionGym/CaxixiSuite-v4").kwargs == {}
    assert gym.spec("PercussionGym/CaxixiSuite-v3").kwargs == V8.changes_from(V9) == {"calibration_model": "plain"}
    assert gym.spec("PercussionGym/CaxixiSuite-v2").kwargs == V7.changes_from(V9) == {"tracking": "pd",
                                                                                    "calibration_model": "plain"}
    assert gym.spec("PercussionGym/CaxixiSuite-v1").kwargs == V6.changes_from(V9)
    assert gym.spec("PercussionGym/CaxixiSuite-v0").kwargs == V5.changes_from(V9)


def test_each_version_is_the_next_one_changed():
    assert V8.changes_from(V9) == {"calibration_model": "plain"}
    assert V7.changes_from(V8) == {"tracking": "pd"}
    assert V6.changes_from(V7) == {"placement": "default", "join": "hermite", "dofs": "position",
                                   "action_scale": (0.0005, 0.0025), "action_basis": None}
    assert V5.changes_from(V6) == {"gp_prior_weight": 1e-6}
    assert V4.changes_from(V5) == {"seed_states": "pool", "baseline": "state", "n_target_renders": 1}
    assert V3.changes_from(V4) == {"accel_limit_scale": 1.0}
    assert V2.changes_from(V3) == {"window_rhythm_lag_s": 0.05}
    with pytest.raises(dataclasses.FrozenInstanceError):
        V6.lead_in_s = 0.0


def test_the_newest_version_uses_the_lower_layers_fits_and_limits():
    """versions.py spells the values out (it is imported to register the ids, numpy only): they must stay the
    lower layers' named fits and limits."""
    from percussion_gym.audio.render import TARGET_FIT_MATERN
    from percussion_gym.reproduction import SOUND_BASELINE
    from percussion_gym.robot import ur3
    from percussion_gym.sim.scene import DEFAULT_N_SEEDS
    from percussion_gym.trajectory.gp import GAP_PRIOR_WEIGHT

    assert V6.context_kwargs()["target_fit"] == TARGET_FIT_MATERN
    assert V6.inducing_dt_s == TARGET_FIT_MATERN.inducing_dt_s and V6.n_seeds == DEFAULT_N_SEEDS
    assert V6.gp_prior_weight == GAP_PRIOR_WEIGHT == V6.reproduction_config().prior_weight == SOUND_BASELINE.prior_weight
    np.testing.assert_array_equal(V3.accel_limits_rad_s2, ur3.PLAYING_ACCEL_LIMIT_RAD_S2)
    np.testing.assert_array_equal(V5.accel_limits_rad_s2, 1.5 * np.asarray(ur3.PLAYING_ACCEL_LIMIT_RAD_S2))


def test_a_version_names_its_sound_settings_for_the_commands():
    """listen, demo and refine take the env's settings from here: the same values the env uses."""
    from percussion_gym.audio.render import TargetFit
    from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv

    kwargs = V6.context_kwargs()
    assert kwargs["target_fit"] == TargetFit("matern52", 0.025, 1e-4) and kwargs["n_target_renders"] == 8
    assert kwargs["robot_prior_weight"] == 1e-4
    assert V5.context_kwargs()["target_fit"] == TargetFit("matern52", 0.025, 1e-6)
    assert V5.context_kwargs()["robot_prior_weight"] == V5.reproduction_config().prior_weight == 1e-6
    config = V5.reproduction_config()
    assert (config.kernel, config.inducing_dt_s) == ("matern52", 0.025)
    np.testing.assert_array_equal(config.accel_limits, V5.accel_limits_rad_s2)
    assert V1.context_kwargs()["target_fit"] == TargetFit("se", 1.0 / 30.0, 1e-6)
    assert V7.context_kwargs()["placement"] == "optimised" and V6.context_kwargs()["placement"] == "default"
    assert V7.reproduction_config().placement_search == "optimised"
    described = V7.describe()
    assert described["placement"] == "optimised" and described["join"] == "qp"
    described = V6.describe()
    assert described["accel_limit_scale"] == 1.5 and described["robot_gp"]["inducing_dt_s"] == 0.025
    defaults = {name: p.default for name, p in inspect.signature(CaxixiRefineEnv).parameters.items()}
    assert {k: defaults[k] for k in ("window_s", "inducing_dt_s", "n_target_renders", "target_seed")} == \
        {k: kwargs[k] for k in ("window_s", "inducing_dt_s", "n_target_renders", "target_seed")}
