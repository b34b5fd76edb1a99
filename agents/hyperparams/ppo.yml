# PPO hyperparameters per env id, rl-zoo3 style. train_ppo.py picks the entry for
# --env-id; an id of this project's families (CaxixiRefine, CaxixiRefineFull, CaxixiSuite)
# without one inherits its family's nearest older version's entry (the run's
# hyperparams_key says "...-v9 (inherited by ...-v10)"), and none is an error; only ids
# of other projects take `default`. CLI flags (--timesteps, --n-envs) override.
# policy_kwargs / normalize may be strings like "dict(net_arch=[64, 64])"
# (parsed safely, no eval). learning_rate may be "lin_3e-4" (linear decay).

# Window mode: one step per 1 s window, an episode is the whole piece (~20 steps).
PercussionGym/CaxixiRefine-v6: &window
  n_timesteps: 20000        # each step is a simulated + synthesised window: expensive
  policy: MlpPolicy
  n_envs: 2                 # the box has 2 cores; one SubprocVecEnv worker each
  normalize: true           # obs and reward normalisation (VecNormalize)
  n_steps: 64               # per env: 128 steps per update, ~6 pieces
  batch_size: 64            # 2 minibatches per epoch
  gae_lambda: 0.9
  gamma: 0.0                # an action changes its own window: the advantage is that
                            # window's reward minus the value, not the next windows'
                            # rewards (noise from the seeds' chaos; v2 used 0.93)
  n_epochs: 10
  ent_coef: 0.001           # a little exploration pressure, actions are continuous refinements
  learning_rate: 3.0e-4     # with the small std on 120 dims these updates are large (approx_kl 1-16):
                            # fast at first, stalled after ~110k steps; ppo_v3_kl.yml (target_kl)
                            # continues a run further (docs/results/refinement.md, "Longer training")
  clip_range: 0.2
  # small obs vector: small nets suffice. log_std_init -2 (std 0.14): with the default
  # std 1 the exploration noise alone (±2 mm per inducing value) cost 0.11 similarity
  # and PPO had not shrunk it after 6k steps (docs/results/refinement.md)
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"

PercussionGym/CaxixiRefine-v9: &window_kl
  <<: *window
  target_kl: 0.03           # PPO's updates on these envs are far larger than PPO intends
                            # (approx_kl 1-16): the KL stop that lifted v3 and trained v5's policy
PercussionGym/CaxixiRefine-v8: *window_kl
PercussionGym/CaxixiRefine-v7: *window_kl
PercussionGym/CaxixiRefine-v5: *window
PercussionGym/CaxixiRefine-v4: *window
# the suite of performances (the generalist): the v9 (v3: v8, v2: v7, v1: v6, v0: v5) window env over a pool, same settings
PercussionGym/CaxixiSuite-v4: *window
PercussionGym/CaxixiSuite-v3: *window
PercussionGym/CaxixiSuite-v2: *window
PercussionGym/CaxixiSuite-v1: *window
PercussionGym/CaxixiSuite-v0: *window
PercussionGym/CaxixiRefine-v3: *window
PercussionGym/CaxixiRefine-v2: &window_v2
  <<: *window
  gamma: 0.93               # windows are nearly independent: short horizon
PercussionGym/CaxixiRefine-v1: *window_v2
PercussionGym/CaxixiRefine-v0: *window_v2

# Full mode: one step per episode (a contextual bandit).
PercussionGym/CaxixiRefineFull-v9: &full
  n_timesteps: 4000         # each step renders the whole clip
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 16               # per env: 32 one-step episodes per update
  batch_size: 32            # one minibatch = the whole rollout
  gae_lambda: 1.0           # irrelevant with one-step episodes (advantage = r - V)
  gamma: 0.0                # no future: the episode ends after the only step
  n_epochs: 10
  ent_coef: 0.0             # exploration comes from the Gaussian policy's std
  learning_rate: 3.0e-4
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[64, 64])"

PercussionGym/CaxixiRefineFull-v8: *full
PercussionGym/CaxixiRefineFull-v7: *full
PercussionGym/CaxixiRefineFull-v6: *full
PercussionGym/CaxixiRefineFull-v5: *full
PercussionGym/CaxixiRefineFull-v4: *full
PercussionGym/CaxixiRefineFull-v3: *full
PercussionGym/CaxixiRefineFull-v2: *full
PercussionGym/CaxixiRefineFull-v1: *full
PercussionGym/CaxixiRefineFull-v0: *full

# Any id outside this project's families (tests, experiments): SB3 PPO defaults except a smaller rollout,
# so short runs still do several updates.
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 1
  normalize: true
  n_steps: 256
  batch_size: 64
  policy_kwargs: "dict(net_arch=[64, 64])"
