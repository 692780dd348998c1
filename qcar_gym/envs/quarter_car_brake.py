"""QuarterCarBrake-v0: one emergency stop of Rill's enhanced quarter car, the agent as the ABS."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from qcar_gym.envs import kernel as K
from qcar_gym.envs.episode import Episode, EpisodeArrays, draw_episode, episode_arrays
from qcar_gym.envs.setup import ARGUMENTS, DEFAULTS, PHYSICS_STEP, EnvSetup, action_to_command
from qcar_gym.envs.snapshot import CarSnapshot, EpisodeView
from qcar_gym.envs.spec import ObservationLayout
from qcar_gym.model import layout as L
from qcar_gym.model.parameters import QuarterCarParameters

__all__ = [
    "PHYSICS_STEP",
    "STEP_INFO_KEYS",
    "QuarterCarBrakeEnv",
    "episode_summary",
    "step_info",
]


class QuarterCarBrakeEnv(gym.Env):
    """Emergency braking of G. Rill's enhanced quarter car; the agent modulates the brake torque.

    ## Description
    The car rolls freely at v0 on a given surface and road, from static equilibrium, and the
    brake is demanded from t = 0. Every control period the agent sets the brake torque limit
    T_B^mx of the dry-friction brake (docs/model.md §5); the model (chassis, bushing, knuckle,
    wheel, coil spring with stops, damper top mount with dry friction, TMeasy tire) is integrated
    with Rill's modified implicit Euler in 2 ms steps. A locked wheel stops in about
    v0²/(2 μ_slide g); an ideal ABS holds the slip at the friction peak λ* and stops in
    d_ideal = v0²/(2 μ_peak g), about 25 % shorter on the base tire.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the commanded T_B^mx ∈ [0, T_max] (a = -1: brake released,
    a = +1: T_max), with u = (a + 1)/2 mapped linearly, T_B^mx = u T_max (default), or with
    ``action_mapping="log"`` as T_B^mx = ((1 + S)^u - 1)/S · T_max, S = 200, so that a step of
    the action changes the torque by a fixed fraction of itself on every surface. Values outside
    are clipped; NaN/inf or a wrong shape raise ``ValueError``. With
    ``actuator_time_constant > 0`` the command passes through a first-order lag with a rate
    limit (a hydraulic actuator).

    ## Observation Space
    ``Box(float32)``; values are clipped into the bounds (which therefore always hold).

    ``observation="full"`` (default):

    | index | observation                             | unit / scale       | bounds      | noise |
    |-------|-----------------------------------------|--------------------|-------------|-------|
    | 0     | vehicle speed v                         | v / v_scale        | [-0.1, 1.1] | yes   |
    | 1     | wheel circumferential speed r_ref Ω     | r_ref Ω / v_scale  | [-0.1, 1.1] | yes   |
    | 2     | braking slip λ = (v - r_D Ω)/v          | -                  | [0, 1]      | yes   |
    | 3     | wheel acceleration r_ref Ω̇, period mean | / 100 m/s²         | [-1, 1]     | yes   |
    | 4     | last brake command                      | T_B^mx cmd / T_max | [0, 1]      | -     |
    | 5     | body acceleration a_x, period mean      | / 19.62 m/s² (2 g) | [-1, 1]     | yes   |

    ``observation="sensors"`` gives only what a production ABS measures:

    | index | observation                             | unit / scale       | bounds      | noise |
    |-------|-----------------------------------------|--------------------|-------------|-------|
    | 0     | wheel circumferential speed r_ref Ω     | r_ref Ω / v_scale  | [-0.1, 1.1] | yes   |
    | 1     | wheel acceleration r_ref Ω̇, period mean | / 100 m/s²         | [-1, 1]     | yes   |
    | 2     | last brake command                      | T_B^mx cmd / T_max | [0, 1]      | -     |
    | 3     | body acceleration a_x, period mean      | / 19.62 m/s² (2 g) | [-1, 1]     | yes   |

    ``sensor_noise`` adds Gaussian noise of that standard deviation (in observation units) to
    the channels marked in the noise column, before clipping. With the actuator on, its current
    T_B^mx / T_max ∈ [0, 1] is appended (no noise).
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

    With ``reward_normalization="time"`` both terms are multiplied by t_ideal / (1 s): every
    second of braking then weighs the same on every surface (with the default ``"episode"``
    a second on ice, where t_ideal is ten times longer, weighs a tenth of one on dry asphalt),
    and a return is the episode one times t_ideal.

    μ_peak is that of the starting surface at the static load. Both terms are in ``info`` as
    ``reward_<name>``. An ideal stop scores about 0, a locked wheel about -2.7 (dry).

    ## Starting State
    Static equilibrium on the road (computed numerically), vehicle speed v0, wheel rolling
    freely (zero slip), brake not yet applied (T_B^mx = 0). v0, surface and road seed are drawn
    from ``self.np_random`` per episode.

    ## Episode End
    ``terminated`` when the vehicle speed drops below ``stop_speed`` (default 1 m/s);
    ``truncated`` when ``max_episode_time`` (default 60 s, enough for ice from 130 km/h with a
    locked wheel, ≈ 41 s) has passed. The final ``info`` also holds ``stopping_distance`` [m],
    ``stopping_time`` [s], ``d_ideal`` [m], ``v0`` [m/s], ``mu`` and ``mu_peak`` [-]; every
    step's ``info`` (and the reset's) holds ``slip``, ``slip_target`` [-], ``vehicle_speed``
    [m/s], ``wheel_speed`` [rad/s], ``distance`` [m], ``time`` [s], ``brake_torque`` and
    ``brake_torque_limit`` [Nm] and the reward terms ``reward_distance``, ``reward_slip``.
    No ``max_episode_steps`` is registered (the env truncates itself at ``max_episode_time``
    for any control period); wrappers that need one (``TimeAwareObservation``) get it from
    ``gymnasium.make(..., max_episode_steps=round(max_episode_time / control_period))``.

    ## Arguments
    ``gymnasium.make("QuarterCarBrake-v0", **kwargs)`` with

    * ``v0``: speed [m/s] or (low, high) range, default 40-130 km/h; above ``stop_speed``;
    * ``surface``: "dry", "wet", "snow", "ice", a number μ_n ∈ [0.05, 1.5], "random"
      (default; μ_n uniform in [0.1, 1.0]) or "random_wide" (μ_n log-uniform in [0.05, 1.5],
      every surface the env accepts, a third of the episodes ice-like);
    * ``road``: "flat", "iso_a" (default, ISO 8608 class A, a new seed per episode), "iso_b";
      ``road_seed`` fixes the seed; ``road_pool`` (default None) draws the seeds from
      range(road_pool) instead, so that the episodes of a large batch share that many road
      tables;
    * ``mu_jump``: ``{"x": metres from the start, "surface": name or μ_n}``, a change of
      surface (UN R13-H high→low and low→high tests), default None;
    * ``control_period``: a whole multiple of 0.002 s (default 0.002), at most
      ``max_episode_time``;
    * ``brake_torque_max``: T_max [Nm], default 2000; ``action_mapping``: "linear" (default)
      or "log" (see Action Space);
    * ``actuator_time_constant`` [s] (default 0 = ideal actuator) and
      ``actuator_rate_limit`` [Nm/s] (default inf);
    * ``observation``: "full" or "sensors"; ``sensor_noise``: std, default 0;
    * ``stop_speed`` [m/s] ∈ [0.05, 1], default 1; ``max_episode_time`` [s], default 60;
    * ``reward_distance_weight`` (1.0), ``reward_slip_weight`` (2.0, large enough that
      releasing a locked wheel pays at once even on ice, where spinning it up takes ~1 s);
      ``reward_normalization``: "episode" (default) or "time" (see Rewards);
    * ``params``: a :class:`QuarterCarParameters` for the car (default: docs/model.md's data);
    * ``render_mode``: None, "rgb_array" or "human".

    ``reset(options=...)`` takes ``v0``, ``surface``, ``road``, ``road_seed`` and ``mu_jump``
    for that episode and the following ones until changed again.

    ## Version History
    * v0: initial version.
    """

    #: ``render_fps`` is one frame per control period (real time): 500 at the default 2 ms; each
    #: env sets its own.
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 500}

    def __init__(
        self,
        v0: float | tuple[float, float] = DEFAULTS["v0"],
        surface: str | float = DEFAULTS["surface"],
        road: str = DEFAULTS["road"],
        road_seed: int | None = DEFAULTS["road_seed"],
        mu_jump: dict | None = DEFAULTS["mu_jump"],
        control_period: float = DEFAULTS["control_period"],
        brake_torque_max: float = DEFAULTS["brake_torque_max"],
        actuator_time_constant: float = DEFAULTS["actuator_time_constant"],
        actuator_rate_limit: float = DEFAULTS["actuator_rate_limit"],
        observation: str = DEFAULTS["observation"],
        sensor_noise: float = DEFAULTS["sensor_noise"],
        stop_speed: float = DEFAULTS["stop_speed"],
        max_episode_time: float = DEFAULTS["max_episode_time"],
        reward_distance_weight: float = DEFAULTS["reward_distance_weight"],
        reward_slip_weight: float = DEFAULTS["reward_slip_weight"],
        params: QuarterCarParameters | None = DEFAULTS["params"],
        render_mode: str | None = None,
        road_pool: int | None = DEFAULTS["road_pool"],
        action_mapping: str = DEFAULTS["action_mapping"],
        reward_normalization: str = DEFAULTS["reward_normalization"],
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r}; allowed: {self.metadata['render_modes']} or None"
            )
        arguments = dict(locals())
        self.setup = EnvSetup.from_kwargs(**{a.name: arguments[a.name] for a in ARGUMENTS})
        # videos play in real time: one frame per control period
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.setup.control_period}
        self.render_mode = render_mode
        self.settings = self.setup.settings
        self.config = self.setup.config  # the kernel's packed configuration (env layer only)
        self.action_space = self.setup.action_space()
        self.observation_space = self.setup.observation_space()
        self.car = np.zeros(K.N_CAR)  # the kernel's car row (env layer only)
        self._snapshot: CarSnapshot | None = None  # snapshot() of the car now; None: stale
        self._work = np.empty(K.STEP_WORK_SIZE)  # the kernel's work buffer
        self._obs = np.zeros(self.observation_space.shape, dtype=np.float32)
        self._arrays: EpisodeArrays | None = None
        self.episode: Episode | None = None
        self.episode_view: EpisodeView | None = None
        self._done = True
        self._renderer: Any = None

    # -- what controllers and tools may read -------------------------------------------------
    @property
    def observation_layout(self) -> ObservationLayout:
        """The observation's channels and scales (``index(name)``, ``unscale(obs, name)``)."""
        return self.setup.layout

    @property
    def observation_mode(self) -> str:
        """``"full"`` or ``"sensors"``."""
        return self.setup.layout.mode

    @property
    def base_params(self):
        """The car (:class:`~qcar_gym.model.parameters.QuarterCarParameters`)."""
        return self.setup.base_params

    @property
    def control_period(self) -> float:
        """Seconds between actions, a whole multiple of the 2 ms physics step."""
        return self.setup.control_period

    @property
    def torque_max(self) -> float:
        """T_max, the brake torque limit of action +1 [Nm]."""
        return self.setup.torque_max

    @property
    def wheel_radius(self) -> float:
        """r_ref, the dynamic tire radius at static load that turns Ω into a speed [m]."""
        return self.setup.wheel_radius

    @property
    def sensor_noise(self) -> float:
        """Noise std on the measured channels, in observation units."""
        return float(self.setup.arguments["sensor_noise"])

    @property
    def actuator_time_constant(self) -> float:
        """Lag of the hydraulic actuator [s]; 0: ideal actuator."""
        return float(self.setup.arguments["actuator_time_constant"])

    def snapshot(self) -> CarSnapshot:
        """The car now, a read-only copy (``RuntimeError`` before the first reset); the same
        object until the next ``step`` or ``reset``."""
        if self.episode_view is None:
            raise RuntimeError("snapshot() called before reset(); call env.reset() first")
        if self._snapshot is None:  # one frozen copy per instant, however often it is asked for
            self._snapshot = CarSnapshot.of(self.car, self.episode_view)
        return self._snapshot

    def __getstate__(self) -> dict[str, Any]:
        """For pickle and deepcopy: a copy builds its own snapshots (a copied one's arrays
        would come back writeable)."""
        return {**self.__dict__, "_snapshot": None}

    @property
    def state(self) -> np.ndarray:
        """The model state x (13 entries, :mod:`qcar_gym.model.layout` order), a copy."""
        return self.car[: L.N_STATES].copy()

    # -- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        settings = self.setup.updated_settings(self.settings, options)  # raises before changes
        super().reset(seed=seed)
        self.settings = settings
        speed_scale = self.setup.layout.speed_scale
        if self.settings.v0[1] > 1.1 * speed_scale:
            gym.logger.warn(
                f"v0 up to {self.settings.v0[1]:.1f} m/s exceeds 1.1 × the speed scale "
                f"{speed_scale:.1f} m/s of this env (its constructor's v0): the "
                "speed observations clip at 1.1 until the car slows down"
            )
        self.episode = draw_episode(self.np_random, self.settings)
        self._arrays = a = episode_arrays(self.episode, self.base_params)
        self.episode_view = EpisodeView.of(self.episode, a, self.base_params, self.torque_max)
        self._snapshot = None
        K.start_car(
            a.params, a.road, a.x0, a.d_ideal, a.t_ideal, self.episode.noise_seed,
            self.car, self.config, self._obs,
        )  # fmt: skip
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
        command = action_to_command(action, self.setup.action_mapping)
        a = self._arrays
        self._snapshot = None
        r_distance, r_slip, terminated, truncated = K.control_step(
            a.params, a.road, self.car, self.config, command, self._obs, self._work
        )
        if self.car[K.C_STATUS] != 0.0:
            self._done = True
            raise K.divergence_error(self.car, self.config)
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
        if self.episode_view is None:
            raise RuntimeError("render() called before reset(); call env.reset() first")
        if self._renderer is None:
            from qcar_gym.envs.rendering import QuarterCarRenderer

            self._renderer = QuarterCarRenderer(self.metadata["render_fps"])
        return self._renderer.render(self.snapshot(), self.render_mode)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers ------------------------------------------------------------------------------
    def _info(self, reward_distance: float = 0.0, reward_slip: float = 0.0) -> dict[str, Any]:
        return step_info(self.car, reward_distance, reward_slip)

    def episode_summary(self) -> dict[str, float]:
        """Stopping figures of the episode so far (the final info of an episode)."""
        assert self.episode is not None and self._arrays is not None
        return episode_summary(self.car, self.episode, self._arrays)


#: The car-row slot of each per-step info entry (the rewards follow them).
STEP_INFO_SLOTS: dict[str, int] = {
    "slip": K.C_SLIP,
    "slip_target": K.C_SLIP_TARGET,
    "vehicle_speed": L.X_VEHICLE_SPEED,
    "wheel_speed": L.X_WHEEL_SPEED,
    "distance": L.X_CHASSIS_X,
    "time": K.C_TIME,
    "brake_torque": K.C_BRAKE_TORQUE,
    "brake_torque_limit": K.C_BRAKE_LIMIT,
}
STEP_INFO_KEYS = (*STEP_INFO_SLOTS, "reward_distance", "reward_slip")


def step_info(car: np.ndarray, reward_distance: float, reward_slip: float) -> dict[str, float]:
    """The per-step ``info`` of a car row: slip, target, speeds, distance, torques, rewards."""
    info = {key: float(car[slot]) for key, slot in STEP_INFO_SLOTS.items()}
    info["reward_distance"] = float(reward_distance)
    info["reward_slip"] = float(reward_slip)
    return info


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
