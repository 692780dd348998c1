"""N braking cars of one env setup, stepped by one compiled call: the engine of the vector envs.

:class:`CarBatch` holds what N cars carry (the kernel's car rows, their parameters and roads,
their random streams, settings and episodes) and starts and steps them with the same episode
logic (:mod:`qcar_gym.envs.episode`) and the same compiled control step
(:func:`qcar_gym.envs.kernel.control_step`) as the single env, so car i seeded with s equals a
``QuarterCarBrake-v0`` env reset with seed s, bit for bit. Both vector envs are thin layers over
it: :class:`~qcar_gym.vector.vector_env.QuarterCarBrakeVectorEnv` (Gymnasium's vector API) and
:class:`~qcar_gym.vector.batched.BatchedQuarterCarVecEnv` (Stable-Baselines3's ``VecEnv``).

Cars whose episodes use the same road (the flat road, or an ISO road with the same class and
seed) share one road table (:class:`RoadTables`), so memory per car is a few KiB beyond the
roads in use.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from qcar_gym.envs import kernel as K
from qcar_gym.envs.episode import (
    Episode,
    EpisodeArrays,
    EpisodeSettings,
    draw_episode,
    episode_arrays,
)
from qcar_gym.envs.quarter_car_brake import STEP_INFO_SLOTS, episode_summary, step_info
from qcar_gym.envs.setup import EnvSetup
from qcar_gym.envs.snapshot import CarSnapshot, EpisodeView
from qcar_gym.model import layout as L

_NO_ROAD = np.zeros(0)
#: Batches smaller than this always run the serial kernel (waking threads costs more).
PARALLEL_MIN_CARS = 16
KERNELS = ("auto", "serial", "parallel")


class RoadTables:
    """Road tables shared by the cars that drive on them, reference-counted by (name, seed).

    ``tables`` is a 2-D array, one padded road per row; ``index[i]`` is car i's row. A row
    whose last car left is reused by the next new road.
    """

    def __init__(self, num_cars: int) -> None:
        self.tables = np.zeros((1, 2))
        self.index = np.zeros(num_cars, dtype=np.int64)
        self._rows: dict[tuple[str, int], int] = {}
        self._users = [0]
        self._key_of_row: list[tuple[str, int] | None] = [None]
        self._car_key: list[tuple[str, int] | None] = [None] * num_cars

    def assign(self, car: int, key: tuple[str, int], road: np.ndarray) -> None:
        """Car ``car`` now drives on ``road`` (identified by ``key``)."""
        old = self._car_key[car]
        if old is not None:
            self._release(old)
        row = self._rows.get(key)
        if row is None:
            row = self._store(key, road)
        self._users[row] += 1
        self._car_key[car] = key
        self.index[car] = row

    def _release(self, key: tuple[str, int]) -> None:
        row = self._rows[key]
        self._users[row] -= 1
        if self._users[row] == 0:
            del self._rows[key]
            self._key_of_row[row] = None

    def _store(self, key: tuple[str, int], road: np.ndarray) -> int:
        free = [r for r, k in enumerate(self._key_of_row) if k is None]
        if free:
            row = free[0]
        else:
            row = len(self._key_of_row)
            self._key_of_row.append(None)
            self._users.append(0)
        width = max(self.tables.shape[1], road.shape[0])
        if row >= self.tables.shape[0] or width > self.tables.shape[1]:
            grown = np.zeros((max(row + 1, 2 * self.tables.shape[0]), width))
            grown[: self.tables.shape[0], : self.tables.shape[1]] = self.tables
            self.tables = grown
        self.tables[row, : road.shape[0]] = road
        self.tables[row, road.shape[0] :] = 0.0
        self._rows[key] = row
        self._key_of_row[row] = key
        return row

    @property
    def rows_in_use(self) -> int:
        return len(self._rows)


class KernelChoice:
    """Serial or parallel kernel (their results are identical), chosen by measuring.

    ``"auto"`` times both kernels on interleaved steps (``TRIAL`` each, after ``WARM_UP``
    untimed ones) and keeps the faster
    for ``KEEP`` steps before measuring again, so that a loaded machine, where numba's thread
    pool slows down badly, falls back to the serial kernel; ``"serial"`` and ``"parallel"``
    fix the choice. Batches under :data:`PARALLEL_MIN_CARS` cars always run serially.
    """

    TRIAL = 8
    #: Calls of each kernel at the start of a trial that are not timed (a sleeping thread pool
    #: wakes up on the first parallel call; timing it would favour the serial kernel).
    WARM_UP = 2
    KEEP = 2000

    def __init__(self, mode: str, num_cars: int) -> None:
        if mode not in KERNELS:
            raise ValueError(f"kernel = {mode!r}; allowed: {list(KERNELS)}")
        self.mode = "serial" if num_cars < PARALLEL_MIN_CARS else mode
        self._kernels = {
            "serial": K.batch_control_step_serial,
            "parallel": K.batch_control_step,
        }
        self._times: dict[str, list[float]] = {"serial": [], "parallel": []}
        self._steps = 0
        self.current = "parallel" if self.mode == "auto" else self.mode

    def run(self, *arrays: Any) -> int:
        """Run the chosen kernel on ``arrays``; returns what it returns."""
        if self.mode != "auto":
            return self._kernels[self.mode](*arrays)
        trial = 2 * (self.WARM_UP + self.TRIAL)
        phase = self._steps % (trial + self.KEEP)
        self._steps += 1
        if phase >= trial:
            return self._kernels[self.current](*arrays)
        name = "serial" if phase % 2 == 0 else "parallel"
        start = time.perf_counter()
        result = self._kernels[name](*arrays)
        if phase >= 2 * self.WARM_UP:
            self._times[name].append(time.perf_counter() - start)
        if phase == trial - 1:
            self.current = min(self._times, key=lambda k: float(np.median(self._times[k])))
            self._times = {"serial": [], "parallel": []}
        return result


class CarBatch:
    """``num_cars`` cars of one :class:`EnvSetup`.

    Args:
        setup: the validated env arguments.
        num_cars: how many cars (a positive integer).
        kernel: ``"auto"`` (default), ``"serial"`` or ``"parallel"`` (:class:`KernelChoice`).
    """

    def __init__(self, setup: EnvSetup, num_cars: int, kernel: str = "auto") -> None:
        if isinstance(num_cars, bool) or not isinstance(num_cars, (int, np.integer)):
            raise ValueError(f"num_envs = {num_cars!r} must be a positive integer")
        if num_cars < 1:
            raise ValueError(f"num_envs = {num_cars!r} must be a positive integer")
        n = int(num_cars)
        self.setup = setup
        self.config = setup.config
        self.num_cars = n
        self.kernel = KernelChoice(kernel, n)
        self.cars = np.zeros((n, K.N_CAR))
        self.params = np.zeros((n, L.N_PARAMS))
        self.roads = RoadTables(n)
        self.obs = np.zeros((n, setup.layout.size), dtype=np.float32)
        self.rewards = np.zeros((n, 3))  # distance, slip, total
        self.flags = np.zeros((n, 2), dtype=np.bool_)
        self.commands = np.zeros(n)
        self.active = np.ones(n, dtype=np.bool_)
        # the kernel's work buffers, one per thread of numba's pool (contents irrelevant)
        self.works = np.empty((K.WORK_ROWS, K.WORK_ROW_SIZE))
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.settings: list[EpisodeSettings] = [setup.settings] * n
        self.episodes: list[Episode | None] = [None] * n
        self.arrays: list[EpisodeArrays | None] = [None] * n
        self.views: list[EpisodeView | None] = [None] * n

    # -- episodes ------------------------------------------------------------------------------
    def update_settings(self, options: list[dict[str, Any] | None]) -> None:
        """Apply per-car ``reset`` options; every car's are validated before any car changes."""
        self.settings = [
            self.setup.updated_settings(settings, car_options)
            for settings, car_options in zip(self.settings, options, strict=True)
        ]

    def seed(self, car: int, seed: int | None) -> None:
        """A new random stream for ``car``, as ``env.reset(seed=seed)`` makes one."""
        self.rngs[car], _ = seeding.np_random(seed)

    def start(self, car: int) -> None:
        """Draw ``car``'s next episode from its stream and put the car at its start."""
        rng = self.rngs[car]
        if rng is None:
            self.seed(car, None)
            rng = self.rngs[car]
        assert rng is not None
        episode = draw_episode(rng, self.settings[car])
        arrays = episode_arrays(episode, self.setup.base_params)
        self.roads.assign(car, (episode.road, episode.road_seed), arrays.road)
        self.params[car] = arrays.params
        K.start_car(
            arrays.params, self.roads.tables[self.roads.index[car]], arrays.x0, arrays.d_ideal,
            arrays.t_ideal, episode.noise_seed, self.cars[car], self.config, self.obs[car],
        )  # fmt: skip
        self.episodes[car] = episode
        # the car's road lives in the shared table only (no per-car 320 KiB array kept)
        self.arrays[car] = replace(arrays, road=_NO_ROAD)
        self.views[car] = None  # built when asked for (snapshots, rendering)

    # -- stepping ------------------------------------------------------------------------------
    def step(self) -> None:
        """One control period of every active car with ``self.commands``; fills ``obs``,
        ``rewards`` (distance, slip, total) and ``flags`` (terminated, truncated).
        ``SimulationDivergedError`` for the first car whose solution diverged."""
        K.check_work_rows(self.works)
        diverged = self.kernel.run(
            self.params, self.roads.tables, self.roads.index, self.active, self.cars,
            self.config, self.commands, self.obs, self.rewards, self.flags, self.works,
        )  # fmt: skip
        if diverged:
            first = int(np.flatnonzero(self.cars[:, K.C_STATUS] != 0.0)[0])
            raise K.divergence_error(self.cars[first], self.config)

    # -- what the layers above report ---------------------------------------------------------
    def step_info(self, car: int) -> dict[str, float]:
        """The single env's per-step info of ``car`` (rewards of its last step)."""
        return step_info(self.cars[car], self.rewards[car, 0], self.rewards[car, 1])

    def reset_info(self, car: int) -> dict[str, float]:
        """The single env's ``reset`` info of ``car`` (rewards 0)."""
        return step_info(self.cars[car], 0.0, 0.0)

    def step_info_columns(self, cars: np.ndarray, reset: bool) -> dict[str, np.ndarray]:
        """:meth:`step_info` (or :meth:`reset_info`) of ``cars`` as one float64 array per key."""
        columns = {key: self.cars[cars, slot] for key, slot in STEP_INFO_SLOTS.items()}
        rewards = np.zeros((len(cars), 2)) if reset else self.rewards[cars]
        columns["reward_distance"] = rewards[:, 0]
        columns["reward_slip"] = rewards[:, 1]
        return columns

    def summary(self, car: int) -> dict[str, float]:
        """The single env's final-info figures of ``car``'s episode."""
        episode, arrays = self.episodes[car], self.arrays[car]
        assert episode is not None and arrays is not None
        return episode_summary(self.cars[car], episode, arrays)

    def snapshot(self, car: int) -> CarSnapshot:
        """A read-only snapshot of ``car`` (for controllers and the renderer)."""
        episode, arrays = self.episodes[car], self.arrays[car]
        if episode is None or arrays is None:
            raise RuntimeError("snapshot() called before reset(); call reset() first")
        view = self.views[car]
        if view is None:
            row = self.roads.tables[self.roads.index[car]]
            road = row[: 2 + 2 * int(row[1])].copy()  # the packed road, out of the shared row
            view = EpisodeView.of(
                episode, replace(arrays, road=road), self.setup.base_params, self.setup.torque_max
            )
            self.views[car] = view
        return CarSnapshot.of(self.cars[car], view)

    def renderer(self) -> Callable[[int], np.ndarray]:
        """A function drawing car i's ``rgb_array`` frame (one renderer for all cars)."""
        from qcar_gym.envs.rendering import QuarterCarRenderer

        renderer = QuarterCarRenderer(1.0 / self.setup.control_period)
        return lambda car: renderer.render(self.snapshot(car), "rgb_array")

    @property
    def memory_bytes(self) -> int:
        """Bytes held in numpy arrays: per-car rows and the road tables in use."""
        arrays = (
            self.cars, self.params, self.obs, self.rewards, self.flags, self.commands,
            self.active, self.works,
        )  # fmt: skip
        return sum(a.nbytes for a in arrays) + self.roads.tables.nbytes + self.roads.index.nbytes
