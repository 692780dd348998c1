"""``QuarterCarBrake-v0`` in Gymnasium's native vector API: N cars in one compiled call.

``gymnasium.make_vec("QuarterCarBrake-v0", num_envs=N, vectorization_mode="vector_entry_point",
**env_kwargs)`` builds a :class:`QuarterCarBrakeVectorEnv`. With the default next-step
autoreset it returns what ``vectorization_mode="sync"`` returns over N single envs, to the bit
(observations, rewards, flags and the info arrays with their ``_key`` masks), at a fraction of
the cost: the cars are stepped by one numba kernel.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from qcar_gym.envs.setup import EnvSetup, actions_to_commands
from qcar_gym.vector.cars import CarBatch

_NO_CARS = np.zeros(0, dtype=np.intp)

#: Keys of the final info of an episode (beyond the per-step info, ``STEP_INFO_KEYS``).
SUMMARY_KEYS = ("stopping_distance", "stopping_time", "d_ideal", "v0", "mu", "mu_peak")


class QuarterCarBrakeVectorEnv(VectorEnv):
    """``num_envs`` braking cars as one ``gymnasium.vector.VectorEnv``.

    Args:
        num_envs: number of cars.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default, as Gymnasium's own vector envs:
            the step after an episode's end resets that car, with reward 0) or
            ``AutoresetMode.SAME_STEP`` (the finished car is reset in the same step; its last
            observation and info are in ``info["final_obs"]`` / ``info["final_info"]``).
        render_mode: None or ``"rgb_array"`` (``render()`` returns one frame per car).
        kernel: ``"auto"``, ``"serial"`` or ``"parallel"`` (see
            :class:`~qcar_gym.vector.cars.KernelChoice`).
        step_infos: False leaves the per-step info out (only final infos, in same-step mode),
            for speed.
        **env_kwargs: the arguments of ``QuarterCarBrake-v0``.

    ``reset(seed=s)`` seeds car i with s + i (a list gives one seed per car); ``options`` apply
    to every car, ``options["reset_mask"]`` resets only the masked cars.
    """

    def __init__(
        self,
        num_envs: int,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        kernel: str = "auto",
        step_infos: bool = True,
        **env_kwargs: Any,
    ) -> None:
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode = DISABLED is not supported; use NEXT_STEP/SAME_STEP")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode = {render_mode!r}; allowed: [None, 'rgb_array']")
        self.setup = EnvSetup.from_kwargs(**env_kwargs)
        self.batch = CarBatch(self.setup, num_envs, kernel=kernel)
        self.num_envs = self.batch.num_cars
        self.autoreset_mode = mode
        self.render_mode = render_mode
        self.step_infos = bool(step_infos)
        self.metadata = {
            "render_modes": ["rgb_array"],
            "render_fps": 1.0 / self.setup.control_period,
            "autoreset_mode": mode,
        }
        self.single_observation_space = self.setup.observation_space()
        self.single_action_space = self.setup.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._autoreset_pending = False  # whether any car waits for its next-step reset
        self._all_cars = np.arange(self.num_envs)
        #: Same-step mode: car → its final info (the rows of ``info["final_info"]``) of the
        #: cars that ended in the last step, for the SB3 adapter.
        self.final_rows: dict[int, dict[str, float]] = {}
        self._draw = None

    # -- Gymnasium vector API ------------------------------------------------------------------
    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        n = self.num_envs
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(n, dtype=np.bool_)))
        if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
            raise ValueError(
                f"options['reset_mask'] must be a bool array of shape ({n},) with a True"
            )
        cars = np.flatnonzero(mask)
        self.reset_cars(cars, self._seeds(seed), [options if m else None for m in mask])
        return self.batch.obs.copy(), self._infos(cars, reset=True)

    def reset_cars(
        self, cars: np.ndarray, seeds: list[int | None], options: list[dict[str, Any] | None]
    ) -> None:
        """Start a new episode of each car in ``cars``: car i reseeded with ``seeds[i]`` unless
        it is None (and the car already has a stream), ``options[i]`` its reset options (every
        car's validated before any car changes)."""
        self.batch.update_settings(options)
        for i in cars:
            if seeds[i] is not None or self.batch.rngs[i] is None:
                self.batch.seed(i, seeds[i])
            self.batch.start(i)
        self._autoreset[cars] = False
        self._autoreset_pending = bool(self._autoreset.any())

    def step(self, actions: Any):
        batch = self.batch
        actions_to_commands(actions, self.num_envs, batch.commands, self.setup.action_mapping)
        # next-step mode: the cars that ended last step start anew instead of stepping
        restart = np.flatnonzero(self._autoreset) if self._autoreset_pending else _NO_CARS
        batch.active[:] = True
        batch.active[restart] = False
        batch.step()
        rewards = batch.rewards[:, 2].copy()
        terminated = batch.flags[:, 0].copy()
        truncated = batch.flags[:, 1].copy()
        for i in restart:
            batch.start(i)
        rewards[restart] = 0.0
        terminated[restart] = truncated[restart] = False
        ended = terminated | truncated
        done = np.flatnonzero(ended)
        stepped = np.flatnonzero(batch.active) if restart.size else self._all_cars
        infos = self._infos(stepped, reset=False, done=done)
        if restart.size:
            infos = self._merge(infos, self._infos(restart, reset=True))
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            infos = self._restart_same_step(done, infos)
        else:
            self._autoreset[:] = ended
            self._autoreset_pending = bool(done.size)
        return batch.obs.copy(), rewards, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            return None
        if self._draw is None:
            self._draw = self.batch.renderer()
        return tuple(self._draw(i) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        self._draw = None

    # -- helpers --------------------------------------------------------------------------------
    def _seeds(self, seed: int | list[int | None] | None) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)):
            return [int(seed) + i for i in range(n)]
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"{len(seeds)} seeds given for num_envs = {n}; give one per car")
        return seeds

    def _infos(self, cars: np.ndarray, reset: bool, done: np.ndarray | None = None) -> dict:
        """Info arrays with ``_key`` masks, as Gymnasium's vector envs merge single infos."""
        infos: dict[str, Any] = {}
        if self.step_infos or reset:
            for key, values in self.batch.step_info_columns(cars, reset).items():
                self._put(infos, key, cars, values)
        if done is not None and done.size and self.autoreset_mode == AutoresetMode.NEXT_STEP:
            summaries = [self.batch.summary(i) for i in done]
            for key in SUMMARY_KEYS:
                self._put(infos, key, done, [s[key] for s in summaries])
        return infos

    def _put(self, infos: dict, key: str, cars: np.ndarray, values: Any) -> None:
        if not len(cars):
            return
        array = infos.get(key)
        if array is None:
            array = infos[key] = np.zeros(self.num_envs, dtype=float)
            infos[f"_{key}"] = np.zeros(self.num_envs, dtype=np.bool_)
        array[cars] = values
        infos[f"_{key}"][cars] = True

    @staticmethod
    def _merge(first: dict, second: dict) -> dict:
        for key, value in second.items():
            if key in first and not key.startswith("_"):
                mask = second[f"_{key}"]
                first[key][mask] = value[mask]
                first[f"_{key}"] |= mask
            elif key not in first:
                first[key] = value
        return first

    def _restart_same_step(self, done: np.ndarray, infos: dict) -> dict:
        """Same-step mode: the finished cars' last observation and info, then their reset."""
        if not done.size:
            self.final_rows = {}
            return infos
        final_obs = np.full(self.num_envs, None, dtype=object)
        rows = []
        for i in done:
            final_obs[i] = self.batch.obs[i].copy()
            rows.append({**self.batch.step_info(i), **self.batch.summary(i)})
            self.batch.start(i)
        final_info: dict[str, Any] = {}
        for key in rows[0]:
            self._put(final_info, key, done, [row[key] for row in rows])
        self.final_rows = dict(zip(done.tolist(), rows, strict=True))
        if self.step_infos:  # the restarted cars report their reset info, as in sync
            infos = self._merge(infos, self._infos(done, reset=True))
        mask = np.zeros(self.num_envs, dtype=np.bool_)
        mask[done] = True
        infos.update(final_obs=final_obs, _final_obs=mask, final_info=final_info)
        infos["_final_info"] = mask.copy()
        return infos
