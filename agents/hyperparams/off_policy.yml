# Off-policy learners (train_ppo.py --algo sac|tqc|crossq), rl-zoo3 style, one entry for all
# three: each env step is a simulated second of music, so a sample is worth reusing.
# policy_kwargs may be a string like "dict(net_arch=[64, 64])" (parsed safely, no eval).
default: &off_policy
  n_timesteps: 20000
  policy: MlpPolicy
  n_envs: 2                 # one SubprocVecEnv worker per core
  normalize: "dict(norm_obs=True, norm_reward=False)"  # Q targets on the raw rewards
  learning_starts: 200      # about ten pieces of random refinements first
  buffer_size: 100000
  batch_size: 128
  train_freq: 1
  gradient_steps: 1
  gamma: 0.0                # as PPO's: an action changes its own window's reward
  learning_rate: 3.0e-4
  policy_kwargs: "dict(net_arch=[64, 64])"
