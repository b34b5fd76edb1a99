# Experiment (docs/results/refinement.md, "Return noise"): the v2 window entry of
# ppo.yml with gamma 0, i.e. each window's advantage is its own reward minus the
# value, without the next windows' rewards (noise from the seeds' chaos that the
# action does not control). Everything else as in ppo.yml.
PercussionGym/CaxixiRefine-v2:
  n_timesteps: 20000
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
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
