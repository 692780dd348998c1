"""Compiled control step of the braking env, shared by the single env and the batched VecEnv.

One control period: map the command to the brake torque limit T_B^mx (optionally through the
hydraulic actuator), integrate the quarter car with the modified implicit Euler in whole 2 ms
steps, then compute observation, reward terms and episode flags. The single env calls
:func:`control_step` for its car; the batched env calls :func:`batch_control_step`, which runs
the very same function over all cars in parallel, so both give identical trajectories.

Everything a car carries between steps lives in one float64 row (slots ``C_*``); the settings
shared by all cars of an env in one config vector (slots ``K_*``), followed by the observation
layout. Both tables, and the observation channels, are defined once in :mod:`qcar_gym.envs.spec`;
the integer slots below are derived from it (numba compiles them as constants). Only the env
layer (``qcar_gym.envs``, ``qcar_gym.vector``) imports this module.
"""

from __future__ import annotations

import numpy as np
from numba import config as numba_config
from numba import get_num_threads, get_thread_id, prange, uint64

from qcar_gym.envs import spec as S
from qcar_gym.errors import SimulationDivergedError
from qcar_gym.integrators.modified_euler import JOINT_WORK_SIZE, step_joint_into
from qcar_gym.model import layout as L
from qcar_gym.model.compiled import njit, unmanaged
from qcar_gym.model.quarter_car import state_is_plausible, tire_contact
from qcar_gym.model.tire import braking_slip, peak_braking_slip

#: The integrator of every control step: the joint modified implicit Euler (``step_joint``),
#: named as :func:`qcar_gym.simulate` names it.
METHOD = "modified_euler_joint"

# --- car row: slots after the model state (qcar_gym.envs.spec.CAR_SLOTS) -----------------
C_BRAKE_LIMIT = S.CAR_INDEX["brake_torque_limit"]
C_COMMAND = S.CAR_INDEX["brake_command"]
C_TIME = S.CAR_INDEX["time"]
C_WHEEL_ACCEL = S.CAR_INDEX["wheel_acceleration"]
C_ACCEL = S.CAR_INDEX["longitudinal_acceleration"]
C_SLIP = S.CAR_INDEX["slip"]
C_SLIP_TARGET = S.CAR_INDEX["slip_target"]
C_BRAKE_TORQUE = S.CAR_INDEX["brake_torque"]
C_NOISE_SEED = S.CAR_INDEX["noise_seed"]
C_NOISE_COUNTER = S.CAR_INDEX["noise_counter"]
C_D_IDEAL = S.CAR_INDEX["d_ideal"]
C_T_IDEAL = S.CAR_INDEX["t_ideal"]
C_STATUS = S.CAR_INDEX["status"]
N_CAR = S.CAR_SIZE

# --- configuration vector (qcar_gym.envs.spec.CONFIG_SLOTS) --------------------------------
K_STEP = S.CONFIG_INDEX["physics_step"]
K_SUBSTEPS = S.CONFIG_INDEX["substeps"]
K_TORQUE_MAX = S.CONFIG_INDEX["torque_max"]
K_ACTUATOR_TAU = S.CONFIG_INDEX["actuator_time_constant"]
K_ACTUATOR_RATE = S.CONFIG_INDEX["actuator_rate_limit"]
K_STOP_SPEED = S.CONFIG_INDEX["stop_speed"]
K_MAX_TIME = S.CONFIG_INDEX["max_episode_time"]
K_W_DISTANCE = S.CONFIG_INDEX["reward_distance_weight"]
K_W_SLIP = S.CONFIG_INDEX["reward_slip_weight"]
K_PER_SECOND = S.CONFIG_INDEX["reward_per_second"]
K_NOISE = S.CONFIG_INDEX["sensor_noise"]
K_SPEED_SCALE = S.CONFIG_INDEX["speed_scale"]
K_WHEEL_RADIUS = S.CONFIG_INDEX["wheel_radius"]
K_WHEEL_ACCEL_SCALE = S.CONFIG_INDEX["wheel_acceleration_scale"]
K_ACCEL_SCALE = S.CONFIG_INDEX["acceleration_scale"]
K_OBS_SIZE = S.CONFIG_INDEX["observation_size"]
K_OBS = len(S.CONFIG_SLOTS)  # first float of the packed observation layout
OBS_WIDTH = S.OBSERVATION_SLOT_WIDTH
N_CONFIG = S.CONFIG_SIZE

# --- observation channel ids (qcar_gym.envs.spec.CHANNELS) ---------------------------------
CH_VEHICLE_SPEED = S.CHANNEL_IDS["vehicle_speed"]
CH_WHEEL_SPEED = S.CHANNEL_IDS["wheel_speed"]
CH_SLIP = S.CHANNEL_IDS["slip"]
CH_WHEEL_ACCEL = S.CHANNEL_IDS["wheel_acceleration"]
CH_COMMAND = S.CHANNEL_IDS["brake_command"]
CH_ACCEL = S.CHANNEL_IDS["longitudinal_acceleration"]
CH_BRAKE_LIMIT = S.CHANNEL_IDS["brake_torque_limit"]


@njit(cache=True)
def _splitmix64(value):
    value = (value + uint64(0x9E3779B97F4A7C15)) & uint64(0xFFFFFFFFFFFFFFFF)
    z = value
    z = ((z ^ (z >> uint64(30))) * uint64(0xBF58476D1CE4E5B9)) & uint64(0xFFFFFFFFFFFFFFFF)
    z = ((z ^ (z >> uint64(27))) * uint64(0x94D049BB133111EB)) & uint64(0xFFFFFFFFFFFFFFFF)
    return z ^ (z >> uint64(31))


@njit(cache=True)
def counter_normal(seed: float, counter: float) -> float:
    """Standard normal draw number ``counter`` of stream ``seed`` (counter-based, Box-Muller).

    Counter-based so that a car's noise depends only on its own seed and step, whether it runs
    alone or in a batch.
    """
    key = _splitmix64(uint64(seed) * uint64(0x100000001B3) + uint64(counter))
    u1 = ((key >> uint64(11)) + uint64(1)) * (1.0 / 9007199254740993.0)  # (0, 1]
    u2 = (_splitmix64(key) >> uint64(11)) * (1.0 / 9007199254740992.0)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


@njit(cache=True)
def observation_size(config: np.ndarray) -> int:
    """Length of the observation vector for ``config``."""
    return int(config[K_OBS_SIZE])


@njit(cache=True)
def _clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


@njit(cache=True)
def _channel_value(car: np.ndarray, config: np.ndarray, channel: int) -> float:
    """The scaled value of observation channel ``channel`` (an id of ``spec.CHANNELS``)."""
    if channel == CH_VEHICLE_SPEED:
        return car[L.X_VEHICLE_SPEED] / config[K_SPEED_SCALE]
    if channel == CH_WHEEL_SPEED:
        return car[L.X_WHEEL_SPEED] * config[K_WHEEL_RADIUS] / config[K_SPEED_SCALE]
    if channel == CH_SLIP:
        return car[C_SLIP]
    if channel == CH_WHEEL_ACCEL:
        return car[C_WHEEL_ACCEL] * config[K_WHEEL_RADIUS] / config[K_WHEEL_ACCEL_SCALE]
    if channel == CH_COMMAND:
        return car[C_COMMAND]
    if channel == CH_ACCEL:
        return car[C_ACCEL] / config[K_ACCEL_SCALE]
    if channel == CH_BRAKE_LIMIT:
        return car[C_BRAKE_LIMIT] / config[K_TORQUE_MAX]
    return np.nan


@njit(cache=True)
def observe(car: np.ndarray, config: np.ndarray, obs: np.ndarray) -> None:
    """Write the observation of ``car`` into ``obs`` (float32 or float64).

    Channel j is described by the layout packed into ``config`` (``spec.pack_observation``):
    its id, bounds and whether ``sensor_noise`` applies; noise is drawn in channel order, then
    the value is clipped into the bounds.
    """
    noise = config[K_NOISE]
    for j in range(int(config[K_OBS_SIZE])):
        k = K_OBS + OBS_WIDTH * j
        value = _channel_value(car, config, int(config[k]))
        if noise > 0.0 and config[k + 3] > 0.5:
            value += noise * counter_normal(car[C_NOISE_SEED], car[C_NOISE_COUNTER])
            car[C_NOISE_COUNTER] += 1.0
        obs[j] = _clip(value, config[k + 1], config[k + 2])


#: Floats of a control step's work buffer: the joint step's and x_{k+1}. The single env keeps one,
#: the batch kernels one per thread, so that a step allocates nothing.
STEP_WORK_SIZE = JOINT_WORK_SIZE + L.N_STATES
#: Row length of the batch kernels' work array: :data:`STEP_WORK_SIZE` rounded up to whole
#: 64-byte cache lines, so that two threads never write to the same line.
WORK_ROW_SIZE = -(-STEP_WORK_SIZE // 8) * 8
#: Rows of the batch kernels' work array: one per thread of numba's pool (at least numba's
#: thread count when this module is imported; the kernels check it against the threads in use).
WORK_ROWS = int(numba_config.NUMBA_NUM_THREADS)


@njit(cache=True)
def _slip_and_target(params: np.ndarray, road: np.ndarray, x: np.ndarray):
    """Braking slip λ and λ* at the current load and surface (docs/model.md §4)."""
    _, vx, _, _, fz, _, _, _, r_dyn, mu = tire_contact(params, road, x)
    slip = braking_slip(vx, x[L.X_WHEEL_SPEED], r_dyn)
    return slip, peak_braking_slip(params, max(fz, 1.0), mu)


@njit(cache=True)
def reset_car(
    params: np.ndarray,
    road: np.ndarray,
    x0: np.ndarray,
    car: np.ndarray,
    d_ideal: float,
    t_ideal: float,
    noise_seed: float,
) -> None:
    """Start a car at the state ``x0`` with no brake applied yet."""
    car[:] = 0.0
    car[: L.N_STATES] = x0
    car[C_D_IDEAL] = d_ideal
    car[C_T_IDEAL] = t_ideal
    car[C_NOISE_SEED] = noise_seed
    slip, target = _slip_and_target(params, road, car[: L.N_STATES])
    car[C_SLIP] = slip
    car[C_SLIP_TARGET] = target


@njit(cache=True)
def control_step(
    params: np.ndarray,
    road: np.ndarray,
    car: np.ndarray,
    config: np.ndarray,
    command: float,
    obs: np.ndarray,
    work: np.ndarray,
):
    """Advance one control period with the brake command ``command`` ∈ [0, 1] (of T_max);
    ``work`` is a buffer of :data:`STEP_WORK_SIZE` floats (contents irrelevant, reused).

    Returns ``(reward_distance, reward_slip, terminated, truncated)``. Rewards per period:

    * reward_distance = -w_d (Δx - (v_k² - v_{k+1}²)/(2 a*)) / d_ideal, with a* = μ_peak g:
      the distance travelled beyond what an ideal stop needs for the same loss of speed. Its
      sum over an episode is -w_d (d_stop/d_ideal - 1 + v_stop²/v0²), so the return contains
      -d_stop/d_ideal, and every period pays at once for a deceleration short of a* (the
      ideal-stop distance v²/(2 a*) acts as a potential, Ng et al. 1999);
    * reward_slip = -w_s Σ|λ - λ*| h / t_ideal over the physics steps, summing to
      -w_s (mean |λ - λ*|) t_stop/t_ideal.
    When the solution diverges it stops with ``car[C_STATUS] = 1``, the bad state in the row and
    ``car[C_TIME]`` at that state; :func:`divergence_error` turns the row into the error.
    """
    # views of these (the state, the work buffers) then cost no reference counting
    params, road, car = unmanaged(params), unmanaged(road), unmanaged(car)
    config, obs, work = unmanaged(config), unmanaged(obs), unmanaged(work)
    h = config[K_STEP]
    substeps = int(config[K_SUBSTEPS])
    torque_max = config[K_TORQUE_MAX]
    tau = config[K_ACTUATOR_TAU]
    command = _clip(command, 0.0, 1.0)
    target = command * torque_max
    car[C_COMMAND] = command
    x = car[: L.N_STATES]
    step_work = work[:JOINT_WORK_SIZE]
    k = JOINT_WORK_SIZE
    x_new = work[k : k + L.N_STATES]
    start_distance = x[L.X_CHASSIS_X]
    start_speed = x[L.X_VEHICLE_SPEED]
    start_wheel = x[L.X_WHEEL_SPEED]
    start_time = car[C_TIME]
    slip_error = 0.0
    terminated = False
    for _ in range(substeps):
        if tau > 0.0:  # first-order lag with a rate limit (docs/model.md §5) [J]
            change = (target - car[C_BRAKE_LIMIT]) * (1.0 - np.exp(-h / tau))
            limit = config[K_ACTUATOR_RATE] * h
            car[C_BRAKE_LIMIT] += _clip(change, -limit, limit)
        else:
            car[C_BRAKE_LIMIT] = target
        car[C_BRAKE_TORQUE] = step_joint_into(
            params, road, x, 0.0, car[C_BRAKE_LIMIT], h, x_new, step_work
        )
        x[:] = x_new
        car[C_TIME] += h
        if not state_is_plausible(x_new):  # the row keeps the bad state for the error
            car[C_STATUS] = 1.0
            return 0.0, 0.0, True, False
        slip, slip_target = _slip_and_target(params, road, x)
        car[C_SLIP] = slip
        car[C_SLIP_TARGET] = slip_target
        slip_error += abs(slip - slip_target) * h
        if x[L.X_VEHICLE_SPEED] < config[K_STOP_SPEED]:
            terminated = True
            break
    elapsed = car[C_TIME] - start_time
    car[C_WHEEL_ACCEL] = (x[L.X_WHEEL_SPEED] - start_wheel) / elapsed
    car[C_ACCEL] = (x[L.X_VEHICLE_SPEED] - start_speed) / elapsed
    ideal_deceleration = 2.0 * car[C_D_IDEAL] / (car[C_T_IDEAL] * car[C_T_IDEAL])  # μ_peak g
    ideal_distance = (start_speed**2 - x[L.X_VEHICLE_SPEED] ** 2) / (2.0 * ideal_deceleration)
    travelled = x[L.X_CHASSIS_X] - start_distance
    reward_distance = -config[K_W_DISTANCE] * (travelled - ideal_distance) / car[C_D_IDEAL]
    reward_slip = -config[K_W_SLIP] * slip_error / car[C_T_IDEAL]
    if config[K_PER_SECOND] != 0.0:  # reward_normalization="time": the same weight per second
        reward_distance *= car[C_T_IDEAL]
        reward_slip *= car[C_T_IDEAL]
    truncated = (not terminated) and car[C_TIME] >= config[K_MAX_TIME] - 0.5 * h
    observe(car, config, obs)
    return reward_distance, reward_slip, terminated, truncated


@njit(cache=True)
def _car_step(i, params, roads, road_index, cars, config, commands, obs, rewards, flags, work):
    r_distance, r_slip, terminated, truncated = control_step(
        params[i], roads[road_index[i]], cars[i], config, commands[i], obs[i], work
    )
    rewards[i, 0] = r_distance
    rewards[i, 1] = r_slip
    rewards[i, 2] = r_distance + r_slip
    flags[i, 0] = terminated
    flags[i, 1] = truncated
    return 1 if cars[i, C_STATUS] != 0.0 else 0


@njit(cache=True, parallel=True)
def batch_control_step(
    params, roads, road_index, active, cars, config, commands, obs, rewards, flags, works
) -> int:
    """:func:`control_step` for every active car i (rows of each array), threads over the cars.

    Car i drives on ``roads[road_index[i]]`` (cars on the same road share its row);
    ``rewards[i] = (distance, slip, their sum)``; ``flags[i] = (terminated, truncated)``.
    ``works`` holds a work buffer per thread (row t for numba's thread t, at least
    :data:`WORK_ROWS` rows), so the buffers stay in the threads' caches whatever the number of
    cars. Inactive cars are left as they are. Returns the number of
    cars whose solution diverged.
    """
    diverged = 0
    for i in prange(cars.shape[0]):
        if active[i]:
            diverged += _car_step(
                i, params, roads, road_index, cars, config, commands, obs, rewards, flags,
                works[get_thread_id()],
            )  # fmt: skip
    return diverged


@njit(cache=True)
def batch_control_step_serial(
    params, roads, road_index, active, cars, config, commands, obs, rewards, flags, works
) -> int:
    """:func:`batch_control_step` in one thread (work buffer ``works[0]``), for small batches
    or a loaded machine (waking the thread pool costs more than it saves there). The rows are
    taken of unmanaged aliases (:func:`~qcar_gym.model.compiled.unmanaged`), as the parallel
    kernel's threads receive them."""
    params, roads, road_index = unmanaged(params), unmanaged(roads), unmanaged(road_index)
    active, cars, config = unmanaged(active), unmanaged(cars), unmanaged(config)
    commands, obs, rewards = unmanaged(commands), unmanaged(obs), unmanaged(rewards)
    flags, work = unmanaged(flags), unmanaged(works)[0]
    diverged = 0
    for i in range(cars.shape[0]):
        if active[i]:
            diverged += _car_step(
                i, params, roads, road_index, cars, config, commands, obs, rewards, flags, work
            )
    return diverged


@njit(cache=True)
def linear_commands(actions: np.ndarray, out: np.ndarray) -> int:
    """``out[i] = clip((actions[i] + 1)/2, 0, 1)`` in float64 (the single env's rule, before
    the action mapping) for a 1-D batch of actions; returns the index of the first non-finite
    action (``out`` then partly written) or -1."""
    for i in range(out.shape[0]):
        value = float(actions[i])
        if not np.isfinite(value):
            return i
        out[i] = _clip(0.5 * (value + 1.0), 0.0, 1.0)
    return -1


def check_work_rows(works: np.ndarray) -> None:
    """``ValueError`` unless ``works`` has a row for each thread numba uses now (a pool larger
    than :data:`WORK_ROWS`, e.g. ``NUMBA_NUM_THREADS`` changed after numba started, would
    otherwise write past its end)."""
    if works.shape[0] < get_num_threads():
        raise ValueError(
            f"the work array has {works.shape[0]} rows for {get_num_threads()} numba threads; "
            "set NUMBA_NUM_THREADS before numba is imported, or numba.set_num_threads() lower"
        )


def divergence_error(car: np.ndarray, config: np.ndarray) -> SimulationDivergedError:
    """The error for a car row whose step diverged (``car[C_STATUS] != 0``): the method, the
    time and index of the physics step that produced the bad state, and that state."""
    h = float(config[K_STEP])
    time = float(car[C_TIME])
    return SimulationDivergedError(METHOD, time, car[: L.N_STATES], round(time / h), h)


@njit(cache=True)
def start_car(
    params: np.ndarray,
    road: np.ndarray,
    x0: np.ndarray,
    d_ideal: float,
    t_ideal: float,
    noise_seed: float,
    car: np.ndarray,
    config: np.ndarray,
    obs: np.ndarray,
) -> None:
    """:func:`reset_car`, then the first observation into ``obs``."""
    reset_car(params, road, x0, car, d_ideal, t_ideal, noise_seed)
    observe(car, config, obs)
