"""The constructor arguments of ``QuarterCarBrake-v0``, written once, and the setup they give.

:data:`ARGUMENTS` is the table of every keyword argument (name, default, what it is); the env
docstring's Arguments section is checked against it by a test. :meth:`EnvSetup.from_kwargs`
validates a set of arguments (each error a ``ValueError`` naming the value and what is allowed)
and derives everything both envs need: the episode settings, the car, the observation layout,
the packed kernel configuration and the spaces. The single env
(:class:`~qcar_gym.envs.quarter_car_brake.QuarterCarBrakeEnv`) and the batched env
(:class:`~qcar_gym.vector.batched.BatchedQuarterCarVecEnv`) are both built from an
``EnvSetup``, neither from the other.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, overload

import numpy as np

from qcar_gym.envs.episode import (
    DEFAULT_V0_RANGE,
    RESET_OPTIONS,
    EpisodeSettings,
    check_v0,
    parse_road_pool,
)
from qcar_gym.envs.kernel import linear_commands
from qcar_gym.envs.spec import ACCEL_SCALE, WHEEL_ACCEL_SCALE, ObservationLayout, pack_config
from qcar_gym.grid import steps_in
from qcar_gym.model import layout as L
from qcar_gym.model.parameters import QuarterCarParameters
from qcar_gym.model.quarter_car import free_rolling, generalized_forces, static_equilibrium
from qcar_gym.model.road import flat_road

#: The modified implicit Euler's step [s]; the control period is a whole multiple of it.
PHYSICS_STEP = 0.002


@dataclass(frozen=True)
class Argument:
    """One keyword argument of the env: its name, default and a line of documentation."""

    name: str
    default: Any
    doc: str


#: Every keyword argument of ``QuarterCarBrake-v0`` except ``render_mode``, in the order of the
#: env's signature (``render_mode`` comes after ``params``; a test keeps the two in step).
ARGUMENTS: tuple[Argument, ...] = (
    Argument("v0", DEFAULT_V0_RANGE, "speed [m/s] or (low, high) range"),
    Argument("surface", "random", "'dry', 'wet', 'snow', 'ice', μ_n or 'random'"),
    Argument("road", "iso_a", "'flat', 'iso_a' or 'iso_b'"),
    Argument("road_seed", None, "seed of the ISO road; None: a new one per episode"),
    Argument("mu_jump", None, "{'x': m from the start, 'surface': name or μ_n} or None"),
    Argument("control_period", PHYSICS_STEP, "a whole multiple of the 0.002 s physics step [s]"),
    Argument("brake_torque_max", 2000.0, "T_max, the torque of action +1 [Nm]"),
    Argument("actuator_time_constant", 0.0, "first-order actuator lag [s]; 0: ideal actuator"),
    Argument("actuator_rate_limit", math.inf, "actuator rate limit [Nm/s]"),
    Argument("observation", "full", "'full' or 'sensors'"),
    Argument("sensor_noise", 0.0, "noise std in observation units on the measured channels"),
    Argument("stop_speed", 1.0, "termination speed [m/s], in [0.05, 1]"),
    Argument("max_episode_time", 60.0, "truncation time [s]"),
    Argument("reward_distance_weight", 1.0, "w_d of the distance reward"),
    Argument("reward_slip_weight", 2.0, "w_s of the slip reward"),
    Argument("params", None, "a QuarterCarParameters; None: the default car"),
    Argument("road_pool", None, "None, or draw ISO road seeds from range(road_pool)"),
    Argument("action_mapping", "linear", "'linear' or 'log': the brake torque of an action"),
    Argument("reward_normalization", "episode", "'episode' or 'time': the scale of the rewards"),
)
DEFAULTS: dict[str, Any] = {a.name: a.default for a in ARGUMENTS}


def _number(
    name: str,
    value: Any,
    low: float,
    high: float,
    *,
    low_open: bool,
    high_open: bool,
    unit: str = "",
) -> float:
    """``value`` as a float in the interval; ``ValueError`` naming it and the interval."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if ok:
        # a float32 0.01 means 0.01: its shortest decimal form, not 0.009999999776
        value = float(str(value)) if isinstance(value, np.floating) else float(value)
        ok = not math.isnan(value)
        ok = ok and (value > low if low_open else value >= low)
        ok = ok and (value < high if high_open else value <= high)
    if not ok:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        shown = f"{value!r} {unit}" if unit else repr(value)
        raise ValueError(f"{name} = {shown} is outside the allowed range {interval}")
    return float(value)


def _positive(name: str, value: Any) -> float:
    return _number(name, value, 0.0, math.inf, low_open=True, high_open=True)


def _non_negative(name: str, value: Any) -> float:
    return _number(name, value, 0.0, math.inf, low_open=False, high_open=True)


def _stop_speed(name: str, value: Any) -> float:
    """In [0.05, 1] m/s: below, the slip and ideal-stop terms divide by near-zero speeds."""
    return _number(name, value, 0.05, 1.0, low_open=False, high_open=False, unit="m/s")


def _observation(name: str, value: Any) -> str:
    ObservationLayout(mode=value, actuator=False, speed_scale=1.0)  # raises for a bad mode
    return str(value)


#: The span of the ``"log"`` action mapping: T(+1) / T(0) - 1 ... see :func:`command_of`.
LOG_MAPPING_SPAN = 200.0
#: How an action a ∈ [-1, 1] becomes the brake command T_B^mx / T_max ∈ [0, 1].
ACTION_MAPPINGS = ("linear", "log")


#: How the reward terms are scaled: per episode (returns O(1) on every surface) or per time.
REWARD_NORMALIZATIONS = ("episode", "time")


def _reward_normalization(name: str, value: Any) -> str:
    if not isinstance(value, str) or value not in REWARD_NORMALIZATIONS:
        raise ValueError(f"{name} = {value!r}; allowed: {list(REWARD_NORMALIZATIONS)}")
    return value


def _action_mapping(name: str, value: Any) -> str:
    if not isinstance(value, str) or value not in ACTION_MAPPINGS:
        raise ValueError(f"{name} = {value!r}; allowed: {list(ACTION_MAPPINGS)}")
    return value


def _params(name: str, value: Any) -> QuarterCarParameters:
    if value is None:
        return QuarterCarParameters()
    if not isinstance(value, QuarterCarParameters):
        raise ValueError(f"{name} = {value!r} must be a QuarterCarParameters or None")
    return value


#: Validators of the non-episode arguments (the episode ones go through EpisodeSettings).
_VALIDATORS: dict[str, Callable[[str, Any], Any]] = {
    "control_period": _positive,  # and a whole multiple of h, below
    "brake_torque_max": _positive,
    "actuator_time_constant": _non_negative,
    "actuator_rate_limit": lambda n, v: _number(
        n, v, 0.0, math.inf, low_open=True, high_open=False
    ),
    "observation": _observation,
    "sensor_noise": _non_negative,
    "stop_speed": _stop_speed,
    "max_episode_time": _positive,
    "reward_distance_weight": _non_negative,
    "reward_slip_weight": _non_negative,
    "params": _params,
    "action_mapping": _action_mapping,
    "reward_normalization": _reward_normalization,
}
assert set(_VALIDATORS) | set(RESET_OPTIONS) | {"road_pool"} == set(DEFAULTS)


@lru_cache(maxsize=8)
def reference_wheel_radius(params: QuarterCarParameters) -> float:
    """Dynamic tire radius at static load [m], the radius that turns Ω into a speed in obs."""
    packed = params.to_array()
    road = flat_road()
    x = free_rolling(packed, road, static_equilibrium(packed, road), 0.0)
    q = np.empty(L.N_COORDINATES)
    jac = np.empty((L.N_COORDINATES, L.N_COORDINATES))
    return float(generalized_forces(packed, road, x, 0.0, q, jac, jac, False)[3])


@dataclass(frozen=True)
class EnvSetup:
    """Validated env arguments and everything derived from them.

    Attributes:
        arguments: every argument of :data:`ARGUMENTS`, validated (numbers as floats).
        settings: what episodes are drawn from (overridable per ``reset``).
        base_params: the car. control_period [s]; substeps: physics steps per period.
        wheel_radius: r_ref [m]. layout: the observation channels and scales.
        config: the kernel's packed configuration vector (env layer only).
    """

    arguments: dict[str, Any]
    settings: EpisodeSettings
    base_params: QuarterCarParameters
    control_period: float
    substeps: int
    wheel_radius: float
    layout: ObservationLayout
    config: np.ndarray

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> EnvSetup:
        """Validate ``kwargs`` (names of :data:`ARGUMENTS`; the others take their defaults)."""
        unknown = sorted(set(kwargs) - set(DEFAULTS))
        if unknown:
            raise TypeError(
                f"unknown QuarterCarBrake-v0 argument(s) {unknown}; allowed: {list(DEFAULTS)}"
            )
        values = {**DEFAULTS, **kwargs}
        settings = EpisodeSettings(road_pool=parse_road_pool(values["road_pool"]))
        settings = settings.updated({k: values[k] for k in RESET_OPTIONS})
        args = {k: f(k, values[k]) for k, f in _VALIDATORS.items()}
        args.update({k: getattr(settings, k) for k in RESET_OPTIONS})
        args["mu_jump"] = values["mu_jump"]
        args["road_pool"] = settings.road_pool
        params = args["params"]
        check_v0(settings, args["stop_speed"])
        if args["control_period"] > args["max_episode_time"]:
            raise ValueError(
                f"control_period = {args['control_period']!r} s is longer than "
                f"max_episode_time = {args['max_episode_time']!r} s"
            )
        substeps = steps_in(
            "control_period", args["control_period"], PHYSICS_STEP, "physics step h"
        )
        layout = ObservationLayout(
            mode=args["observation"],
            actuator=args["actuator_time_constant"] > 0.0,
            speed_scale=settings.v0[1],
            wheel_acceleration_scale=WHEEL_ACCEL_SCALE,
            acceleration_scale=ACCEL_SCALE,
            torque_max=args["brake_torque_max"],
        )
        radius = reference_wheel_radius(params)
        config = pack_config(
            {
                "physics_step": PHYSICS_STEP,
                "substeps": substeps,
                "torque_max": args["brake_torque_max"],
                "actuator_time_constant": args["actuator_time_constant"],
                "actuator_rate_limit": args["actuator_rate_limit"],
                "stop_speed": args["stop_speed"],
                "max_episode_time": args["max_episode_time"],
                "reward_distance_weight": args["reward_distance_weight"],
                "reward_slip_weight": args["reward_slip_weight"],
                "reward_per_second": float(args["reward_normalization"] == "time"),
                "sensor_noise": args["sensor_noise"],
                "speed_scale": settings.v0[1],
                "wheel_radius": radius,
                "wheel_acceleration_scale": WHEEL_ACCEL_SCALE,
                "acceleration_scale": ACCEL_SCALE,
            },
            layout,
        )
        return cls(args, settings, params, args["control_period"], substeps, radius, layout, config)

    def updated_settings(
        self, settings: EpisodeSettings, options: dict[str, Any] | None
    ) -> EpisodeSettings:
        """``settings`` with the ``reset(options=...)`` overrides, validated (``ValueError``)."""
        new = settings.updated(options)
        check_v0(new, self.arguments["stop_speed"])
        return new

    @property
    def torque_max(self) -> float:
        """T_max [Nm]."""
        return float(self.arguments["brake_torque_max"])

    def observation_space(self) -> Any:
        return self.layout.space()

    @property
    def action_mapping(self) -> str:
        """``"linear"`` or ``"log"``: how an action becomes the brake command."""
        return str(self.arguments["action_mapping"])

    def action_space(self) -> Any:
        """``Box(-1, 1, (1,), float32)``: the brake command (see :func:`command_of`)."""
        from gymnasium import spaces

        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def command_of(u: Any, mapping: str) -> Any:
    """The brake command c = T_B^mx / T_max of u = (a + 1)/2 ∈ [0, 1] (a float or an array).

    ``"linear"``: c = u. ``"log"``: c = ((1 + S)^u - 1) / S with S = :data:`LOG_MAPPING_SPAN`,
    0 at a = -1 and 1 at a = +1 like the linear mapping, but an action step changes the torque
    by a fixed fraction of itself (dc/c ≈ ln(1 + S) du for c ≫ 1/S): a policy's resolution and
    exploration are the same on ice (T_B ≈ 0.05 T_max) as on dry asphalt (≈ 0.6 T_max).
    """
    if mapping == "linear":
        return u
    return np.expm1(np.log1p(LOG_MAPPING_SPAN) * u) / LOG_MAPPING_SPAN


def _action_of_command(command: float, mapping: str) -> float:
    c = min(max(command, 0.0), 1.0)
    u = (
        c
        if mapping == "linear"
        else math.log1p(LOG_MAPPING_SPAN * c) / math.log1p(LOG_MAPPING_SPAN)
    )
    return 2.0 * u - 1.0


@overload
def action_of(command: float, mapping: str = "linear") -> float: ...
@overload
def action_of(command: np.ndarray, mapping: str = "linear") -> np.ndarray: ...
def action_of(command: float | np.ndarray, mapping: str = "linear") -> float | np.ndarray:
    """The action a ∈ [-1, 1] whose brake command is ``command`` ∈ [0, 1] (clipped into it):
    the inverse of :func:`command_of`, for controllers that compute a torque. A float gives a
    float; an array gives a float64 array of its shape, element by element the same.
    ``ValueError`` for a ``mapping`` not in :data:`ACTION_MAPPINGS`."""
    if mapping not in ACTION_MAPPINGS:
        raise ValueError(f"mapping = {mapping!r}; allowed: {list(ACTION_MAPPINGS)}")
    if np.ndim(command) == 0:
        return _action_of_command(float(command), mapping)
    values = np.asarray(command, dtype=np.float64)
    actions = [_action_of_command(float(c), mapping) for c in values.ravel()]
    return np.array(actions, dtype=np.float64).reshape(values.shape)


def action_to_command(action: Any, mapping: str = "linear") -> float:
    """Map an action in [-1, 1] to the brake command in [0, 1]; ``ValueError`` if malformed."""
    a = np.asarray(action, dtype=np.float64)
    if a.size != 1 or a.ndim > 1:
        raise ValueError(f"action {action!r} must have shape (1,) (got shape {a.shape})")
    value = float(a.reshape(-1)[0])
    if not math.isfinite(value):
        raise ValueError(f"action {action!r} is not finite; allowed: a number in [-1, 1]")
    return float(command_of(min(max(0.5 * (value + 1.0), 0.0), 1.0), mapping))


#: Action dtypes that :func:`~qcar_gym.envs.kernel.linear_commands` reads as they are (native
#: byte order); anything else is converted to float64 first.
_COMPILED_ACTION_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def actions_to_commands(
    actions: Any, num_envs: int, out: np.ndarray, mapping: str = "linear"
) -> None:
    """Map a batch of actions, shape (n, 1) or (n,), into ``out`` (n, float64) with the single
    env's rule (u = clip((a + 1)/2, 0, 1) in float64, then the mapping) and its error for a
    non-finite entry; ``ValueError`` for a wrong shape."""
    fast = type(actions) is np.ndarray and actions.dtype in _COMPILED_ACTION_DTYPES
    a = actions if fast else np.asarray(actions, dtype=np.float64)
    if a.shape not in ((num_envs, 1), (num_envs,)):
        raise ValueError(
            f"actions of shape {a.shape} must have shape ({num_envs}, 1) for {num_envs} cars"
        )
    bad = linear_commands(a.reshape(num_envs), out)
    if bad >= 0:
        value = np.asarray(a, dtype=np.float64).reshape(num_envs)[bad : bad + 1]
        raise ValueError(
            f"action {value!r} of car {bad} is not finite; allowed: a number in [-1, 1]"
        )
    if mapping != "linear":
        out[:] = command_of(out, mapping)
