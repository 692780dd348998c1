"""Tests of the batched SB3 VecEnv: car-for-car equality with single envs, VecEnv API, wrappers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

import qcar_gym
from qcar_gym.envs.spec import OBSERVATION_MODES

ENV_ID = qcar_gym.ENV_ID
SUMMARY_KEYS = ("stopping_distance", "stopping_time", "d_ideal", "v0", "mu", "mu_peak")
#: Short episodes (10 ms control, at most 1 s) so that every car finishes several, some
#: terminated (stopped) and some truncated (time limit).
SHORT = {"control_period": 0.01, "max_episode_time": 1.0, "v0": (5.0, 12.0)}


def _close(a: float, b: float, tol: float = 1e-12) -> bool:
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


def _assert_info_close(batched: dict, single: dict, keys) -> None:
    for key in keys:
        assert _close(batched[key], single[key]), (key, batched[key], single[key])


CASES = [
    pytest.param({"road": "iso_a", "observation": "full"}, id="iso_a-full"),
    pytest.param({"road": "flat", "observation": "full"}, id="flat-full"),
    pytest.param(
        {"road": "iso_a", "observation": "sensors", "sensor_noise": 0.02}, id="iso_a-sensors"
    ),
    pytest.param(
        {
            "road": "flat",
            "observation": "sensors",
            "sensor_noise": 0.05,
            "actuator_time_constant": 0.02,
            "actuator_rate_limit": 1e5,
        },
        id="flat-sensors-actuator",
    ),
]


@pytest.mark.parametrize("kwargs", CASES)
def test_matches_single_envs_car_for_car(kwargs):
    n, seed, steps = 4, 21, 300
    kwargs = {**SHORT, **kwargs}
    venv = qcar_gym.make_batched_vec_env(n, seed=seed, step_info=True, **kwargs)
    singles = [gym.make(ENV_ID, **kwargs) for _ in range(n)]
    obs = venv.reset()
    for i, env in enumerate(singles):
        single_obs, single_info = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], single_obs)
        _assert_info_close(venv.reset_infos[i], single_info, single_info)
    rng = np.random.default_rng(seed)
    finished = {"terminated": 0, "truncated": 0}
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, size=(n, 1)).astype(np.float32)
        obs, rewards, dones, infos = venv.step(actions)
        assert rewards.dtype == np.float32 and dones.dtype == np.bool_
        for i, env in enumerate(singles):
            s_obs, s_reward, terminated, truncated, s_info = env.step(actions[i])
            # SB3 VecEnvs hand out float32 rewards; the float64 terms are in the infos
            assert rewards[i] == np.float32(s_reward)
            _assert_info_close(infos[i], s_info, s_info)
            assert dones[i] == (terminated or truncated)
            if not dones[i]:
                np.testing.assert_array_equal(obs[i], s_obs)
                assert "terminal_observation" not in infos[i]
                continue
            finished["terminated" if terminated else "truncated"] += 1
            np.testing.assert_array_equal(infos[i]["terminal_observation"], s_obs)
            assert infos[i]["TimeLimit.truncated"] == (truncated and not terminated)
            assert infos[i]["terminated"] == terminated
            _assert_info_close(infos[i], s_info, SUMMARY_KEYS)
            reset_obs, _ = env.reset()  # the batched car auto-reset from its own generator
            np.testing.assert_array_equal(obs[i], reset_obs)
    assert finished["terminated"] >= n and finished["truncated"] >= 1, finished


def test_episode_end_infos_without_step_info():
    kwargs = {**SHORT, "max_episode_time": 3.0}  # long enough for every stop
    venv = qcar_gym.make_batched_vec_env(3, seed=0, surface="dry", road="flat", **kwargs)
    venv.reset()
    done_infos = []
    for _ in range(200):
        _, _, dones, infos = venv.step(np.ones((3, 1), np.float32))
        for done, info in zip(dones, infos, strict=True):
            if done:
                done_infos.append(info)
            else:
                assert info == {}
    assert len(done_infos) >= 3
    for info in done_infos:
        assert set(SUMMARY_KEYS) <= set(info)
        assert {"terminal_observation", "TimeLimit.truncated", "slip", "distance"} <= set(info)
        assert info["stopping_distance"] == info["distance"] > 0.0
        assert info["TimeLimit.truncated"] is False and info["terminated"] is True


# --- SB3 VecEnv API -------------------------------------------------------------------------
def test_seed_reseeds_the_cars_at_the_next_reset():
    venv = qcar_gym.make_batched_vec_env(3, seed=1)
    first = venv.reset()
    assert venv.seed(40) == [40, 41, 42]
    reseeded = venv.reset()
    for i in range(3):
        single_obs, _ = gym.make(ENV_ID).reset(seed=40 + i)
        np.testing.assert_array_equal(reseeded[i], single_obs)
    assert not np.array_equal(first, reseeded)
    venv.seed(1)
    np.testing.assert_array_equal(venv.reset(), first)
    continued = venv.reset()  # no new seed: the generators continue, new episodes
    assert not np.array_equal(continued, first)


def test_set_options_per_car_and_persistent():
    venv = qcar_gym.make_batched_vec_env(2, seed=3, road="flat", control_period=0.02)
    venv.set_options({"v0": 10.0})
    venv.reset()
    assert [info["vehicle_speed"] for info in venv.reset_infos] == [10.0, 10.0]
    venv.set_options([{"surface": "ice", "v0": 6.0}, {"surface": "dry"}])
    venv.reset()
    assert [info["vehicle_speed"] for info in venv.reset_infos] == [6.0, 10.0]
    ends = {}
    while len(ends) < 2:
        _, _, dones, infos = venv.step(np.ones((2, 1), np.float32))
        for i in np.flatnonzero(dones):
            ends.setdefault(int(i), infos[i])
    assert ends[0]["mu"] == 0.1 and ends[1]["mu"] == 1.0  # ice, dry
    assert ends[0]["stopping_distance"] > 2.0 * ends[1]["stopping_distance"]
    venv.reset()  # the options stay until changed, like reset(options=...) of the single env
    assert [info["vehicle_speed"] for info in venv.reset_infos] == [6.0, 10.0]
    single = gym.make(ENV_ID, road="flat", control_period=0.02)
    single.reset(seed=4, options={"v0": 10.0})
    _, info = single.reset(options={"surface": "dry"})
    assert info["vehicle_speed"] == 10.0
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['speed'\]"):
        venv.set_options({"speed": 3.0})
        venv.reset()


def test_truncation_flags_and_dones():
    venv = qcar_gym.make_batched_vec_env(
        2, seed=0, surface="ice", control_period=0.01, max_episode_time=0.05
    )
    obs = venv.reset()
    assert obs.shape == (2, len(OBSERVATION_MODES["full"])) and obs.dtype == np.float32
    for step in range(5):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 1), np.float32))
        assert dones.shape == (2,) and rewards.shape == (2,)
        assert dones.tolist() == [step == 4] * 2
    assert all(info["TimeLimit.truncated"] is True for info in infos)
    assert all(info["terminated"] is False for info in infos)
    assert all(info["stopping_time"] == pytest.approx(0.05) for info in infos)
    assert venv.reset_infos == [{}, {}]  # SB3: reset_infos hold the last reset() call's infos


def test_vecenv_plumbing():
    venv = qcar_gym.make_batched_vec_env(3, seed=0, observation="sensors")
    assert isinstance(venv, VecEnv) and venv.num_envs == 3
    assert venv.observation_space.shape == (len(OBSERVATION_MODES["sensors"]),)
    assert venv.get_attr("observation_mode") == ["sensors"] * 3
    assert venv.get_attr("control_period", indices=[0, 2]) == [0.002, 0.002]
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 3
    assert venv.get_images() == [None] * 3
    with pytest.raises(AttributeError, match="set_attr"):
        venv.set_attr("control_period", 0.01)
    with pytest.raises(AttributeError, match="env_method"):
        venv.env_method("reset")
    with pytest.raises(RuntimeError, match="before reset"):
        venv.step(np.zeros((3, 1), np.float32))
    venv.close()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"num_envs": 0}, r"num_envs = 0 must be a positive integer"),
        ({"num_envs": 2, "render_mode": "human"}, r"render_mode='human' is not supported"),
        ({"num_envs": 2, "road": "gravel"}, r"unknown road 'gravel'; allowed"),
        ({"num_envs": 2, "control_period": 0.003}, r"control_period = 0.003"),
    ],
)
def test_bad_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        qcar_gym.make_batched_vec_env(**kwargs)


@pytest.mark.parametrize(
    "actions, match",
    [
        (np.array([[0.0], [np.nan]], np.float32), "not finite"),
        (np.array([[np.inf], [0.0]], np.float32), "not finite"),
        (np.zeros((3, 1), np.float32), r"shape \(3, 1\) must have shape \(2, 1\)"),
        (np.zeros((2, 2), np.float32), r"shape \(2, 2\) must have shape \(2, 1\)"),
        (np.zeros(1, np.float32), r"must have shape \(2, 1\)"),
    ],
    ids=["nan", "inf", "three-cars", "two-dims", "flat"],
)
def test_bad_actions(actions, match):
    venv = qcar_gym.make_batched_vec_env(2, seed=0)
    venv.reset()
    state = venv.cars.copy()
    with pytest.raises(ValueError, match=match):
        venv.step(actions)
    np.testing.assert_array_equal(venv.cars, state)  # nothing was stepped


def test_flat_actions_and_clipping():
    venv = qcar_gym.make_batched_vec_env(2, seed=0, surface="dry")
    twin = qcar_gym.make_batched_vec_env(2, seed=0, surface="dry")
    venv.reset()
    twin.reset()
    obs, *_ = venv.step(np.array([5.0, -5.0], np.float32))  # (n,) is accepted, and clipped
    twin_obs, *_ = twin.step(np.array([[1.0], [-1.0]], np.float32))
    np.testing.assert_array_equal(obs, twin_obs)
    command = OBSERVATION_MODES["full"].index("brake_command")
    assert obs[:, command].tolist() == [1.0, 0.0]


# --- SB3 wrappers and training --------------------------------------------------------------
def test_vec_monitor_and_vec_normalize():
    venv = VecNormalize(
        VecMonitor(qcar_gym.make_batched_vec_env(4, seed=2, surface="dry", **SHORT)),
        gamma=0.99,
    )
    obs = venv.reset()
    assert obs.shape == (4, len(OBSERVATION_MODES["full"]))
    episodes = []
    for _ in range(200):
        obs, rewards, dones, infos = venv.step(np.ones((4, 1), np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))
        episodes += [info["episode"] for info, done in zip(infos, dones, strict=True) if done]
        assert all("terminal_observation" in infos[i] for i in np.flatnonzero(dones))
    assert len(episodes) >= 4
    for episode in episodes:
        assert episode["r"] < 0.0 and 10 <= episode["l"] <= 150
    assert venv.obs_rms.count > 800


def test_ppo_learns_without_errors():
    venv = VecMonitor(qcar_gym.make_batched_vec_env(4, seed=0, **SHORT))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 1) and np.all(np.abs(action) <= 1.0)


@pytest.mark.parametrize(
    "dtype",
    [np.float16, np.float32, np.float64, np.dtype(">f8"), np.longdouble, np.int8, np.int64,
     np.uint8, np.bool_],
    ids=lambda d: np.dtype(d).str,
)  # fmt: skip
def test_every_numeric_action_dtype_gives_the_single_env_command(dtype):
    from qcar_gym.envs.setup import action_to_command

    values = np.array([[-1.0], [0.0], [0.25], [1.0], [3.0]]).astype(dtype)
    venv = qcar_gym.make_batched_vec_env(5, seed=0)
    venv.reset()
    venv.step(values)
    expected = [action_to_command(v) for v in values]
    assert venv.vector.batch.commands.tolist() == expected


def test_action_lists_are_converted():
    venv = qcar_gym.make_batched_vec_env(2, seed=0)
    venv.reset()
    venv.step([[0.5], [-0.5]])
    assert venv.vector.batch.commands.tolist() == [0.75, 0.25]
