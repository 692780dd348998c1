"""The env's tables (qcar_gym.envs.spec, qcar_gym.envs.setup) and what is derived from them."""

from __future__ import annotations

import dataclasses
import inspect
import math
import re

import numpy as np
import pytest

from qcar_gym.envs import QuarterCarBrakeEnv
from qcar_gym.envs import kernel as K
from qcar_gym.envs.setup import (
    ARGUMENTS,
    LOG_MAPPING_SPAN,
    EnvSetup,
    action_to_command,
    actions_to_commands,
)
from qcar_gym.envs.spec import (
    CAR_INDEX,
    CAR_SIZE,
    CHANNELS,
    CONFIG_SLOTS,
    MAX_CHANNELS,
    NOISY_CHANNELS,
    OBSERVATION_MODES,
    ObservationLayout,
    observation_table,
    pack_config,
)
from qcar_gym.errors import SimulationDivergedError
from qcar_gym.model import layout as L

DOC = inspect.cleandoc(QuarterCarBrakeEnv.__doc__ or "")


@pytest.mark.parametrize("mode", list(OBSERVATION_MODES))
def test_docstring_shows_the_spec_tables(mode):
    assert observation_table(mode) in DOC


def test_docstring_documents_every_argument():
    section = DOC.split("## Arguments", 1)[1].split("## Version History", 1)[0]
    documented = set(re.findall(r"``(\w+)``", section))
    missing = [a.name for a in ARGUMENTS if a.name not in documented]
    assert not missing, f"arguments missing from the docstring: {missing}"


@pytest.mark.parametrize("mode", list(OBSERVATION_MODES))
@pytest.mark.parametrize("actuator", [False, True])
def test_space_and_kernel_follow_the_layout(mode, actuator):
    kwargs = {"observation": mode, "actuator_time_constant": 0.02 if actuator else 0.0}
    env = QuarterCarBrakeEnv(surface="wet", road="flat", v0=20.0, **kwargs)
    layout = env.observation_layout
    assert layout.names == OBSERVATION_MODES[mode] + (("brake_torque_limit",) if actuator else ())
    assert env.observation_space.shape == (layout.size,)
    np.testing.assert_array_equal(env.observation_space.low, layout.low)
    np.testing.assert_array_equal(env.observation_space.high, layout.high)
    assert K.observation_size(env.config) == layout.size


@pytest.mark.parametrize("mode", list(OBSERVATION_MODES))
def test_unscaled_channels_are_the_physical_values(mode):
    env = QuarterCarBrakeEnv(
        surface="dry", road="flat", v0=25.0, observation=mode, actuator_time_constant=0.02
    )
    env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(np.array([0.2], np.float32))
    car = env.snapshot()
    layout = env.observation_layout
    expected = {
        "vehicle_speed": car.vehicle_speed,
        "wheel_speed": car.wheel_speed * env.wheel_radius,
        "slip": car.slip,
        "wheel_acceleration": car.wheel_acceleration * env.wheel_radius,
        "brake_command": car.brake_command * env.torque_max,
        "longitudinal_acceleration": car.longitudinal_acceleration,
        "brake_torque_limit": car.brake_torque_limit,
    }
    for name, channel in zip(layout.names, layout.channels, strict=True):
        scale = layout.scale(name)
        clipped = min(max(expected[name] / scale, channel.low), channel.high) * scale
        value = float(layout.unscale(obs, name))
        assert value == pytest.approx(clipped, rel=1e-6, abs=1e-6 * scale), name


def test_layout_lookup_errors_name_the_channels():
    layout = ObservationLayout(mode="sensors", actuator=False, speed_scale=30.0)
    assert layout.index("longitudinal_acceleration") == 3
    with pytest.raises(ValueError, match=r"'vehicle_speed' is not in the 'sensors' observation"):
        layout.index("vehicle_speed")
    with pytest.raises(ValueError, match=r"observation = 'pixels'; allowed"):
        ObservationLayout(mode="pixels", actuator=False, speed_scale=30.0)


@pytest.mark.parametrize("mode", list(OBSERVATION_MODES))
def test_noise_goes_only_to_the_noisy_channels(mode):
    kwargs = {"surface": "wet", "road": "flat", "v0": 20.0, "observation": mode}
    clean, noisy = QuarterCarBrakeEnv(**kwargs), QuarterCarBrakeEnv(sensor_noise=0.01, **kwargs)
    a, _ = clean.reset(seed=1)
    b, _ = noisy.reset(seed=1)
    layout = clean.observation_layout
    for name in layout.names:
        i = layout.index(name)
        if name in NOISY_CHANNELS[mode]:
            assert a[i] != b[i], name
        else:
            assert a[i] == b[i], name


def test_slot_tables_are_consistent():
    assert sorted(CAR_INDEX.values()) == list(range(L.N_STATES, CAR_SIZE))
    assert len({c.name for c in CHANNELS}) == len(CHANNELS)
    assert max(len(names) for names in OBSERVATION_MODES.values()) + 1 <= MAX_CHANNELS
    for mode, noisy in NOISY_CHANNELS.items():
        assert set(noisy) <= set(OBSERVATION_MODES[mode])


def test_pack_config_names_missing_and_unknown_values():
    layout = ObservationLayout(mode="full", actuator=False, speed_scale=30.0)
    values = {s.name: 1.0 for s in CONFIG_SLOTS if s.name != "observation_size"}
    config = pack_config(values, layout)
    assert config[K.K_OBS_SIZE] == layout.size
    del values["stop_speed"]
    with pytest.raises(ValueError, match=r"missing \['stop_speed'\], unknown \['speed'\]"):
        pack_config({**values, "speed": 1.0}, layout)


def test_unknown_argument_lists_the_allowed_ones():
    with pytest.raises(TypeError, match=r"unknown QuarterCarBrake-v0 argument\(s\) \['tyre'\]"):
        EnvSetup.from_kwargs(tyre="slick")


def test_numpy_scalars_are_numbers():
    setup = EnvSetup.from_kwargs(control_period=np.float32(0.01), brake_torque_max=np.int64(1500))
    assert setup.substeps == 5 and setup.torque_max == 1500.0


def test_snapshot_is_a_read_only_copy():
    env = QuarterCarBrakeEnv(surface="dry", road="flat", v0=20.0)
    with pytest.raises(RuntimeError, match="before reset"):
        env.snapshot()
    env.reset(seed=0)
    before = env.snapshot()
    env.step(np.array([1.0], np.float32))
    after = env.snapshot()
    assert after.time > before.time and before.time == 0.0
    assert after.distance > before.distance
    with pytest.raises(ValueError, match="read-only"):
        before.state[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        before.episode.packed_parameters[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        before.slip = 0.5  # type: ignore[misc]
    assert before.episode.mu_peak == env.episode_summary()["mu_peak"]
    assert env.snapshot() is after  # one copy per instant, however often it is asked for
    env.reset(seed=1)
    again = env.snapshot()  # a reset is a new instant
    assert again.time == 0.0 and again.distance == 0.0 and after.time > 0.0
    assert again.episode is env.episode_view is not after.episode


def test_divergence_error_names_method_time_step_and_state():
    setup = EnvSetup.from_kwargs()
    car = np.zeros(CAR_SIZE)
    car[: L.N_STATES] = np.arange(L.N_STATES)
    car[CAR_INDEX["time"]] = 0.014
    car[CAR_INDEX["status"]] = 1.0
    error = K.divergence_error(car, setup.config)
    assert isinstance(error, SimulationDivergedError)
    assert (error.method, error.step, error.t, error.h) == (K.METHOD, 7, 0.014, 0.002)
    np.testing.assert_array_equal(error.state, np.arange(L.N_STATES))


def test_action_mapping_single_and_batched_agree():
    actions = np.array([-2.0, -1.0, -0.3, 0.0, 0.7, 1.0, 3.0])
    out = np.empty(actions.size)
    actions_to_commands(actions[:, None], actions.size, out)
    assert out.tolist() == [action_to_command([a]) for a in actions]
    with pytest.raises(ValueError, match=r"of car 1 is not finite"):
        actions_to_commands(np.array([0.0, math.nan]), 2, out[:2])
    with pytest.raises(ValueError, match=r"must have shape \(3, 1\) for 3 cars"):
        actions_to_commands(np.zeros((2, 1)), 3, out[:3])


@pytest.mark.parametrize(("period", "fps"), [(0.002, 500.0), (0.01, 100.0)])
def test_render_fps_follows_the_control_period(period, fps):
    assert QuarterCarBrakeEnv(control_period=period).metadata["render_fps"] == pytest.approx(fps)
    assert QuarterCarBrakeEnv.metadata["render_fps"] == 500  # the class default is unchanged


def test_the_env_signature_is_the_argument_table():
    parameters = inspect.signature(QuarterCarBrakeEnv.__init__).parameters
    names = [name for name in parameters if name not in ("self", "render_mode")]
    assert names == [a.name for a in ARGUMENTS]
    for argument in ARGUMENTS:
        assert parameters[argument.name].default == argument.default, argument.name
    assert QuarterCarBrakeEnv(20.0, "dry").settings.v0 == (20.0, 20.0)  # positional, as before


def test_docstring_names_every_info_key():
    from qcar_gym.envs.quarter_car_brake import STEP_INFO_KEYS
    from qcar_gym.vector.vector_env import SUMMARY_KEYS

    section = DOC.split("## Episode End", 1)[1].split("## Arguments", 1)[0]
    missing = [k for k in (*STEP_INFO_KEYS, *SUMMARY_KEYS) if f"``{k}``" not in section]
    assert not missing, missing


def test_log_action_mapping_keeps_the_ends_and_has_a_constant_relative_resolution():
    a = np.linspace(-1.0, 1.0, 201)
    out = np.empty(a.size)
    actions_to_commands(a, a.size, out, "log")
    assert out[0] == 0.0 and out[-1] == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.diff(out) > 0.0)
    assert out.tolist() == [action_to_command([x], "log") for x in a]
    # c = ((1 + S)^u - 1)/S: d ln(c + 1/S)/du = ln(1 + S) everywhere
    u = 0.5 * (a + 1.0)
    slope = np.diff(np.log(out + 1.0 / LOG_MAPPING_SPAN)) / np.diff(u)
    np.testing.assert_allclose(slope, np.log1p(LOG_MAPPING_SPAN), rtol=1e-9)
    # ice (c ≈ 0.05) and dry (c ≈ 0.6): the same action step moves the torque by a similar share
    step = 0.02
    ice = action_to_command([0.05], "log")
    at = {c: next(x for x in a if action_to_command([x], "log") >= c) for c in (0.05, 0.6)}
    ice_share = action_to_command([at[0.05] + step], "log") / action_to_command([at[0.05]], "log")
    dry_share = action_to_command([at[0.6] + step], "log") / action_to_command([at[0.6]], "log")
    assert ice > 0.0 and abs(ice_share - dry_share) < 0.02
    linear_ice = action_to_command([-0.9 + step]) / action_to_command([-0.9])
    assert linear_ice - 1.0 > 3 * (dry_share - 1.0)  # the linear mapping: 20 % on ice


def test_the_linear_mapping_is_the_default_and_a_bad_mapping_is_refused():
    assert EnvSetup.from_kwargs().action_mapping == "linear"
    assert action_to_command([0.0]) == 0.5
    with pytest.raises(ValueError, match=r"action_mapping = 'exp'; allowed: \['linear', 'log'\]"):
        EnvSetup.from_kwargs(action_mapping="exp")


def test_random_wide_draws_every_accepted_mu_log_uniformly():
    from qcar_gym.envs.episode import EpisodeSettings, draw_episode
    from qcar_gym.model.parameters import MU_RANGE

    rng = np.random.default_rng(0)
    settings = EpisodeSettings(surface="random_wide")
    mus = np.array([draw_episode(rng, settings).mu for _ in range(4000)])
    assert MU_RANGE[0] <= mus.min() and mus.max() <= MU_RANGE[1]
    share = np.log(mus / MU_RANGE[0]) / np.log(MU_RANGE[1] / MU_RANGE[0])
    counts, _ = np.histogram(share, bins=4, range=(0.0, 1.0))
    assert np.all(np.abs(counts - 1000) < 120)  # uniform in log μ
    assert np.mean(mus < 0.15) == pytest.approx(np.log(3) / np.log(30), abs=0.03)


def test_random_draws_as_before():
    """``surface="random"``: μ_n = 0.1 + 0.9 u, the same number as rng.uniform(0.1, 1.0)."""
    from qcar_gym.envs.episode import EpisodeSettings, draw_episode

    for seed in range(50):
        reference = np.random.default_rng(seed)
        reference.uniform()  # v0 is drawn first
        expected = reference.uniform(0.1, 1.0)
        episode = draw_episode(np.random.default_rng(seed), EpisodeSettings(surface="random"))
        assert episode.mu == expected
