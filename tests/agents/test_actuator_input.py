"""agents.actuator_input: the actuator's time constant as an input, alike in every wrapper."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

import qcar_gym
from agents.actuator_input import (
    INPUT_HIGH,
    TIME_CONSTANT_SCALE,
    ActuatorInputObservation,
    VecActuatorInput,
    car_time_constants,
    scaled,
    wants_actuator_input,
)
from agents.distillation import DistillationConfig, distill
from agents.experiment.randomization import Randomization, randomized_batched_env
from agents.policy import CommandLag, FailSafe, RunSettings, TrainedPolicy
from qcar_gym.envs import QuarterCarBrakeEnv

ENV = {"control_period": 0.004, "v0": (6.0, 9.0), "actuator_time_constant": 0.002}


@pytest.mark.parametrize("value", [1, "yes", 0.5])
def test_the_entry_must_be_a_bool(value):
    with pytest.raises(ValueError, match=f"actuator_input = {value!r} must be true or false"):
        wants_actuator_input({"actuator_input": value})


def test_the_entry_is_off_unless_true():
    assert wants_actuator_input({}) is False
    assert wants_actuator_input({"actuator_input": None}) is False
    assert wants_actuator_input({"actuator_input": True}) is True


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
    """Two lag groups: each car's input is its group's τ_a, in its terminal observation too;
    ``ValueError`` for a count of time constants that is not the cars'."""
    groups = Randomization.from_entry({"actuator_time_constant": [0.002, 0.03]})
    cars = randomized_batched_env(4, 0, ENV, groups)
    taus = car_time_constants(cars, ENV)
    assert taus.tolist() == [0.002, 0.002, 0.03, 0.03]
    assert (
        car_time_constants(qcar_gym.make_batched_vec_env(3, seed=0, **ENV), ENV).tolist()
        == [0.002] * 3
    )
    venv = VecActuatorInput(cars, taus)
    expected = (taus / TIME_CONSTANT_SCALE).astype(np.float32)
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
    with pytest.raises(ValueError, match="3 actuator time constants for 4 cars"):
        VecActuatorInput(cars, taus[:3])


def test_the_distillation_student_reads_the_input():
    """``actuator_input``: the student's observations have the input (the model's space is the
    wider one, and the fit runs on it)."""
    groups = Randomization.from_entry({"actuator_time_constant": [0.002, 0.03]})
    cars = randomized_batched_env(2, 0, ENV, groups)
    venv = VecNormalize(VecActuatorInput(cars, car_time_constants(cars, ENV)))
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
    inputs = venv.obs_rms.mean[-1]  # the normaliser saw both groups' inputs
    assert scaled(0.002) < inputs < scaled(0.03)


def _policy(tmp_path: Path) -> TrainedPolicy:
    """An untrained PPO on the actuator input, as load_policy would give it."""
    groups = Randomization.from_entry({"actuator_time_constant": [0.002, 0.03]})
    cars = randomized_batched_env(2, 0, ENV, groups)
    venv = VecNormalize(VecActuatorInput(cars, car_time_constants(cars, ENV)))
    venv.obs_rms.mean[:] = 0.3
    venv.obs_rms.var[:] = 0.2
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [16]}, device="cpu", seed=0)
    config = {"env_kwargs": ENV, "hyperparams": {"actuator_input": True}}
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
    obs, _ = QuarterCarBrakeEnv(**{**ENV, "actuator_time_constant": 0.03}).reset(seed=1)
    wide = np.append(obs, np.float32(scaled(0.03)))
    expected, _ = policy.model.predict(policy.normalizer.normalize_obs(wide), deterministic=True)
    action, _ = policy.told(0.03).predict(obs)
    assert np.array_equal(action, expected)
    assert not np.array_equal(policy.predict(obs)[0], action)  # the input reaches the actor


def test_the_run_settings_widen_the_space_by_the_input(tmp_path):
    config = {"algo": "ppo", "env_kwargs": ENV, "hyperparams": {"actuator_input": True}}
    settings = RunSettings.from_config(config, tmp_path / "config.json")
    plain = RunSettings.from_config({**config, "hyperparams": {}}, tmp_path / "config.json")
    assert settings.actuator_input and not plain.actuator_input
    assert settings.observation_space.shape[0] == plain.observation_space.shape[0] + 1
    assert settings.observation_space.high[-1] == INPUT_HIGH
    bad = {**config, "hyperparams": {"actuator_input": "yes"}}
    with pytest.raises(ValueError, match="actuator_input = 'yes' must be true or false"):
        RunSettings.from_config(bad, tmp_path / "config.json")
