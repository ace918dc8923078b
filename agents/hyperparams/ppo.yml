# RL-Zoo3-style hyperparameters for HeadStabWalker-v0 (neck controllers).
HeadStabWalker-v0:
  n_envs: 16
  n_timesteps: 1000000
  policy: MlpPolicy
  normalize: true            # VecNormalize on observations and rewards
  n_steps: 256
  batch_size: 512
  gae_lambda: 0.95
  gamma: 0.995
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: 3.0e-4
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  env_kwargs:
    neck_control: residual   # the action is added to the paper's PD
    terrain_sigma: 0.03
