"""The refinement environment: Gymnasium/SB3 conformance, determinism, reward bookkeeping."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

from percussion_gym.audio.synthesis import RATE  # noqa: E402
from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.envs import FULL_ID, WINDOW_ID, versioned_id  # noqa: E402
from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv  # noqa: E402
from percussion_gym.envs.seed_states import TEST_RANGE, TRAIN_RANGE  # noqa: E402
from percussion_gym.envs.versions import LATEST, VERSIONS  # noqa: E402
from percussion_gym.envs.wrappers import EpisodeAudioRecorder  # noqa: E402
from percussion_gym.errors import PercussionGymError  # noqa: E402

SHORT = perform("samba", 0, duration_s=3.0).measured  # 3 windows of 1 s
V6_CHANGES = VERSIONS[6].changes_from(VERSIONS[LATEST])  # v6's placement, joins, action and servo (what the older ids' tests compare with)
N_OBS = 31 + 6 * 40 + 18 + 62 + 30  # v2 on: 40 inducing points per 1 s window; v11: + the controller (30)
ERRORS = 31 + 6 * 40 + 18  # where the two error slices start


def make(mode="window", **kwargs):
    """The newest version on SHORT; 2 reference states and 2 target renders (8 each by default) keep it quick."""
    return CaxixiRefineEnv(demo=SHORT, mode=mode, **{"n_seed_states": 2, "n_reference_states": 2, "n_target_renders": 2, **kwargs})


@pytest.fixture(scope="module")
def env():
    return make()


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards, infos = [], []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            break
    return np.array(out), np.array(rewards), infos


def test_registered_ids_make_without_import():
    import gymnasium

    spec = gymnasium.spec(WINDOW_ID)
    assert spec.max_episode_steps and gymnasium.spec(FULL_ID).max_episode_steps is None  # the env ends it
    env = gymnasium.make(f"percussion_gym:{WINDOW_ID}", demo=SHORT, n_reference_states=1, n_target_renders=2, window_s=1.5)
    assert env.unwrapped.config.window_s == 1.5 and env.unwrapped.n_steps == 2  # kwargs pass through make
    assert env.action_space.shape == (10 * 6 + 6,)  # 10 smooth bumps per (1.5 s) window, x y z and rotation, 6 shares
    env.close()


def test_v0_ids_keep_the_first_version():
    import gymnasium

    with pytest.warns(DeprecationWarning):  # Gymnasium points users to the newest version
        env = gymnasium.make(versioned_id("CaxixiRefine", 0), demo=SHORT, n_seed_states=1)
    raw = env.unwrapped
    assert env.observation_space.shape == (169,) and raw.config.lead_in_s == 0.0 and not raw.config.observe_errors
    assert np.allclose(raw.task.action_scale, 0.01)
    assert raw.config.inducing_dt_s == 0.05 and raw.config.target_fit().kernel == "se"
    assert gymnasium.spec(versioned_id("CaxixiRefineFull", 0)).kwargs["mode"] == "full"
    env.close()


def test_v1_ids_keep_the_v1_fits():
    """v1: the robot's GP every 0.05 s, the target's motion from the SE fit at 1/30 s;
    v2 (the class defaults): both Matérn 5/2 at 0.025 s."""
    import gymnasium

    with pytest.warns(DeprecationWarning):
        env = gymnasium.make(versioned_id("CaxixiRefine", 1), demo=SHORT, n_seed_states=1)
    raw = env.unwrapped
    assert env.observation_space.shape == (231,) and env.action_space.shape == (60,)
    assert raw.config.inducing_dt_s == 0.05 and raw.config.target_fit().kernel == "se" and raw.config.lead_in_s == 0.05
    assert np.isclose(raw.config.target_fit().inducing_dt_s, 1 / 30)
    assert np.allclose(raw.task.action_scale, 0.002)
    assert gymnasium.spec(versioned_id("CaxixiRefineFull", 1)).kwargs["mode"] == "full"
    env.close()
    v2 = make(**V6_CHANGES)
    assert v2.observation_space.shape == (N_OBS - 30,) and v2.action_space.shape == (120,)  # no controller slice
    assert v2.config.target_fit().kernel == "matern52" and v2.config.target_fit().inducing_dt_s == 0.025 == v2.config.inducing_dt_s
    assert np.allclose(v2.task.action_scale, 0.0005)  # the same acceleration per unit action as v1's 2 mm


def test_v2_ids_keep_the_windows_rhythm_lag_search():
    """v2: a window's rhythm term searched lags within ±50 ms; v3 compares the onsets
    at lag 0. Same spaces, same whole-clip scale; the windows'
    normalisers and scores differ."""
    import gymnasium

    with pytest.warns(DeprecationWarning):
        env = gymnasium.make(versioned_id("CaxixiRefine", 2), demo=SHORT, n_seed_states=2)
    v2 = env.unwrapped
    assert v2.config.window_rhythm_lag_s == 0.05 and v2.context.target.window_rhythm_lag_s == 0.05
    assert gymnasium.spec(versioned_id("CaxixiRefineFull", 2)).kwargs == {"mode": "full", "window_rhythm_lag_s": 0.05, "accel_limit_scale": 1.0,
                                                 "seed_states": "pool", "baseline": "state", "n_target_renders": 1,
                                                 "gp_prior_weight": 1e-6, **V6_CHANGES}
    v3 = make(accel_limit_scale=1.0, seed_states="pool", baseline="state", n_target_renders=1, gp_prior_weight=1e-6,
              **V6_CHANGES)
    assert v3.config.window_rhythm_lag_s == 0.0 and v3.context.target.window_rhythm_lag_s == 0.0
    assert v2.observation_space == v3.observation_space and v2.action_space == v3.action_space
    t2, t3 = v2.context.target, v3.context.target
    assert t2.normaliser == t3.normaliser  # the clip keeps its lag search
    assert [w.normaliser.ceiling["timbre"] for w in t2.windows] == [w.normaliser.ceiling["timbre"] for w in t3.windows]
    # the target itself 30 ms late: v2's window lag search forgives it, v3's lag 0 does not
    late = np.concatenate([np.zeros(int(0.03 * RATE), np.float32), t2.target.audio])
    loudest = int(np.argmax([w.features.onset.max() for w in t2.windows]))
    rhythm2 = t2.score_window(loudest, late, offset_s=0.0)[1]["rhythm"]
    rhythm3 = t3.score_window(loudest, late, offset_s=0.0)[1]["rhythm"]
    assert rhythm2 > 0.9 and rhythm3 < rhythm2 - 0.2
    zero = np.zeros(v3.action_space.shape)
    infos2, infos3 = rollout(v2, 0, [zero] * 3)[2], rollout(v3, 0, [zero] * 3)[2]
    assert infos2[-1]["clip_similarity"] == infos3[-1]["clip_similarity"]  # the same sound, the same clip score
    env.close()


def test_v3_ids_keep_the_playing_acceleration_limits():
    """v4 (the class defaults) lets the limit stage use 1.5x the playing acceleration
    limits; the v3 ids keep 1x. Same spaces; v4's limit stage changes the joints less."""
    import gymnasium

    pool = {"seed_states": "pool", "baseline": "state", "n_target_renders": 1, "gp_prior_weight": 1e-6, **V6_CHANGES}
    assert gymnasium.spec(versioned_id("CaxixiRefine", 3)).kwargs == {"mode": "window", **pool, "accel_limit_scale": 1.0}
    assert gymnasium.spec(versioned_id("CaxixiRefineFull", 3)).kwargs == {"mode": "full", **pool, "accel_limit_scale": 1.0}
    assert gymnasium.spec(versioned_id("CaxixiRefine", 4)).kwargs == {"mode": "window", **pool}
    with pytest.warns(DeprecationWarning):
        v3 = gymnasium.make(versioned_id("CaxixiRefine", 3), demo=SHORT, n_seed_states=2).unwrapped
    v4 = make(**pool)
    assert v3.config.accel_limit_scale == 1.0 and v4.config.accel_limit_scale == 1.5
    assert v3.observation_space == v4.observation_space and v3.action_space == v4.action_space
    zero = np.zeros(v4.action_space.shape, np.float32)
    dev3 = np.mean([i["limit_deviation_rad"] for i in rollout(v3, 0, [zero] * 3)[2]])
    dev4 = np.mean([i["limit_deviation_rad"] for i in rollout(v4, 0, [zero] * 3)[2]])
    assert dev4 < 0.8 * dev3, (dev3, dev4)


def test_v6_fits_both_gps_with_the_stronger_ridge_and_v5_keeps_its_own():
    """v6: the robot's GP and the target's fit bridge occlusion gaps with the prior ridge
    1e-4 (trajectory.gp.DEFAULT_PRIOR_WEIGHT; what it changes: tests/trajectory/test_gp.py);
    the v5 ids keep 1e-6, so that v5's results and policies stay reproducible."""
    import gymnasium

    assert gymnasium.spec(versioned_id("CaxixiRefine", 5)).kwargs == {"mode": "window", "gp_prior_weight": 1e-6, **V6_CHANGES}
    v6 = make(**V6_CHANGES)
    assert v6.context.gp.prior_weight == v6.config.target_fit().prior_weight == 1e-4
    with pytest.warns(DeprecationWarning):
        v5 = gymnasium.make(versioned_id("CaxixiRefine", 5), demo=SHORT, n_seed_states=2, n_reference_states=2, n_target_renders=2).unwrapped
    assert v5.context.gp.prior_weight == v5.config.target_fit().prior_weight == 1e-6
    assert v5.observation_space == v6.observation_space and v5.action_space == v6.action_space
    with pytest.raises(ValueError, match="gp_prior_weight"):
        make(gp_prior_weight=-1.0)


def test_v5_targets_the_mean_of_renders_and_v4_one_render():

    import gymnasium

    assert VERSIONS[LATEST].n_target_renders == 8
    assert gymnasium.spec(versioned_id("CaxixiRefine", 4)).kwargs["n_target_renders"] == 1
    e = make(n_target_renders=3)
    assert len(e.context.target.renders) == 3
    assert len(make(n_target_renders=1).context.target.renders) == 1
    with pytest.raises(ValueError, match="n_target_renders"):
        make(n_target_renders=0)


def test_the_target_fit_changes_the_target():
    """The target's motion estimate decides what the target sounds like: the same
    recording through the v1 and v2 fits gives two different targets."""
    v1 = make(target_kernel="se", target_inducing_dt_s=1 / 30)
    v2 = make()
    a, b = v1.context.target.features.onset, v2.context.target.features.onset
    assert a.shape == b.shape and not np.allclose(a, b, atol=1e-3)


@pytest.mark.parametrize("kwargs, match", [
    ({"target_kernel": "cubic"}, "kernel"),
    ({"target_inducing_dt_s": 0.0}, "inducing_dt_s"),
    ({"inducing_dt_s": -0.01}, "inducing_dt_s"),
    ({"inducing_dt_s": 2.0}, "window_s"),
    ({"window_rhythm_lag_s": -0.01}, "window_rhythm_lag_s"),
    ({"window_rhythm_lag_s": float("nan")}, "window_rhythm_lag_s"),
])
def test_bad_fit_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_error_slices_of_the_observation():
    """289:320 is the zero action's error on the upcoming window; 320:351 the robot's on
    the last one. With the zero action on the (only) reference state, the last error is
    the baseline's error."""
    env = make(n_reference_states=1)
    upcoming_slice, last_slice = slice(ERRORS, ERRORS + 31), slice(ERRORS + 31, ERRORS + 62)
    obs, _ = env.reset(seed=0, options={"seed_state": 0})  # the reference state
    raw = env.unwrapped
    assert np.allclose(obs[last_slice], 0.0)  # nothing played yet
    upcoming = obs[upcoming_slice].copy()
    assert np.abs(upcoming).max() > 0.01  # the baseline differs from the target
    obs, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
    assert np.allclose(obs[last_slice], upcoming, atol=1e-6)
    assert np.allclose(obs[upcoming_slice], raw._baseline["errors"][1])
    obs, *_ = env.step(np.ones(env.action_space.shape, np.float32))  # a different sound
    assert not np.allclose(obs[last_slice], raw._baseline["errors"][1], atol=1e-3)


def test_lead_in_keeps_resonance_across_window_starts():
    """v0 synthesised each window alone, so resonance stopped dead at window starts
    (digital silence until the window's first impact). The lead-in lets the previous
    window's last impacts ring on; the physics is the same."""
    from percussion_gym.envs.performance import Performance
    from percussion_gym.envs.versions import VERSIONS

    env = make(**VERSIONS[4].changes_from(VERSIONS[5]))
    context, model = env.context, env.model

    def leading_silence(lead_in_s):
        perf = Performance(context, model, 0, lead_in_s=lead_in_s, accel_limit_scale=VERSIONS[4].accel_limit_scale)
        played = [perf.play_window(i, context.gp) for i in range(context.n_windows)]
        return [int(np.flatnonzero(r.audio)[0]) for r in played[1:]], [r.n_events for r in played]

    silence_v0, events_v0 = leading_silence(0.0)
    silence_v1, events_v1 = leading_silence(0.05)
    assert events_v0 == events_v1
    assert all(a <= b for a, b in zip(silence_v1, silence_v0)) and sum(silence_v1) < sum(silence_v0)


@pytest.mark.parametrize("mode", ["window", "full"])
def test_gymnasium_and_sb3_check_env(mode):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = make(mode)
    gym_check(env, skip_render_check=True)
    sb3_check(env, warn=True)


def test_same_seed_same_episode(env):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (3,) + env.action_space.shape).astype(np.float32)
    other = make()
    a = rollout(env, 7, actions)
    b = rollout(other, 7, actions)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert len(a[1]) == 3 and a[2][-1]["window"] == 2


def test_zero_action_reproduces_the_baseline_and_terms_sum():
    env = make(baseline="state")  # the baseline of the episode's own seed state
    _, rewards, infos = rollout(env, 3, [np.zeros(env.action_space.shape, np.float32)] * 3)
    for r, info in zip(rewards, infos):
        assert info["similarity"] == info["baseline_similarity"]
        parts = [v for k, v in info.items() if k.startswith("reward_")]
        assert r == pytest.approx(sum(parts), abs=1e-12)
        assert 0.0 <= info["similarity"] <= 1.0 and 0.0 < info["ceiling_similarity"] <= 1.0
        assert not info["sim_unstable"]
    # the last step scores the whole episode as one clip: the zero action is the clip baseline
    assert all("clip_similarity" not in info for info in infos[:-1])
    assert infos[-1]["clip_similarity"] == infos[-1]["clip_baseline_similarity"]
    assert 0.0 < infos[-1]["clip_ceiling_similarity"] <= 1.0


def test_full_mode_zero_action_reproduces_the_clip_baseline():
    full = make("full", baseline="state")
    assert full.action_space.shape == (full.unwrapped.context.n_windows * (10 * 6 + 6),)  # 10 bumps x 6 dofs, 6 shares
    full.reset(seed=3)
    _, reward, terminated, truncated, info = full.step(np.zeros(full.action_space.shape, np.float32))
    assert terminated and not truncated
    assert info["similarity"] == info["baseline_similarity"] and info["window"] == 0
    assert full.unwrapped.last_audio.size == pytest.approx(3 * 44100, abs=10)


def test_actions_change_the_sound_and_are_penalised(env):
    _, base, _ = rollout(env, 3, [np.zeros(env.action_space.shape, np.float32)] * 3)
    _, pushed, infos = rollout(env, 3, [np.ones(env.action_space.shape, np.float32)] * 3)
    assert infos[0]["reward_action"] == pytest.approx(-0.01)
    assert not np.allclose(base, pushed)
    assert any(i["similarity"] != i["baseline_similarity"] for i in infos)


def test_bad_actions(env):
    env.reset(seed=1)
    a = np.zeros(env.action_space.shape, np.float32)
    a[4] = np.nan
    with pytest.raises(ValueError, match=r"action\[4\]"):
        env.step(a)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    # out of range is clipped: 5 plays like 1
    _, r_big, _ = rollout(env, 2, [np.full(env.action_space.shape, 5.0, np.float32)])
    _, r_one, _ = rollout(env, 2, [np.ones(env.action_space.shape, np.float32)])
    assert np.array_equal(r_big, r_one)


@pytest.mark.parametrize("kwargs, match", [({"accel_limit_scale": 0.0}, "accel_limit_scale"),
                                           ({"lead_in_s": -0.1}, "lead_in_s"),
                                           ({"action_scale": (-1.0, 0.1)}, "action_scale")])
def test_bad_arguments_name_the_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_accel_limit_scale_loosens_the_limit_stage():
    """samba needs ~90 rad/s² on the shoulder lift against a playing limit of 40: the
    limit stage changes the joints; with twice the limits it changes less."""
    deviation = {}
    for scale in (1.0, 2.0):
        e = make(accel_limit_scale=scale, **V6_CHANGES)  # the fixed placement (v7's keeps samba within the limits)
        _, _, infos = rollout(e, 0, [np.zeros(e.action_space.shape, np.float32)] * 3)
        deviation[scale] = np.mean([i["limit_deviation_rad"] for i in infos])
    assert deviation[1.0] > 3e-4 and deviation[2.0] < 0.5 * deviation[1.0], deviation


def test_info_reports_the_motors_torque_use():
    """The zero action keeps the UR3 below its torque limits; with the limits cut to a
    tenth the actuators clamp, and info says so."""
    e = make()
    _, _, infos = rollout(e, 0, [np.zeros(e.action_space.shape, np.float32)])
    assert 0.05 < infos[0]["max_torque_ratio"] < 1.0 and infos[0]["torque_saturated_fraction"] == 0.0
    e.reset(seed=0)
    e.unwrapped.model.jnt_actfrcrange[:] *= 0.1
    info = e.step(np.zeros(e.action_space.shape, np.float32))[4]
    assert info["max_torque_ratio"] == pytest.approx(1.0) and info["torque_saturated_fraction"] > 0.5


@pytest.mark.parametrize("mode", ["window", "full"])
def test_unstable_simulation_ends_the_episode_as_a_failure(mode):
    env = make(mode)
    env.reset(seed=0)
    env.unwrapped.model.opt.gravity[:] = [0.0, 0.0, -5e4]  # seeds smash through the gourd
    _, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert terminated and not truncated and info["sim_unstable"]
    assert np.isfinite(reward) and info["clip_similarity"] == 0.0


def test_pickle_clone_plays_the_same_episode(env):
    clone = pickle.loads(pickle.dumps(env))
    actions = np.random.default_rng(1).uniform(-1, 1, (3,) + env.action_space.shape).astype(np.float32)
    a, b = rollout(env, 5, actions), rollout(clone, 5, actions)
    assert a[0].shape == (4, N_OBS) and a[0].dtype == np.float32
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_options_switch_the_demo_for_one_episode_only(env):
    other = perform("tilt", 0, duration_s=3.0).measured
    _, info = env.reset(seed=0, options={"demo": other})
    assert info["demo"] == other.name and env.unwrapped.demo is other
    env.step(np.zeros(env.action_space.shape, np.float32))
    _, info = env.reset(seed=0)
    assert info["demo"] == SHORT.name  # back to the env's own demonstration


def test_a_failed_reset_leaves_the_env_unchanged(env, tmp_path):
    obs, info = env.reset(seed=2)
    step = env.step(np.zeros(env.action_space.shape, np.float32))
    bad_options = [{"demo": str(tmp_path / "missing.csv")}, {"seed_state": TEST_RANGE[0]}, {"seed_state": 1.5},
                   {"seed_state": 0, "tempo": 2}]
    for options in bad_options:
        with pytest.raises((ValueError, PercussionGymError)):
            env.reset(seed=9, options=options)
    raw = env.unwrapped
    assert raw.demo is SHORT and raw.state_index == info["seed_state"] and raw._performance.window == 1
    again = env.step(np.zeros(env.action_space.shape, np.float32))  # the episode goes on as if nothing happened
    assert again[4]["window"] == 1 and step[4]["window"] == 0


def test_seed_states_are_fresh_and_split():
    """Every reset draws a new state id from np_random; train and test ids never meet;
    a pinned id plays that state; pool (v0-v4) draws one of the first n_seed_states."""
    train = make()
    ids = [train.reset(seed=s)[1]["seed_state"] for s in range(12)]
    assert len(set(ids)) == 12 and all(TRAIN_RANGE[0] <= i < TRAIN_RANGE[1] for i in ids)
    assert ids == [train.reset(seed=s)[1]["seed_state"] for s in range(12)]  # seeded
    test = make(seed_states="test")
    test_ids = [test.reset(seed=s)[1]["seed_state"] for s in range(12)]
    assert all(TEST_RANGE[0] <= i < TEST_RANGE[1] for i in test_ids)
    assert test.reset(seed=0, options={"seed_state": test_ids[3]})[1]["seed_state"] == test_ids[3]
    with pytest.raises(ValueError, match="not a 'test' state id"):
        test.reset(options={"seed_state": ids[0]})
    pool = make(seed_states="pool", n_seed_states=3)
    assert {pool.reset(seed=s)[1]["seed_state"] for s in range(20)} == {0, 1, 2}
    with pytest.raises(ValueError, match="seed_states"):
        make(seed_states="validation")


def test_the_observation_does_not_tell_the_seed_state(env):
    """With the reference baseline, the observation at reset (and the zero-action error
    of every window) is the same whichever state plays, but for the arm's micro-radian
    settling under the seeds; with baseline="state" it is not."""
    first = [env.reset(seed=s)[0] for s in range(3)]
    joints = slice(31 + 6 * 40, 31 + 6 * 40 + 12)
    for o in first[1:]:
        assert np.array_equal(np.delete(first[0], np.r_[joints]), np.delete(o, np.r_[joints]))
        np.testing.assert_allclose(o[joints], first[0][joints], atol=1e-5)
    own = make(baseline="state")
    first = [own.reset(seed=s)[0] for s in range(2)]
    assert not np.array_equal(first[0][ERRORS:ERRORS + 31], first[1][ERRORS:ERRORS + 31])


def test_the_baseline_is_replayed_when_the_model_changes():
    e = make(baseline="state")
    e.reset(seed=0)
    before = float(e.unwrapped._baseline["clip"])
    e.unwrapped.model.geom_friction[:, 0] *= 0.2  # slipperier seeds: another sound
    e.reset(seed=0)
    assert len(e.unwrapped.context.baselines) >= 2 and float(e.unwrapped._baseline["clip"]) != before


def test_reference_baselines_played_in_parallel_are_the_serial_ones(env):
    from percussion_gym.envs.performance import baselines

    raw = env.unwrapped
    raw.reset(seed=0)
    context, ids = raw.context, [3, 1, 3, 4]  # a state asked twice is played once
    settings = {"lead_in_s": raw.config.lead_in_s, "accel_limit_scale": raw.config.accel_limit_scale}
    forked = baselines(context, raw.model, ids, workers=2, **settings)
    for key in [k for k in context.baselines if k[0] in ids]:
        del context.baselines[key]
    serial = baselines(context, raw.model, ids, workers=1, **settings)
    assert forked[0] is forked[2] and len({id(b) for b in forked}) == 3
    for a, b in zip(forked, serial):
        assert a.clip_similarity == b.clip_similarity
        assert [w.similarity for w in a.windows] == [w.similarity for w in b.windows]
        assert np.array_equal(a.clip_features.onset, b.clip_features.onset)


def test_render_fps_is_one_frame_per_step():
    assert make().metadata["render_fps"] == pytest.approx(1.0)
    assert make(window_s=1.5).metadata["render_fps"] == pytest.approx(1 / 1.5)
    assert make("full").metadata["render_fps"] == pytest.approx(1 / SHORT.t[-1], rel=0.02)


def test_a_list_of_demos_draws_one_per_episode():
    other = perform("samba", 1, duration_s=3.0).measured
    e = CaxixiRefineEnv(demo=[SHORT, other], n_seed_states=1, n_reference_states=1, n_target_renders=1)
    drawn = [e.reset(seed=s)[1]["demo"] for s in range(8)]
    assert set(drawn) == {SHORT.name, other.name}
    assert drawn == [e.reset(seed=s)[1]["demo"] for s in range(8)]  # seeded
    with pytest.raises(ValueError, match="non-empty"):
        CaxixiRefineEnv(demo=[])


def test_a_list_of_target_seeds_draws_one_target_per_episode():
    pool = CaxixiRefineEnv(demo=SHORT, target_seed=[3, 4], n_reference_states=1, n_target_renders=1)
    drawn = [pool.reset(seed=s)[1]["target_seed"] for s in range(8)]
    assert set(drawn) == {3, 4} and pool.target_seed == 3
    assert drawn == [pool.reset(seed=s)[1]["target_seed"] for s in range(8)]  # seeded
    single = CaxixiRefineEnv(demo=SHORT, target_seed=4, n_reference_states=1, n_target_renders=1)
    obs_single, info = single.reset(seed=0, options={"seed_state": 7})
    assert info["target_seed"] == 4
    heard = {}
    for s in range(8):  # a pool member is that draw, and the observation shows which target plays
        obs, info = pool.reset(seed=s, options={"seed_state": 7})
        heard.setdefault(info["target_seed"], obs)
    np.testing.assert_array_equal(heard[4], obs_single)
    assert not np.allclose(heard[3][:31], heard[4][:31])  # the window's target sound differs per draw
    for bad, match in (([], "non-empty"), ([1, 1], "twice"), ([0, -1], r"target_seed\[1\]"), (True, "target_seed must")):
        with pytest.raises(ValueError, match=match):
            CaxixiRefineEnv(demo=SHORT, target_seed=bad)


def test_vector_envs():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    vec = make_vec_env(WINDOW_ID, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                       env_kwargs={"demo": SHORT, "n_reference_states": 1, "n_target_renders": 1})
    obs = vec.reset()
    assert obs.shape == (2, N_OBS)
    obs, rewards, dones, infos = vec.step(np.zeros((2,) + vec.action_space.shape, np.float32))
    assert rewards.shape == (2,) and "similarity" in infos[0]
    vec.close()
    envs = gym.make_vec(WINDOW_ID, num_envs=2, vectorization_mode="sync", demo=SHORT, n_reference_states=1,
                        n_target_renders=1)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, N_OBS)
    zero = np.zeros((2,) + envs.single_action_space.shape, np.float32)
    for _ in range(3):  # the whole 3-window piece
        _, _, terminated, truncated, _ = envs.step(zero)
    assert terminated.all() and not truncated.any()
    obs_next, rewards, terminated, _, _ = envs.step(zero)  # Gymnasium's next-step autoreset
    np.testing.assert_allclose(obs_next, obs, atol=1e-5)  # a new episode's first observation
    assert not terminated.any() and np.all(rewards == 0)
    _, _, _, _, info = envs.step(zero)  # and the new episode plays
    assert list(info["window"]) == [0, 0]
    envs.close()


def test_episode_wav_and_last_audio(tmp_path):
    from percussion_gym.audio.synthesis import read_wav

    env = EpisodeAudioRecorder(make(), tmp_path)
    env.reset(seed=0)
    info = {}
    for _ in range(3):
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert env.unwrapped.last_audio.dtype == np.float32 and env.unwrapped.last_audio.size > 40000
    assert term and "episode_wav" in info
    audio, rate = read_wav(info["episode_wav"])
    assert rate == 44100 and audio.size == pytest.approx(3 * 44100, abs=10)


RENDER_SCRIPT = """
import sys, numpy as np
from percussion_gym.demo.synthetic import perform
from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv
env = CaxixiRefineEnv(demo=perform("samba", 0, duration_s=2.0).measured, n_seed_states=1, render_mode="rgb_array")
env.reset(seed=0)
try:
    frame = env.render()
except Exception as exc:
    print("NO-GL", exc)
    sys.exit(0)
env.step(np.zeros(env.action_space.shape, np.float32))
after = env.render()
print("FRAME", frame.shape, frame.dtype, float(frame.std()), float(np.abs(after.astype(int) - frame).mean()))
"""


def test_render_rgb_array():
    """Off-screen rendering in a fresh process (the GL backend is chosen at MuJoCo's
    import: EGL unless MUJOCO_GL says otherwise); skipped without a backend."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = subprocess.run([sys.executable, "-c", RENDER_SCRIPT], capture_output=True, text=True, env=env, timeout=600)
    if "NO-GL" in out.stdout or "FRAME" not in out.stdout:
        pytest.skip(f"no OpenGL backend: {out.stdout[-300:]} {out.stderr[-300:]}")

    words = out.stdout.split("FRAME", 1)[1].split()
    assert "(240, 320, 3)" in " ".join(words[:3]) and "uint8" in words
    assert float(words[-2]) > 1.0 and float(words[-1]) > 0.0  # a picture, and the arm moved


@pytest.mark.slow
def test_short_ppo_run_saves_and_loads(tmp_path):
    """64 real env steps (one rollout): train, save beside VecNormalize, load, evaluate."""
    import json

    pytest.importorskip("stable_baselines3")
    from agents import evaluate, train_ppo
    out = tmp_path / "run"
    kwargs = {"demo": "builtin:eighths", "n_target_renders": 1, "n_reference_states": 1}  # quick to build
    run = train_ppo.main(["--env-id", WINDOW_ID, "--env-kwargs", *(f"{k}={v}" for k, v in kwargs.items()),
                           "--timesteps", "64", "--n-envs", "1", "--out", str(out), "--checkpoint-freq", "0",
                           "--eval-freq", "0", "--no-progress"])
    assert run["env_kwargs"] == kwargs
    assert (out / "model.zip").exists() and (out / "vecnormalize.pkl").exists()
    curve = (out / "curve.csv").read_text().splitlines()
    assert curve[0].startswith("env_steps,similarity") and len(curve) == 2  # one rollout of 64 steps
    steps, similarity, baseline, n = curve[1].split(",")
    assert int(steps) == 64 and int(n) == 64 and 0.0 <= float(similarity) <= 1.0
    import contextlib
    import io

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        evaluate.main(["--model", str(out), "--episodes", "1", "--policies", "zero,ppo", "--json"])
    report = json.loads(buffer.getvalue())
    assert report["policies"]["zero"]["gap_closure"] == pytest.approx(0.0, abs=1e-12)
    assert 0.0 <= report["policies"]["ppo"]["similarity"] <= 1.0


@pytest.mark.slow
def test_pretrained_policy_loads_and_listens(tmp_path, monkeypatch):
    """The shipped policy runs on its training piece and beats the zero action there."""
    from pathlib import Path

    pytest.importorskip("stable_baselines3")
    root = Path(__file__).resolve().parents[2]
    pretrained = root / "agents" / "pretrained" / "ppo_samba"
    if not (pretrained / "model.zip").is_file():
        pytest.skip("no shipped policy")
    from agents import listen_policy

    # 2 target renders and 2 reference states instead of 8 + 8 (a minute less); the same spaces.
    # A pool of target draws (as a run trained against several) is heard against its first.
    result = listen_policy.main(["--model", str(pretrained), "--seed", "0", "--out", str(tmp_path), "--env-kwargs",
                                 "demo=builtin:samba", "n_target_renders=2", "n_reference_states=2", "target_seed=[0,1]"])
    assert result["env_kwargs"]["target_seed"] == 0
    assert result["refined"]["similarity"] > result["baseline"]["similarity"]
    # the target's first render against the target (the mean of 2 renders): near, not at, 1
    assert 0.95 < result["clip_similarity"]["target"] <= 1.0
    assert result["split"] == "test" and len(result["seed_states"]) == 1
    assert set(result["clip_terms"]) == {"baseline", "refined"}
    assert set(result["clip_terms"]["refined"]) == set(result["refined"]["terms"])  # the same terms, whole clip
    truth = result["true_sound_similarity"]  # a built-in: also scored against the performer's true sound
    assert set(truth) == {"target", "baseline", "refined"} and all(0.0 <= v <= 1.0 for v in truth.values())
    for name in ("target.wav", "baseline.wav", "refined.wav", "comparison.png"):
        assert (tmp_path / name).stat().st_size > 1000


@pytest.mark.slow
def test_reward_noise_probe(tmp_path, monkeypatch):
    """scripts/experiments/reward_noise/reward_noise.py: the discounted noise sum is exact on a known reward
    matrix, and the report runs on a built-in (2 seed states)."""

    pytest.importorskip("stable_baselines3")
    from scripts.experiments.reward_noise import reward_noise

    rewards = np.array([[1.0, 1.0], [-1.0, -1.0]])  # noise +-1, the same in both windows
    assert reward_noise.advantage_noise(rewards, 0.0, 0.9) == pytest.approx(1.0)
    assert reward_noise.advantage_noise(rewards, 0.5, 1.0) == pytest.approx(np.sqrt((1.5**2 + 1.0) / 2))
    out = tmp_path / "noise.md"
    text = reward_noise.main(["--env-kwargs", "demo=builtin:eighths", "n_seed_states=2", "--out", str(out)])
    assert out.read_text() == text and "| 0.93 | 0.9 |" in text and "2 seed states" in text
    with pytest.raises(SystemExit, match="window mode"):
        reward_noise.main(["--env-id", FULL_ID, "--env-kwargs", "demo=builtin:eighths", "n_seed_states=1"])


@pytest.mark.slow
def test_torque_headroom_report(tmp_path, monkeypatch):
    """scripts/experiments/torque_headroom/torque_headroom.py plays the newest version as it plays (its joins and
    controller): looser acceleration limits never change the joints more, the motors stay within their torque, and
    the table has one row per (built-in, scale). (On v10 eighths and samba meet the playing limits: the limit
    stage changes them by < 1e-4 rad at either scale; on v4, docs/results/torque_headroom.md, by 5e-4 and 3e-3 at 1x.)"""

    from scripts.experiments.torque_headroom import torque_headroom

    out = tmp_path / "headroom.md"
    text = torque_headroom.main(["--demos", "builtin:eighths", "--scales", "1", "3", "--states", "1", "--out", str(out)])
    assert out.read_text() == text
    rows = [line.split("|")[1:-1] for line in text.splitlines() if line.startswith("| builtin:eighths")]
    assert [r[1].strip() for r in rows] == ["1", "3"]
    deviation, torque = [float(r[4]) for r in rows], [float(r[5]) for r in rows]
    assert deviation[1] <= deviation[0] < 1e-4 and 0.05 < min(torque) and max(torque) < 1.0


def test_named_observation_slices_hold_what_they_name(env):
    obs, _ = env.reset(seed=0)
    names = env.observation_slices
    assert names["zero_action_error"].start == ERRORS and list(names.values())[-1].stop == N_OBS
    q = env._performance.sim.state()[1 : 1 + env.model.nq][env._performance.sim._qadr]
    np.testing.assert_allclose(obs[names["joint_angles"]], q / np.pi, rtol=1e-6)
    assert obs[names["progress"]][0] == 0.0 and not obs[names["last_error"]].any()
    obs, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
    assert obs[names["progress"]][0] == pytest.approx(1 / env.n_steps) and obs[names["last_error"]].any()


def test_basis_actions_are_smooth_perturbations_of_the_inducing_values():
    basis_env, plain = make(**{**V6_CHANGES, "action_basis": 6}), make(**V6_CHANGES)
    assert basis_env.action_space.shape == (6 * 3,) and plain.action_space.shape == (40 * 3,)
    # a partition of unity: equal coefficients are the equal perturbation at every point
    results, moved = [], []
    for env, action in ((basis_env, np.full(18, 0.5, np.float32)), (plain, np.full(120, 0.5, np.float32))):
        env.reset(seed=3)
        start = env._gamma.copy()
        results.append(env.step(action)[4])
        moved.append(env._gamma - start)
    # the same perturbation to rounding (the basis's rows sum to 1 in the BLAS's order; one ulp
    # can move the chaotic sound, so the similarities are not compared)
    np.testing.assert_allclose(moved[0], moved[1], rtol=0, atol=1e-12)
    assert np.abs(moved[1]).max() > 0
    assert results[0]["reward_action"] == pytest.approx(results[1]["reward_action"])
    with pytest.raises(ValueError, match="action_basis"):
        make(action_basis=1)
