# RL-Zoo3 hyperparameters of TD3 for HeadStabWalker-v0.
HeadStabWalker-v0:
  n_envs: 4
  n_timesteps: 1000000
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: 1.0e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.995
  train_freq: 4
  gradient_steps: 1
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_kwargs:
    neck_control: setpoint
    terrain_sigma: 0.03
