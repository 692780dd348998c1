"""Tests of the hand-written baselines in :mod:`agents.baselines`.

The SB3 calling convention and episode resets, :func:`run_episode`, and the acceptance figures
of a flat road from 100 km/h (docs/model.md §8, §9): the locked wheel stops within 5 % of
v0²/(2 μ_slide g), the oracle slip controller within 5 % (dry, wet) or 8 % (snow, ice) of
d_ideal, the rule-based ABS (sensors only) shorter than the locked wheel, and the episode
returns rank the three as their stopping distances do.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import qcar_gym  # registers QuarterCarBrake-v0
from agents import LockedWheel, OracleSlipController, RuleBasedABS, run_episode
from agents import baselines as B
from qcar_gym.model.parameters import GRAVITY, QuarterCarParameters, surface_friction
from qcar_gym.model.tire import friction_coefficients

#: Initial speed of the acceptance runs, 100 km/h [m/s].
V0 = 100.0 / 3.6
SURFACES = ("dry", "wet", "snow", "ice")
#: Locked wheel: |d / (v0²/(2 μ_slide g)) - 1| bound [-].
LOCKED_TOLERANCE = 0.05
#: Oracle: d / d_ideal - 1 bound per surface [-].
ORACLE_TOLERANCE = {"dry": 0.05, "wet": 0.05, "snow": 0.08, "ice": 0.08}
#: Controllers of the acceptance runs and the observation each is given.
CONTROLLERS = {
    "locked": (LockedWheel, "full"),
    "abs": (RuleBasedABS, "sensors"),
    "oracle": (OracleSlipController, "full"),
}
TRACE_KEYS = ("time", "vehicle_speed", "wheel_speed", "slip", "slip_target", "brake_torque")
#: Seed of the ISO 8608 class B road of the robustness runs.
ROUGH_ROAD_SEED = 7


def make_env(surface: str, observation: str = "full", road: str = "flat", **kwargs: Any):
    """The braking env of the acceptance runs: fixed v0, surface and road."""
    return gym.make(
        qcar_gym.ENV_ID, road=road, surface=surface, v0=V0, observation=observation, **kwargs
    )


def sliding_distance(surface: str, v0: float = V0) -> float:
    """v0²/(2 μ_slide g) with μ_slide at the static wheel load [m]."""
    params = QuarterCarParameters()
    packed = params.with_surface(surface).to_array()
    load = params.masses.static_wheel_load
    _, mu_slide = friction_coefficients(packed, load, surface_friction(surface))
    return v0**2 / (2.0 * mu_slide * GRAVITY)


def drive(env: gym.Env, controller: Any, steps: int, *, seed: int | None = 0) -> np.ndarray:
    """Reset (with ``seed``), then ``steps`` steps without ``episode_start``; the actions."""
    obs, _ = env.reset(seed=seed)
    actions = []
    for _ in range(steps):
        action, _ = controller.predict(obs)
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return np.concatenate(actions)


@pytest.fixture(scope="module")
def flat_runs() -> Callable[[str], dict[str, dict[str, Any]]]:
    """``runs(surface)[name]``: the run_episode result of each controller, computed once."""
    cache: dict[str, dict[str, dict[str, Any]]] = {}

    def runs(surface: str) -> dict[str, dict[str, Any]]:
        if surface not in cache:
            cache[surface] = {}
            for name, (cls, observation) in CONTROLLERS.items():
                env = make_env(surface, observation)
                cache[surface][name] = run_episode(env, cls(env), seed=0)
                env.close()
        return cache[surface]

    return runs


# --- calling convention ----------------------------------------------------------------------
@pytest.mark.parametrize("cls", [LockedWheel, RuleBasedABS, OracleSlipController])
@pytest.mark.parametrize("observation", ["full", "sensors"])
def test_predict_follows_the_sb3_convention(cls, observation):
    env = make_env("wet", observation)
    controller = cls(env)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        action, state = controller.predict(obs, state=None, episode_start=None)
        assert state is None
        assert action.shape == (1,) and action.dtype == np.float32
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)
    # a batch of one (as from a one-env VecEnv) gives a batch of one
    action, state = controller.predict(obs[None, :], episode_start=np.array([False]))
    assert action.shape == (1, 1) and action.dtype == np.float32 and state is None


def test_locked_wheel_takes_batches_and_brakes_fully():
    env = make_env("dry")
    controller = LockedWheel(env)
    obs, _ = env.reset(seed=0)
    action, _ = controller.predict(np.repeat(obs[None, :], 5, axis=0))
    assert action.shape == (5, 1) and action.dtype == np.float32
    np.testing.assert_array_equal(action, 1.0)


@pytest.mark.parametrize("cls", [RuleBasedABS, OracleSlipController])
def test_stateful_controllers_refuse_a_batch_of_several(cls):
    env = make_env("dry")
    controller = cls(env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="one env"):
        controller.predict(np.repeat(obs[None, :], 2, axis=0))


@pytest.mark.parametrize("cls", [LockedWheel, RuleBasedABS, OracleSlipController])
def test_wrong_observation_shape_is_rejected(cls):
    env = make_env("dry", "sensors")
    controller = cls(env)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="observation of shape"):
        controller.predict(np.zeros(5, dtype=np.float32))  # a full observation, sensors env
    with pytest.raises(ValueError, match="observation of shape"):
        controller.predict(np.zeros((1, 1, 4), dtype=np.float32))


def test_controllers_need_a_braking_env():
    with pytest.raises(ValueError, match="not a QuarterCarBrake env"):
        RuleBasedABS(gym.make("CartPole-v1"))


def test_one_env_dummy_vec_env_is_accepted_and_more_are_not():
    from stable_baselines3.common.vec_env import DummyVecEnv

    single = DummyVecEnv([lambda: make_env("dry")])
    assert OracleSlipController(single).torque_max == pytest.approx(2000.0)
    double = DummyVecEnv([lambda: make_env("dry"), lambda: make_env("dry")])
    with pytest.raises(ValueError, match="2 envs"):
        RuleBasedABS(double)


# --- resets --------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", [RuleBasedABS, OracleSlipController])
def test_episode_start_resets_the_internal_state(cls):
    env = make_env("snow", "sensors")
    used = cls(env)
    drive(env, used, 400)  # mid-episode: phases, integrator, estimates all moved
    obs, _ = env.reset(seed=1)
    fresh = cls(env)
    for flag in (True, np.array([True])):
        expected, _ = fresh.predict(obs, episode_start=flag)
        action, _ = used.predict(obs, episode_start=flag)
        np.testing.assert_array_equal(action, expected)
        fresh.reset()
        used.reset()
    assert vars(used).keys() == vars(fresh).keys()


@pytest.mark.parametrize("cls", [RuleBasedABS, OracleSlipController])
def test_an_env_reset_is_noticed_without_episode_start(cls):
    env = make_env("wet", "sensors")
    controller = cls(env)
    first = drive(env, controller, 700)
    drive(env, controller, 300)  # part of an episode, then the env is reset under it
    again = drive(env, controller, 700)
    np.testing.assert_array_equal(again, first)


@pytest.mark.parametrize("cls", [RuleBasedABS, OracleSlipController])
def test_run_episode_twice_with_one_instance_is_reproducible(cls):
    env = make_env("dry", "sensors")
    controller = cls(env)
    first = run_episode(env, controller, seed=0)
    second = run_episode(env, controller, seed=0)
    assert second["stopping_distance"] == first["stopping_distance"]
    assert second["return"] == first["return"]
    np.testing.assert_array_equal(second["brake_torque"], first["brake_torque"])


# --- run_episode -----------------------------------------------------------------------------
def test_run_episode_returns_the_final_info_return_and_traces(flat_runs):
    result = flat_runs("dry")["oracle"]
    for key in ("stopping_distance", "stopping_time", "d_ideal", "v0", "mu", "mu_peak"):
        assert math.isfinite(result[key])
    assert result["terminated"] and not result["truncated"]
    assert result["v0"] == pytest.approx(V0)
    n = result["length"]
    for key in TRACE_KEYS:
        trace = result[key]
        assert trace.shape == (n + 1,) and trace.dtype == np.float64
        assert np.all(np.isfinite(trace))
    time = result["time"]
    assert time[0] == 0.0 and np.all(np.diff(time) > 0.0)
    assert time[-1] == pytest.approx(result["stopping_time"])
    assert result["vehicle_speed"][0] == pytest.approx(V0)
    assert result["vehicle_speed"][-1] < 1.0  # the env's default stop speed [m/s]
    # the return holds -(d_stop/d_ideal - 1 + v_stop²/v0²) plus a (negative) slip term
    v_ratio = result["vehicle_speed"][-1] / result["vehicle_speed"][0]
    distance_part = -(result["stopping_distance"] / result["d_ideal"] - 1.0 + v_ratio**2)
    assert result["return"] <= distance_part + 1e-9


def test_sb3_evaluate_policy_treats_a_controller_like_a_model(flat_runs):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(make_env("dry", "sensors"))
    controller = RuleBasedABS(env)
    rewards, lengths = evaluate_policy(
        controller, env, n_eval_episodes=2, deterministic=True, return_episode_rewards=True
    )
    expected = flat_runs("dry")["abs"]
    assert lengths == [expected["length"]] * 2
    assert rewards == pytest.approx([expected["return"]] * 2, rel=1e-5)


# --- acceptance: flat road, 100 km/h ---------------------------------------------------------
@pytest.mark.parametrize("surface", SURFACES)
def test_locked_wheel_stops_in_the_sliding_distance(flat_runs, surface):
    result = flat_runs(surface)["locked"]
    assert result["terminated"]
    ratio = result["stopping_distance"] / sliding_distance(surface)
    assert abs(ratio - 1.0) < LOCKED_TOLERANCE, ratio
    assert np.median(result["slip"][len(result["slip"]) // 2 :]) > 0.99  # locked


@pytest.mark.parametrize("surface", SURFACES)
def test_oracle_stops_close_to_the_ideal_distance(flat_runs, surface):
    result = flat_runs(surface)["oracle"]
    assert result["terminated"]
    ratio = result["stopping_distance"] / result["d_ideal"]
    assert ratio - 1.0 < ORACLE_TOLERANCE[surface], ratio
    assert ratio > 0.98, ratio  # d_ideal is a bound up to the load swings of the quarter car


@pytest.mark.parametrize("surface", SURFACES)
def test_rule_based_abs_stops_shorter_than_the_locked_wheel(flat_runs, surface):
    runs = flat_runs(surface)
    assert runs["abs"]["terminated"]
    assert runs["abs"]["stopping_distance"] < runs["locked"]["stopping_distance"]


@pytest.mark.parametrize("surface", SURFACES)
def test_returns_rank_the_controllers_as_their_stopping_distances(flat_runs, surface):
    runs = flat_runs(surface)
    by_distance = sorted(runs, key=lambda name: runs[name]["stopping_distance"])
    by_return = sorted(runs, key=lambda name: -runs[name]["return"])
    assert by_distance == ["oracle", "abs", "locked"]
    assert by_return == by_distance


# --- robustness ------------------------------------------------------------------------------
@pytest.mark.parametrize("surface", ["dry", "wet"])
def test_iso_b_road_every_controller_stops_with_finite_traces(surface):
    results = {}
    for name, (cls, observation) in CONTROLLERS.items():
        env = make_env(surface, observation, road="iso_b", road_seed=ROUGH_ROAD_SEED)
        result = run_episode(env, cls(env), seed=0)
        assert result["terminated"], name
        for key in TRACE_KEYS:
            assert np.all(np.isfinite(result[key])), (name, key)
        assert math.isfinite(result["return"])
        assert 0.9 * result["d_ideal"] < result["stopping_distance"], name
        assert result["stopping_distance"] < 1.5 * sliding_distance(surface), name
        results[name] = result["stopping_distance"]
    assert results["oracle"] < results["abs"] < results["locked"]


@pytest.mark.parametrize("surface", SURFACES)
def test_rule_based_abs_works_from_the_full_observation(flat_runs, surface):
    env = make_env(surface, "full")
    result = run_episode(env, RuleBasedABS(env), seed=0)
    assert result["terminated"]
    assert result["stopping_distance"] < flat_runs(surface)["locked"]["stopping_distance"]


@pytest.mark.parametrize("surface", ["dry", "wet"])
def test_rule_based_abs_with_noisy_sensors_still_beats_the_locked_wheel(flat_runs, surface):
    env = make_env(surface, "sensors", sensor_noise=0.01)
    result = run_episode(env, RuleBasedABS(env), seed=0)
    assert result["stopping_distance"] < flat_runs(surface)["locked"]["stopping_distance"]


def test_oracle_bandwidth_respects_the_control_period_and_the_actuator():
    default = OracleSlipController(make_env("dry"))
    assert default.bandwidth == B.ORACLE_BANDWIDTH
    slow = OracleSlipController(make_env("dry", control_period=0.02))
    assert slow.bandwidth == pytest.approx(B.ORACLE_SAMPLING_LIMIT / 0.02)
    lagging = OracleSlipController(make_env("dry", actuator_time_constant=0.03))
    assert lagging.bandwidth == pytest.approx(B.ORACLE_INVERTED_ACTUATOR_LIMIT / 0.03)
    assert lagging.actuator_decay == pytest.approx(np.exp(-lagging.control_period / 0.03))
    assert default.actuator_decay == 0.0
    # a rate-limited actuator is not inverted: the loop is slowed to its lag instead
    limited = make_env("dry", actuator_time_constant=0.03, actuator_rate_limit=2e4)
    rate_limited = OracleSlipController(limited)
    assert rate_limited.actuator_decay == 0.0
    assert rate_limited.bandwidth == pytest.approx(B.ORACLE_ACTUATOR_LIMIT / 0.03)


@pytest.mark.parametrize("surface", ["dry", "wet"])
def test_oracle_inverts_the_actuator_lag(flat_runs, surface):
    """With a 10 ms lag the oracle commands past its wanted torque so that the actuator gets
    there within a period: it stops within 2 % of d_ideal of its stop on an ideal actuator
    (without the inversion, at ω_p τ ≤ 0.5: 1.12 against 1.02 × d_ideal on dry)."""
    env = make_env(surface, actuator_time_constant=0.01)
    lagging = run_episode(env, OracleSlipController(env), seed=0)
    ideal = flat_runs(surface)["oracle"]
    ratio = lagging["stopping_distance"] / lagging["d_ideal"]
    assert ratio < ideal["stopping_distance"] / ideal["d_ideal"] + 0.02
    assert lagging["length"] > 0 and not lagging["truncated"]


def test_the_docstring_table_lists_the_tuned_constants():
    rows = re.findall(r"^\s+([A-Z][A-Z_]+)\s+([0-9.]+)\s", RuleBasedABS.__doc__, re.MULTILINE)
    assert len(rows) >= 15
    for name, value in rows:
        assert float(value) == getattr(B, name), name


@pytest.mark.parametrize("surface", ["snow", "ice"])
def test_the_hold_oracle_has_no_state_the_pi_oracle_does(surface):
    """Watching a stop driven by someone else (a steady torque that keeps the slip below λ*),
    the PI oracle's integrator winds up, so its command depends on the past; the hold oracle's
    depends on the present state only: one that watched the whole stop and one built at its
    end command the same."""
    results = {}
    for reference in B.ORACLE_TORQUE_REFERENCES:
        env = make_env(surface, control_period=0.004, action_mapping="log")
        watcher = OracleSlipController(env, torque_reference=reference)
        obs, _ = env.reset(seed=0)
        watcher.predict(obs, episode_start=True)
        for _ in range(300):  # 1.2 s at a steady 73 Nm (log mapping): the slip stays below λ*
            obs, *_ = env.step(np.array([-0.2], dtype=np.float32))
            watched = watcher.predict(obs)[0]
        car = env.unwrapped.snapshot()
        assert 0.0 < car.slip < car.slip_target
        fresh = OracleSlipController(env, torque_reference=reference)
        results[reference] = (float(watched[0]), float(fresh.predict(obs)[0][0]))
    watched, fresh = results["hold"]
    assert watched == pytest.approx(fresh, abs=1e-6)
    watched, fresh = results["integral"]
    assert watched > fresh + 0.1  # the wound-up integrator asks for much more torque


@pytest.mark.parametrize(("surface", "bound"), [("dry", 1.06), ("wet", 1.01), ("snow", 1.0)])
def test_the_hold_oracle_stops_short(surface, bound):
    """From 30 km/h on a flat road at 4 ms control and a 2 ms lag (where the PI oracle's
    feedforward is furthest off: dry 1.089 × d_ideal) the hold oracle stops within the bound
    (dry 1.049, wet 1.004, snow 0.988 measured) and no longer than the PI oracle."""
    ratios = {}
    for reference in B.ORACLE_TORQUE_REFERENCES:
        env = gym.make(
            qcar_gym.ENV_ID,
            road="flat",
            surface=surface,
            v0=30 / 3.6,
            control_period=0.004,
            action_mapping="log",
            actuator_time_constant=0.002,
        )
        result = run_episode(env, OracleSlipController(env, torque_reference=reference), seed=0)
        assert result["terminated"]
        ratios[reference] = result["stopping_distance"] / result["d_ideal"]
    assert ratios["hold"] < bound
    assert ratios["hold"] <= ratios["integral"] + 1e-3
    if surface == "dry":  # where the PI's feedforward is furthest off
        assert ratios["hold"] < ratios["integral"] - 0.02


def test_at_brake_onset_both_oracles_command_the_feedforward():
    """At t = 0 nothing has acted yet (no torque, no acceleration): the hold oracle starts from
    the feedforward T_ff + K_p e like the PI, not from a hold torque of 0."""
    first = {}
    for reference in B.ORACLE_TORQUE_REFERENCES:
        env = gym.make(
            qcar_gym.ENV_ID,
            road="flat",
            surface="wet",
            v0=10 / 3.6,
            control_period=0.004,
            action_mapping="log",
        )
        obs, _ = env.reset(seed=0)
        oracle = OracleSlipController(env, torque_reference=reference)
        first[reference] = float(oracle.predict(obs)[0][0])
    # T_ff ≈ 840 Nm on wet (action 0.73); from a hold torque of 0, K_p e alone at 10 km/h would
    # be about 0.02
    assert first["hold"] == first["integral"] > 0.5


def test_an_unknown_oracle_reference_is_refused():
    message = r"torque_reference = 'pid'; allowed: \['integral', 'hold'\]"
    with pytest.raises(ValueError, match=message):
        OracleSlipController(make_env("dry"), torque_reference="pid")


def _grippy_lagging_env() -> gym.Env:
    """μ_n 1.5 from 30 km/h on a flat road with a 30 ms lag, 4 ms control, log mapping."""
    return gym.make(
        qcar_gym.ENV_ID,
        road="flat",
        surface=1.5,
        v0=30 / 3.6,
        control_period=0.004,
        action_mapping="log",
        actuator_time_constant=0.03,
    )


def _grippy_lagging_stop(controller: Callable[[gym.Env], Any]) -> dict[str, Any]:
    """The stop of :func:`_grippy_lagging_env` from reset seed 0."""
    env = _grippy_lagging_env()
    return run_episode(env, controller(env), seed=0)


def test_the_slip_prediction_releases_in_time_under_a_long_lag():
    """At μ_n 1.5 from 30 km/h with a 30 ms lag the hold oracle releases once λ has passed λ*,
    too late for the slow actuator, and stops longer than the locked wheel (1.037 × its
    distance measured); predicting the rising slip half a lag ahead it releases in time and
    stops shorter (0.953)."""
    locked = _grippy_lagging_stop(LockedWheel)["stopping_distance"]
    ratios = {
        p: _grippy_lagging_stop(lambda env, p=p: OracleSlipController(env, "hold", p))[
            "stopping_distance"
        ]
        / locked
        for p in (0.0, 0.5)
    }
    assert ratios[0.0] > 1.02
    assert ratios[0.5] < 0.97


def test_only_a_rising_slip_is_predicted():
    """Asked along the same stop (the stateless hold oracle, a 30 ms lag, μ_n 1.5 from 30 km/h),
    the oracle with p = 0.5 commands what the one without does wherever the slip is not rising
    (λ̇ ≤ 0, from the snapshot's means), and less wherever it rises."""
    env = _grippy_lagging_env()
    plain = OracleSlipController(env, "hold")
    predicting = OracleSlipController(env, "hold", slip_prediction=0.5)
    obs, _ = env.reset(seed=0)
    start, rising, falling, released = True, 0, 0, 0
    for _ in range(120):
        car = env.unwrapped.snapshot()
        action = plain.predict(obs, episode_start=start)[0]
        predicted = predicting.predict(obs, episode_start=start)[0]
        start = False
        steady = (1.0 - car.slip) * car.longitudinal_acceleration / plain.wheel_radius
        slip_rate = plain.wheel_radius * (steady - car.wheel_acceleration)
        if car.time > 0.0 and slip_rate > 0.0:
            rising += 1
            assert predicted[0] <= action[0]
            released += predicted[0] < action[0]
        else:
            falling += 1
            assert predicted[0] == action[0]
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert rising > 10 and falling > 10 and released > 5


def test_the_slip_prediction_needs_an_inverted_lag():
    """Without an actuator (or with a rate-limited one, which is not inverted) there is no lag
    to predict over: the same stop, bit for bit."""
    for kwargs in ({}, {"actuator_time_constant": 0.03, "actuator_rate_limit": 2e4}):
        distances = []
        for p in (0.0, 0.5):
            env = make_env("wet", control_period=0.004, **kwargs)
            oracle = OracleSlipController(env, "hold", slip_prediction=p)
            assert oracle.prediction_time == 0.0
            distances.append(run_episode(env, oracle, seed=0)["stopping_distance"])
        assert distances[0] == distances[1]
    lagging = OracleSlipController(make_env("dry", actuator_time_constant=0.03), "hold", 0.5)
    assert lagging.prediction_time == pytest.approx(0.015)


@pytest.mark.parametrize("value", [-0.5, math.nan, math.inf, True, "half"])
def test_a_bad_slip_prediction_is_refused(value):
    with pytest.raises(ValueError, match=re.escape(f"slip_prediction = {value!r} must be")):
        OracleSlipController(make_env("dry"), slip_prediction=value)
