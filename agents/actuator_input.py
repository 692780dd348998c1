"""The actuator's time constant as an extra input of a policy.

The brake's hydraulics respond with a first-order lag of time constant τ_a (the env's
``actuator_time_constant``), a calibrated property of the car that its ECU knows: the
rule-based ABS and the slip oracle are given it at construction. A policy trained on cars of
several lags (``randomize: {actuator_time_constant: [...]}``) that is not told τ_a must infer
it from how the actuator's torque follows its commands, and early in a stop it cannot. A
hyperparameter entry asks for it with ``actuator_input: true`` in its ``qcar-gym`` section
(ignored by the RL Zoo), together with cars of two or more lags; the policy then sees, after
the env's own channels (and after the speed estimates, :mod:`agents.estimation`, when it has
them), one more:

===========================  =============================  =====  ===========================
channel                      quantity                       unit   scaling
===========================  =============================  =====  ===========================
``actuator_time_constant``   τ_a, the actuator's time       s      τ_a / TIME_CONSTANT_SCALE,
                             constant (constant in a stop)         clipped to [0, INPUT_HIGH]
===========================  =============================  =====  ===========================

:class:`ActuatorInputObservation` adds it to a Gymnasium env (the env's own τ_a),
:class:`VecActuatorInput` to an SB3 ``VecEnv`` (one τ_a per car, its group's),
and :class:`agents.policy.TrainedPolicy` to the observations it is given, from the τ_a it was
told (:meth:`agents.policy.TrainedPolicy.for_env` tells it the env's).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from agents.estimation import appended_space, project_flag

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
    ``actuator_input`` is true, false, null or absent, and, if true, unless its ``randomize``
    gives the cars two or more actuator time constants: with one the input is a constant,
    whose spread the observation normaliser would divide by (about 0), so that any other τ_a
    would reach the actor far outside anything it was trained on."""
    if not project_flag(hyperparams, ENTRY_KEY):
        return False
    randomize = hyperparams.get("randomize")
    lags = randomize.get(CHANNEL) if isinstance(randomize, Mapping) else None
    if not isinstance(lags, (list, tuple)) or len(set(lags)) < 2:
        raise ValueError(
            f"{ENTRY_KEY}: true needs cars of two or more actuator lags (randomize: "
            f"{{{CHANNEL}: [...]}}), not randomize = {randomize!r}: with one lag the input "
            "is a constant the normaliser cannot scale"
        )
    return True


def scaled(time_constant: float) -> float:
    """The input of an actuator of time constant ``time_constant`` [s] (≥ 0, finite)."""
    tau = float(time_constant)
    if not 0.0 <= tau < np.inf:
        raise ValueError(f"actuator time constant {time_constant!r} s must be finite and >= 0")
    return min(tau / TIME_CONSTANT_SCALE, INPUT_HIGH)


def widened_space(space: gym.spaces.Box) -> gym.spaces.Box:
    """``space`` with the actuator channel appended."""
    return appended_space(space, 0.0, INPUT_HIGH)


def appended(obs: np.ndarray, inputs: np.ndarray | float) -> np.ndarray:
    """Observations (..., width) with one input per row appended (..., width + 1), float32."""
    obs = np.asarray(obs, dtype=np.float32)
    column = np.broadcast_to(np.asarray(inputs, dtype=np.float32), obs.shape[:-1])[..., None]
    return np.concatenate([obs, column], axis=-1)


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
    actuator time constant appended, read once from its cars (``get_attr``: a
    :class:`~agents.experiment.randomization.GroupedVecEnv`'s cars their group's)."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv, observation_space=widened_space(venv.observation_space))
        taus = venv.get_attr("actuator_time_constant")
        self.inputs = np.array([scaled(t) for t in taus], dtype=np.float32)

    def reset(self) -> np.ndarray:
        return appended(self.venv.reset(), self.inputs)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            terminal = infos[i].get("terminal_observation")
            if terminal is not None:
                infos[i]["terminal_observation"] = appended(terminal, self.inputs[i])
        return appended(obs, self.inputs), rewards, dones, infos
