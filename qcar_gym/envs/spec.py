"""The tables of the braking env, each written once: observation channels, configuration, car row.

Everything else is derived from these tables:

* the observation space and its bounds (:meth:`ObservationLayout.space`), the channel lookup of
  the controllers (:meth:`ObservationLayout.index`, :meth:`ObservationLayout.unscale`) and the
  observation tables of the env's docstring (:func:`observation_table`, kept in sync by a test);
* the slot indices of the compiled kernel (:mod:`qcar_gym.envs.kernel` reads ``CONFIG_SLOTS``,
  ``CAR_SLOTS`` and ``CHANNELS`` at import; numba compiles the resulting module-level integers as
  constants) and the kernel's observation writer, which loops over the layout packed into the
  configuration vector (:func:`pack_observation`).

Nothing here imports numba or Gymnasium at import time except for building a space.
"""

from __future__ import annotations

import unicodedata
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from qcar_gym.model import layout as L


@dataclass(frozen=True)
class Channel:
    """One observation channel.

    Attributes:
        name: the channel's name (``ObservationLayout.index(name)``).
        quantity: what it measures, for the docstring table.
        scaling: how the physical value is scaled, for the docstring table.
        unit: the unit of the unscaled value.
        scale: which scale of :class:`ObservationLayout` turns the observation back into
            ``unit`` (``"speed"``, ``"wheel_acceleration"``, ``"acceleration"``, ``"torque"``)
            or None for a dimensionless channel.
        low, high: the bounds; the env clips the observation into them.
    """

    name: str
    quantity: str
    scaling: str
    unit: str
    scale: str | None
    low: float
    high: float


#: Every observation channel, in the kernel's channel-id order (the id is the position).
CHANNELS: tuple[Channel, ...] = (
    Channel("vehicle_speed", "vehicle speed v", "v / v_scale", "m/s", "speed", -0.1, 1.1),
    Channel(
        "wheel_speed",
        "wheel circumferential speed r_ref Ω",
        "r_ref Ω / v_scale",
        "m/s",
        "speed",
        -0.1,
        1.1,
    ),
    Channel("slip", "braking slip λ = (v - r_D Ω)/v", "-", "-", None, 0.0, 1.0),
    Channel(
        "wheel_acceleration",
        "wheel acceleration r_ref Ω̇, period mean",
        "/ 100 m/s²",
        "m/s²",
        "wheel_acceleration",
        -1.0,
        1.0,
    ),
    Channel("brake_command", "last brake command", "T_B^mx cmd / T_max", "Nm", "torque", 0.0, 1.0),
    Channel(
        "longitudinal_acceleration",
        "body acceleration a_x, period mean",
        "/ 19.62 m/s² (2 g)",
        "m/s²",
        "acceleration",
        -1.0,
        1.0,
    ),
    Channel(
        "brake_torque_limit",
        "actuator's current T_B^mx",
        "T_B^mx / T_max",
        "Nm",
        "torque",
        0.0,
        1.0,
    ),
)
CHANNEL_IDS: dict[str, int] = {c.name: i for i, c in enumerate(CHANNELS)}

#: The channels of each observation mode, in observation order.
OBSERVATION_MODES: dict[str, tuple[str, ...]] = {
    "full": (
        "vehicle_speed",
        "wheel_speed",
        "slip",
        "wheel_acceleration",
        "brake_command",
        "longitudinal_acceleration",
    ),
    # only what a production ABS measures: the wheel-speed sensor and an accelerometer
    "sensors": ("wheel_speed", "wheel_acceleration", "brake_command", "longitudinal_acceleration"),
}
#: Channels to which ``sensor_noise`` is added, per mode: every measured or estimated
#: quantity; not the controller's own last command.
NOISY_CHANNELS: dict[str, tuple[str, ...]] = {
    "full": (
        "vehicle_speed",
        "wheel_speed",
        "slip",
        "wheel_acceleration",
        "longitudinal_acceleration",
    ),
    "sensors": ("wheel_speed", "wheel_acceleration", "longitudinal_acceleration"),
}
#: Channel appended to either mode when the hydraulic actuator is on.
ACTUATOR_CHANNEL = "brake_torque_limit"
#: Largest number of channels an observation may have (room in the configuration vector).
MAX_CHANNELS = 8

#: Scale of the wheel and chassis accelerations in the observation, 10 g and 2 g [m/s²].
WHEEL_ACCEL_SCALE = 100.0
ACCEL_SCALE = 2.0 * 9.81


@dataclass(frozen=True)
class Slot:
    """A named slot of a packed float64 vector: name, unit and meaning."""

    name: str
    unit: str
    meaning: str


#: The configuration vector shared by all cars of an env, in slot order; the observation layout
#: follows it (:data:`OBSERVATION_SLOT_WIDTH` floats per channel, see :func:`pack_observation`).
CONFIG_SLOTS: tuple[Slot, ...] = (
    Slot("physics_step", "s", "physics step h of the modified implicit Euler"),
    Slot("substeps", "-", "physics steps per control period"),
    Slot("torque_max", "Nm", "T_max, the brake torque limit of action +1"),
    Slot("actuator_time_constant", "s", "first-order lag of the actuator; 0: no actuator"),
    Slot("actuator_rate_limit", "Nm/s", "rate limit of the actuator"),
    Slot("stop_speed", "m/s", "the episode terminates below this vehicle speed"),
    Slot("max_episode_time", "s", "the episode is truncated after this time"),
    Slot("reward_distance_weight", "-", "w_d"),
    Slot("reward_slip_weight", "-", "w_s"),
    Slot("reward_per_second", "-", "1: both reward terms × t_ideal / 1 s; 0: per episode"),
    Slot("sensor_noise", "-", "noise std in observation units on the noisy channels"),
    Slot("speed_scale", "m/s", "v_scale, upper end of the constructor's v0 range"),
    Slot("wheel_radius", "m", "r_ref, dynamic tire radius at static load"),
    Slot("wheel_acceleration_scale", "m/s²", "scale of the wheel acceleration channel"),
    Slot("acceleration_scale", "m/s²", "scale of the body acceleration channel"),
    Slot("observation_size", "-", "number of observation channels"),
)
CONFIG_INDEX: dict[str, int] = {s.name: i for i, s in enumerate(CONFIG_SLOTS)}
#: Floats per observation channel after the configuration slots: id, low, high, noisy.
OBSERVATION_SLOT_WIDTH = 4
CONFIG_SIZE = len(CONFIG_SLOTS) + OBSERVATION_SLOT_WIDTH * MAX_CHANNELS

#: What a car carries between steps after the model state x (``qcar_gym.model.layout``).
CAR_SLOTS: tuple[Slot, ...] = (
    Slot("brake_torque_limit", "Nm", "actual T_B^mx after the actuator"),
    Slot("brake_command", "-", "last commanded T_B^mx / T_max"),
    Slot("time", "s", "time since brake onset"),
    Slot("wheel_acceleration", "rad/s²", "mean Ω̇ over the last control period"),
    Slot("longitudinal_acceleration", "m/s²", "mean chassis acceleration over the last period"),
    Slot("slip", "-", "braking slip λ"),
    Slot("slip_target", "-", "λ* at the current load and surface"),
    Slot("brake_torque", "Nm", "brake torque applied in the last physics step"),
    Slot("noise_seed", "-", "seed of the sensor-noise stream (an integer < 2^52)"),
    Slot("noise_counter", "-", "draws taken from that stream"),
    Slot("d_ideal", "m", "v0²/(2 μ_peak g)"),
    Slot("t_ideal", "s", "v0/(μ_peak g)"),
    Slot("status", "-", "0: ok; 1: the solution diverged (the row holds the bad state)"),
)
#: Index of each car slot in the car row (the model state comes first).
CAR_INDEX: dict[str, int] = {s.name: L.N_STATES + i for i, s in enumerate(CAR_SLOTS)}
CAR_SIZE = L.N_STATES + len(CAR_SLOTS)


def pack_config(values: Mapping[str, float], layout: ObservationLayout) -> np.ndarray:
    """The kernel's configuration vector from every slot's value and the observation layout.

    ``values`` must name each of :data:`CONFIG_SLOTS` except ``observation_size`` (taken from
    the layout); ``ValueError`` names what is missing or unknown.
    """
    names = {s.name for s in CONFIG_SLOTS} - {"observation_size"}
    missing, unknown = sorted(names - set(values)), sorted(set(values) - names)
    if missing or unknown:
        raise ValueError(f"config values: missing {missing}, unknown {unknown}")
    config = np.zeros(CONFIG_SIZE)
    for name, value in values.items():
        config[CONFIG_INDEX[name]] = float(value)
    config[CONFIG_INDEX["observation_size"]] = len(layout.names)
    pack_observation(layout, config)
    return config


def pack_observation(layout: ObservationLayout, config: np.ndarray) -> None:
    """Write the layout's channels (id, low, high, noisy) after the configuration slots."""
    start = len(CONFIG_SLOTS)
    for j, channel in enumerate(layout.channels):
        k = start + OBSERVATION_SLOT_WIDTH * j
        noisy = channel.name in NOISY_CHANNELS[layout.mode]
        config[k : k + OBSERVATION_SLOT_WIDTH] = (
            CHANNEL_IDS[channel.name],
            channel.low,
            channel.high,
            1.0 if noisy else 0.0,
        )


@dataclass(frozen=True)
class ObservationLayout:
    """The channels of one env's observation and the scales that turn them into SI units.

    Controllers read observations through this object, never by a hard-coded index:
    ``layout.index("wheel_speed")``, ``layout.unscale(obs, "wheel_speed")`` [m/s].

    Attributes:
        mode: ``"full"`` or ``"sensors"``.
        actuator: whether the actuator channel is appended.
        speed_scale: v_scale [m/s]; wheel_acceleration_scale, acceleration_scale [m/s²];
        torque_max: T_max [Nm].
    """

    mode: str
    actuator: bool
    speed_scale: float
    wheel_acceleration_scale: float = WHEEL_ACCEL_SCALE
    acceleration_scale: float = ACCEL_SCALE
    torque_max: float = 2000.0

    def __post_init__(self) -> None:
        if self.mode not in OBSERVATION_MODES:
            raise ValueError(f"observation = {self.mode!r}; allowed: {list(OBSERVATION_MODES)}")

    @property
    def names(self) -> tuple[str, ...]:
        """Channel names in observation order."""
        extra = (ACTUATOR_CHANNEL,) if self.actuator else ()
        return OBSERVATION_MODES[self.mode] + extra

    @property
    def channels(self) -> tuple[Channel, ...]:
        return tuple(CHANNELS[CHANNEL_IDS[name]] for name in self.names)

    @property
    def size(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of channel ``name``; ``ValueError`` naming the channels this layout has."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(
                f"observation channel {name!r} is not in the {self.mode!r} observation; "
                f"it has {list(self.names)}"
            ) from None

    def has(self, name: str) -> bool:
        return name in self.names

    def scale(self, name: str) -> float:
        """The factor from observation units to the channel's unit (1 if dimensionless)."""
        key = CHANNELS[CHANNEL_IDS[name]].scale
        scales = {
            None: 1.0,
            "speed": self.speed_scale,
            "wheel_acceleration": self.wheel_acceleration_scale,
            "acceleration": self.acceleration_scale,
            "torque": self.torque_max,
        }
        return scales[key]

    def unscale(self, observation: Any, name: str) -> Any:
        """Channel ``name`` of ``observation`` (…, size) in its unit (m/s, m/s², Nm or -)."""
        obs = np.asarray(observation, dtype=np.float64)
        return obs[..., self.index(name)] * self.scale(name)

    @property
    def low(self) -> np.ndarray:
        return np.array([c.low for c in self.channels], dtype=np.float32)

    @property
    def high(self) -> np.ndarray:
        return np.array([c.high for c in self.channels], dtype=np.float32)

    def space(self) -> Any:
        """The observation ``gymnasium.spaces.Box`` (float32, the channels' bounds)."""
        from gymnasium import spaces

        return spaces.Box(self.low, self.high, dtype=np.float32)


def _width(text: str) -> int:
    """Display width: combining marks (the dot of Ω̇) take no column."""
    return sum(not unicodedata.combining(c) for c in text)


def observation_table(mode: str) -> str:
    """The markdown table of mode's channels as the env docstring shows it."""
    rows = [(str(i), CHANNELS[CHANNEL_IDS[n]]) for i, n in enumerate(OBSERVATION_MODES[mode])]
    header = ("index", "observation", "unit / scale", "bounds", "noise")
    noisy = NOISY_CHANNELS[mode]
    cells = [
        (i, c.quantity, c.scaling, f"[{c.low:g}, {c.high:g}]", "yes" if c.name in noisy else "-")
        for i, c in rows
    ]
    widths = [max(_width(h), *(_width(r[k]) for r in cells)) for k, h in enumerate(header)]

    def line(parts: tuple[str, ...]) -> str:
        padded = (p + " " * (w - _width(p)) for p, w in zip(parts, widths, strict=True))
        return "| " + " | ".join(padded) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(header), rule, *(line(c) for c in cells)])
