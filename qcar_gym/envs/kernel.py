"""Compiled control step of the braking env, shared by the single env and the batched VecEnv.

One control period: map the command to the brake torque limit T_B^mx (optionally through the
hydraulic actuator), integrate the quarter car with the modified implicit Euler in whole 2 ms
steps, then compute observation, reward terms and episode flags. The single env calls
:func:`control_step` for its car; the batched env calls :func:`batch_control_step`, which runs
the very same function over all cars in parallel, so both give identical trajectories.

Everything a car carries between steps lives in one float64 row (slots ``C_*``); the settings
shared by all cars of an env in one config vector (slots ``K_*``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange, uint64

from qcar_gym.integrators.modified_euler import step_joint
from qcar_gym.model import layout as L
from qcar_gym.model.quarter_car import generalized_forces, state_is_plausible
from qcar_gym.model.tire import braking_slip, peak_braking_slip

# --- car row ------------------------------------------------------------------------------
C_BRAKE_LIMIT = L.N_STATES  # actual T_B^mx after the actuator [Nm]
C_COMMAND = C_BRAKE_LIMIT + 1  # last commanded T_B^mx / T_max [-]
C_TIME = C_BRAKE_LIMIT + 2  # time since brake onset [s]
C_WHEEL_ACCEL = C_BRAKE_LIMIT + 3  # mean Ω̇ over the last period [rad/s²]
C_ACCEL = C_BRAKE_LIMIT + 4  # mean chassis acceleration over the last period [m/s²]
C_SLIP = C_BRAKE_LIMIT + 5  # braking slip λ [-]
C_SLIP_TARGET = C_BRAKE_LIMIT + 6  # λ* at the current load and surface [-]
C_BRAKE_TORQUE = C_BRAKE_LIMIT + 7  # brake torque applied in the last physics step [Nm]
C_NOISE_SEED = C_BRAKE_LIMIT + 8  # seed of the sensor noise stream (integer < 2^52)
C_NOISE_COUNTER = C_BRAKE_LIMIT + 9  # draws taken from it
C_D_IDEAL = C_BRAKE_LIMIT + 10  # v0²/(2 μ_peak g) [m]
C_T_IDEAL = C_BRAKE_LIMIT + 11  # v0/(μ_peak g) [s]
C_STATUS = C_BRAKE_LIMIT + 12  # 0 ok, 1 the solution diverged
N_CAR = C_BRAKE_LIMIT + 13

# --- config vector ------------------------------------------------------------------------
K_STEP = 0  # physics step h [s]
K_SUBSTEPS = 1  # physics steps per control period
K_TORQUE_MAX = 2  # T_max [Nm]
K_ACTUATOR_TAU = 3  # actuator time constant [s], 0 = no actuator
K_ACTUATOR_RATE = 4  # actuator rate limit [Nm/s]
K_STOP_SPEED = 5  # [m/s]
K_MAX_TIME = 6  # [s]
K_W_DISTANCE = 7
K_W_SLIP = 8
K_SENSORS = 9  # 0: full observation, 1: production-ABS sensors
K_NOISE = 10  # sensor noise std in observation units
K_SPEED_SCALE = 11  # [m/s]
K_WHEEL_RADIUS = 12  # reference radius that turns Ω into a speed [m]
K_WHEEL_ACCEL_SCALE = 13  # [m/s²]
K_ACCEL_SCALE = 14  # [m/s²]
N_CONFIG = 15

# observation layout (the actuator's torque is appended when it is on)
OBS_FULL = (
    "vehicle_speed",
    "wheel_speed",
    "slip",
    "wheel_acceleration",
    "brake_command",
    "longitudinal_acceleration",
)
OBS_SENSORS = ("wheel_speed", "wheel_acceleration", "brake_command", "longitudinal_acceleration")
OBS_ACTUATOR = "brake_torque_limit"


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
    base = len(OBS_SENSORS) if config[K_SENSORS] > 0.5 else len(OBS_FULL)
    return base + (1 if config[K_ACTUATOR_TAU] > 0.0 else 0)


@njit(cache=True)
def _clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


@njit(cache=True)
def _noisy(car: np.ndarray, config: np.ndarray, value: float) -> float:
    if config[K_NOISE] <= 0.0:
        return value
    draw = counter_normal(car[C_NOISE_SEED], car[C_NOISE_COUNTER])
    car[C_NOISE_COUNTER] += 1.0
    return value + config[K_NOISE] * draw


@njit(cache=True)
def observe(car: np.ndarray, config: np.ndarray, obs: np.ndarray) -> None:
    """Write the (clipped) observation of ``car`` into ``obs`` (float32 or float64)."""
    speed_scale = config[K_SPEED_SCALE]
    wheel = car[L.X_WHEEL_SPEED] * config[K_WHEEL_RADIUS] / speed_scale
    wheel_accel = car[C_WHEEL_ACCEL] * config[K_WHEEL_RADIUS] / config[K_WHEEL_ACCEL_SCALE]
    if config[K_SENSORS] > 0.5:
        obs[0] = _clip(_noisy(car, config, wheel), -0.1, 1.1)
        obs[1] = _clip(_noisy(car, config, wheel_accel), -1.0, 1.0)
        obs[2] = car[C_COMMAND]
        accel = car[C_ACCEL] / config[K_ACCEL_SCALE]
        obs[3] = _clip(_noisy(car, config, accel), -1.0, 1.0)
        last = 4
    else:
        obs[0] = _clip(car[L.X_VEHICLE_SPEED] / speed_scale, -0.1, 1.1)
        obs[1] = _clip(wheel, -0.1, 1.1)
        obs[2] = car[C_SLIP]
        obs[3] = _clip(wheel_accel, -1.0, 1.0)
        obs[4] = car[C_COMMAND]
        obs[5] = _clip(car[C_ACCEL] / config[K_ACCEL_SCALE], -1.0, 1.0)
        last = 6
    if config[K_ACTUATOR_TAU] > 0.0:
        obs[last] = car[C_BRAKE_LIMIT] / config[K_TORQUE_MAX]


@njit(cache=True)
def _slip_and_target(params: np.ndarray, road: np.ndarray, x: np.ndarray):
    """Braking slip λ and λ* at the current load and surface (MODEL.md §4)."""
    q = np.empty(L.N_COORDINATES)
    jac = np.empty((L.N_COORDINATES, L.N_COORDINATES))
    _, fz, _, r_dyn, _, _, vx, _, mu, _ = generalized_forces(
        params, road, x, 0.0, q, jac, jac, False
    )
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
):
    """Advance one control period with the brake command ``command`` ∈ [0, 1] (of T_max).

    Returns ``(reward_distance, reward_slip, terminated, truncated)``. Rewards per period:

    * reward_distance = -w_d (Δx - (v_k² - v_{k+1}²)/(2 a*)) / d_ideal, with a* = μ_peak g:
      the distance travelled beyond what an ideal stop needs for the same loss of speed. Its
      sum over an episode is -w_d (d_stop/d_ideal - 1 + v_stop²/v0²), so the return contains
      -d_stop/d_ideal, and every period pays at once for a deceleration short of a* (the
      ideal-stop distance v²/(2 a*) acts as a potential, Ng et al. 1999);
    * reward_slip = -w_s Σ|λ - λ*| h / t_ideal over the physics steps, summing to
      -w_s (mean |λ - λ*|) t_stop/t_ideal.
    Sets ``car[C_STATUS] = 1`` and stops when the solution diverges.
    """
    h = config[K_STEP]
    substeps = int(config[K_SUBSTEPS])
    torque_max = config[K_TORQUE_MAX]
    tau = config[K_ACTUATOR_TAU]
    command = _clip(command, 0.0, 1.0)
    target = command * torque_max
    car[C_COMMAND] = command
    x = car[: L.N_STATES]
    x_new = np.empty(L.N_STATES)
    start_distance = x[L.X_CHASSIS_X]
    start_speed = x[L.X_VEHICLE_SPEED]
    start_wheel = x[L.X_WHEEL_SPEED]
    start_time = car[C_TIME]
    slip_error = 0.0
    terminated = False
    for _ in range(substeps):
        if tau > 0.0:  # first-order lag with a rate limit (MODEL.md §5) [J]
            change = (target - car[C_BRAKE_LIMIT]) * (1.0 - np.exp(-h / tau))
            limit = config[K_ACTUATOR_RATE] * h
            car[C_BRAKE_LIMIT] += _clip(change, -limit, limit)
        else:
            car[C_BRAKE_LIMIT] = target
        car[C_BRAKE_TORQUE] = step_joint(params, road, x, 0.0, car[C_BRAKE_LIMIT], h, x_new)
        if not state_is_plausible(x_new):
            car[C_STATUS] = 1.0
            return 0.0, 0.0, True, False
        x[:] = x_new
        car[C_TIME] += h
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
    truncated = (not terminated) and car[C_TIME] >= config[K_MAX_TIME] - 0.5 * h
    observe(car, config, obs)
    return reward_distance, reward_slip, terminated, truncated


@njit(cache=True)
def _car_step(i, params, roads, cars, config, commands, obs, rewards, flags) -> None:
    r_distance, r_slip, terminated, truncated = control_step(
        params[i], roads[i], cars[i], config, commands[i], obs[i]
    )
    rewards[i, 0] = r_distance
    rewards[i, 1] = r_slip
    flags[i, 0] = terminated
    flags[i, 1] = truncated


@njit(cache=True, parallel=True)
def batch_control_step(params, roads, cars, config, commands, obs, rewards, flags) -> None:
    """:func:`control_step` for every car i (rows of each array), threads over the cars.

    ``rewards[i] = (distance, slip)``; ``flags[i] = (terminated, truncated)``.
    """
    for i in prange(cars.shape[0]):
        _car_step(i, params, roads, cars, config, commands, obs, rewards, flags)


@njit(cache=True)
def batch_control_step_serial(params, roads, cars, config, commands, obs, rewards, flags) -> None:
    """:func:`batch_control_step` in one thread, for small batches (waking the thread pool
    costs more than it saves there, and competes with torch on a loaded machine)."""
    for i in range(cars.shape[0]):
        _car_step(i, params, roads, cars, config, commands, obs, rewards, flags)


#: Batches smaller than this run serially.
PARALLEL_MIN_CARS = 16
