"""agents.estimation: the speed estimates a sensors-only policy reads, alike in every wrapper."""

from __future__ import annotations

import numpy as np
import pytest

import qcar_gym
from agents.baselines import OracleSlipController
from agents.estimation import (
    ESTIMATE_CHANNELS,
    SpeedEstimateObservation,
    SpeedEstimates,
    VecSpeedEstimate,
    wants_estimates,
)
from qcar_gym.envs import QuarterCarBrakeEnv

SENSORS = {"observation": "sensors", "control_period": 0.004}


def _stop(surface: str, road: str, **env_kwargs):
    """A stop from 100 km/h under the oracle (which reads a full-observation twin), with the
    sensors env's widened observations and its infos, step by step."""
    env = SpeedEstimateObservation(
        QuarterCarBrakeEnv(**SENSORS, **env_kwargs), env_kwargs.get("sensor_noise", 0.0)
    )
    twin = QuarterCarBrakeEnv(control_period=0.004, **env_kwargs)
    oracle = OracleSlipController(twin)
    options = {"surface": surface, "road": road, "v0": 100 / 3.6}
    obs, info = env.reset(seed=2, options=options)
    full, _ = twin.reset(seed=2, options=options)
    rows, infos, start, done = [obs], [info], True, False
    while not done:
        action, _ = oracle.predict(full, episode_start=start)
        start = False
        full, _, _, _, _ = twin.step(action)
        obs, _, terminated, truncated, info = env.step(action)
        rows.append(obs)
        infos.append(info)
        done = terminated or truncated
    return env, np.array(rows), infos


@pytest.mark.parametrize("surface", ["dry", "ice"])
@pytest.mark.parametrize("road", ["flat", "iso_b"])
def test_noise_free_reference_speed_follows_the_car(surface, road):
    """Without noise v̂ = v_0 + ∫a_x (held above the wheel): within 1 % of v0 of the true
    vehicle speed over the whole stop, and the slip estimate within 0.05 while v > 5 m/s."""
    env, rows, infos = _stop(surface, road)
    scale = env.unwrapped.observation_layout.scale("wheel_speed")
    speed = np.array([i["vehicle_speed"] for i in infos])
    slip = np.array([i["slip"] for i in infos])
    assert rows.shape[1] == env.unwrapped.observation_layout.size + len(ESTIMATE_CHANNELS)
    assert np.max(np.abs(rows[:, -2] * scale - speed)) < 0.01 * 100 / 3.6
    fast = speed > 5.0
    assert np.max(np.abs(rows[fast, -1] - slip[fast])) < 0.05
    assert env.observation_space.contains(rows[-1])


def test_noisy_estimates_stay_close():
    """With noise 0.01 (0.4 m/s per wheel-speed sample) the filtered v̂ keeps within 2 % of v0."""
    env, rows, infos = _stop("wet", "iso_a", sensor_noise=0.01)
    scale = env.unwrapped.observation_layout.scale("wheel_speed")
    speed = np.array([i["vehicle_speed"] for i in infos])
    error = rows[:, -2] * scale - speed
    assert np.max(np.abs(error)) < 0.02 * 100 / 3.6
    assert np.std(np.diff(rows[:, -2] * scale)) < 0.1  # smoother than the 0.4 m/s raw noise


def test_vec_wrapper_equals_the_single_env_wrapper_car_by_car():
    """The batched env with VecSpeedEstimate gives each car what a single env with
    SpeedEstimateObservation gives, over resets, terminal observations included."""
    kwargs = {**SENSORS, "v0": (5.0, 8.0), "sensor_noise": 0.02, "actuator_time_constant": 0.01}
    n, steps = 3, 400
    venv = VecSpeedEstimate(qcar_gym.make_batched_vec_env(n, seed=5, **kwargs), kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, size=(steps, n, 1)).astype(np.float32)
    batched = [venv.reset()]
    terminals = []
    for t in range(steps):
        venv.step_async(actions[t])
        obs, _, dones, infos = venv.step_wait()
        batched.append(obs)
        terminals += [(t, i, infos[i]["terminal_observation"]) for i in np.flatnonzero(dones)]
    assert terminals, "no episode ended: the test would not check terminal observations"
    for i in range(n):
        env = SpeedEstimateObservation(QuarterCarBrakeEnv(**kwargs), kwargs["sensor_noise"])
        obs, _ = env.reset(seed=5 + i)
        np.testing.assert_array_equal(batched[0][i], obs)
        for t in range(steps):
            obs, _, terminated, truncated, _ = env.step(actions[t, i])
            if terminated or truncated:
                ends = [o for (s, j, o) in terminals if s == t and j == i]
                np.testing.assert_array_equal(ends[0], obs)
                obs, _ = env.reset()
            np.testing.assert_array_equal(batched[t + 1][i], obs)
    space = venv.observation_space
    assert space.shape == (venv.venv.observation_space.shape[0] + 2,)
    np.testing.assert_array_equal(space.low[-2:], np.float32([-0.1, 0.0]))
    np.testing.assert_array_equal(space.high[-2:], np.float32([1.1, 1.0]))


def test_the_filter_is_designed_for_the_given_noise_not_the_env_s():
    env = QuarterCarBrakeEnv(**SENSORS, sensor_noise=0.03)
    scale = env.observation_layout.scale("wheel_speed")
    observer = SpeedEstimateObservation(env, 0.01).estimates.observers[0]
    assert observer.speed_variance == pytest.approx((0.01 * scale) ** 2)  # r of the filter
    estimates = SpeedEstimates.for_env_kwargs({**SENSORS, "sensor_noise": 0.02}, 4)
    assert len(estimates) == 4
    assert estimates.observers[3].speed_variance == pytest.approx((0.02 * scale) ** 2)


def test_a_copy_of_some_cars_shares_the_others_and_leaves_the_original_alone():
    env = QuarterCarBrakeEnv(**SENSORS, sensor_noise=0.01)
    estimates = SpeedEstimates(env.observation_layout, 0.004, 0.01, 3)
    rows = [env.reset(seed=s)[0] for s in range(3)]
    for i, row in enumerate(rows):
        estimates.update(i, row, start=True)
    before = [dict(vars(observer)) for observer in estimates.observers]
    twin = estimates.copy([1])
    assert twin.observers[0] is estimates.observers[0]
    assert twin.observers[1] is not estimates.observers[1]
    twin.update(1, rows[1] * 0.9)
    twin.update(2, rows[2], start=True)  # a start replaces the filter, it does not move it
    assert [vars(observer) for observer in estimates.observers] == before
    assert twin.observers[1].vehicle != estimates.observers[1].vehicle
    full = estimates.copy()
    assert all(a is not b for a, b in zip(full.observers, estimates.observers, strict=True))


@pytest.mark.parametrize("value", ["yes", 1, 0.0])
def test_speed_estimate_entry_must_be_a_bool(value):
    with pytest.raises(ValueError, match=f"speed_estimate = {value!r} must be true or false"):
        wants_estimates({"speed_estimate": value})


def test_absent_entry_asks_for_nothing():
    assert wants_estimates({}) is False
    assert wants_estimates({"speed_estimate": None}) is False
    assert wants_estimates({"speed_estimate": True}) is True


TINY_SENSORS_YAML = """\
QuarterCarBrake-v0:
  n_timesteps: 512
  n_envs: 2
  n_steps: 128
  batch_size: 256
  n_epochs: 1
  frame_stack: 3
  normalize: {norm_obs: true, norm_reward: true}
  policy_kwargs: {net_arch: [16]}
  env_kwargs: {control_period: 0.01, observation: sensors, sensor_noise: 0.01}
qcar-gym:
  distill: {rounds: 1, steps: 200, envs: 2}
  speed_estimate: true
"""


@pytest.fixture(scope="module")
def tiny_estimating_policy(tmp_path_factory):
    """A tiny run with ``speed_estimate`` (and a 3-frame stack), loaded."""
    import torch

    from agents.experiment import Experiment, RunConfig
    from agents.policy import load_policy

    folder = tmp_path_factory.mktemp("estimating")
    hyperparams = folder / "tiny.yml"
    hyperparams.write_text(TINY_SENSORS_YAML)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        config = RunConfig.from_options(hyperparams=hyperparams, out=folder / "run")
        Experiment.create(config).run(progress=False)
    finally:
        torch.set_num_threads(threads)
    return load_policy(folder / "run")


def test_a_trained_policy_computes_the_estimates_as_training_did(tiny_estimating_policy):
    """The loaded policy's model reads the widened, stacked observation, and its ``predict`` on
    the raw observations of a stop gives the actions the training wrappers (VecSpeedEstimate,
    the frozen normaliser, VecFrameStack) give."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

    from agents.policy import EstimatorState

    policy = tiny_estimating_policy
    assert policy.speed_estimate and policy.frame_stack == 3
    width = QuarterCarBrakeEnv(**policy.env_kwargs).observation_space.shape[0]
    assert policy.model.observation_space.shape == (3 * (width + 2),)

    def make():
        return QuarterCarBrakeEnv(**policy.env_kwargs)

    estimated = VecSpeedEstimate(DummyVecEnv([make]), policy.env_kwargs)
    normalised = VecNormalize(estimated, training=False, norm_reward=False)
    normalised.obs_rms = policy.normalizer.obs_rms
    venv = VecFrameStack(normalised, 3)
    venv.seed(9)
    stacked = venv.reset()
    env = make()
    obs, _ = env.reset(seed=9)
    state, start, steps = None, True, 0
    while True:
        action, state = policy.predict(obs, state, np.array([start]))
        expected, _ = policy.model.predict(stacked, deterministic=True)
        np.testing.assert_array_equal(action, expected[0])
        assert isinstance(state, EstimatorState)
        obs, _, terminated, truncated, _ = env.step(action)
        stacked, _, _, _ = venv.step(expected)
        start, steps = False, steps + 1
        if terminated or truncated or steps == 200:
            break
    assert steps > 50


def test_predict_keeps_one_filter_per_row_and_leaves_the_given_state_alone(
    tiny_estimating_policy,
):
    """A batch of two stops gives each row what it gives alone; ``episode_start`` restarts a
    row; the state passed in is not changed (calling twice with it gives the same action)."""
    policy = tiny_estimating_policy
    envs = [QuarterCarBrakeEnv(**policy.env_kwargs) for _ in range(2)]
    obs = np.stack([env.reset(seed=20 + i)[0] for i, env in enumerate(envs)])
    batch_state = None
    single = [None, None]
    starts = np.array([True, True])
    for t in range(40):
        actions, batch_state = policy.predict(obs, batch_state, starts)
        for i in range(2):
            alone, single[i] = policy.predict(obs[i], single[i], starts[i : i + 1])
            # a batch of two goes through other matrix kernels than one row: ulps apart
            np.testing.assert_allclose(actions[i], alone, rtol=0, atol=1e-6)
        again, _ = policy.predict(obs, batch_state, np.array([False, False]))
        twice, _ = policy.predict(obs, batch_state, np.array([False, False]))
        np.testing.assert_array_equal(again, twice)
        starts = np.array([False, t == 20])  # row 1 starts a new stop (same car, reset)
        if starts[1]:
            obs[1] = envs[1].reset(seed=99)[0]
            obs[0] = envs[0].step(actions[0])[0]
        else:
            obs = np.stack([env.step(a)[0] for env, a in zip(envs, actions, strict=True)])
    fresh, _ = policy.predict(obs[1], None)
    restarted, _ = policy.predict(obs[1], single[1], np.array([True]))
    np.testing.assert_array_equal(fresh, restarted)


def test_a_hyperparameter_file_with_a_bad_speed_estimate_is_refused(tmp_path):
    from agents.training import HyperparameterError, load_hyperparams

    path = tmp_path / "bad.yml"
    path.write_text("QuarterCarBrake-v0:\n  n_timesteps: 100\nqcar-gym:\n  speed_estimate: 'yes'\n")
    with pytest.raises(HyperparameterError, match="speed_estimate = 'yes' must be true or false"):
        load_hyperparams("ppo", path)
