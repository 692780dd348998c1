"""agents.actuator_input: the actuator's time constant as an input, alike in every wrapper."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

import qcar_gym
from agents.actuator_input import (
    INPUT_HIGH,
    TIME_CONSTANT_SCALE,
    ActuatorInputObservation,
    VecActuatorInput,
    scaled,
    wants_actuator_input,
)
from agents.distillation import DistillationConfig, distill
from agents.estimation import ESTIMATE_CHANNELS
from agents.experiment.builders import build_envs
from agents.experiment.config import RunConfig
from agents.experiment.randomization import Randomization, randomized_batched_env
from agents.experiment.run import Experiment
from agents.policy import CommandLag, FailSafe, RunSettings, TrainedPolicy, load_policy
from agents.training import HyperparameterError, load_hyperparams
from qcar_gym.envs import QuarterCarBrakeEnv

ENV = {"control_period": 0.004, "v0": (6.0, 9.0), "actuator_time_constant": 0.002}
LAGS = {"randomize": {"actuator_time_constant": [0.002, 0.03]}}


@pytest.mark.parametrize("value", [1, "yes", 0.5])
def test_the_entry_must_be_a_bool(value):
    with pytest.raises(ValueError, match=f"actuator_input = {value!r} must be true or false"):
        wants_actuator_input({"actuator_input": value})


def test_the_entry_is_off_unless_true():
    assert wants_actuator_input({}) is False
    assert wants_actuator_input({"actuator_input": None}) is False
    assert wants_actuator_input({"actuator_input": True, **LAGS}) is True


@pytest.mark.parametrize(
    "randomize",
    [None, {"sensor_noise": [0.0, 0.01]}, {"actuator_time_constant": [0.01, 0.01]}],
)
def test_the_input_needs_cars_of_several_lags(randomize):
    """With one lag the input would be a constant the normaliser divides by about 0."""
    with pytest.raises(ValueError, match="needs cars of two or more actuator lags"):
        wants_actuator_input({"actuator_input": True, "randomize": randomize})


def test_the_input_is_the_time_constant_over_its_scale_clipped():
    assert scaled(0.0) == 0.0
    assert scaled(TIME_CONSTANT_SCALE) == 1.0
    assert scaled(0.01) == pytest.approx(1 / 3)
    assert scaled(1.0) == INPUT_HIGH
    for bad in (-0.001, math.inf, math.nan):
        with pytest.raises(ValueError, match="must be finite and >= 0"):
            scaled(bad)


@pytest.mark.parametrize("lag", [0.002, 0.03])
def test_the_env_wrapper_appends_its_own_time_constant(lag):
    env = ActuatorInputObservation(QuarterCarBrakeEnv(**{**ENV, "actuator_time_constant": lag}))
    width = env.unwrapped.observation_space.shape[0]
    obs, _ = env.reset(seed=0)
    assert obs.shape == (width + 1,) and obs[-1] == np.float32(lag / TIME_CONSTANT_SCALE)
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(np.array([1.0], dtype=np.float32))
    assert obs[-1] == np.float32(lag / TIME_CONSTANT_SCALE)
    assert env.observation_space.contains(obs)


def test_each_car_of_a_grouped_env_reads_its_groups_time_constant():
    """Two lag groups: each car's input is its group's τ_a, in its terminal observation too,
    also under another wrapper; a single batched env's cars read its own."""
    groups = Randomization.from_entry(LAGS["randomize"])
    cars = randomized_batched_env(4, 0, ENV, groups)
    venv = VecActuatorInput(VecMonitor(cars))
    expected = (np.array([0.002, 0.002, 0.03, 0.03]) / TIME_CONSTANT_SCALE).astype(np.float32)
    obs = venv.reset()
    assert np.array_equal(obs[:, -1], expected)
    terminals = 0
    for _ in range(400):
        obs, _, dones, infos = venv.step(np.ones((4, 1), dtype=np.float32))
        assert np.array_equal(obs[:, -1], expected)
        for i in np.flatnonzero(dones):
            assert infos[i]["terminal_observation"][-1] == expected[i]
            terminals += 1
    assert terminals > 0
    single = VecActuatorInput(qcar_gym.make_batched_vec_env(3, seed=0, **ENV))
    assert np.array_equal(single.reset()[:, -1], np.full(3, scaled(0.002), dtype=np.float32))


#: A tiny run with the speed estimates and the input, on two lag groups.
TINY_YAML = """QuarterCarBrake-v0:
  n_timesteps: 256
  n_envs: 4
  n_steps: 64
  batch_size: 64
  normalize: {norm_obs: true, norm_reward: true}
  policy_kwargs: {net_arch: [16]}
  env_kwargs: {control_period: 0.004, observation: sensors, actuator_time_constant: 0.002}
qcar-gym:
  speed_estimate: true
  actuator_input: true
  randomize: {actuator_time_constant: [0.002, 0.03]}
"""


def test_the_training_envs_append_it_after_the_estimates(tmp_path):
    """build_envs with both options: the estimates, then each training car's group τ_a, and
    validation's nominal τ_a (the normaliser not yet moved: its raw observations)."""
    hyperparams = tmp_path / "h.yml"
    hyperparams.write_text(TINY_YAML)
    config = RunConfig.from_options(hyperparams=hyperparams, out=tmp_path / "run")
    venv, validation = build_envs(config)
    own = QuarterCarBrakeEnv(**config.env_kwargs).observation_space.shape[0]
    width = own + len(ESTIMATE_CHANNELS) + 1
    assert venv.observation_space.shape == validation.observation_space.shape == (width,)
    cars = venv.venv  # VecNormalize over VecMonitor over VecActuatorInput
    while not isinstance(cars, VecActuatorInput):
        cars = cars.venv
    taus = np.array([0.002, 0.002, 0.03, 0.03]) / TIME_CONSTANT_SCALE
    assert np.array_equal(cars.inputs, taus.astype(np.float32))
    obs = cars.reset()
    assert np.array_equal(obs[:, -1], taus.astype(np.float32))
    assert np.all((obs[:, own] > 0.0) & (obs[:, own + 1] >= 0.0))  # v̂ and λ̂ before it
    checked = validation.venv
    while not isinstance(checked, VecActuatorInput):
        checked = checked.venv
    assert checked.inputs.tolist() == [np.float32(scaled(0.002))]


def test_a_trained_run_loads_with_the_input_and_runs_on_any_lag(tmp_path):
    """train → load_policy: the policy knows it reads the input, its model the wider space,
    and it brakes an env of each lag through for_env."""
    hyperparams = tmp_path / "h.yml"
    hyperparams.write_text(TINY_YAML)
    out = tmp_path / "run"
    config = RunConfig.from_options(hyperparams=hyperparams, out=out, eval_freq=256)
    Experiment.create(config).run(progress=False)
    policy = load_policy(out)
    own = QuarterCarBrakeEnv(**policy.env_kwargs).observation_space.shape[0]
    assert policy.actuator_input and policy.told_time_constant == 0.002
    assert policy.model.observation_space.shape == (own + len(ESTIMATE_CHANNELS) + 1,)
    for lag in (0.002, 0.03):
        env = QuarterCarBrakeEnv(**{**policy.env_kwargs, "actuator_time_constant": lag})
        predictor = policy.for_env(env)
        obs, _ = env.reset(seed=0)
        action, state = predictor.predict(obs)
        obs, *_ = env.step(action)
        action, _ = predictor.predict(obs, state)
        assert env.action_space.contains(action)


def test_a_hyperparameter_file_with_a_bad_entry_is_refused(tmp_path):
    bad = tmp_path / "bad.yml"
    bad.write_text("QuarterCarBrake-v0:\n  n_timesteps: 256\nqcar-gym:\n  actuator_input: 1\n")
    with pytest.raises(HyperparameterError, match="actuator_input = 1 must be true or false"):
        load_hyperparams("ppo", bad)
    bad.write_text("QuarterCarBrake-v0:\n  n_timesteps: 256\nqcar-gym:\n  actuator_input: true\n")
    with pytest.raises(HyperparameterError, match="needs cars of two or more actuator lags"):
        load_hyperparams("ppo", bad)


def test_the_distillation_student_reads_the_input():
    """``actuator_input``: the student's observations have the input (the model's space is the
    wider one, and the fit runs on it)."""
    groups = Randomization.from_entry(LAGS["randomize"])
    cars = randomized_batched_env(2, 0, ENV, groups)
    venv = VecNormalize(VecActuatorInput(cars))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [16]}, device="cpu", seed=0)
    config = DistillationConfig(rounds=1, steps=400, envs=2, epochs=1, batch_size=128)
    records = distill(
        model,
        ENV,
        config,
        normalizer=venv,
        groups=groups.groups(),
        actuator_input=True,
        seed=0,
        progress=False,
    )
    assert records[0]["samples"] == 400
    # the normaliser saw round 0's 400 observations, from both groups' envs in equal numbers
    mean = (scaled(0.002) + scaled(0.03)) / 2
    assert venv.obs_rms.mean[-1] == pytest.approx(mean, rel=1e-3)


def _policy(tmp_path: Path) -> TrainedPolicy:
    """An untrained PPO on the actuator input, as load_policy would give it."""
    groups = Randomization.from_entry(LAGS["randomize"])
    cars = randomized_batched_env(2, 0, ENV, groups)
    venv = VecNormalize(VecActuatorInput(cars))
    venv.obs_rms.mean[:] = 0.3
    venv.obs_rms.var[:] = 0.2
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [16]}, device="cpu", seed=0)
    config = {"env_kwargs": ENV, "hyperparams": {"actuator_input": True, **LAGS}}
    return TrainedPolicy(model, venv, dict(ENV), tmp_path / "model.zip", config, 1, False, True)


def test_a_policy_is_told_the_time_constant_of_what_reaches_the_brake(tmp_path):
    """for_env tells the policy the env's τ_a, or its nominal one where a CommandLag matches a
    faster actuator to it; predict appends the input it was told before normalising."""
    policy = _policy(tmp_path)
    assert policy.told_time_constant == 0.002
    for lag, told in ((0.03, 0.03), (0.01, 0.01), (0.002, 0.002), (0.0, 0.002)):
        env = QuarterCarBrakeEnv(**{**ENV, "actuator_time_constant": lag})
        guarded = policy.for_env(env)
        assert isinstance(guarded, FailSafe)
        inner = guarded.predictor
        assert isinstance(inner, CommandLag) == (lag == 0.0)
        while not isinstance(inner, TrainedPolicy):
            inner = getattr(inner, "policy", None) or inner.predictor
        assert inner.told_time_constant == told and inner.model is policy.model
    assert policy.told_time_constant == 0.002  # told() copies
    env = QuarterCarBrakeEnv(**{**ENV, "actuator_time_constant": 0.001})  # faster, unmatched
    bare = policy.for_env(env, fail_safe=False, match_actuator=False)
    assert isinstance(bare, TrainedPolicy) and bare.told_time_constant == 0.001  # what it gets
    with pytest.raises(ValueError, match="must be finite and >= 0"):
        policy.told(-0.01)
    plain = TrainedPolicy(policy.model, None, dict(ENV), tmp_path / "m.zip", {}, 1, False, False)
    assert plain.told_time_constant is None
    with pytest.raises(ValueError, match="trained without actuator_input"):
        plain.told(0.01)
    obs, _ = QuarterCarBrakeEnv(**{**ENV, "actuator_time_constant": 0.03}).reset(seed=1)
    wide = np.append(obs, np.float32(scaled(0.03)))
    expected, _ = policy.model.predict(policy.normalizer.normalize_obs(wide), deterministic=True)
    action, _ = policy.told(0.03).predict(obs)
    assert np.array_equal(action, expected)
    assert not np.array_equal(policy.predict(obs)[0], action)  # the input reaches the actor


def test_the_run_settings_widen_the_space_by_the_input(tmp_path):
    config = {"algo": "ppo", "env_kwargs": ENV, "hyperparams": {"actuator_input": True, **LAGS}}
    settings = RunSettings.from_config(config, tmp_path / "config.json")
    plain = RunSettings.from_config({**config, "hyperparams": LAGS}, tmp_path / "config.json")
    assert settings.actuator_input and not plain.actuator_input
    assert settings.observation_space.shape[0] == plain.observation_space.shape[0] + 1
    assert settings.observation_space.high[-1] == INPUT_HIGH
    bad = {**config, "hyperparams": {"actuator_input": "yes"}}
    with pytest.raises(ValueError, match="actuator_input = 'yes' must be true or false"):
        RunSettings.from_config(bad, tmp_path / "config.json")
