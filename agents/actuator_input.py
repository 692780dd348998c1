"""The actuator's time constant as an extra input of a policy.

The brake's hydraulics respond with a first-order lag of time constant τ_a (the env's
``actuator_time_constant``), a calibrated property of the car that its ECU knows: the
rule-based ABS and the slip oracle are given it at construction. A policy trained on cars of
several lags (``randomize: {actuator_time_constant: [...]}``) that is not told τ_a must infer
it from how the actuator's torque follows its commands, and early in a stop it cannot. A
hyperparameter entry asks for it with ``actuator_input: true`` in its ``qcar-gym`` section
(ignored by the RL Zoo); the policy then sees, after the env's own channels (and after the
speed estimates, :mod:`agents.estimation`, when it has them), one more:

===========================  =============================  =====  ===========================
channel                      quantity                       unit   scaling
===========================  =============================  =====  ===========================
``actuator_time_constant``   τ_a, the actuator's time       s      τ_a / TIME_CONSTANT_SCALE,
                             constant (constant in a stop)         clipped to [0, INPUT_HIGH]
===========================  =============================  =====  ===========================

:class:`ActuatorInputObservation` adds it to a Gymnasium env (the env's own τ_a),
:class:`VecActuatorInput` to an SB3 ``VecEnv`` (one τ_a per car, :func:`car_time_constants`),
and :class:`agents.policy.TrainedPolicy` to the observations it is given, from the τ_a it was
told (:meth:`agents.policy.TrainedPolicy.for_env` tells it the env's).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

#: The hyperparameter key (``qcar-gym`` section) that asks for the input.
ENTRY_KEY = "actuator_input"
#: The channel's name.
CHANNEL = "actuator_time_constant"
#: τ_a of input 1 [s]: the slowest actuator the env's benchmarks and robustness table use.
TIME_CONSTANT_SCALE = 0.03
#: The input's upper bound (τ_a = 2 TIME_CONSTANT_SCALE; a slower actuator reads as this).
INPUT_HIGH = 2.0


def wants_actuator_input(hyperparams: Mapping[str, Any]) -> bool:
    """Whether a hyperparameter entry asks for the actuator input; ``ValueError`` unless its
    ``actuator_input`` is true, false, null or absent."""
    value = hyperparams.get(ENTRY_KEY)
    if value is None:
        return False
    if not isinstance(value, bool):
        raise ValueError(f"{ENTRY_KEY} = {value!r} must be true or false")
    return value


def scaled(time_constant: float) -> float:
    """The input of an actuator of time constant ``time_constant`` [s] (≥ 0, finite)."""
    tau = float(time_constant)
    if not 0.0 <= tau < np.inf:
        raise ValueError(f"actuator time constant {time_constant!r} s must be finite and >= 0")
    return min(tau / TIME_CONSTANT_SCALE, INPUT_HIGH)


def widened_space(space: gym.spaces.Box) -> gym.spaces.Box:
    """``space`` with the actuator channel appended."""
    low = np.concatenate([space.low, [0.0]]).astype(np.float32)
    high = np.concatenate([space.high, [INPUT_HIGH]]).astype(np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


def appended(obs: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """Observations (..., width) with one input per row appended (..., width + 1), float32."""
    obs = np.asarray(obs, dtype=np.float32)
    column = np.broadcast_to(np.asarray(inputs, dtype=np.float32), obs.shape[:-1])[..., None]
    return np.concatenate([obs, column], axis=-1)


def car_time_constants(venv: VecEnv, env_kwargs: Mapping[str, Any]) -> np.ndarray:
    """τ_a [s] of each car of ``venv``: a :class:`~agents.experiment.randomization.
    GroupedVecEnv`'s from its groups (``env_kwargs``' where a group does not set it), any
    other's from ``env_kwargs``."""
    from agents.experiment.randomization import GroupedVecEnv

    default = float(env_kwargs.get("actuator_time_constant", 0.0))
    if isinstance(venv, GroupedVecEnv):
        taus: list[float] = []
        for env, group in zip(venv.envs, venv.groups, strict=True):
            taus += [float(group.get("actuator_time_constant", default))] * env.num_envs
        return np.array(taus)
    return np.full(venv.num_envs, default)


class ActuatorInputObservation(gym.Wrapper):
    """A Gymnasium env whose observation has its actuator's time constant appended."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.input = scaled(float(env.unwrapped.actuator_time_constant))
        self.observation_space = widened_space(env.observation_space)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return appended(obs, self.input), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return appended(obs, self.input), reward, terminated, truncated, info


class VecActuatorInput(VecEnvWrapper):
    """An SB3 ``VecEnv`` whose observations (and ``terminal_observation``\\ s) have each car's
    actuator time constant ``time_constants`` [s] appended."""

    def __init__(self, venv: VecEnv, time_constants: Sequence[float]) -> None:
        super().__init__(venv, observation_space=widened_space(venv.observation_space))
        if len(time_constants) != venv.num_envs:
            raise ValueError(
                f"{len(time_constants)} actuator time constants for {venv.num_envs} cars"
            )
        self.inputs = np.array([scaled(t) for t in time_constants], dtype=np.float32)

    def reset(self) -> np.ndarray:
        return appended(self.venv.reset(), self.inputs)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            terminal = infos[i].get("terminal_observation")
            if terminal is not None:
                infos[i]["terminal_observation"] = appended(terminal, self.inputs[i])
        return appended(obs, self.inputs), rewards, dones, infos
