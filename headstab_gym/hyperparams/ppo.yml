# RL-Zoo3 hyperparameters of PPO for HeadStabWalker-v0 (neck controllers); also readable by
# `python -m rl_zoo3.train --algo ppo --env HeadStabWalker-v0 --gym-packages headstab_gym`
# `--conf-file "$(python -m headstab_gym.hyperparams ppo)"`.
# The measured best configuration (docs/EXPERIMENTS.md), the champion's
# (agents/champion/hyperparams.yml): one decision per walking step that moves the paper's neck
# PD set-points (range 1 rad) and scales its gains, with a one-step terrain preview and a fall
# penalty of 100; the discount is per walking step.
HeadStabWalker-v0:
  n_envs: 16
  n_timesteps: 2000000
  policy: MlpPolicy
  normalize: true            # VecNormalize on observations and rewards
  n_steps: 128
  batch_size: 512
  gae_lambda: 0.95
  gamma: 0.999
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: 3.0e-4
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  env_kwargs:
    neck_control: setpoint   # the action moves the paper's PD set-points
    act_at: heel_strike      # one decision per walking step
    gain_scales: true
    setpoint_range: [1.0, 1.0]
    observe_next_slope: true
    fall_penalty: 100.0
    terrain_sigma: 0.03
