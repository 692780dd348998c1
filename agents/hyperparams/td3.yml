# TD3 for QuarterCarBrake-v0 (RL Baselines3 Zoo layout; mappings, never evaluated strings).
QuarterCarBrake-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 8
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  train_freq: 8
  gradient_steps: 8
  gamma: 0.99
  noise_type: normal
  noise_std: 0.1
  normalize:
    norm_obs: false
    norm_reward: true
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    control_period: 0.01
