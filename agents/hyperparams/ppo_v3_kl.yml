# Experiment (docs/results/refinement.md, "Longer training"): the v3 window entry of
# ppo.yml with an early stop on the update's KL divergence. With std 0.14-0.4 on 120
# action dims, ppo.yml's 10 epochs at 3e-4 move the policy far outside PPO's trust
# region: approx_kl 1-60 per update and 70-85 % of the samples clipped (TensorBoard,
# runs/v3_ppo_samba_s0). target_kl stops an update's epochs once approx_kl > 1.5 x 0.03.
# Everything else as in ppo.yml.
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
  ent_coef: 0.001
  learning_rate: 3.0e-4
  clip_range: 0.2
  target_kl: 0.03
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
