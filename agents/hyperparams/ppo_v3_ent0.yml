# Experiment (docs/results/refinement.md, "Longer training"): the v3 window entry of
# ppo.yml without the entropy bonus. With ent_coef 0.001 the exploration std of the
# 120 action dimensions grew from 0.14 to 0.44 over 130k steps: on rewards this noisy
# the bonus is probably the only consistent gradient on log_std. Everything else as in ppo.yml.
PercussionGym/CaxixiRefine-v3:
  n_timesteps: 20000
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 64
  batch_size: 64
  gae_lambda: 0.9           # no effect with gamma 0
  gamma: 0.0
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: 3.0e-4
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
