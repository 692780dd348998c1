"""agents.policy: the shipped policies by name and what their configurations say."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents import LockedWheel
from agents.baselines import (
    FULL_BRAKE,
    LOW_SPEED_REASON,
    NOISE_REASON,
    START_SPEED,
    start_fail_safe_reason,
)
from agents.policy import (
    PRETRAINED,
    PRETRAINED_DIR,
    START_SAMPLES,
    UNTRAINED_NOISE_REASON,
    ChannelAdapter,
    CommandLag,
    CommandLagState,
    FailSafe,
    PolicyLoadError,
    TrainedPolicy,
    load_policy,
    resolve_model_path,
)
from qcar_gym.envs import QuarterCarBrakeEnv
from qcar_gym.envs.setup import action_of, actions_to_commands, command_of


def test_names_select_the_shipped_policies_and_paths_stay_paths(tmp_path, monkeypatch):
    assert resolve_model_path(None)[0] == resolve_model_path("full")[0]
    assert resolve_model_path("full")[0].parent in (PRETRAINED_DIR, PRETRAINED_DIR / "best")
    sensors = resolve_model_path("sensors")[0]
    assert PRETRAINED["sensors"] in sensors.parents or sensors.parent == PRETRAINED["sensors"]
    monkeypatch.chdir(tmp_path)
    with pytest.raises(PolicyLoadError, match="does not exist"):
        resolve_model_path(Path("sensors"))  # a Path is a path, not a name


@pytest.mark.parametrize("name", ["full", "sensors"])
def test_each_shipped_policy_says_how_it_was_trained(name):
    policy = load_policy(name)
    kwargs = policy.env_kwargs
    assert kwargs.get("observation", "full") == name
    assert kwargs["control_period"] == 0.004 and kwargs["action_mapping"] == "log"
    randomize = policy.config["hyperparams"]["randomize"]
    assert {"sensor_noise", "actuator_time_constant"} <= set(randomize)
    assert max(randomize["sensor_noise"]) == 0.03  # trained up to the noise it is tested at
    if name == "sensors":
        assert randomize["road"] == ["flat", "iso_b"]  # the validation's ISO A lies between
        assert kwargs["observation"] == "sensors"
        assert (kwargs["sensor_noise"], kwargs["actuator_time_constant"]) == (0.01, 0.01)
        assert policy.frame_stack == 16
        assert policy.speed_estimate  # the reference speed and slip estimates as inputs
    else:
        assert kwargs["actuator_time_constant"] == 0.002 and "sensor_noise" not in kwargs
        assert "road" not in randomize  # ISO A, the env's default road
        assert policy.frame_stack == 4
        assert not policy.speed_estimate
    assert policy.config["hyperparams"]["distill"]["rounds"] >= 1
    assert policy.config["seed"] == 0  # the shipped seed (README: the seed statistics)


def _stop(env, controller, v0: float, seed: int = 0):
    """One stop from ``v0`` [m/s] on dry: the actions, the final info and the controller's
    last fail-safe reason."""
    obs, _ = env.reset(seed=seed, options={"surface": "dry", "v0": v0})
    state, start, actions = None, True, []
    while True:
        action, state = controller.predict(obs, state, episode_start=start)
        start = False
        actions.append(np.array(action, copy=True))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return np.array(actions), info, getattr(controller, "fail_safe", "")


def test_the_trained_noise_is_the_largest_of_the_training_groups():
    for name in ("full", "sensors"):
        policy = load_policy(name)
        top = policy.layout.scale("wheel_speed")  # the v0 range top [m/s]
        assert policy.trained_noise == 0.03
        assert policy.trained_speed_noise == pytest.approx(0.03 * top)


@pytest.mark.parametrize(
    ("env_kwargs", "config", "expected"),
    [
        ({"sensor_noise": 0.02}, {}, 0.02),  # no hyperparams: the env's own noise
        ({}, {"hyperparams": {"randomize": {"actuator_time_constant": [0.01]}}}, 0.0),
        ({"sensor_noise": 0.01}, {"hyperparams": {"randomize": {"sensor_noise": [0.005]}}}, 0.01),
    ],
)
def test_the_trained_noise_is_the_largest_of_env_and_groups(env_kwargs, config, expected):
    policy = TrainedPolicy(None, None, {"v0": (10.0, 20.0), **env_kwargs}, Path("x"), config)
    assert policy.trained_noise == expected
    assert policy.trained_speed_noise == pytest.approx(expected * 20.0)


@pytest.mark.parametrize("name", ["full", "sensors"])
def test_inside_its_training_the_fail_safe_changes_nothing(name):
    """At noise 0.01 from 80 km/h the policy brakes the stop: its actions bit for bit."""
    policy = load_policy(name)
    env = QuarterCarBrakeEnv(**{**policy.env_kwargs, "sensor_noise": 0.01})
    guarded, info, reason = _stop(env, policy.for_env(env), 80 / 3.6)
    plain, plain_info, _ = _stop(env, policy.for_env(env, fail_safe=False), 80 / 3.6)
    assert reason == ""
    np.testing.assert_array_equal(guarded, plain)
    assert info["stopping_distance"] == plain_info["stopping_distance"]
    assert (guarded < 1.0).any()  # it modulates


@pytest.mark.parametrize(
    ("top_kmh", "noise", "v0_kmh", "expected"),
    [
        (200.0, 0.03, 100.0, UNTRAINED_NOISE_REASON),  # σ_v 1.67 m/s > 0.03 × 36.1 m/s
        (130.0, 0.03, 30.0, NOISE_REASON),  # σ_v 1.08 m/s > 0.1 × 8.3 m/s
        (130.0, 0.0, 8.0, LOW_SPEED_REASON),  # 2.2 m/s < START_SPEED
    ],
)
def test_outside_its_training_the_policy_brakes_fully(top_kmh, noise, v0_kmh, expected):
    """Where the rule-based ABS would not cycle either, or with more wheel-speed noise than any
    training car had, the sensors policy brakes like the locked wheel, and says why."""
    policy = load_policy("sensors")
    kwargs = {**policy.env_kwargs, "sensor_noise": noise, "v0": (v0_kmh / 3.6, top_kmh / 3.6)}
    env = QuarterCarBrakeEnv(**kwargs)
    actions, info, reason = _stop(env, policy.for_env(env), v0_kmh / 3.6)
    assert reason == expected
    assert (actions == FULL_BRAKE).all()
    _, locked, _ = _stop(env, LockedWheel(env), v0_kmh / 3.6)
    assert info["stopping_distance"] == locked["stopping_distance"]


def _guarded_stop(env, guard, seed: int, v0: float):
    """One stop from ``v0`` [m/s] on dry: the actions and the fail-safe's states."""
    obs, _ = env.reset(seed=seed, options={"surface": "dry", "v0": v0})
    state, start, actions, states = None, True, [], []
    while True:
        action, state = guard.predict(obs, state, episode_start=start)
        start = False
        actions.append(float(np.asarray(action).reshape(-1)[0]))
        states.append(state)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            return np.array(actions), states


def test_one_high_first_reading_does_not_decide_the_start():
    """From 30 km/h with noise 0.03 (σ_v 1.08 m/s) the slip cannot be resolved (σ_v > 0.1 ×
    8.3 m/s), but the first wheel-speed reading of seed 0 is 11.2 m/s, which alone would pass.
    The filtered estimate of the next observation fails the check: the policy's action until
    then, full braking from there to the end of the stop."""
    policy = load_policy("full")
    env = QuarterCarBrakeEnv(**{**policy.env_kwargs, "sensor_noise": 0.03})
    guard = policy.for_env(env)
    obs, _ = env.reset(seed=0, options={"surface": "dry", "v0": 30 / 3.6})
    first = float(obs[policy.layout.index("wheel_speed")]) * policy.layout.scale("wheel_speed")
    assert start_fail_safe_reason(first, guard.speed_noise) == ""  # one reading would pass
    actions, states = _guarded_stop(env, guard, 0, 30 / 3.6)
    bare, _, _ = _stop(env, policy.for_env(env, fail_safe=False), 30 / 3.6)
    decided = next(k for k, state in enumerate(states) if state.reasons[0])
    assert decided == 1  # the second observation
    assert states[-1].reasons == (NOISE_REASON,) and guard.fail_safe == NOISE_REASON
    assert states[-1].checked == (decided + 1,)  # the check stopped with its failure
    np.testing.assert_array_equal(actions[:decided], bare[:decided, 0])
    assert (actions[decided:] == FULL_BRAKE).all()


def test_without_noise_only_the_first_reading_decides_a_low_speed():
    """At noise 0 the estimate falls as the car brakes; a stop from just above START_SPEED is
    still the policy's (the low-speed check is made at the first observation only), one from
    just below it is braked fully from the start."""
    policy = load_policy("full")
    env = QuarterCarBrakeEnv(**policy.env_kwargs)
    actions, states = _guarded_stop(env, policy.for_env(env), 0, START_SPEED + 0.05)
    estimates = [state.estimates.observers[0].vehicle for state in states[:START_SAMPLES]]
    assert min(estimates) < START_SPEED  # a check on the estimate would have fired
    assert states[-1].reasons == ("",) and (actions < FULL_BRAKE).any()
    actions, states = _guarded_stop(env, policy.for_env(env), 0, START_SPEED - 0.05)
    assert states[0].reasons == (LOW_SPEED_REASON,) and (actions == FULL_BRAKE).all()


def test_the_start_check_keeps_the_callers_state_and_ends_after_its_samples():
    """The same state passed twice gives the same decision and leaves the caller's filter as
    it was; after START_SAMPLES observations of a stop the check no longer runs."""
    policy = load_policy("full")
    env = QuarterCarBrakeEnv(**{**policy.env_kwargs, "sensor_noise": 0.01})
    guard = policy.for_env(env)
    obs, _ = env.reset(seed=0, options={"surface": "dry", "v0": 80 / 3.6})
    _, state = guard.predict(obs, None, episode_start=True)
    before = dict(vars(state.estimates.observers[0]))
    obs, *_ = env.step(np.array([0.5], dtype=np.float32))
    _, once = guard.predict(obs, state)
    _, twice = guard.predict(obs, state)
    assert vars(state.estimates.observers[0]) == before  # the caller's filter did not move
    assert once.estimates.observers[0] is not twice.estimates.observers[0]
    assert vars(once.estimates.observers[0]) == vars(twice.estimates.observers[0]) != before
    assert state.checked == (1,) and once.checked == twice.checked == (2,)
    for _ in range(2 * START_SAMPLES):
        obs, *_ = env.step(np.array([0.5], dtype=np.float32))
        _, state = guard.predict(obs, state)
    assert state.checked == (START_SAMPLES,) and state.reasons == ("",)
    obs, *_ = env.step(np.array([0.5], dtype=np.float32))
    assert guard.predict(obs, state)[1].estimates is state.estimates  # nothing moves on


def test_the_start_check_runs_per_row_with_staggered_starts():
    """In a batch, a row's episode start restarts its check and filter alone; a state of
    another batch size starts every row anew."""
    policy = load_policy("full")
    env = QuarterCarBrakeEnv(**{**policy.env_kwargs, "sensor_noise": 0.01})
    guard = policy.for_env(env)
    rows = np.stack([env.reset(seed=s, options={"v0": 80 / 3.6})[0] for s in range(2)])
    _, state = guard.predict(rows, None, episode_start=np.array([True, True]))
    for _ in range(START_SAMPLES + 1):
        _, state = guard.predict(rows, state, episode_start=np.array([False, False]))
    assert state.checked == (START_SAMPLES, START_SAMPLES)
    kept = state.estimates.observers[0]
    _, restarted = guard.predict(rows, state, episode_start=np.array([False, True]))
    assert restarted.checked == (START_SAMPLES, 1)
    assert restarted.estimates.observers[0] is kept  # a finished check's filter is not copied
    assert restarted.estimates.observers[1].vehicle == pytest.approx(
        float(rows[1, policy.layout.index("wheel_speed")]) * policy.layout.scale("wheel_speed")
    )
    _, wider = guard.predict(np.concatenate([rows, rows[:1]]), restarted)
    assert wider.checked == (1, 1, 1) and len(wider.estimates) == 3


@pytest.mark.parametrize("period", [0.0, -0.004, float("inf"), float("nan")])
def test_the_fail_safe_refuses_a_bad_control_period(period):
    policy = load_policy("full")
    with pytest.raises(ValueError, match="control_period"):
        FailSafe(policy, policy.layout, 0.0, 0.03, 1.0, period)


def test_the_fail_safe_decides_per_env_and_per_stop():
    """A batch of two cars, one of which starts too slowly: only that row brakes fully, and an
    episode start of that row alone lets the policy brake its next stop."""
    policy = load_policy("full")
    env = QuarterCarBrakeEnv(**policy.env_kwargs)
    guard = policy.for_env(env)
    fast, _ = env.reset(seed=0, options={"v0": 80 / 3.6})
    slow, _ = env.reset(seed=0, options={"v0": 2.0})
    batch = np.stack([fast, slow])
    action, state = guard.predict(batch, None, episode_start=np.array([True, True]))
    assert state.reasons == ("", LOW_SPEED_REASON)
    assert action[1, 0] == FULL_BRAKE and action[0, 0] < FULL_BRAKE
    action, state = guard.predict(batch[::-1], state, episode_start=np.array([False, True]))
    assert state.reasons == ("", "")  # row 0 keeps its decision, row 1 re-decides (80 km/h)
    assert guard.fail_safe == ""


def test_the_fail_safe_refuses_a_state_it_did_not_return():
    policy = load_policy("full")
    env = QuarterCarBrakeEnv(**policy.env_kwargs)
    obs, _ = env.reset(seed=0)
    _, bare_state = policy.predict(obs, None, episode_start=True)
    assert bare_state is not None  # the stacked observations
    with pytest.raises(TypeError, match="pass back the FailSafeState"):
        policy.for_env(env).predict(obs, bare_state)


def test_more_noise_than_trained_on_any_channel_is_outside_the_training():
    """Noise 0.04 with a v0 range top of 80 km/h: σ_v 0.89 m/s is below the trained 1.08 m/s,
    but the accelerations' noise (0.04 of their fixed scales) is beyond the training's 0.03."""
    policy = load_policy("sensors")
    kwargs = {**policy.env_kwargs, "sensor_noise": 0.04, "v0": (60 / 3.6, 80 / 3.6)}
    env = QuarterCarBrakeEnv(**kwargs)
    guard = policy.for_env(env)
    assert guard.speed_noise < policy.trained_speed_noise
    actions, _, reason = _stop(env, guard, 70 / 3.6)
    assert reason == UNTRAINED_NOISE_REASON and (actions == FULL_BRAKE).all()


@pytest.mark.parametrize(("fail_safe", "match"), [(True, True), (False, True), (True, False)])
def test_the_comparison_runs_the_policies_behind_the_fail_safe_unless_told(fail_safe, match):
    from agents.comparison import default_controllers

    specs = default_controllers(
        ["policy", "policy_sensors"], fail_safe=fail_safe, match_actuator=match
    )
    for spec in specs:
        env = QuarterCarBrakeEnv(**spec.env_kwargs)
        assert isinstance(spec.make(env), FailSafe) == fail_safe
        ideal = QuarterCarBrakeEnv(**{**spec.env_kwargs, "actuator_time_constant": 0.0})
        assert any(isinstance(layer, CommandLag) for layer in _layers(spec.make(ideal))) == match
        record = json.loads(json.dumps(spec.record()))  # what summary.json keeps of it
        assert record["fail_safe"] is fail_safe and record["model_file"].endswith("model.zip")
        assert record["actuator_matching"] is match
        assert record["env_kwargs"]["control_period"] == 0.004
        assert ("without fail-safe" in spec.label) != fail_safe
        assert spec.label.endswith("without actuator matching") != match


def test_evaluate_refuses_the_policy_flags_without_a_policy(tmp_path, capsys):
    from agents.cli.evaluate import main

    for flag in ("--no-fail-safe", "--no-actuator-matching"):
        code = main(["--controllers", "locked,rule_based", flag, "--out", str(tmp_path)])
        assert code == 2
        assert f"{flag} is for a policy" in capsys.readouterr().err


def test_the_policy_runs_on_an_env_from_gymnasium_make():
    import gymnasium as gym

    import qcar_gym

    policy = load_policy("sensors")
    env = gym.make(qcar_gym.ENV_ID, **policy.env_kwargs)
    guard = policy.for_env(env)
    assert guard.speed_noise == pytest.approx(0.01 * policy.layout.scale("wheel_speed"))
    actions, info, reason = _stop(env, guard, 80 / 3.6)
    assert reason == "" and info["stopping_distance"] > 0 and (actions < 1.0).any()


def test_a_malformed_randomize_entry_is_refused_at_load(tmp_path):
    """The fail-safe reads the training noise from ``randomize``: a bad entry fails the load,
    naming the file, not the first ``for_env``."""
    import shutil

    run = Path(
        shutil.copytree(PRETRAINED_DIR, tmp_path / "run", ignore=shutil.ignore_patterns("sensors"))
    )
    config = json.loads((run / "config.json").read_text())
    config["hyperparams"]["randomize"] = {"sensor_noise": "0.03"}
    (run / "config.json").write_text(json.dumps(config))
    with pytest.raises(PolicyLoadError, match=r"config\.json' is invalid: randomize: sensor_noise"):
        load_policy(run)


def test_a_batch_with_one_episode_start_flag_restarts_every_row():
    """A stacking policy given a batch and one ``episode_start`` flag for all of it (as a
    one-env caller passes it) starts every row's stack anew, as a None ``state`` does."""
    policy = load_policy("full")
    assert policy.frame_stack > 1
    env = QuarterCarBrakeEnv(**policy.env_kwargs)
    rows = np.stack([env.reset(seed=s)[0] for s in range(3)])
    _, state = policy.predict(rows, None)
    _, state = policy.predict(rows * 0.5, state, episode_start=False)
    fresh, fresh_state = policy.predict(rows, None)
    restarted, restarted_state = policy.predict(rows, state, episode_start=True)
    np.testing.assert_array_equal(restarted, fresh)
    np.testing.assert_array_equal(restarted_state, fresh_state)
    _, kept = policy.predict(rows, state, episode_start=np.zeros(3, dtype=bool))
    assert not np.array_equal(kept, fresh_state)  # without a start the stack rolls on
    _, mixed = policy.predict(rows, state, episode_start=np.array([True, False, True]))
    np.testing.assert_array_equal(mixed[[0, 2]], fresh_state[[0, 2]])
    np.testing.assert_array_equal(mixed[1], kept[1])
    with pytest.raises(ValueError, match=r"episode_start of shape \(2,\) for 3 observation"):
        policy.predict(rows, state, episode_start=[True, False])


class _ScriptedActions:
    """A predictor that returns ``actions[k]`` (one per row) at its k-th call, its state k + 1."""

    def __init__(self, actions):
        self.actions = np.asarray(actions, dtype=np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        k = state or 0
        rows = self.actions[k]
        return (rows[:1, 0] if np.ndim(obs) == 1 else rows), k + 1


def _commands(actions, mapping):
    """The env's brake commands of ``actions`` (n, 1)."""
    out = np.empty(len(actions))
    actions_to_commands(np.asarray(actions, dtype=np.float32), len(actions), out, mapping)
    return out


@pytest.mark.parametrize("mapping", ["linear", "log"])
def test_the_command_lag_is_a_first_order_lag_of_the_command_per_row(mapping):
    """c_f,k = c_f,k-1 + (c_k − c_f,k-1) g, g = 1 − exp(−h/τ), c_f = 0 at a start, on the env's
    commands of varying actions; a row's episode start restarts its lag alone; the inner state
    is passed on and the caller's state is left as it was."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, size=(5, 2, 1))
    lag = CommandLag(_ScriptedActions(actions), 0.01, 0.004, mapping)
    g = 1.0 - np.exp(-0.4)
    assert lag.gain == pytest.approx(g, rel=1e-15)
    obs = np.zeros((2, 3), dtype=np.float32)
    expected = np.zeros(2)
    state = None
    for k in range(5):
        start = np.array([k == 0, k == 3])
        expected[start] = 0.0
        expected += (_commands(actions[k], mapping) - expected) * g
        before = None if state is None else state.command.copy()
        action, new_state = lag.predict(obs, state, episode_start=start)
        if state is not None:
            np.testing.assert_array_equal(state.command, before)  # the caller's is kept
        state = new_state
        assert action.shape == (2, 1) and action.dtype == np.float32
        assert isinstance(state, CommandLagState) and state.inner == k + 1
        np.testing.assert_allclose(_commands(action, mapping), expected, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(state.command, expected, rtol=1e-12)
    # one env's observation keeps its shape; a state of another batch size starts anew
    one, one_state = lag.predict(np.zeros(3, dtype=np.float32), state)
    assert one.shape == (1,) and one_state.command.shape == (1,) and one_state.inner == 1
    np.testing.assert_allclose(one_state.command, g * _commands(actions[0][:1], mapping))


def test_the_command_lag_refuses_a_bad_time_or_state():
    predictor = _ScriptedActions(np.ones((1, 1, 1)))
    for tau in (0.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match=r"time_constant = .* s and control_period"):
            CommandLag(predictor, tau, 0.004, "log")
    with pytest.raises(ValueError, match=r"mapping = 'exp'; allowed: \['linear', 'log'\]"):
        CommandLag(predictor, 0.01, 0.004, "exp")
    lag = CommandLag(predictor, 0.01, 0.004, "log")
    with pytest.raises(TypeError, match="pass back the CommandLagState"):
        lag.predict(np.zeros(3, dtype=np.float32), state=3)


def test_action_of_takes_arrays_as_it_takes_floats():
    commands = np.array([0.0, 0.01, 0.3, 1.0, 1.5])
    for mapping in ("linear", "log"):
        arrays = action_of(commands, mapping)
        assert arrays.shape == commands.shape
        np.testing.assert_array_equal(arrays, [action_of(float(c), mapping) for c in commands])
        assert arrays.dtype == np.float64 and action_of(commands.reshape(5, 1), mapping).shape == (
            5,
            1,
        )
        np.testing.assert_allclose(command_of(0.5 * (arrays[:4] + 1.0), mapping), commands[:4])
    with pytest.raises(ValueError, match=r"mapping = 'exp'; allowed"):
        action_of(0.5, "exp")


def _layers(predictor):
    """The predictor's layers from the outside in (FailSafe, CommandLag, ChannelAdapter, ...)."""
    chain = [predictor]
    while isinstance(chain[-1], (FailSafe, CommandLag, ChannelAdapter)):
        layer = chain[-1]
        chain.append(layer.policy if isinstance(layer, ChannelAdapter) else layer.predictor)
    return chain


@pytest.mark.parametrize(
    ("name", "env_lag", "expected"),
    [
        ("sensors", 0.0, 0.01),  # an ideal actuator: all of the nominal 10 ms
        ("sensors", 0.002, 0.008),
        ("sensors", 0.01, None),  # its nominal actuator
        ("sensors", 0.03, None),  # slower: nothing to match
        ("full", 0.0, 0.002),
        ("full", 0.002, None),
        ("full", 0.002 * (1 - 1e-12), None),  # a last-bit difference is no faster actuator
    ],
)
def test_for_env_matches_only_an_actuator_faster_than_the_nominal_one(name, env_lag, expected):
    policy = load_policy(name)
    env = QuarterCarBrakeEnv(**{**policy.env_kwargs, "actuator_time_constant": env_lag})
    layers = _layers(policy.for_env(env))
    assert isinstance(layers[0], FailSafe) and layers[-1] is policy
    lags = [layer for layer in layers if isinstance(layer, CommandLag)]
    if expected is None:
        assert lags == []
    else:
        assert len(lags) == 1 and lags[0].time_constant == pytest.approx(expected)
        assert lags[0].mapping == "log"
    assert isinstance(layers[-2], ChannelAdapter) == (env_lag == 0.0)  # no actuator channel
    bare = _layers(policy.for_env(env, fail_safe=False, match_actuator=False))
    assert not any(isinstance(layer, (FailSafe, CommandLag)) for layer in bare)
    unguarded = _layers(policy.for_env(env, fail_safe=False))
    assert not isinstance(unguarded[0], FailSafe)
    assert any(isinstance(layer, CommandLag) for layer in unguarded) == (expected is not None)


def test_on_an_ideal_actuator_the_sensors_policy_stops_shorter_with_its_nominal_lag():
    """The sensors policy (trained on 2-30 ms actuators, nominal 10 ms) on an ideal actuator:
    without the lag match it switches between little and full torque from one period to the
    next; with it, the torque it asks for changes less and the stop is shorter."""
    policy = load_policy("sensors")
    env = QuarterCarBrakeEnv(
        **{**policy.env_kwargs, "sensor_noise": 0.0, "actuator_time_constant": 0.0}
    )
    matched, info, _ = _stop(env, policy.for_env(env), 100 / 3.6)
    raw, raw_info, _ = _stop(env, policy.for_env(env, match_actuator=False), 100 / 3.6)

    def swing(actions):  # mean |Δc| per control period
        return np.abs(np.diff(command_of(0.5 * (actions.ravel() + 1.0), "log"))).mean()

    assert swing(matched) < 0.5 * swing(raw)
    assert info["stopping_distance"] < raw_info["stopping_distance"]
