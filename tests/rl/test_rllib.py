"""RLlib as a second client: the registered id trains under RLlib's PPO unchanged (the rllib extra)."""

from __future__ import annotations

import pytest

pytest.importorskip("ray.rllib")
pytest.importorskip("mujoco")


@pytest.mark.long
def test_the_registered_id_trains_under_rllib_ppo(tmp_path):
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig

    from percussion_gym.demo.readers.native import write_npz
    from percussion_gym.demo.synthetic import perform

    demo = str(write_npz(perform("samba", 0, duration_s=2.0).measured, tmp_path / "short.npz"))
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR")
    try:
        # "module:id" makes gymnasium import percussion_gym in RLlib's env runners, which registers the id
        config = (PPOConfig()
                  .environment("percussion_gym:PercussionGym/CaxixiRefine-v5",
                               env_config={"demo": demo, "n_target_renders": 1, "n_reference_states": 1})
                  .env_runners(num_env_runners=1, rollout_fragment_length=8)
                  .training(train_batch_size_per_learner=16, minibatch_size=8, num_epochs=1))
        algo = config.build_algo()
        sampled = [algo.train()["env_runners"]["num_env_steps_sampled_lifetime"] for _ in range(2)]
        algo.stop()
    finally:
        ray.shutdown()
    assert sampled[1] > sampled[0] >= 16
