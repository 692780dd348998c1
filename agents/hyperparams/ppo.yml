# PPO for QuarterCarBrake-v0, full observation, in the RL Baselines3 Zoo layout (keyed by env id).
# Runs unchanged under `train.py` and the Zoo (`python -m rl_zoo3.train --gym-packages qcar_gym`).
# `policy_kwargs`, `normalize` and `env_kwargs` are YAML mappings, never Python strings (nothing
# here is evaluated). The activation is SB3's default for PPO (Tanh, ActorCriticPolicy).
#
# How the shipped policy is trained (README "The learned ABS"):
# * the env: 4 ms control (at 10 ms even the slip oracle loses 6 % on dry asphalt), every μ_n
#   the env accepts drawn log-uniformly (`random_wide`: a third of the stops ice-like), and the
#   log action mapping (an action step moves the torque by the same share on ice as on dry),
#   v0 20-130 km/h (the env's default starts at 40; from 20, before the full-braking margin
#   below, the grid mean over three seeds was 1.015 instead of 1.016, and seed 0's worst stop
#   beyond the grid, 30 km/h at μ_n 1.5, 1.057 × the locked wheel's instead of 1.078);
# * the `qcar-gym` section below (ignored by the Zoo, which trains plain PPO from this file,
#   from scratch, at this small learning rate and exploration: far from the shipped policy):
#   the privileged slip oracle (which inverts the actuator's lag; in its stateless form, the
#   hold torque in place of the PI's integrator, so that its labels depend on the present state
#   only, not on how the student drove there) teaches the actor by DAgger
#   first (agents/distillation.py; each refit of actor and critic lets its learning rate fall
#   from 1e-3 to 1e-5, and every stop weighs the same in the actor's, not every step: a dry
#   stop is 10 × shorter than an icy one; where the oracle brakes fully, any actor mean in
#   [1, 2] meets its label, `full_braking_margin: 1.0`, since the env clips the action at 1:
#   with the plain squared error the policy shipped before held its action near 0.985, about
#   1920 Nm instead of 2000, where full braking is best, at μ_n 1.5; across seeds no gain
#   beyond the grid, README), then PPO fine-tunes it on the env's reward with a
#   small learning rate and the observation normaliser frozen at the distilled statistics;
# * robustness: the 128 cars are 8 groups of sensor noise 0 / 0.01 / 0.02 / 0.03 × actuator lag
#   2 / 10 ms (`randomize`); the nominal env (validation, evaluation) has a 2 ms lag and no
#   noise. Trained without them the policy stopped at 1.23 × d_ideal with a 10 ms lag and
#   longer than a locked wheel in some stops with noise 0.03; with them and a teacher that
#   did not invert the lag at 1.067 (1.015 with a 10 ms lag now; README "What was tried").
# Tuned on this 2-core machine so that `python train.py` finishes within 15 minutes.
QuarterCarBrake-v0:
  n_timesteps: !!float 4e6
  policy: MlpPolicy
  frame_stack: 4
  n_envs: 128
  n_steps: 256
  batch_size: 8192
  n_epochs: 5
  learning_rate: !!float 1e-5
  gamma: 0.992
  gae_lambda: 0.967
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize:
    norm_obs: true
    norm_reward: true
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -2.5
  env_kwargs:
    v0: [5.555555555555555, 36.11111111111111]  # 20-130 km/h [m/s]
    control_period: 0.004
    surface: random_wide
    action_mapping: log
    actuator_time_constant: 0.002
qcar-gym:
  distill:
    {rounds: 12, steps: 150000, final_learning_rate: 1.0e-5, weighting: stops,
     teacher_reference: hold, full_braking_margin: 1.0}
  randomize:
    sensor_noise: [0.0, 0.01, 0.02, 0.03]
    actuator_time_constant: [0.002, 0.01]
