# RL-Zoo3 hyperparameters of SAC for HeadStabWalker-v0.
HeadStabWalker-v0:
  n_envs: 4
  n_timesteps: 1000000
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: 3.0e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.995
  tau: 0.005
  train_freq: 4
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  env_kwargs:
    neck_control: setpoint
    terrain_sigma: 0.03
