# Search space of `python sweep.py` for PPO on QuarterCarBrake-v0 (agents/sweep/space.py reads
# it with yaml.safe_load). Keys mirror agents/hyperparams/ppo.yml, whose values every trial
# starts from; each leaf is loguniform [low, high], uniform [low, high], choice [...] or fixed.
# The default configuration (ppo.yml) lies inside every range, so it is the sweep's first trial.
# The objective (validation mean d/d_ideal) does not depend on the reward weights, so trials
# with different weights compare; a longer control period takes fewer env steps per stop, so at
# a fixed step budget it sees more stops.
QuarterCarBrake-v0:
  learning_rate: {loguniform: [3.0e-6, 3.0e-4]}
  n_steps: {choice: [128, 256, 512]}
  batch_size: {choice: [2048, 8192, 16384]}
  n_epochs: {choice: [5, 10, 20]}
  gamma: {uniform: [0.95, 0.995]}
  gae_lambda: {uniform: [0.85, 0.98]}
  clip_range: {uniform: [0.1, 0.3]}
  policy_kwargs:
    log_std_init: {uniform: [-3.0, -1.0]}
  env_kwargs:
    reward_distance_weight: {uniform: [0.5, 2.0]}
    reward_slip_weight: {uniform: [0.5, 4.0]}
    control_period: {choice: [0.004, 0.006, 0.01]}  # whole multiples of the 0.002 s step
