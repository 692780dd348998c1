"""Tests of QuarterCarBrake-v0: API checkers, vectorisation, determinism, physics, errors."""

from __future__ import annotations

import copy
import math
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import qcar_gym
from qcar_gym.envs import QuarterCarBrakeEnv
from qcar_gym.envs.episode import ENV_ROADS, RESET_OPTIONS
from qcar_gym.envs.rendering import HEIGHT, WIDTH
from qcar_gym.envs.spec import OBSERVATION_MODES
from qcar_gym.model.parameters import GRAVITY

ENV_ID = qcar_gym.ENV_ID
ACTUATOR = {"actuator_time_constant": 0.02, "actuator_rate_limit": 1e5}
SURFACES = ("dry", "wet", "snow", "ice", "random")
#: check_env also builds the env with render_mode="human"; on a machine without a display the
#: renderer's one "no display" warning is the documented behaviour, not an API problem.
NO_DISPLAY_WARNING = r".*render_mode='human' needs a display"


def _kwargs(observation: str, actuator: bool, **extra) -> dict:
    kwargs = {"observation": observation, **extra}
    if observation == "sensors":
        kwargs["sensor_noise"] = 0.01
    if actuator:
        kwargs.update(ACTUATOR)
    return kwargs


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 1)).astype(np.float32)


def _rollout(env, seed, actions, options=None):
    """Observations, rewards, flags and infos over ``actions`` (resetting at episode ends)."""
    obs, info = env.reset(seed=seed, options=options)
    observations, rewards, flags, infos = [obs], [], [], [info]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        flags.append((terminated, truncated))
        infos.append(info)
        if terminated or truncated:
            obs, info = env.reset()
            observations.append(obs)
            infos.append(info)
    return observations, rewards, flags, infos


def _assert_same_rollout(a, b) -> None:
    obs_a, rew_a, flags_a, infos_a = a
    obs_b, rew_b, flags_b, infos_b = b
    assert len(obs_a) == len(obs_b)
    for x, y in zip(obs_a, obs_b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert rew_a == rew_b
    assert flags_a == flags_b
    assert infos_a == infos_b


def _run_episode(env, policy, seed=0, options=None):
    """Step ``policy(obs, info)`` to the episode's end; return the infos and rewards."""
    obs, info = env.reset(seed=seed, options=options)
    infos, rewards = [info], []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        infos.append(info)
        rewards.append(reward)
        assert not (terminated and truncated)
        if terminated or truncated:
            return infos, rewards, terminated, truncated


# --- API checkers ---------------------------------------------------------------------------
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
@pytest.mark.parametrize("actuator", [False, True], ids=["ideal", "actuator"])
@pytest.mark.parametrize("observation", ["full", "sensors"])
def test_checkers_pass_without_warnings(observation, actuator, render_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=NO_DISPLAY_WARNING)
        env = gym.make(ENV_ID, render_mode=render_mode, **_kwargs(observation, actuator))
        gym_check_env(env.unwrapped)
        sb3_check_env(env)
        env.close()
    expected = len(OBSERVATION_MODES[observation]) + int(actuator)
    assert env.observation_space.shape == (expected,)


# --- vectorisation --------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["sync", "async"])
def test_gymnasium_make_vec(mode):
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode, v0=15.0, surface="dry")
    try:
        obs, _ = envs.reset(seed=3)
        assert obs.shape == (2, len(OBSERVATION_MODES["full"]))
        for _ in range(10):
            obs, reward, _, _, infos = envs.step(envs.action_space.sample())
            assert envs.observation_space.contains(obs)
            assert reward.shape == (2,) and np.all(np.isfinite(reward))
        assert "slip" in infos
        assert not np.array_equal(obs[0], obs[1])  # seeds 3 and 4 draw different roads
    finally:
        envs.close()


@pytest.mark.parametrize("vec_env_cls", [DummyVecEnv, SubprocVecEnv])
def test_sb3_make_vec_env(vec_env_cls):
    venv = make_vec_env(
        "qcar_gym:QuarterCarBrake-v0",
        n_envs=2,
        seed=5,
        vec_env_cls=vec_env_cls,
        env_kwargs={"v0": 12.0, "surface": "dry", "control_period": 0.01},
    )
    try:
        obs = venv.reset()
        assert obs.shape == (2, len(OBSERVATION_MODES["full"]))
        finished = 0
        for _ in range(200):  # a stop from 12 m/s on dry takes ~1 s: both cars auto-reset
            obs, rewards, dones, infos = venv.step(np.ones((2, 1), dtype=np.float32))
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))
            for done, info in zip(dones, infos, strict=True):
                if done:
                    finished += 1
                    assert "terminal_observation" in info and info["stopping_distance"] > 0.0
        assert finished >= 2
    finally:
        venv.close()


# --- determinism, pickling, copying ---------------------------------------------------------
@pytest.mark.parametrize("observation", ["full", "sensors"])
def test_same_seed_same_episode(observation):
    kwargs = _kwargs(observation, actuator=True, v0=(10.0, 15.0), control_period=0.004)
    actions = _actions(1500, seed=1)  # about two stops on random surfaces
    a = _rollout(gym.make(ENV_ID, **kwargs), 11, actions)
    b = _rollout(gym.make(ENV_ID, **kwargs), 11, actions)
    _assert_same_rollout(a, b)
    assert any(terminated or truncated for terminated, truncated in a[2])
    c = _rollout(gym.make(ENV_ID, **kwargs), 12, actions)
    assert not np.array_equal(a[0][0], c[0][0]) or a[1] != c[1]


@pytest.mark.parametrize("clone", ["pickle", "deepcopy"])
@pytest.mark.parametrize("observation", ["full", "sensors"])
def test_clone_mid_episode_continues_identically(clone, observation):
    env = gym.make(ENV_ID, render_mode="rgb_array", **_kwargs(observation, actuator=True))
    env.reset(seed=7)
    for action in _actions(100, seed=2):
        env.step(action)
    env.render()  # the copy carries the renderer too
    env.unwrapped.snapshot()  # cached in the env: the twin must build its own
    twin = pickle.loads(pickle.dumps(env)) if clone == "pickle" else copy.deepcopy(env)
    assert twin.unwrapped.snapshot().time == env.unwrapped.snapshot().time
    assert not twin.unwrapped.snapshot().state.flags.writeable
    actions = _actions(200, seed=3)
    steps = [env.step(a) for a in actions]  # the original first: the twin must not share state
    twin_steps = [twin.step(a) for a in actions]
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(steps, twin_steps, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, te1, tr1, i1) == (r2, te2, tr2, i2)
    np.testing.assert_array_equal(env.render(), twin.render())
    # and the episode draws after the clone point continue identically too
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])


# --- physics through the env ----------------------------------------------------------------
def test_random_actions_stay_in_bounds_on_all_surfaces_and_roads():
    """A short version of the benchmark's 10⁶ random-action steps: bounds, finiteness, rewards."""
    rng = np.random.default_rng(0)
    steps_per_case = 1400  # 15 cases, about 21k steps
    episodes = 0
    for case, (surface, road) in enumerate((s, r) for s in SURFACES for r in ENV_ROADS):
        observation = ("full", "sensors")[case % 2]
        kwargs = _kwargs(observation, actuator=case % 3 == 0, surface=surface, road=road)
        env = gym.make(ENV_ID, max_episode_time=1.0, **kwargs)
        env.reset(seed=100 + case)
        for _ in range(steps_per_case):
            action = rng.uniform(-1.5, 1.5, size=(1,)).astype(np.float32)  # some out of range
            obs, reward, terminated, truncated, info = env.step(action)
            assert env.observation_space.contains(obs), (surface, road, obs)
            assert np.all(np.isfinite(obs))
            assert math.isfinite(reward)
            assert reward == info["reward_distance"] + info["reward_slip"]
            assert info["reward_slip"] <= 0.0
            assert 0.0 <= info["slip"] <= 1.0 and 0.0 < info["slip_target"] < 0.5
            assert not (terminated and truncated)
            if terminated or truncated:
                episodes += 1
                env.reset()
    assert episodes >= 15


@pytest.mark.parametrize("road", ["iso_a", "iso_b"])
def test_reset_finds_the_static_equilibrium_on_rough_roads(road):
    """Every drawn road must give a start state (the tire may sit in a dip at the start)."""
    env = QuarterCarBrakeEnv(road=road, v0=20.0)
    failures = {}
    for seed in range(40):
        try:
            env.reset(seed=seed)
        except Exception as error:  # collect them all for the message
            failures[seed] = f"road_seed {env.episode.road_seed}: {error!r}"
            continue
        assert np.all(np.isfinite(env.state))
    assert not failures, failures


@pytest.mark.parametrize("surface", ["dry", "snow"])
def test_final_info_stopping_figures(surface):
    env = gym.make(ENV_ID, surface=surface, road="flat", v0=(15.0, 25.0), reward_slip_weight=0.3)
    infos, rewards, terminated, truncated = _run_episode(env, lambda o, i: [0.0], seed=4)
    final = infos[-1]
    assert terminated and not truncated
    assert final["vehicle_speed"] < 1.0 <= infos[-2]["vehicle_speed"]
    for key in ("stopping_distance", "stopping_time", "d_ideal", "v0", "mu", "mu_peak"):
        assert key in final
        assert all(key not in info for info in infos[:-1])
    assert final["stopping_distance"] == final["distance"]
    assert final["stopping_time"] == pytest.approx(final["time"])
    assert final["stopping_time"] == pytest.approx(0.002 * (len(infos) - 1), abs=1e-9)
    v0, mu_peak = final["v0"], final["mu_peak"]
    assert 15.0 <= v0 <= 25.0
    assert final["d_ideal"] == pytest.approx(v0**2 / (2.0 * mu_peak * GRAVITY), rel=1e-12)
    assert mu_peak > final["mu"]  # the base tire's peak is above μ_n (Rill's TMeasy data)
    # a stop cannot be shorter than the ideal one; a half-torque stop is not absurdly long
    assert final["d_ideal"] < final["stopping_distance"] < 5.0 * final["d_ideal"]
    # the distance rewards add up to -w_d (d_stop / d_ideal - 1 + v_stop² / v0²)
    total_distance = sum(info["reward_distance"] for info in infos[1:])
    v_stop = final["vehicle_speed"]
    expected = -(final["stopping_distance"] / final["d_ideal"] - 1.0 + v_stop**2 / v0**2)
    assert total_distance == pytest.approx(expected, rel=1e-9)
    assert sum(rewards) == pytest.approx(
        sum(i["reward_distance"] + i["reward_slip"] for i in infos)
    )


def _stop_distance(policy, **kwargs) -> dict:
    env = gym.make(ENV_ID, road="flat", v0=20.0, **kwargs)
    return _run_episode(env, policy, seed=3)[0][-1]


def _slip_switching(obs, info):
    return [1.0 if info["slip"] < info["slip_target"] else -1.0]


def test_locked_wheel_is_longer_than_slip_control():
    locked = _stop_distance(lambda o, i: [1.0], surface="dry", control_period=0.004)
    controlled = _stop_distance(_slip_switching, surface="dry", control_period=0.004)
    d_ideal = locked["d_ideal"]
    assert locked["slip"] == pytest.approx(1.0, abs=0.01)
    assert 1.15 * d_ideal < locked["stopping_distance"] < 1.6 * d_ideal  # μ_slide < μ_peak
    assert controlled["stopping_distance"] < 0.9 * locked["stopping_distance"]
    assert d_ideal * 0.99 < controlled["stopping_distance"] < 1.1 * d_ideal


@pytest.mark.parametrize("surface", ["dry", "wet", "snow", "ice"])
def test_no_policy_beats_the_ideal_stop(surface):
    # A bang-bang brake (0 <-> T_max every step) once exploited the linearised tire force of the
    # joint step (13 % shorter than d_ideal on ice); the secant tire step bounds it by μ F_z.
    info = _stop_distance(_slip_switching, surface=surface, control_period=0.004)
    # stopping at 1 m/s instead of 0 saves (1/20)² = 0.25 % of d_ideal
    assert info["stopping_distance"] > 0.99 * info["d_ideal"], info


def _switching_stop_with_step(surface: float, h: float) -> float:
    """Bang-bang stop from 20 m/s, switching every 2 ms, integrated with step h; d/d_ideal."""
    from qcar_gym.envs.episode import Episode, episode_arrays
    from qcar_gym.envs.kernel import _slip_and_target
    from qcar_gym.integrators.modified_euler import step_joint
    from qcar_gym.model.parameters import QuarterCarParameters

    arrays = episode_arrays(Episode(20.0, surface, "flat", 0, None, 0), QuarterCarParameters())
    x, x_new = arrays.x0.copy(), np.empty(13)
    substeps, k, command = round(0.002 / h), 0, 0.0
    while x[6] > 1.0:
        if k % substeps == 0:
            slip, target = _slip_and_target(arrays.params, arrays.road, x)
            command = 2000.0 if slip < target else 0.0
        step_joint(arrays.params, arrays.road, x, 0.0, command, h, x_new)
        x[:] = x_new
        k += 1
    return x[0] / arrays.d_ideal


@pytest.mark.parametrize("mu", [1.0, 0.65, 0.1])
def test_switching_brake_stop_agrees_with_a_finer_integration(mu):
    # the harshest input for the 2 ms step: the brake switched 0 <-> T_max every step. The
    # env's stopping distance must agree with a 10x finer integration of the same controller
    # (an integration error, not an exploit: the old linearised tire force was 13 % off on ice)
    coarse = _switching_stop_with_step(mu, 0.002)
    fine = _switching_stop_with_step(mu, 0.0002)
    assert abs(coarse / fine - 1.0) < 0.05, (coarse, fine)
    assert fine > 0.99


def test_terminated_below_stop_speed_and_truncated_at_max_time():
    env = gym.make(ENV_ID, surface="dry", road="flat", v0=5.0, stop_speed=0.5)
    infos, _, terminated, truncated = _run_episode(env, lambda o, i: [1.0])
    assert terminated and not truncated
    assert infos[-1]["vehicle_speed"] < 0.5 <= infos[-2]["vehicle_speed"]
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step([0.0])

    env = gym.make(ENV_ID, surface="ice", max_episode_time=0.05, control_period=0.01)
    infos, _, terminated, truncated = _run_episode(env, lambda o, i: [0.0])
    assert truncated and not terminated
    assert len(infos) == 6 and infos[-1]["time"] == pytest.approx(0.05)
    assert infos[-1]["stopping_time"] == pytest.approx(0.05)
    assert "stopping_distance" in infos[-1]


# --- control period, μ-jump, sensor noise ---------------------------------------------------
@pytest.mark.parametrize("period, substeps", [(0.004, 2), (0.01, 5)])
def test_control_period_substeps(period, substeps):
    kwargs = {"surface": "wet", "road": "iso_a", "v0": 20.0, **ACTUATOR}
    slow = gym.make(ENV_ID, control_period=period, **kwargs)
    fast = gym.make(ENV_ID, **kwargs)
    assert slow.unwrapped.setup.substeps == substeps
    slow.reset(seed=9)
    fast.reset(seed=9)
    for action in _actions(40, seed=4):
        _, reward, *_, info = slow.step(action)
        fast_reward = sum(fast.step(action)[1] for _ in range(substeps))
        assert info["time"] == pytest.approx(fast.unwrapped.snapshot().time, abs=1e-12)
        # the same command held over the substeps: the same state, bit for bit
        np.testing.assert_array_equal(slow.unwrapped.state, fast.unwrapped.state)
        assert reward == pytest.approx(fast_reward, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize("period", [0.003, 0.0, -0.002, float("nan")])
def test_control_period_not_a_multiple_raises(period):
    with pytest.raises(ValueError, match=rf"control_period = {period!r}"):
        gym.make(ENV_ID, control_period=period)


@pytest.mark.parametrize("through", ["constructor", "reset"])
def test_mu_jump_changes_the_surface_mid_stop(through):
    kwargs = {"surface": "dry", "road": "flat", "v0": 20.0}
    jump = {"x": 5.0, "surface": "ice"}
    plain = gym.make(ENV_ID, **kwargs)
    if through == "constructor":
        jumped = gym.make(ENV_ID, mu_jump=jump, **kwargs)
        options = None
    else:
        jumped = gym.make(ENV_ID, **kwargs)
        options = {"mu_jump": jump}
    policy = lambda o, i: [-0.3]  # noqa: E731
    before, _, _, _ = _run_episode(plain, policy)
    after, _, _, _ = _run_episode(jumped, policy, options=options)
    n_before = sum(info["distance"] < 4.9 for info in before)
    assert before[:n_before] == after[:n_before]  # identical up to the jump
    ahead = [info for info in after if info["distance"] > 5.2]
    assert all(info["slip_target"] < 0.5 * before[0]["slip_target"] for info in ahead)
    assert after[-1]["stopping_distance"] > 2.0 * before[-1]["stopping_distance"]
    assert after[-1]["mu"] == before[-1]["mu"] == 1.0  # μ at the start
    if through == "reset":  # the option stays until changed
        again, _, _, _ = _run_episode(jumped, policy)
        assert again[-1]["stopping_distance"] == after[-1]["stopping_distance"]
        cleared, _, _, _ = _run_episode(jumped, policy, options={"mu_jump": None})
        assert cleared[-1]["stopping_distance"] == before[-1]["stopping_distance"]


def test_sensor_noise_is_reproducible_and_leaves_the_physics_alone():
    base = {"observation": "sensors", "surface": "wet", "v0": 20.0}
    actions = _actions(300, seed=5)
    clean = gym.make(ENV_ID, **base)
    noisy = [gym.make(ENV_ID, sensor_noise=0.02, **base) for _ in range(2)]
    obs_clean = [clean.reset(seed=1)[0]] + [clean.step(a)[0] for a in actions]
    runs = []
    for env in noisy:
        runs.append([env.reset(seed=1)[0]] + [env.step(a)[0] for a in actions])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))
    difference = np.array(runs[0]) - np.array(obs_clean)
    assert np.all(difference[:, 2] == 0.0)  # the brake command is not measured: no noise
    unclipped = np.abs(np.array(obs_clean)[:, [0, 1, 3]]) < 0.9
    assert 0.01 < np.std(difference[:, [0, 1, 3]][unclipped]) < 0.03
    np.testing.assert_array_equal(noisy[0].unwrapped.state, clean.unwrapped.state)
    other = gym.make(ENV_ID, sensor_noise=0.02, **base)
    other_obs = [other.reset(seed=2)[0]] + [other.step(a)[0] for a in actions]
    assert not np.array_equal(np.array(other_obs), np.array(runs[0]))


# --- rendering ------------------------------------------------------------------------------
def test_rgb_array_frames():
    env = gym.make(ENV_ID, render_mode="rgb_array", surface="wet", road="iso_b", v0=20.0)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (HEIGHT, WIDTH, 3) and first.dtype == np.uint8
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 20
    for _ in range(50):
        env.step([0.5])
    second = env.render()
    assert second.shape == first.shape and not np.array_equal(first, second)
    env.close()
    third = env.render()  # a closed env renders again on demand
    np.testing.assert_array_equal(second, third)


def test_render_without_mode_and_before_reset():
    env = QuarterCarBrakeEnv(render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="before reset"):
        env.render()
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert QuarterCarBrakeEnv().render() is None


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="display detection via $DISPLAY")
def test_human_mode_without_display_warns_once(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = QuarterCarBrakeEnv(render_mode="human", surface="dry")
    with pytest.warns(UserWarning, match="needs a display") as record:
        env.reset(seed=0)  # renders
        for _ in range(3):
            env.step([0.0])
        assert env.render() is None
    assert sum("needs a display" in str(w.message) for w in record) == 1
    env.close()


@pytest.mark.filterwarnings("ignore:.*non-interactive:UserWarning")
def test_human_mode_window_path(monkeypatch):
    """The window code path, with the Agg backend standing in for a display."""
    plt = pytest.importorskip("matplotlib.pyplot")
    from qcar_gym.envs.rendering import QuarterCarRenderer

    monkeypatch.setattr(QuarterCarRenderer, "_has_display", staticmethod(lambda mpl: True))
    env = QuarterCarBrakeEnv(render_mode="human", surface="wet")
    env.reset(seed=0)
    for _ in range(3):
        env.step([0.5])
    renderer = env._renderer
    figure = renderer._figure
    assert figure is not None and plt.fignum_exists(figure.number)
    shown = np.asarray(renderer._image_artist.get_array())
    np.testing.assert_array_equal(shown, renderer.frame(env.snapshot()))
    clone = copy.deepcopy(env)  # the window is not copied
    assert clone._renderer._figure is None
    env.close()
    assert not plt.fignum_exists(figure.number)


def test_env_import_and_step_import_no_renderer_or_matplotlib():
    code = (
        "import sys, gymnasium as gym, qcar_gym\n"
        "before = 'matplotlib' in sys.modules\n"
        "env = gym.make('QuarterCarBrake-v0', render_mode='rgb_array')\n"
        "env.reset(seed=0); env.step([0.0])\n"
        "assert 'qcar_gym.envs.rendering' not in sys.modules\n"
        "env.render()\n"
        "assert 'qcar_gym.envs.rendering' in sys.modules\n"
        "assert before or 'matplotlib' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# --- bad input ------------------------------------------------------------------------------
def test_step_before_reset():
    with pytest.raises(RuntimeError, match=r"before reset\(\)"):
        QuarterCarBrakeEnv().step(np.zeros(1, np.float32))


@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([np.nan], np.float32), "not finite"),
        (np.array([np.inf], np.float32), "not finite"),
        (np.zeros(2, np.float32), r"must have shape \(1,\)"),
        (np.zeros((1, 1), np.float32), r"must have shape \(1,\)"),
        (np.zeros(0, np.float32), r"must have shape \(1,\)"),
    ],
    ids=["nan", "inf", "two", "2d", "empty"],
)
def test_malformed_action(action, match):
    env = QuarterCarBrakeEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_out_of_range_action_is_clipped():
    env = QuarterCarBrakeEnv(surface="dry")
    env.reset(seed=0)
    obs, *_ = env.step(np.array([7.0], np.float32))
    assert obs[OBSERVATION_MODES["full"].index("brake_command")] == 1.0  # last command / T_max


def test_unknown_reset_option():
    env = QuarterCarBrakeEnv()
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['speed'\]; allowed") as err:
        env.reset(seed=0, options={"speed": 10.0})
    assert all(name in str(err.value) for name in RESET_OPTIONS)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"v0": -5.0}, r"v0 = -5.0: .* outside the allowed range \(0, 55.556\]"),
        ({"v0": (10.0, 80.0)}, r"80.0 m/s is outside the allowed range"),
        (
            {"surface": "tarmac"},
            r"unknown surface 'tarmac'; allowed: \['dry', 'ice', 'snow', 'wet'",
        ),
        ({"surface": 2.0}, r"μ_n = 2.0 is outside the allowed range \[0.05, 1.5\]"),
        ({"road": "gravel"}, r"unknown road 'gravel'; allowed: \['flat', 'iso_a', 'iso_b'\]"),
        ({"observation": "pixels"}, r"observation = 'pixels'; allowed: \['full', 'sensors'\]"),
        ({"render_mode": "ansi"}, r"render_mode = 'ansi'; allowed: \['rgb_array', 'human'\]"),
        ({"stop_speed": 2.0}, r"stop_speed = 2.0 m/s is outside the allowed range \[0.05, 1\]"),
        ({"sensor_noise": -0.1}, r"sensor_noise = -0.1 is outside the allowed range \[0, inf\)"),
        ({"mu_jump": {"x": 5.0}}, r"mu_jump = .* exactly the keys 'x' and 'surface'"),
        ({"surface": "random_narrow"}, r"or 'random_wide' \(μ_n log-uniform in \(0.05, 1.5\)\)"),
        ({"reward_normalization": "step"}, r"allowed: \['episode', 'time'\]"),
    ],
    ids=lambda v: str(v) if isinstance(v, dict) else "",
)
@pytest.mark.filterwarnings("ignore:.*render_mode='ansi' that is not in the possible")
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(ENV_ID, **kwargs)


@pytest.mark.parametrize(
    "options, match",
    [
        ({"v0": -5.0}, r"v0 = -5.0: .* outside the allowed range"),
        ({"surface": "tarmac"}, r"unknown surface 'tarmac'; allowed"),
        ({"road": "gravel"}, r"unknown road 'gravel'; allowed"),
        ({"road_seed": -1}, r"road_seed = -1 must be a non-negative integer"),
    ],
)
def test_bad_reset_options(options, match):
    env = QuarterCarBrakeEnv()
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize("surface", ["dry", "ice"])
def test_time_normalised_rewards_are_the_episode_ones_times_t_ideal(surface):
    """Same stop, both normalisations: each step's terms differ by t_ideal = 2 d_ideal / v0
    exactly, and the observations and the physics not at all."""
    options = {"surface": surface, "v0": 20.0, "road": "flat"}
    a, b = (
        QuarterCarBrakeEnv(control_period=0.01),
        QuarterCarBrakeEnv(control_period=0.01, reward_normalization="time"),
    )
    a.reset(seed=3, options=options)
    b.reset(seed=3, options=options)
    rng = np.random.default_rng(0)
    done = False
    while not done:
        action = rng.uniform(-1.0, 1.0, 1).astype(np.float32)
        oa, _, ta, ua, ia = a.step(action)
        ob, _, tb, ub, ib = b.step(action)
        np.testing.assert_array_equal(oa, ob)
        assert (ta, ua) == (tb, ub)
        done = ta or ua
    t_ideal = 2.0 * ia["d_ideal"] / ia["v0"]
    assert ib["reward_distance"] == pytest.approx(ia["reward_distance"] * t_ideal, rel=1e-12)
    assert ib["reward_slip"] == pytest.approx(ia["reward_slip"] * t_ideal, rel=1e-12)
    assert (t_ideal > 10.0) == (surface == "ice")
