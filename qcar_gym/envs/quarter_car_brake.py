"""QuarterCarBrake-v0: one emergency stop of Rill's enhanced quarter car, the agent as the ABS."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from qcar_gym.envs import kernel as K
from qcar_gym.envs.episode import (
    Episode,
    EpisodeArrays,
    EpisodeSettings,
    draw_episode,
    episode_arrays,
    parse_mu_jump,
    parse_road,
    parse_seed,
    parse_surface,
    parse_v0,
)
from qcar_gym.errors import SimulationDivergedError
from qcar_gym.grid import whole_multiple
from qcar_gym.model import layout as L
from qcar_gym.model.parameters import QuarterCarParameters
from qcar_gym.model.quarter_car import free_rolling, static_equilibrium
from qcar_gym.model.road import flat_road

#: The modified implicit Euler's step [s]; the control period is a whole multiple of it.
PHYSICS_STEP = 0.002
#: Scale of the wheel and chassis accelerations in the observation, 10 g and 2 g [m/s²].
WHEEL_ACCEL_SCALE = 100.0
ACCEL_SCALE = 2.0 * 9.81


def control_substeps(control_period: float, physics_step: float = PHYSICS_STEP) -> int:
    """Physics steps per control period; ``ValueError`` unless a whole multiple of the step."""
    if not isinstance(control_period, (int, float)) or not math.isfinite(control_period):
        raise ValueError(f"control_period = {control_period!r} s must be a finite number")
    n = whole_multiple(control_period, physics_step)
    if n is None or n < 1:
        raise ValueError(
            f"control_period = {control_period!r} s must be a whole multiple (1, 2, 3, ...) of the "
            f"{physics_step} s physics step"
        )
    return n


def _positive(name: str, value: Any, allow_zero: bool = False, allow_inf: bool = False) -> float:
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not math.isnan(value)
    if ok:
        ok = (value >= 0.0 if allow_zero else value > 0.0) and (allow_inf or math.isfinite(value))
    if not ok:
        low = "[0" if allow_zero else "(0"
        high = "inf]" if allow_inf else "inf)"
        raise ValueError(f"{name} = {value!r} is outside the allowed range {low}, {high}")
    return float(value)


class QuarterCarBrakeEnv(gym.Env):
    """Emergency braking of G. Rill's enhanced quarter car; the agent modulates the brake torque.

    ## Description
    The car rolls freely at v0 on a given surface and road, from static equilibrium, and the
    brake is demanded from t = 0. Every control period the agent sets the brake torque limit
    T_B^mx of the dry-friction brake (MODEL.md §5); the model (chassis, bushing, knuckle,
    wheel, coil spring with stops, damper top mount with dry friction, TMeasy tire) is integrated
    with Rill's modified implicit Euler in 2 ms steps. A locked wheel stops in about
    v0²/(2 μ_slide g); an ideal ABS holds the slip at the friction peak λ* and stops in
    d_ideal = v0²/(2 μ_peak g), about 25 % shorter on the base tire.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the commanded T_B^mx, mapped linearly to [0, T_max]
    (a = -1: brake released, a = +1: T_max). Values outside are clipped; NaN/inf or a wrong shape
    raise ``ValueError``. With ``actuator_time_constant > 0`` the command passes through a
    first-order lag with a rate limit (a hydraulic actuator).

    ## Observation Space
    ``Box(float32)``; values are clipped into the bounds (which therefore always hold).

    ``observation="full"`` (default):

    | index | observation                                 | unit / scale       | bounds      |
    |-------|---------------------------------------------|--------------------|-------------|
    | 0     | vehicle speed v                             | v / v_scale        | [-0.1, 1.1] |
    | 1     | wheel circumferential speed r_ref Ω         | r_ref Ω / v_scale  | [-0.1, 1.1] |
    | 2     | braking slip λ = (v - r_D Ω)/v              | -                  | [0, 1]      |
    | 3     | wheel acceleration r_ref Ω̇, period mean     | / 100 m/s²         | [-1, 1]     |
    | 4     | last brake command                          | T_B^mx cmd / T_max | [0, 1]      |
    | 5     | longitudinal body acceleration, period mean | / 19.62 m/s² (2 g) | [-1, 1]     |

    ``observation="sensors"`` gives only what a production ABS measures:

    | index | observation                          | unit / scale       | bounds      |
    |-------|--------------------------------------|--------------------|-------------|
    | 0     | wheel circumferential speed r_ref Ω  | r_ref Ω / v_scale  | [-0.1, 1.1] |
    | 1     | wheel acceleration r_ref Ω̇           | / 100 m/s²         | [-1, 1]     |
    | 2     | last brake command                   | / T_max            | [0, 1]      |
    | 3     | longitudinal acceleration of the body | / 19.62 m/s² (2 g) | [-1, 1]     |

    ``sensor_noise`` adds Gaussian noise of that standard deviation (in observation units) to
    the measured channels. With the actuator on, its current T_B^mx / T_max ∈ [0, 1] is appended.
    v_scale is the upper end of the v0 range; r_ref the dynamic tire radius at static load.

    ## Rewards
    Per control period, ``reward = reward_distance + reward_slip`` with

    * ``reward_distance = -w_d (Δx - (v_k² - v_{k+1}²)/(2 μ_peak g)) / d_ideal``: the distance
      travelled beyond what an ideal stop needs for the same loss of speed. Summed over an
      episode it is ``-w_d (d_stop/d_ideal - 1 + v_stop²/v0²)``, so the return contains
      -stopping distance / d_ideal, and each period pays at once for a deceleration short of
      μ_peak g (the ideal remaining distance v²/(2 μ_peak g) acts as a potential; without it the
      benefit of braking harder arrives only seconds later, beyond a discounted horizon);
    * ``reward_slip = -w_s Σ |λ - λ*| h / t_ideal`` over the 2 ms steps, where λ* is the slip
      at the friction peak for the current surface and wheel load (known to the simulator, not
      observed) and t_ideal = v0/(μ_peak g).

    μ_peak is that of the starting surface at the static load. Both terms are in ``info`` as
    ``reward_<name>``. An ideal stop scores about 0, a locked wheel about -2.7 (dry).

    ## Starting State
    Static equilibrium on the road (computed numerically), vehicle speed v0, wheel rolling
    freely (zero slip), brake not yet applied (T_B^mx = 0). v0, surface and road seed are drawn
    from ``self.np_random`` per episode.

    ## Episode End
    ``terminated`` when the vehicle speed drops below ``stop_speed`` (default 1 m/s);
    ``truncated`` when ``max_episode_time`` (default 60 s, enough for ice from 130 km/h with a
    locked wheel, ≈ 41 s) has passed. The final ``info`` holds ``stopping_distance`` [m],
    ``stopping_time`` [s] and ``d_ideal`` [m]; every step's ``info`` holds ``slip``,
    ``slip_target``, ``vehicle_speed`` [m/s], ``distance`` [m], ``brake_torque`` [Nm] and the
    reward terms.

    ## Arguments
    ``gymnasium.make("QuarterCarBrake-v0", **kwargs)`` with

    * ``v0``: speed [m/s] or (low, high) range, default 40-130 km/h;
    * ``surface``: "dry", "wet", "snow", "ice", a number μ_n ∈ (0, 1.5], or "random"
      (default; μ_n uniform in [0.1, 1.0]);
    * ``road``: "flat", "iso_a" (default, ISO 8608 class A, a new seed per episode), "iso_b";
      ``road_seed`` fixes the seed;
    * ``mu_jump``: ``{"x": metres from the start, "surface": name or μ_n}``, a change of
      surface (UN R13-H high→low and low→high tests), default None;
    * ``control_period``: a whole multiple of 0.002 s (default 0.002);
    * ``brake_torque_max``: T_max [Nm], default 2000;
    * ``actuator_time_constant`` [s] (default 0 = ideal actuator) and
      ``actuator_rate_limit`` [Nm/s] (default inf);
    * ``observation``: "full" or "sensors"; ``sensor_noise``: std, default 0;
    * ``stop_speed`` [m/s] ∈ (0, 1], default 1; ``max_episode_time`` [s], default 60;
    * ``reward_distance_weight`` (1.0), ``reward_slip_weight`` (2.0, large enough that
      releasing a locked wheel pays at once even on ice, where spinning it up takes ~1 s);
    * ``params``: a :class:`QuarterCarParameters` for the car (default: MODEL.md's data);
    * ``render_mode``: None, "rgb_array" or "human".

    ``reset(options=...)`` takes ``v0``, ``surface``, ``road``, ``road_seed`` and ``mu_jump``
    for that episode and the following ones until changed again.

    ## Version History
    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(
        self,
        v0: float | tuple[float, float] = EpisodeSettings.v0,
        surface: str | float = "random",
        road: str = "iso_a",
        road_seed: int | None = None,
        mu_jump: dict | None = None,
        control_period: float = PHYSICS_STEP,
        brake_torque_max: float = 2000.0,
        actuator_time_constant: float = 0.0,
        actuator_rate_limit: float = math.inf,
        observation: str = "full",
        sensor_noise: float = 0.0,
        stop_speed: float = 1.0,
        max_episode_time: float = 60.0,
        reward_distance_weight: float = 1.0,
        reward_slip_weight: float = 2.0,
        params: QuarterCarParameters | None = None,
        render_mode: str | None = None,
    ):
        if observation not in ("full", "sensors"):
            raise ValueError(f"observation = {observation!r}; allowed: ['full', 'sensors']")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r}; allowed: {self.metadata['render_modes']} or None"
            )
        if params is not None and not isinstance(params, QuarterCarParameters):
            raise ValueError(f"params = {params!r} must be a QuarterCarParameters or None")
        stop_speed = _positive("stop_speed", stop_speed)
        if stop_speed > 1.0:
            raise ValueError(f"stop_speed = {stop_speed!r} m/s is outside the allowed range (0, 1]")
        self.settings = EpisodeSettings(
            v0=parse_v0(v0),
            surface=parse_surface(surface),
            road=parse_road(road),
            road_seed=parse_seed(road_seed),
            mu_jump=parse_mu_jump(mu_jump),
        )
        self.base_params = params or QuarterCarParameters()
        self.control_period = float(control_period)
        self.render_mode = render_mode
        self.observation_mode = observation
        self.config = make_config(
            control_period=control_period,
            brake_torque_max=_positive("brake_torque_max", brake_torque_max),
            actuator_time_constant=_positive(
                "actuator_time_constant", actuator_time_constant, allow_zero=True
            ),
            actuator_rate_limit=_positive(
                "actuator_rate_limit", actuator_rate_limit, allow_inf=True
            ),
            sensors=observation == "sensors",
            sensor_noise=_positive("sensor_noise", sensor_noise, allow_zero=True),
            stop_speed=stop_speed,
            max_episode_time=_positive("max_episode_time", max_episode_time),
            reward_distance_weight=_positive(
                "reward_distance_weight", reward_distance_weight, allow_zero=True
            ),
            reward_slip_weight=_positive("reward_slip_weight", reward_slip_weight, allow_zero=True),
            speed_scale=self.settings.v0[1],
            wheel_radius=reference_wheel_radius(self.base_params),
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = observation_space(self.config)
        self.car = np.zeros(K.N_CAR)
        self._obs = np.zeros(self.observation_space.shape, dtype=np.float32)
        self._arrays = None
        self.episode = None
        self._done = True
        self._renderer = None

    # -- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.settings = self.settings.updated(options)
        if self.settings.v0[1] > 1.1 * self.config[K.K_SPEED_SCALE]:
            gym.logger.warn(
                f"v0 up to {self.settings.v0[1]:.1f} m/s exceeds 1.1 × the speed scale "
                f"{self.config[K.K_SPEED_SCALE]:.1f} m/s of this env (its constructor's v0): the "
                "speed observations clip at 1.1 until the car slows down"
            )
        self.episode = draw_episode(self.np_random, self.settings)
        self._arrays = episode_arrays(self.episode, self.base_params)
        a = self._arrays
        K.reset_car(a.params, a.road, a.x0, self.car, a.d_ideal, a.t_ideal, self.episode.noise_seed)
        K.observe(self.car, self.config, self._obs)
        self._done = False
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), self._info()

    def step(self, action):
        if self._arrays is None:
            raise RuntimeError("step() called before reset(); call env.reset() first")
        if self._done:
            raise RuntimeError(
                "step() called after the episode ended (terminated or truncated); call reset()"
            )
        command = action_to_command(action)
        a = self._arrays
        r_distance, r_slip, terminated, truncated = K.control_step(
            a.params, a.road, self.car, self.config, command, self._obs
        )
        if self.car[K.C_STATUS] != 0.0:
            self._done = True
            raise SimulationDivergedError(
                "modified_euler", self.car[K.C_TIME], self.car[: L.N_STATES], -1, PHYSICS_STEP
            )
        self._done = terminated or truncated
        info = self._info(r_distance, r_slip)
        if self._done:
            info.update(self.episode_summary())
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), float(r_distance + r_slip), terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; set render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from qcar_gym.envs.rendering import QuarterCarRenderer

            self._renderer = QuarterCarRenderer(self)
        return self._renderer.render(self.render_mode)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers ------------------------------------------------------------------------------
    def _info(self, reward_distance: float = 0.0, reward_slip: float = 0.0) -> dict[str, Any]:
        return step_info(self.car, reward_distance, reward_slip)

    def episode_summary(self) -> dict[str, float]:
        """Stopping figures of the episode so far (the final info of an episode)."""
        return episode_summary(self.car, self.episode, self._arrays)

    @property
    def state(self) -> np.ndarray:
        """The model state x (13 entries, :mod:`qcar_gym.model.layout` order), a copy."""
        return self.car[: L.N_STATES].copy()


def step_info(car: np.ndarray, reward_distance: float, reward_slip: float) -> dict[str, float]:
    """The per-step ``info`` of a car row: slip, target, speeds, distance, torques, rewards."""
    return {
        "slip": float(car[K.C_SLIP]),
        "slip_target": float(car[K.C_SLIP_TARGET]),
        "vehicle_speed": float(car[L.X_VEHICLE_SPEED]),
        "wheel_speed": float(car[L.X_WHEEL_SPEED]),
        "distance": float(car[L.X_CHASSIS_X]),
        "time": float(car[K.C_TIME]),
        "brake_torque": float(car[K.C_BRAKE_TORQUE]),
        "brake_torque_limit": float(car[K.C_BRAKE_LIMIT]),
        "reward_distance": float(reward_distance),
        "reward_slip": float(reward_slip),
    }


def episode_summary(car: np.ndarray, episode: Episode, arrays: EpisodeArrays) -> dict[str, float]:
    """Final-info figures of an episode: stopping distance [m] and time [s], d_ideal [m], ..."""
    return {
        "stopping_distance": float(car[L.X_CHASSIS_X]),
        "stopping_time": float(car[K.C_TIME]),
        "d_ideal": float(arrays.d_ideal),
        "v0": float(episode.v0),
        "mu": float(episode.mu),
        "mu_peak": float(arrays.mu_peak),
    }


def action_to_command(action) -> float:
    """Map an action in [-1, 1] to the brake command in [0, 1]; ``ValueError`` if malformed."""
    a = np.asarray(action, dtype=np.float64)
    if a.size != 1 or a.ndim > 1:
        raise ValueError(f"action {action!r} must have shape (1,) (got shape {a.shape})")
    value = float(a.reshape(-1)[0])
    if not math.isfinite(value):
        raise ValueError(f"action {action!r} is not finite; allowed: a number in [-1, 1]")
    return min(max(0.5 * (value + 1.0), 0.0), 1.0)


def reference_wheel_radius(params: QuarterCarParameters) -> float:
    """Dynamic tire radius at static load [m], the radius that turns Ω into a speed in obs."""
    from qcar_gym.model.quarter_car import generalized_forces

    packed = params.to_array()
    road = flat_road()
    x = free_rolling(packed, road, static_equilibrium(packed, road), 0.0)
    q = np.empty(L.N_COORDINATES)
    jac = np.empty((L.N_COORDINATES, L.N_COORDINATES))
    return float(generalized_forces(packed, road, x, 0.0, q, jac, jac, False)[3])


def make_config(
    *,
    control_period: float,
    brake_torque_max: float,
    actuator_time_constant: float,
    actuator_rate_limit: float,
    sensors: bool,
    sensor_noise: float,
    stop_speed: float,
    max_episode_time: float,
    reward_distance_weight: float,
    reward_slip_weight: float,
    speed_scale: float,
    wheel_radius: float,
) -> np.ndarray:
    """The kernel's config vector (slots ``K_*`` of :mod:`qcar_gym.envs.kernel`)."""
    config = np.zeros(K.N_CONFIG)
    config[K.K_STEP] = PHYSICS_STEP
    config[K.K_SUBSTEPS] = control_substeps(control_period)
    config[K.K_TORQUE_MAX] = brake_torque_max
    config[K.K_ACTUATOR_TAU] = actuator_time_constant
    config[K.K_ACTUATOR_RATE] = actuator_rate_limit
    config[K.K_STOP_SPEED] = stop_speed
    config[K.K_MAX_TIME] = max_episode_time
    config[K.K_W_DISTANCE] = reward_distance_weight
    config[K.K_W_SLIP] = reward_slip_weight
    config[K.K_SENSORS] = 1.0 if sensors else 0.0
    config[K.K_NOISE] = sensor_noise
    config[K.K_SPEED_SCALE] = speed_scale
    config[K.K_WHEEL_RADIUS] = wheel_radius
    config[K.K_WHEEL_ACCEL_SCALE] = WHEEL_ACCEL_SCALE
    config[K.K_ACCEL_SCALE] = ACCEL_SCALE
    return config


def observation_space(config: np.ndarray) -> spaces.Box:
    """The observation Box for ``config`` (bounds of the tables in the env docstring)."""
    if config[K.K_SENSORS] > 0.5:
        low, high = [-0.1, -1.0, 0.0, -1.0], [1.1, 1.0, 1.0, 1.0]
    else:
        low, high = [-0.1, -0.1, 0.0, -1.0, 0.0, -1.0], [1.1, 1.1, 1.0, 1.0, 1.0, 1.0]
    if config[K.K_ACTUATOR_TAU] > 0.0:
        low.append(0.0)
        high.append(1.0)
    return spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)
