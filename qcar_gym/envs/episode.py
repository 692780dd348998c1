"""Episode settings of the braking env: validation, random draws and the arrays a car needs.

Shared by :class:`~qcar_gym.envs.quarter_car_brake.QuarterCarBrakeEnv` and the batched VecEnv, so
that a car seeded with s draws exactly the same episodes in either.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from qcar_gym.model.parameters import GRAVITY, MU_RANGE, QuarterCarParameters, surface_friction
from qcar_gym.model.quarter_car import free_rolling, static_equilibrium
from qcar_gym.model.road import flat_road, iso8608_road
from qcar_gym.model.tire import friction_coefficients

#: Roads an episode may use.
ENV_ROADS = ("flat", "iso_a", "iso_b")
#: Length and sampling of an episode's ISO road [m]; periodic, so any stop fits [J].
ROAD_LENGTH = 1024.0
ROAD_DX = 0.05
#: Range of μ_n drawn for ``surface="random"`` (ice to dry), uniformly [J].
RANDOM_MU_RANGE = (0.1, 1.0)
#: Range of μ_n drawn for ``surface="random_wide"``: every μ_n the env accepts, log-uniformly, so
#: that each factor of friction gets the same share (a third of the episodes have μ_n < 0.15,
#: ice-like, against 6 % under ``"random"``) [J].
WIDE_MU_RANGE = MU_RANGE
#: The random surfaces: μ_n as a function of a uniform draw u ∈ [0, 1).
RANDOM_SURFACES: dict[str, Callable[[float], float]] = {
    "random": lambda u: RANDOM_MU_RANGE[0] + (RANDOM_MU_RANGE[1] - RANDOM_MU_RANGE[0]) * u,
    "random_wide": lambda u: WIDE_MU_RANGE[0] * (WIDE_MU_RANGE[1] / WIDE_MU_RANGE[0]) ** u,
}
#: Range of v0 drawn by default, 40-130 km/h [m/s].
DEFAULT_V0_RANGE = (40.0 / 3.6, 130.0 / 3.6)
#: Largest v0 the env accepts [m/s] (200 km/h).
MAX_V0 = 200.0 / 3.6
RESET_OPTIONS = ("v0", "surface", "road", "road_seed", "mu_jump")


def _speed(value: Any, v0: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"v0 = {v0!r}: {value!r} is not a speed in m/s (a real number)")
    speed = float(value)
    if not (math.isfinite(speed) and 0.0 < speed <= MAX_V0):
        raise ValueError(
            f"v0 = {v0!r}: {speed!r} m/s is outside the allowed range (0, {MAX_V0:.3f}] m/s"
        )
    return speed


def parse_v0(v0: Any) -> tuple[float, float]:
    """A speed [m/s] or a (low, high) range as a range; ``ValueError`` outside (0, 200 km/h].

    Strings, bools and complex numbers are refused (a string is not a range of speeds). The
    env also requires the speeds to lie above its ``stop_speed`` (:func:`check_v0`).
    """
    if isinstance(v0, numbers.Number):
        low = high = _speed(v0, v0)
    elif isinstance(v0, (str, bytes)) or not hasattr(v0, "__len__") or len(v0) != 2:
        raise ValueError(f"v0 = {v0!r} must be a speed in m/s or a (low, high) pair of speeds")
    else:
        low, high = (_speed(v, v0) for v in v0)
    if high < low:
        raise ValueError(f"v0 range {v0!r} has low > high")
    return low, high


def check_v0(settings: EpisodeSettings, stop_speed: float) -> None:
    """``ValueError`` unless every v0 of ``settings`` lies above ``stop_speed`` [m/s] (an
    episode that starts at or below it would end before its first step)."""
    if settings.v0[0] <= stop_speed:
        raise ValueError(
            f"v0 = {settings.v0[0]!r} m/s must be above stop_speed = {stop_speed!r} m/s"
        )


def parse_surface(surface: Any) -> str | float:
    """A random surface, a surface name or a μ_n number; ``ValueError`` listing what is
    allowed."""
    if isinstance(surface, str) and surface in RANDOM_SURFACES:
        return surface
    try:
        surface_friction(surface)
    except ValueError as error:
        raise ValueError(
            f"{error}; or 'random' (μ_n uniform in {RANDOM_MU_RANGE}) or 'random_wide' "
            f"(μ_n log-uniform in {WIDE_MU_RANGE})"
        ) from None
    return surface


def parse_road(road: Any) -> str:
    if road not in ENV_ROADS:
        raise ValueError(f"unknown road {road!r}; allowed: {list(ENV_ROADS)}")
    return road


def parse_mu_jump(mu_jump: Any) -> tuple[float, float] | None:
    """``None`` or ``{"x": metres from the start, "surface": name or μ_n}`` → (x, μ_n)."""
    if mu_jump is None:
        return None
    if not isinstance(mu_jump, dict) or set(mu_jump) != {"x", "surface"}:
        raise ValueError(
            f"mu_jump = {mu_jump!r} must be None or a dict with exactly the keys 'x' and 'surface'"
        )
    x = mu_jump["x"]
    if not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0.0:
        raise ValueError(f"mu_jump x = {x!r} must be a finite distance >= 0 m")
    return float(x), surface_friction(mu_jump["surface"])


@dataclass(frozen=True)
class EpisodeSettings:
    """What the env draws episodes from (constructor arguments, overridable per reset)."""

    v0: tuple[float, float] = DEFAULT_V0_RANGE
    surface: str | float = "random"
    road: str = "iso_a"
    road_seed: int | None = None
    mu_jump: tuple[float, float] | None = None
    #: None: an ISO road seed drawn from [0, 2^31 - 1) per episode; k: from range(k), so that
    #: episodes share k road tables (memory and synthesis time of large batches).
    road_pool: int | None = None

    def updated(self, options: dict[str, Any] | None) -> EpisodeSettings:
        """These settings with the ``reset(options=...)`` overrides; ``ValueError`` if unknown."""
        if not options:
            return self
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: {list(RESET_OPTIONS)}")
        return replace(self, **{key: _PARSERS[key](value) for key, value in options.items()})


def parse_road_pool(pool: Any) -> int | None:
    """None or a positive whole number of ISO road seeds; ``ValueError`` otherwise."""
    if pool is None:
        return None
    if isinstance(pool, bool) or not isinstance(pool, (int, np.integer)) or pool < 1:
        raise ValueError(f"road_pool = {pool!r} must be None or a positive integer")
    return int(pool)


def parse_seed(seed: Any) -> int | None:
    if seed is None:
        return None
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"road_seed = {seed!r} must be a non-negative integer or None")
    return int(seed)


#: The parser of each setting, also the allowed ``reset(options=...)`` keys.
_PARSERS: dict[str, Callable[[Any], Any]] = {
    "v0": parse_v0,
    "surface": parse_surface,
    "road": parse_road,
    "road_seed": parse_seed,
    "mu_jump": parse_mu_jump,
}
assert tuple(_PARSERS) == RESET_OPTIONS


@dataclass(frozen=True)
class Episode:
    """One drawn emergency stop."""

    v0: float  # [m/s]
    mu: float  # μ_n at the start
    road: str
    road_seed: int
    mu_jump: tuple[float, float] | None
    noise_seed: int

    def parameters(self, base: QuarterCarParameters) -> QuarterCarParameters:
        params = base.with_surface(self.mu)
        if self.mu_jump is not None:
            params = replace(params, mu_jump_x=self.mu_jump[0], mu_after_jump=self.mu_jump[1])
        return params


def draw_episode(rng: np.random.Generator, settings: EpisodeSettings) -> Episode:
    """Draw an episode from ``settings`` with ``rng`` (the env's ``np_random``), always 4 draws."""
    v_low, v_high = settings.v0
    v0 = float(rng.uniform(v_low, v_high))
    unit = float(rng.random())
    road_seed = int(rng.integers(0, 2**31 - 1))
    noise_seed = int(rng.integers(0, 2**52))
    draw = RANDOM_SURFACES.get(settings.surface) if isinstance(settings.surface, str) else None
    mu = draw(unit) if draw is not None else surface_friction(settings.surface)
    if settings.road_seed is not None:
        road_seed = settings.road_seed
    elif settings.road_pool is not None:
        road_seed %= settings.road_pool
    return Episode(v0, mu, settings.road, road_seed, settings.mu_jump, noise_seed)


#: ISO roads kept in memory for reuse (each 320 KiB); a road pool up to this size never
#: synthesises a road twice.
ROAD_CACHE_SIZE = 128


@lru_cache(maxsize=ROAD_CACHE_SIZE)
def _road(name: str, seed: int) -> np.ndarray:
    if name == "flat":
        return flat_road()
    road = iso8608_road(name[-1].upper(), seed, length=ROAD_LENGTH, dx=ROAD_DX)
    road.setflags(write=False)
    return road


@lru_cache(maxsize=8)
def _flat_equilibrium(params: QuarterCarParameters) -> np.ndarray:
    return static_equilibrium(params.to_array(), flat_road(), 0.0)


@dataclass(frozen=True)
class EpisodeArrays:
    """The packed arrays and bounds of one episode."""

    params: np.ndarray
    road: np.ndarray
    x0: np.ndarray
    d_ideal: float  # v0²/(2 μ_peak g) [m]
    t_ideal: float  # v0/(μ_peak g) [s]
    mu_peak: float


def episode_arrays(episode: Episode, base: QuarterCarParameters) -> EpisodeArrays:
    """Parameters, road and initial state (static equilibrium rolling at v0) of an episode."""
    params = episode.parameters(base)
    packed = params.to_array()
    road = _road(episode.road, episode.road_seed)
    if episode.road == "flat":
        x0 = _flat_equilibrium(base)  # independent of the surface: no tire force at rest
    else:
        x0 = static_equilibrium(packed, road, 0.0)
    x0 = free_rolling(packed, road, x0, episode.v0)
    fz = base.masses.static_wheel_load
    mu_peak, _ = friction_coefficients(packed, fz, episode.mu)
    return EpisodeArrays(
        params=packed,
        road=road,
        x0=x0,
        d_ideal=episode.v0**2 / (2.0 * mu_peak * GRAVITY),
        t_ideal=episode.v0 / (mu_peak * GRAVITY),
        mu_peak=float(mu_peak),
    )
