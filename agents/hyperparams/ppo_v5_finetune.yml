# Continuing a trained window policy on v5 (fresh seed states every episode, the
# zero-action error from the reference states): ppo.yml's window entry with the
# early stop on the update's KL divergence that lifted the stalled v3 run
# (ppo_v3_kl.yml, docs/results/refinement.md). Used for the shipped v5 policy,
# continued from the v4 policy (which trained on the first 8 train states).
PercussionGym/CaxixiRefine-v5:
  n_timesteps: 50000
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 64
  batch_size: 64
  gae_lambda: 0.9           # no effect with gamma 0
  gamma: 0.0
  n_epochs: 10
  ent_coef: 0.001
  learning_rate: 3.0e-4
  clip_range: 0.2
  target_kl: 0.03
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
