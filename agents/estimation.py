"""Speed estimates from the production sensors, as extra inputs of a sensors-only policy.

A production ABS does not measure the vehicle speed: its ECU estimates a reference speed from
the wheel-speed sensors and the accelerometer, and reads the slip off that estimate. A policy
that sees only stacked sensor samples (64 ms) has no such memory. A hyperparameter entry asks
for the estimates with ``speed_estimate: true`` in its ``qcar-gym`` section (ignored by the RL
Zoo); the policy then sees, after the env's own channels:

======================  ==========================================  ======  ==============
channel                 quantity                                    unit    scaling
======================  ==========================================  ======  ==============
``reference_speed``     v̂, the estimated vehicle speed              m/s     v̂ / v_scale
``estimated_slip``      λ̂ = (v̂ − v̂_W)/v̂, v̂_W the filtered wheel   -       -
                        speed r_ref Ω
======================  ==========================================  ======  ==============

Both come from one :class:`agents.baselines.SpeedObserver` per car, the Kalman filter of the
rule-based ABS (predicted with the measured accelerations, corrected by the measured wheel
speed), designed for the noise of the training env's nominal ``sensor_noise`` and started at
each episode's first observation; unlike the rule-based ABS nothing re-synchronises it (that
needs the ABS's phase). :class:`SpeedEstimateObservation` adds them to a Gymnasium env,
:class:`VecSpeedEstimate` to an SB3 ``VecEnv``, and :class:`agents.policy.TrainedPolicy` to the
observations it is given, so training, distillation, validation and evaluation see the same
inputs. They are computed from the observation only: the simulator's state is never read.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from agents.baselines import SpeedObserver
from qcar_gym.envs.setup import EnvSetup
from qcar_gym.envs.spec import ObservationLayout

#: The estimate channels appended to the observation, in order, with their bounds (clipped).
ESTIMATE_CHANNELS: tuple[str, ...] = ("reference_speed", "estimated_slip")
ESTIMATE_LOW = np.array([-0.1, 0.0], dtype=np.float32)
ESTIMATE_HIGH = np.array([1.1, 1.0], dtype=np.float32)
_SPEED_BOUNDS = (float(ESTIMATE_LOW[0]), float(ESTIMATE_HIGH[0]))
_SLIP_HIGH = float(ESTIMATE_HIGH[1])  # λ̂ ≥ 0 by construction
#: The hyperparameter key (``qcar-gym`` section) that asks for the estimates.
ENTRY_KEY = "speed_estimate"


def project_flag(hyperparams: Mapping[str, Any], key: str) -> bool:
    """A yes/no key of a hyperparameter entry's ``qcar-gym`` section: ``ValueError`` unless it
    is true, false, null or absent (null and absent: false)."""
    value = hyperparams.get(key)
    if value is None:
        return False
    if not isinstance(value, bool):
        raise ValueError(f"{key} = {value!r} must be true or false")
    return value


def wants_estimates(hyperparams: Mapping[str, Any]) -> bool:
    """Whether a hyperparameter entry asks for the speed estimates; ``ValueError`` unless its
    ``speed_estimate`` is true, false, null or absent."""
    return project_flag(hyperparams, ENTRY_KEY)


def appended_space(space: gym.spaces.Box, low: Any, high: Any) -> gym.spaces.Box:
    """``space`` with channels of bounds ``low`` and ``high`` appended (float32)."""
    low = np.concatenate([space.low, np.atleast_1d(low)]).astype(np.float32)
    high = np.concatenate([space.high, np.atleast_1d(high)]).astype(np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


def widened_space(space: gym.spaces.Box) -> gym.spaces.Box:
    """``space`` with the estimate channels appended."""
    return appended_space(space, ESTIMATE_LOW, ESTIMATE_HIGH)


class SpeedEstimates:
    """The speed estimates of ``n`` cars from their raw observations of ``layout``.

    Args:
        layout: the env's observation (it needs the wheel speed and both accelerations).
        control_period: h_c [s].
        sensor_noise: the noise the filter is designed for (the env's ``sensor_noise``, a share
            of each channel's scale) [-].
        n: the number of cars.
    """

    def __init__(
        self, layout: ObservationLayout, control_period: float, sensor_noise: float, n: int
    ) -> None:
        self.layout = layout
        self.control_period = float(control_period)
        self.sensor_noise = float(sensor_noise)
        self._speed = (layout.index("wheel_speed"), layout.scale("wheel_speed"))
        self._wheel_accel = (layout.index("wheel_acceleration"), layout.scale("wheel_acceleration"))
        self._accel = (
            layout.index("longitudinal_acceleration"),
            layout.scale("longitudinal_acceleration"),
        )
        self.observers = [self._new_observer() for _ in range(n)]

    @classmethod
    def for_env_kwargs(cls, env_kwargs: Mapping[str, Any], n: int) -> SpeedEstimates:
        """For ``n`` cars of an env made with ``env_kwargs`` (its nominal noise)."""
        setup = EnvSetup.from_kwargs(**dict(env_kwargs))
        noise = float(setup.arguments["sensor_noise"])
        return cls(setup.layout, setup.control_period, noise, n)

    def copy(self, cars: Iterable[int] | None = None) -> SpeedEstimates:
        """A copy with the same filters in the same state: independent ones, or with ``cars``
        only those cars' (the others shared with this one, for a caller that moves no other
        car's filter on in the copy; starting one, ``update(..., start=True)``, replaces it)."""
        twin = copy.copy(self)
        if cars is None:
            twin.observers = [copy.copy(observer) for observer in self.observers]
        else:
            twin.observers = list(self.observers)
            for i in cars:
                twin.observers[i] = copy.copy(self.observers[i])
        return twin

    def _new_observer(self) -> SpeedObserver:
        return SpeedObserver.for_layout(self.layout, self.control_period, self.sensor_noise)

    def __len__(self) -> int:
        return len(self.observers)

    def _step(self, i: int, row: list[float], start: bool) -> tuple[float, float]:
        """Car ``i``'s scaled estimates after its raw observation ``row``, clipped."""
        if start:
            self.observers[i] = self._new_observer()
        observer = self.observers[i]
        (si, ss), (wi, ws), (ai, as_) = self._speed, self._wheel_accel, self._accel
        observer.update(row[si] * ss, row[wi] * ws, row[ai] * as_)
        slip, _ = observer.slip()
        speed = min(max(observer.vehicle / ss, _SPEED_BOUNDS[0]), _SPEED_BOUNDS[1])
        return speed, min(slip, _SLIP_HIGH)

    def update(self, i: int, obs: np.ndarray, start: bool = False) -> np.ndarray:
        """Car ``i``'s estimates (2,) float32 after its observation ``obs`` (raw, one row);
        ``start``: the first observation of an episode (the filter starts anew)."""
        return np.array(self._step(i, np.asarray(obs).tolist(), start), dtype=np.float32)

    def append(self, obs: np.ndarray, starts: Any) -> np.ndarray:
        """The raw observations (n, width) with each car's estimates appended (n, width + 2);
        ``starts[i]``: ``obs[i]`` begins an episode."""
        obs = np.asarray(obs, dtype=np.float32)
        n, width = obs.shape
        if isinstance(starts, (bool, np.bool_)):
            flags = [bool(starts)] * n
        else:
            flags = np.broadcast_to(np.asarray(starts, dtype=bool), (n,)).tolist()
        out = np.empty((n, width + len(ESTIMATE_CHANNELS)), dtype=np.float32)
        out[:, :width] = obs
        out[:, width:] = [self._step(i, row, flags[i]) for i, row in enumerate(obs.tolist())]
        return out


class SpeedEstimateObservation(gym.Wrapper):
    """A Gymnasium env whose observation has the speed estimates appended.

    ``sensor_noise`` is the filter's design noise: the *training* env's nominal
    ``sensor_noise`` (its ``env_kwargs``), whatever the noise of this env, as a policy's own
    filter does not know the car it runs on.
    """

    def __init__(self, env: gym.Env, sensor_noise: float) -> None:
        super().__init__(env)
        base = env.unwrapped
        self.estimates = SpeedEstimates(
            base.observation_layout, float(base.control_period), float(sensor_noise), 1
        )
        self.observation_space = widened_space(env.observation_space)

    def _widen(self, obs: np.ndarray, start: bool) -> np.ndarray:
        return self.estimates.append(np.asarray(obs)[None], start)[0]

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._widen(obs, True), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._widen(obs, False), reward, terminated, truncated, info


class VecSpeedEstimate(VecEnvWrapper):
    """An SB3 ``VecEnv`` whose observations have the speed estimates appended.

    A finished car's ``terminal_observation`` gets the estimates of its last step, the new
    episode's first observation those of a filter started anew.
    """

    def __init__(self, venv: VecEnv, env_kwargs: Mapping[str, Any]) -> None:
        super().__init__(venv, observation_space=widened_space(venv.observation_space))
        self.estimates = SpeedEstimates.for_env_kwargs(env_kwargs, venv.num_envs)

    def reset(self) -> np.ndarray:
        return self.estimates.append(self.venv.reset(), True)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            terminal = infos[i].get("terminal_observation")
            if terminal is not None:
                extra = self.estimates.update(int(i), np.asarray(terminal))
                infos[i]["terminal_observation"] = np.concatenate([terminal, extra])
        return self.estimates.append(obs, dones), rewards, dones, infos
