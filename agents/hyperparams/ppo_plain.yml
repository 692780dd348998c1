# Plain PPO for QuarterCarBrake-v0 (no warm start, no project section), RL Baselines3 Zoo layout:
# the earlier default (then with lin_2e-4 and batches of 4096: grid mean 1.064 × d_ideal, ice 1.11)
# with a constant learning rate and batches of 8192, inside ppo_space.yml, so it is the
# base of quick sweeps (`sweep.py --hyperparams agents/hyperparams/ppo_plain.yml`).
# Runs unchanged under `train.py` and the Zoo (`python -m rl_zoo3.train --gym-packages qcar_gym`).
# `policy_kwargs`, `normalize` and `env_kwargs` are YAML mappings, never Python strings (nothing
# here is evaluated). The activation is SB3's default for PPO (Tanh, ActorCriticPolicy): an
# `activation_fn` name here works with train.py but reaches torch as a string under the Zoo.
# Tuned on this 2-core machine so that `python train.py` finishes within 15 minutes.
QuarterCarBrake-v0:
  n_timesteps: !!float 10e6
  policy: MlpPolicy
  n_envs: 128
  n_steps: 128
  batch_size: 8192
  n_epochs: 10
  learning_rate: !!float 2e-4
  gamma: 0.98
  gae_lambda: 0.92
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize:
    norm_obs: true
    norm_reward: true
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.5
  env_kwargs:
    control_period: 0.01
