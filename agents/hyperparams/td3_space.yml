# Search space of `python sweep.py --algo td3` (see ppo_space.yml for the format). Starts from
# agents/hyperparams/td3.yml, which lies inside every range (the first trial).
QuarterCarBrake-v0:
  learning_rate: {loguniform: [1.0e-4, 3.0e-3]}
  batch_size: {choice: [128, 256, 512]}
  gamma: {uniform: [0.95, 0.995]}
  noise_std: {uniform: [0.05, 0.3]}
  train_freq: {choice: [4, 8, 16]}
  gradient_steps: {choice: [4, 8, 16]}
  env_kwargs:
    reward_distance_weight: {uniform: [0.5, 2.0]}
    reward_slip_weight: {uniform: [0.5, 4.0]}
    control_period: {choice: [0.006, 0.01, 0.02]}
