"""Tests of :class:`agents.RuleBasedABS`: never worse than the locked wheel, the high-grip
low-speed stop, the fail-safe on a broken accelerometer, and the documentation of its constants.

The stops run in envs built for v0 up to 200 km/h (v_scale 55.6 m/s, so ``sensor_noise`` 0.03 is
1.7 m/s of wheel-speed noise per sample), like ``benchmarks/bench_rule_based_abs.py``. The default
tests are a slice of that study's grid; ``-m slow`` adds a wider grid.
"""

from __future__ import annotations

import itertools
import math
import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from agents import LockedWheel, RuleBasedABS, run_episode
from agents import baselines as B
from qcar_gym.envs import QuarterCarBrakeEnv

#: Top of the v0 range the envs are built for, 200 km/h [m/s].
SPEED_SCALE = 200.0 / 3.6
#: d_ABS ≤ (1 + this) d_locked counts as never worse than the locked wheel [-].
LOCKED_TOLERANCE = 0.005
#: Least applied brake torque of the μ_n 1.2 stop after its first application [Nm].
LEAST_TORQUE = 300.0
#: A stop on a broken sensor ends within this factor of the locked wheel's distance [-]: the
#: fault shows only once the ABS has released the brake on the false slip it reads.
FAULT_TOLERANCE = 1.2
#: Truncation time, beyond the slowest stop here [s].
MAX_EPISODE_TIME = 200.0


def make_env(noise: float = 0.0, lag: float = 0.0) -> QuarterCarBrakeEnv:
    return QuarterCarBrakeEnv(
        observation="sensors",
        v0=(10.0 / 3.6, SPEED_SCALE),
        sensor_noise=noise,
        actuator_time_constant=lag,
        max_episode_time=MAX_EPISODE_TIME,
    )


def options(mu: float, speed_kmh: float, road: str = "flat", jump: Any = None) -> dict:
    return {"surface": mu, "v0": speed_kmh / 3.6, "road": road, "mu_jump": jump}


def stop(
    controller_class: type, env: gym.Env, reset: dict, *, must_stop: bool = True
) -> dict[str, Any]:
    """One stop (seed 0); the run_episode result plus the controller."""
    controller = controller_class(env)
    result = run_episode(env, controller, seed=0, options=reset)
    assert result["terminated"] or not must_stop, reset
    return {**result, "controller": controller}


def assert_not_worse_than_locked(mu: float, speed_kmh: float, road: str, noise: float,
                                 lag: float, jump: Any = None) -> None:  # fmt: skip
    reset = options(mu, speed_kmh, road, jump)
    abs_stop = stop(RuleBasedABS, make_env(noise, lag), reset)
    locked = stop(LockedWheel, make_env(0.0, lag), reset)["stopping_distance"]
    ratio = abs_stop["stopping_distance"] / locked
    reason = abs_stop["controller"].fail_safe
    assert ratio <= 1.0 + LOCKED_TOLERANCE, (reset, noise, lag, ratio, reason)


# --- never worse than the locked wheel ----------------------------------------------------
@pytest.mark.parametrize("noise, lag", [(0.0, 0.0), (0.03, 0.0), (0.0, 0.03), (0.03, 0.03)])
@pytest.mark.parametrize(
    "mu, speed_kmh, road",
    [(0.05, 60.0, "flat"), (1.2, 30.0, "iso_b"), (1.5, 100.0, "flat"), (0.3, 150.0, "iso_a")],
)
def test_never_worse_than_the_locked_wheel(mu, speed_kmh, road, noise, lag):
    assert_not_worse_than_locked(mu, speed_kmh, road, noise, lag)


@pytest.mark.parametrize("noise", [0.0, 0.03])
@pytest.mark.parametrize("before, x, after", [(1.0, 3.0, 0.1), (0.1, 20.0, 1.0)])
def test_never_worse_than_the_locked_wheel_on_a_mu_jump(before, x, after, noise):
    assert_not_worse_than_locked(before, 50.0, "flat", noise, 0.0, {"x": x, "surface": after})


#: Stops of the wide grid known to end more than 0.5 % behind the locked wheel, and why.
KNOWN_EXCEPTIONS = {
    (1.5, 60.0, "flat", 0.03, 0.0): (
        "μ_n 1.5: T_max is about the tyre's capacity, so the locked wheel's instant full torque "
        "is near the best start; 1.7 m/s of wheel-speed noise costs the first cycles 0.8 %"
    ),
}


def wide_grid() -> list[Any]:
    cells = itertools.product(
        (0.05, 0.15, 0.5, 1.0, 1.2, 1.5), (10.0, 60.0, 150.0), ("flat", "iso_b"),
        (0.0, 0.01, 0.03), (0.0, 0.03),
    )  # fmt: skip
    return [
        pytest.param(*cell, marks=pytest.mark.xfail(reason=KNOWN_EXCEPTIONS[cell], strict=True))
        if cell in KNOWN_EXCEPTIONS
        else cell
        for cell in cells
    ]


@pytest.mark.slow
@pytest.mark.parametrize("mu, speed_kmh, road, noise, lag", wide_grid())
def test_never_worse_than_the_locked_wheel_on_a_wide_grid(mu, speed_kmh, road, noise, lag):
    assert_not_worse_than_locked(mu, speed_kmh, road, noise, lag)


# --- the high-grip stop that a slow reference speed spoilt --------------------------------
def test_high_grip_dry_from_30_kmh_keeps_the_brake_on():
    """μ_n 1.2 from 30 km/h: a reference speed that fell more slowly than the car decelerates
    read slip that was not there and released the brake (2.5 × d_ideal, the locked wheel 1.38)."""
    result = stop(RuleBasedABS, make_env(), options(1.2, 30.0))
    locked = stop(LockedWheel, make_env(), options(1.2, 30.0))["stopping_distance"]
    ratio = result["stopping_distance"] / result["d_ideal"]
    assert result["stopping_distance"] < locked
    assert ratio < 1.3, ratio
    # after the first application (0.1 s) the brake stays on down to 2 m/s
    late = (result["time"] > 0.1) & (result["vehicle_speed"] > 2.0)
    assert np.min(-result["brake_torque"][late]) > LEAST_TORQUE


# --- fail-safe ------------------------------------------------------------------------------
class BrokenAccelerometer(gym.ObservationWrapper):
    """A sensor fault: the accelerometer stuck at 0, or offset by +0.25 g (it reports 0.25 g
    less deceleration than there is)."""

    def __init__(self, env: gym.Env, fault: str) -> None:
        super().__init__(env)
        self.fault = fault
        layout = env.unwrapped.observation_layout
        self._accel = layout.index("longitudinal_acceleration")
        self._offset = 0.25 * 9.81 / layout.scale("longitudinal_acceleration")

    def observation(self, observation: np.ndarray) -> np.ndarray:
        observation = observation.copy()
        if self.fault == "stuck at 0":
            observation[self._accel] = 0.0
        else:
            observation[self._accel] += self._offset
        return observation


@pytest.mark.parametrize("fault", ["stuck at 0", "offset +0.25 g"])
def test_fail_safe_brakes_fully_when_the_estimate_fails(fault, monkeypatch):
    reset = options(0.65, 80.0)
    locked = stop(LockedWheel, make_env(), reset)["stopping_distance"]
    result = stop(RuleBasedABS, BrokenAccelerometer(make_env(), fault), reset)
    reason = result["controller"].fail_safe
    assert reason and reason != B.LOW_SPEED_REASON, reason
    assert result["controller"].phase == B.PHASE_FULL_BRAKE
    assert result["stopping_distance"] < FAULT_TOLERANCE * locked
    # the estimate really fails there: without the fail-safe the ABS stops much later
    monkeypatch.setattr(B, "PLAUSIBLE_SPEED_ERROR_MIN", math.inf)
    monkeypatch.setattr(B, "MAX_RESYNCS", math.inf)
    monkeypatch.setattr(B, "MAX_RELEASE_TIME", math.inf)
    unguarded = stop(RuleBasedABS, BrokenAccelerometer(make_env(), fault), reset, must_stop=False)
    assert unguarded["controller"].fail_safe == ""
    assert unguarded["truncated"] or unguarded["stopping_distance"] > 1.1 * locked


def test_noise_too_large_for_the_speed_brakes_fully_from_the_start():
    env = make_env(noise=0.03)  # σ_v = 1.7 m/s per sample: no slip resolution at 40 km/h
    result = stop(RuleBasedABS, env, options(0.3, 40.0))
    assert result["controller"].fail_safe == B.NOISE_REASON
    locked = stop(LockedWheel, make_env(), options(0.3, 40.0))
    assert result["stopping_distance"] == locked["stopping_distance"]  # full brake throughout


# --- documentation -------------------------------------------------------------------------
def rule_based_constants() -> set[str]:
    """The module's float constants that belong to the rule-based ABS."""
    others = {"FULL_BRAKE", "SLIP_SPEED_FLOOR", "GRAVITY"}
    return {
        name
        for name, value in vars(B).items()
        if name.isupper() and isinstance(value, float) and not name.startswith("ORACLE_")
    } - others


def test_the_docstring_table_lists_every_constant_with_its_value():
    table = re.findall(r"^\s+([A-Z][A-Z_]+)\s+([0-9.]+)\s", RuleBasedABS.__doc__, re.MULTILINE)
    names = [name for name, _ in table]
    assert len(names) == len(set(names))
    assert set(names) == rule_based_constants()
    for name, value in table:
        assert float(value) == getattr(B, name), name


def test_the_docstring_names_its_sources_and_tuning_set():
    doc = RuleBasedABS.__doc__
    for text in ("Bosch", "Burckhardt", "TUNING", "Fail-safe", "Estimator", "Noise"):
        assert text in doc, text
