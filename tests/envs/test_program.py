"""The program an episode played, and its replay from other seed states (envs/program.py)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv  # noqa: E402
from percussion_gym.envs.performance import Performance, demo_context  # noqa: E402
from percussion_gym.envs.program import play, program_of, replay  # noqa: E402
from percussion_gym.envs.versions import VERSIONS  # noqa: E402
from percussion_gym.errors import PercussionGymError  # noqa: E402

SHORT = perform("samba", 0, duration_s=3.0).measured  # 3 windows of 1 s
KWARGS = {"n_reference_states": 2, "n_target_renders": 2}
PLAY = VERSIONS[10].play_kwargs()  # the newest: the program streamed through the export default's servoj


@pytest.fixture(scope="module")
def env():
    return CaxixiRefineEnv(demo=SHORT, **KWARGS)


def episode(env, actions, state):
    env.reset(seed=0, options={"seed_state": state})
    for a in actions:
        _, _, terminated, _, info = env.step(a)
    assert terminated
    return info, program_of(env._performance, env._gamma)


def test_one_set_of_defaults_the_env_and_the_commands_share_one_context(env):
    context = demo_context(SHORT, **{**VERSIONS[7].context_kwargs(), "n_target_renders": 2})
    assert context is env.context  # the same cache entry: the same target, GP and windows


def test_replaying_the_zero_program_is_the_env_zero_action_episode_on_any_state(env):
    zero = np.zeros(env.action_space.shape, np.float32)
    info_a, program = episode(env, [zero] * 3, 11)
    info_b, program_b = episode(env, [zero] * 3, 12)
    np.testing.assert_array_equal(program.q_rad, program_b.q_rad)  # the joints do not depend on the state
    for state, info in ((11, info_a), (12, info_b)):
        sound = replay(env.context, env.model, program, state, **PLAY)
        assert sound.clip_similarity == info["clip_similarity"] and not sound.unstable
    other = replay(env.context, env.model, program, 13, **PLAY)
    assert other.clip_similarity != info_a["clip_similarity"]  # another state: the seeds' chaos


def test_a_perturbed_program_replays_exactly_as_played(env):
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, env.action_space.shape).astype(np.float32) for _ in range(3)]
    env.reset(seed=0, options={"seed_state": 21})
    audio = []
    for a in actions:
        env.step(a)
        audio.append(env.last_audio)
    program = program_of(env._performance, env._gamma)
    sound = replay(env.context, env.model, program, 21, **PLAY)
    np.testing.assert_array_equal(sound.audio, np.concatenate(audio))
    # the window seams: what each window played at its last sample is kept apart from the next one's start
    assert program.window_end_index.tolist()[:2] == [300, 600]
    assert not np.array_equal(program.window_end_qd_rad_s[0], program.qd_rad_s[300])


def test_play_gives_the_full_mode_program(env):
    program, sound = play(env.context, env.model, env.context.gp, 11, **PLAY)
    _, from_env = episode(env, [np.zeros(env.action_space.shape, np.float32)] * 3, 11)
    np.testing.assert_array_equal(program.q_rad, from_env.q_rad)
    assert program.t_s.size == SHORT.t.size and sound.n_events > 0


def test_an_unfinished_performance_is_no_program(env):
    performance = Performance(env.context, env.model, 3, **PLAY)
    performance.play_window(0, env.context.gp)
    with pytest.raises(PercussionGymError, match="after 1 of 3 windows"):
        program_of(performance, env.context.gp.inducing_values_)


def test_a_program_of_another_grid_or_start_is_refused(env):
    program, _ = play(env.context, env.model, env.context.gp, 11, **PLAY)
    with pytest.raises(PercussionGymError, match="shaped|expected"):
        program.with_joints(program.q_rad[:-1])
    shorter = program.__class__(program.t_s[::2], program.q_rad[::2], program.qd_rad_s[::2], program.inducing_values,
                                program.q_start_rad, program.window_end_q_rad, program.window_end_qd_rad_s,
                                program.window_end_index)
    with pytest.raises(PercussionGymError, match="time grid"):
        replay(env.context, env.model, shorter, 1, **PLAY)
    moved = program.__class__(program.t_s, program.q_rad, program.qd_rad_s, program.inducing_values,
                              program.q_start_rad + 0.1, program.window_end_q_rad, program.window_end_qd_rad_s,
                              program.window_end_index)
    with pytest.raises(PercussionGymError, match="starts from other joints"):
        replay(env.context, env.model, moved, 1, **PLAY)


def test_with_joints_moves_the_seams_with_the_joints(env):
    program, _ = play(env.context, env.model, env.context.gp, 11, **PLAY)
    shifted = program.with_joints(program.q_rad + 0.01)
    np.testing.assert_allclose(shifted.window_end_q_rad, program.q_rad[program.window_end_index] + 0.01)
    np.testing.assert_allclose(shifted.qd_rad_s, np.gradient(program.q_rad, program.t_s, axis=0), atol=1e-9)


def test_the_env_hands_out_the_program_it_played(env):
    zero = np.zeros(env.action_space.shape, np.float32)
    _, program = episode(env, [zero] * 3, 11)
    np.testing.assert_array_equal(env.played_program().q_rad, program.q_rad)
    with pytest.raises(RuntimeError, match="reset"):
        CaxixiRefineEnv(demo=SHORT, **KWARGS).played_program()
