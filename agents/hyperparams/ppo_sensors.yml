# PPO for QuarterCarBrake-v0 on the production sensors only (wheel speed, accelerometer and the
# brake actuator's state): `python train.py --hyperparams agents/hyperparams/ppo_sensors.yml`.
# As ppo.yml, plus: the last 16 observations (64 ms) stacked, since one sample of the wheel speed
# says nothing of the slip; and, in the `qcar-gym` section, the speed estimates of a production
# ABS's reference-speed filter as two more inputs (`speed_estimate`, agents/estimation.py: v̂ from
# the accelerometer and the wheel speed, and the slip λ̂ read off it), and training cars in 32
# groups of road (flat, ISO class B) × sensor noise × actuator lag
# (agents/experiment/randomization.py), the nominal car below (ISO class A, noise 0.01, 10 ms
# lag) being the validation's. The Zoo ignores that section and would train on the nominal car
# only, without the estimates.
# The teacher is the stateless hold oracle on the grippy stops (μ_peak ≥ 0.45: dry, wet) and the
# PI oracle on the others (`teacher_hold_above`): the hold label is the present torque corrected
# by the slip error, which this student resolves where λ* is large but not on snow and ice:
# with the hold oracle on every stop its validation after the distillation was 1.109 (snow
# 1.241, ice 1.122); the PI alone left dry behind the rule-based ABS (README "What was
# tried"). 32 distillation envs, one per group.
QuarterCarBrake-v0:
  n_timesteps: !!float 4e6
  policy: MlpPolicy
  frame_stack: 16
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
    control_period: 0.004
    surface: random_wide
    action_mapping: log
    observation: sensors
    sensor_noise: 0.01
    actuator_time_constant: 0.01
qcar-gym:
  distill:
    {rounds: 12, steps: 150000, envs: 32, final_learning_rate: 1.0e-5, weighting: stops,
     teacher_hold_above: 0.45}
  speed_estimate: true
  randomize:
    road: [flat, iso_b]
    sensor_noise: [0.0, 0.01, 0.02, 0.03]
    actuator_time_constant: [0.002, 0.01, 0.02, 0.03]
