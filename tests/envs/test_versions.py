"""One config per env version: the registered ids, the class defaults and the lower
layers' constants agree with envs/versions.py."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

from percussion_gym.envs.versions import LATEST, VERSIONS  # noqa: E402


def test_the_env_is_built_from_its_config_and_overrides():
    """The env takes a version's config plus settings by name, keeps that one config and pickles through it."""
    import pickle

    from percussion_gym.demo.synthetic import perform
    from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv

    short = perform("samba", 0, duration_s=2.0).measured
    env = CaxixiRefineEnv(demo=short, config=VERSIONS[6], n_target_renders=1, n_reference_states=1)
    assert env.config == dataclasses.replace(VERSIONS[6], n_target_renders=1, n_reference_states=1)
    assert env.action_space.shape == (3 * 40,)  # v6: positions only, one action per inducing point
    again = pickle.loads(pickle.dumps(env))
    assert again.config == env.config and again.action_space == env.action_space
    assert CaxixiRefineEnv(demo=short, n_target_renders=1, n_reference_states=1).config == \
        dataclasses.replace(VERSIONS[LATEST], n_target_renders=1, n_reference_states=1)
    with pytest.raises(TypeError, match="unknown env setting.*'n_seedz'"):
        CaxixiRefineEnv(demo=short, n_seedz=3)


@pytest.mark.parametrize("setting, value", [
    ("window_s", 0.0), ("inducing_dt_s", 2.0), ("inducing_dt_s", float("nan")), ("lead_in_s", -0.1),
    ("window_rhythm_lag_s", 1.0), ("accel_limit_scale", 0.0), ("gp_prior_weight", -1.0), ("limit_weight", "high"),
    ("n_target_renders", 0), ("n_target_renders", 1.5), ("n_reference_states", 0), ("n_seed_states", 0), ("n_seeds", -1),
    ("dofs", "xyz"), ("target_kernel", "rbf"), ("seed_states", "val"), ("baseline", "mean"), ("placement", "best"),
    ("join", "spline"), ("tracking", "ideal"), ("calibration_model", "fancy"), ("action_basis", 1),
    ("action_basis", True), ("target_seed", []), ("target_seed", [1, 1]), ("target_seed", -2),
    ("action_scale", (-0.1, 0.0)), ("observe_errors", "yes"),
])
def test_a_bad_setting_is_refused_by_the_config_naming_it(setting, value):
    with pytest.raises(ValueError, match=setting):
        VERSIONS[LATEST].with_settings(**{setting: value})


def test_the_choices_copied_for_a_cheap_import_equal_their_owners():
    from percussion_gym.envs import versions
    from percussion_gym.reproduction.placement import PLACEMENTS
    from percussion_gym.trajectory.kernels import KERNELS

    assert versions.PLACEMENTS == PLACEMENTS and versions.TARGET_KERNELS == KERNELS


def test_the_ids_and_suite_ids_follow_the_versions():
    from percussion_gym.envs import FULL_ID, SUITE_ID, WINDOW_ID, versioned_id
    from percussion_gym.envs.versions import SUITE_VERSIONS

    assert WINDOW_ID == versioned_id("CaxixiRefine", LATEST) and FULL_ID == versioned_id("CaxixiRefineFull", LATEST)
    assert SUITE_VERSIONS[int(SUITE_ID.rsplit("-v", 1)[1])] == LATEST
    assert sorted(SUITE_VERSIONS.values()) == [v for v in sorted(VERSIONS) if v >= 5]


def test_every_id_registers_its_version_as_the_changes_from_the_newest():
    import percussion_gym  # noqa: F401

    for version, config in VERSIONS.items():
        for name, mode in (("CaxixiRefine", "window"), ("CaxixiRefineFull", "full")):
            kwargs = gym.spec(f"PercussionGym/{name}-v{version}").kwargs
            assert kwargs == {"mode": mode, **config.changes_from(VERSIONS[LATEST])}
            assert dataclasses.replace(VERSIONS[LATEST], **{k: v for k, v in kwargs.items() if k != "mode"}) == config


def test_each_suite_id_is_its_window_version_over_a_pool():
    import percussion_gym  # noqa: F401

    assert gym.spec("PercussionGym/CaxixiSuite-v6").kwargs == {}
    blind = {"observe_controller": False}
    assert gym.spec("PercussionGym/CaxixiSuite-v5").kwargs == VERSIONS[10].changes_from(VERSIONS[11]) == blind
    ideal = {**blind, "controller": "ideal", "inversion_scale": None}
    assert gym.spec("PercussionGym/CaxixiSuite-v4").kwargs == VERSIONS[9].changes_from(VERSIONS[11]) == ideal
    assert gym.spec("PercussionGym/CaxixiSuite-v3").kwargs == VERSIONS[8].changes_from(VERSIONS[11]) == {
        **ideal, "calibration_model": "plain"}
    assert gym.spec("PercussionGym/CaxixiSuite-v2").kwargs == VERSIONS[7].changes_from(VERSIONS[11]) == {
        **ideal, "tracking": "pd", "calibration_model": "plain"}
    assert gym.spec("PercussionGym/CaxixiSuite-v1").kwargs == VERSIONS[6].changes_from(VERSIONS[11])
    assert gym.spec("PercussionGym/CaxixiSuite-v0").kwargs == VERSIONS[5].changes_from(VERSIONS[11])


def test_each_version_is_the_next_one_changed():
    assert VERSIONS[10].changes_from(VERSIONS[11]) == {"observe_controller": False}
    assert VERSIONS[9].changes_from(VERSIONS[10]) == {"controller": "ideal", "inversion_scale": None}
    assert VERSIONS[8].changes_from(VERSIONS[9]) == {"calibration_model": "plain"}
    assert VERSIONS[7].changes_from(VERSIONS[8]) == {"tracking": "pd"}
    assert VERSIONS[6].changes_from(VERSIONS[7]) == {"placement": "default", "join": "hermite", "dofs": "position",
                                   "action_scale": (0.0005, 0.0025), "action_basis": None}
    assert VERSIONS[5].changes_from(VERSIONS[6]) == {"gp_prior_weight": 1e-6}
    assert VERSIONS[4].changes_from(VERSIONS[5]) == {"seed_states": "pool", "baseline": "state", "n_target_renders": 1}
    assert VERSIONS[3].changes_from(VERSIONS[4]) == {"accel_limit_scale": 1.0}
    assert VERSIONS[2].changes_from(VERSIONS[3]) == {"window_rhythm_lag_s": 0.05}
    with pytest.raises(dataclasses.FrozenInstanceError):
        VERSIONS[6].lead_in_s = 0.0


def test_the_newest_version_uses_the_lower_layers_fits_and_limits():
    """versions.py spells the values out (it is imported to register the ids, numpy only): they must stay the
    lower layers' named fits and limits."""
    from percussion_gym.audio.render import TARGET_FIT_MATERN
    from percussion_gym.reproduction import SOUND_BASELINE
    from percussion_gym.robot import ur3
    from percussion_gym.sim.scene import DEFAULT_N_SEEDS
    from percussion_gym.trajectory.gp import GAP_PRIOR_WEIGHT

    assert VERSIONS[6].context_kwargs()["target_fit"] == TARGET_FIT_MATERN
    assert VERSIONS[6].inducing_dt_s == TARGET_FIT_MATERN.inducing_dt_s and VERSIONS[6].n_seeds == DEFAULT_N_SEEDS
    assert VERSIONS[6].gp_prior_weight == GAP_PRIOR_WEIGHT == VERSIONS[6].reproduction_config().prior_weight == SOUND_BASELINE.prior_weight
    np.testing.assert_array_equal(VERSIONS[3].accel_limits_rad_s2, ur3.PLAYING_ACCEL_LIMIT_RAD_S2)
    np.testing.assert_array_equal(VERSIONS[5].accel_limits_rad_s2, 1.5 * np.asarray(ur3.PLAYING_ACCEL_LIMIT_RAD_S2))


def test_a_version_names_its_sound_settings_for_the_commands():
    """listen, demo and refine take the env's settings from here: the same values the env uses."""
    from percussion_gym.audio.render import TargetFit
    kwargs = VERSIONS[6].context_kwargs()
    assert kwargs["target_fit"] == TargetFit("matern52", 0.025, 1e-4) and kwargs["n_target_renders"] == 8
    assert kwargs["robot_prior_weight"] == 1e-4
    assert VERSIONS[5].context_kwargs()["target_fit"] == TargetFit("matern52", 0.025, 1e-6)
    assert VERSIONS[5].context_kwargs()["robot_prior_weight"] == VERSIONS[5].reproduction_config().prior_weight == 1e-6
    config = VERSIONS[5].reproduction_config()
    assert (config.kernel, config.inducing_dt_s) == ("matern52", 0.025)
    np.testing.assert_array_equal(config.accel_limits, VERSIONS[5].accel_limits_rad_s2)
    assert VERSIONS[1].context_kwargs()["target_fit"] == TargetFit("se", 1.0 / 30.0, 1e-6)
    assert VERSIONS[7].context_kwargs()["placement"] == "optimised" and VERSIONS[6].context_kwargs()["placement"] == "default"
    assert VERSIONS[7].reproduction_config().placement_search == "optimised"
    described = VERSIONS[7].describe()
    assert described["placement"] == "optimised" and described["join"] == "qp"
    described = VERSIONS[6].describe()
    assert described["accel_limit_scale"] == 1.5 and described["robot_gp"]["inducing_dt_s"] == 0.025
    assert {k: getattr(VERSIONS[6], k) for k in ("window_s", "inducing_dt_s", "n_target_renders", "target_seed")} == \
        {k: kwargs[k] for k in ("window_s", "inducing_dt_s", "n_target_renders", "target_seed")}
