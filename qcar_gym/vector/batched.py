"""An SB3 ``VecEnv`` of N quarter cars stepped by one compiled kernel.

A thin adapter over :class:`~qcar_gym.vector.vector_env.QuarterCarBrakeVectorEnv` in same-step
autoreset mode: car i behaves exactly like a ``QuarterCarBrake-v0`` env reset with seed
``seed + i`` (SB3's ``make_vec_env`` convention), with SB3's auto-reset and
``terminal_observation`` in the info of a finished car.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from qcar_gym.envs.quarter_car_brake import STEP_INFO_KEYS
from qcar_gym.vector.vector_env import QuarterCarBrakeVectorEnv


class BatchedQuarterCarVecEnv(VecEnv):
    """``num_envs`` braking cars in one VecEnv; keyword arguments as ``QuarterCarBrake-v0``.

    ``step_info=False`` (default) leaves the per-step infos empty except at an episode's end
    (``terminal_observation``, ``TimeLimit.truncated``, ``terminated`` and the single env's
    final info), which keeps training fast; ``step_info=True`` gives every step the single
    env's info. ``render_mode="rgb_array"`` makes ``get_images()`` return one frame per car;
    ``kernel`` is ``"auto"``, ``"serial"`` or ``"parallel"``.
    """

    def __init__(
        self,
        num_envs: int,
        seed: int | None = None,
        step_info: bool = False,
        render_mode: str | None = None,
        kernel: str = "auto",
        **env_kwargs: Any,
    ):
        if render_mode == "human":
            raise ValueError("render_mode='human' is not supported by the batched env")
        self.vector = QuarterCarBrakeVectorEnv(
            num_envs,
            autoreset_mode=AutoresetMode.SAME_STEP,
            render_mode=render_mode,
            kernel=kernel,
            step_infos=step_info,
            **env_kwargs,
        )
        self.setup = self.vector.setup
        self.config = self.setup.config
        self.step_info = bool(step_info)
        self._actions: np.ndarray | None = None
        self._started = False
        super().__init__(
            self.vector.num_envs, self.setup.observation_space(), self.setup.action_space()
        )
        if seed is not None:
            self.seed(seed)

    @property
    def cars(self) -> np.ndarray:
        """The kernel's car rows (env layer only)."""
        return self.vector.batch.cars

    # -- SB3 VecEnv API -------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        batch = self.vector.batch
        cars = np.arange(self.num_envs)
        self.vector.reset_cars(cars, list(self._seeds), [o or None for o in self._options])
        for i in cars:
            self.reset_infos[i] = batch.reset_info(i)
        self._reset_seeds()
        self._reset_options()
        self._started = True
        return batch.obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        if not self._started:
            raise RuntimeError("step() called before reset(); call reset() first")
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.vector.step(self._actions)
        dones = terminated | truncated
        if self.step_info:
            rows = [
                {key: float(infos[key][i]) for key in STEP_INFO_KEYS} for i in range(self.num_envs)
            ]
        else:
            rows = [{} for _ in range(self.num_envs)]
        final = self.vector.final_rows
        for i in np.flatnonzero(dones):
            info = rows[i]
            info.update(final[int(i)])
            info["terminal_observation"] = infos["final_obs"][i]
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            info["terminated"] = bool(terminated[i])
            self.reset_infos[i] = {}
        return obs, rewards.astype(np.float32), dones, rows

    def close(self) -> None:
        self.vector.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.vector.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    # -- VecEnv plumbing ------------------------------------------------------------------------
    def _indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """Attributes of the env configuration (the same for every car): ``setup`` and its
        fields, the spaces, ``render_mode``, ``metadata`` and the constructor arguments."""
        value = self._shared_attribute(attr_name)
        return [value for _ in self._indices(indices)]

    def _shared_attribute(self, name: str) -> Any:
        setup = self.setup
        known = {
            "setup": setup,
            "settings": setup.settings,
            "base_params": setup.base_params,
            "control_period": setup.control_period,
            "observation_layout": setup.layout,
            "observation_mode": setup.layout.mode,
            "torque_max": setup.torque_max,
            "wheel_radius": setup.wheel_radius,
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "render_mode": self.vector.render_mode,
            "metadata": self.vector.metadata,
        }
        if name in known:
            return known[name]
        if name in setup.arguments:
            return setup.arguments[name]
        raise AttributeError(f"the batched env has no attribute {name!r}; known: {sorted(known)}")

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(
            f"set_attr({attr_name!r}) is not supported: the cars share one compiled config; "
            "create a new batched env with other arguments instead"
        )

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        raise AttributeError(
            f"env_method({method_name!r}) is not supported by the batched env (no per-car "
            "Python env exists); use reset() / step() or single envs"
        )

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]
