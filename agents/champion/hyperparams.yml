# The champion's configuration (RL-Zoo3 format; docs/EXPERIMENTS.md says how it was chosen).
#   python agents/multi_seed.py --seeds 0,1,2 --jobs 3 --no-score --out runs/champion -- \
#       --conf-file agents/champion/hyperparams.yml --eval-freq 250000
# One env step is one walking step (act_at: heel_strike): the policy moves the set-points and
# scales the gains of the paper's neck PD once per stance, from the post-impact state and the
# slopes of this and the next stance; the PD runs at the physics rate and its torques saturate
# at the default torque limits (50 N m). Reward: +1 per heel strike, -100 at a fall.
HeadStabWalker-v0:
  n_envs: 16
  n_timesteps: 2000000
  policy: MlpPolicy
  normalize: true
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
    neck_control: setpoint
    act_at: heel_strike
    gain_scales: true
    setpoint_range: [1.0, 1.0]
    observe_next_slope: true
    fall_penalty: 100.0
    terrain_sigma: 0.03
