"""agents.distillation: the oracle teaches the actor; its settings and their errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

import qcar_gym
from agents.baselines import OracleSlipController
from agents.distillation import DistillationConfig, _student_actions, distill
from agents.estimation import SpeedEstimateObservation, VecSpeedEstimate
from qcar_gym.envs import QuarterCarBrakeEnv

ENV = {"control_period": 0.01, "v0": (8.0, 15.0), "surface": "random_wide"}


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _teacher_error(model, normalizer, steps=300, env_kwargs=ENV, estimates=False) -> float:
    """RMS difference of the student's and the oracle's actions along the oracle's stops; with
    ``estimates`` the student reads the speed estimates too (the oracle its snapshot)."""
    env = QuarterCarBrakeEnv(**env_kwargs)
    teacher = OracleSlipController(env)
    width = env.observation_space.shape[0]
    if estimates:
        env = SpeedEstimateObservation(env, env_kwargs["sensor_noise"])
    errors = []
    obs, _ = env.reset(seed=123)
    start = True
    for _ in range(steps):
        action, _ = teacher.predict(obs[:width], episode_start=start)
        student = _student_actions(model.policy, normalizer.normalize_obs(obs)[None])[0]
        errors.append(float((student - action)[0] ** 2))
        obs, _, terminated, truncated, _ = env.step(action)
        start = terminated or truncated
        if start:
            obs, _ = env.reset()
    return float(np.sqrt(np.mean(errors)))


def test_distillation_brings_the_actor_to_the_oracle():
    venv = VecNormalize(qcar_gym.make_batched_vec_env(2, seed=0, **ENV))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [32, 32]}, device="cpu", seed=0)
    before = _teacher_error(model, venv)
    config = DistillationConfig(rounds=2, steps=3000, envs=4, epochs=20, batch_size=256)
    records = distill(model, ENV, config, normalizer=venv, seed=1, progress=False)
    assert [r["round"] for r in records] == [0, 1]
    assert [r["teacher_share"] for r in records] == [1.0, 0.0]
    assert records[1]["samples"] == 2 * 3000
    after = _teacher_error(model, venv)
    assert after < 0.5 * before, (before, after)
    assert venv.obs_rms.count > 3000  # the normaliser saw the teacher's round


def test_distillation_with_speed_estimates_on_the_sensors():
    """``speed_estimate``: the student reads the sensors and the two estimates (the teacher the
    env's own observation), and comes closer to the oracle on them."""
    env = {**ENV, "observation": "sensors", "sensor_noise": 0.01}
    venv = VecNormalize(VecSpeedEstimate(qcar_gym.make_batched_vec_env(2, seed=0, **env), env))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [32, 32]}, device="cpu", seed=0)
    before = _teacher_error(model, venv, env_kwargs=env, estimates=True)
    config = DistillationConfig(rounds=2, steps=3000, envs=4, epochs=20, batch_size=256)
    distill(model, env, config, normalizer=venv, speed_estimate=True, seed=1, progress=False)
    after = _teacher_error(model, venv, env_kwargs=env, estimates=True)
    assert after < 0.5 * before, (before, after)


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"rounds": 0}, "rounds = 0 must be a whole number"),
        ({"steps": 1.5}, "steps = 1.5 must be a whole number"),
        ({"learning_rate": -1.0}, "learning_rate = -1.0 must be a number > 0"),
        ({"gamma": 1.5}, r"gamma = 1.5 must lie in \(0, 1\]"),
        ({"teacher": "rule_based"}, r"unknown key\(s\) \['teacher'\]"),
        ("yes", "must be a mapping"),
    ],
)
def test_bad_settings_are_refused(entry, message):
    with pytest.raises(ValueError, match=message):
        DistillationConfig.from_entry(entry)


def test_absent_or_true_settings():
    assert DistillationConfig.from_entry(None) is None
    assert DistillationConfig.from_entry(False) is None
    assert DistillationConfig.from_entry(True) == DistillationConfig()
    assert DistillationConfig.from_entry({"rounds": 2}).rounds == 2
