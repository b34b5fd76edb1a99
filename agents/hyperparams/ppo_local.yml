# PPO with the local conv actor (agents/local_policy.py): the generalist over the suite of
# performances. The window entry of ppo.yml otherwise (gamma 0: an action changes its own
# window; small initial std), raw actions (one per inducing point and dof).
PercussionGym/CaxixiSuite-v0: &local
  n_timesteps: 60000
  policy: agents.local_policy.LocalConvPolicy
  n_envs: 2
  normalize: true
  n_steps: 64
  batch_size: 64
  gae_lambda: 0.9
  gamma: 0.0
  n_epochs: 10
  ent_coef: 0.001
  learning_rate: 3.0e-4
  clip_range: 0.2
  target_kl: 0.03
  policy_kwargs: "dict(log_std_init=-2.0, channels=64, kernel=5, embedding=16)"
# the same actor on one performance (a diagnostic: does the local actor learn one piece
# as fast as ppo.yml's MLP, and does what it learns there transfer?)
PercussionGym/CaxixiRefine-v5: *local
PercussionGym/CaxixiSuite-v1: *local
