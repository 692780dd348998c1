"""agents.experiment.randomization: groups of cars with other sensor noise, actuator lag, road."""

from __future__ import annotations

import numpy as np
import pytest

import qcar_gym
from agents.experiment.randomization import GroupedVecEnv, Randomization, randomized_batched_env

BASE = {"control_period": 0.01, "observation": "sensors", "v0": (5.0, 15.0)}
ENTRY = {"sensor_noise": [0.0, 0.03], "actuator_time_constant": [0.005, 0.02]}


def test_every_combination_is_a_group():
    groups = Randomization.from_entry(ENTRY).groups()
    assert groups == [
        {"sensor_noise": 0.0, "actuator_time_constant": 0.005},
        {"sensor_noise": 0.0, "actuator_time_constant": 0.02},
        {"sensor_noise": 0.03, "actuator_time_constant": 0.005},
        {"sensor_noise": 0.03, "actuator_time_constant": 0.02},
    ]
    assert Randomization.from_entry(None) is None


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"mu": [0.3]}, "cannot be randomised"),
        ({"road": ["flat", "gravel"]}, r"has \['gravel'\]; allowed: \['flat', 'iso_a', 'iso_b'\]"),
        ({"road": "iso_b"}, "non-empty list"),
        ({"sensor_noise": ["0.01"]}, "list of numbers"),
        ({"actuator_time_constant": [True]}, "list of numbers"),
        ({"sensor_noise": []}, "non-empty list"),
        ({"sensor_noise": 0.01}, "non-empty list"),
        ({"actuator_time_constant": [0.0, 0.01]}, "mixes 0"),
        ([1, 2], "must be a mapping"),
    ],
)
def test_bad_entries_are_refused(entry, message):
    with pytest.raises(ValueError, match=message):
        Randomization.from_entry(entry)


def test_each_group_steps_like_its_own_batched_env():
    """Cars 4-5 of the grouped env are the second group's batched env seeded seed + 2."""
    grouped = randomized_batched_env(8, 7, BASE, Randomization.from_entry(ENTRY))
    assert grouped.num_envs == 8 and len(grouped.envs) == 4
    second = qcar_gym.make_batched_vec_env(2, seed=9, **BASE, sensor_noise=0.0,
                                           actuator_time_constant=0.02)  # fmt: skip
    obs, alone = grouped.reset(), second.reset()
    np.testing.assert_array_equal(obs[2:4], alone)
    rng = np.random.default_rng(1)
    for _ in range(60):
        actions = rng.uniform(-1, 1, (8, 1)).astype(np.float32)
        grouped.step_async(actions)
        second.step_async(actions[2:4])
        (o, r, d, _), (o2, r2, d2, _) = grouped.step_wait(), second.step_wait()
        np.testing.assert_array_equal(o[2:4], o2)
        np.testing.assert_array_equal(r[2:4], r2)
        np.testing.assert_array_equal(d[2:4], d2)
    assert grouped.get_attr("sensor_noise") == [0.0] * 4 + [0.03] * 4
    assert grouped.get_attr("actuator_time_constant", [0, 3]) == [0.005, 0.02]
    grouped.close()


def test_road_groups_drive_their_own_roads():
    """Road names make groups too: each group's cars are a batched env on its own road."""
    roads = Randomization.from_entry({"road": ["flat", "iso_b"], "sensor_noise": [0.01]})
    assert roads.groups() == [
        {"road": "flat", "sensor_noise": 0.01},
        {"road": "iso_b", "sensor_noise": 0.01},
    ]
    assert roads.as_dict() == {"road": ["flat", "iso_b"], "sensor_noise": [0.01]}
    grouped = randomized_batched_env(4, 3, BASE, roads)
    alone = [
        qcar_gym.make_batched_vec_env(2, seed=3 + 2 * g, **BASE, road=road, sensor_noise=0.01)
        for g, road in enumerate(("flat", "iso_b"))
    ]
    np.testing.assert_array_equal(grouped.reset(), np.concatenate([e.reset() for e in alone]))
    actions = np.ones((4, 1), dtype=np.float32)
    for _ in range(40):
        grouped.step_async(actions)
        for env in alone:
            env.step_async(actions[:2])
        obs = grouped.step_wait()[0]
        np.testing.assert_array_equal(obs, np.concatenate([e.step_wait()[0] for e in alone]))
    assert grouped.get_attr("road") == ["flat", "flat", "iso_b", "iso_b"]
    grouped.close()


def test_cars_must_divide_into_the_groups():
    with pytest.raises(ValueError, match="use a multiple of 4"):
        randomized_batched_env(6, 0, BASE, Randomization.from_entry(ENTRY))


def test_groups_must_share_the_observation_space():
    full = qcar_gym.make_batched_vec_env(1, **{**BASE, "observation": "full"})
    sensors = qcar_gym.make_batched_vec_env(1, **BASE)
    with pytest.raises(ValueError, match="observation space"):
        GroupedVecEnv([sensors, full], [{}, {"observation": "full"}])


def test_the_groups_must_observe_what_the_validation_env_observes():
    lags = Randomization.from_entry({"actuator_time_constant": [0.002, 0.01]})
    with pytest.raises(ValueError, match="give env_kwargs a nominal actuator_time_constant"):
        lags.check_env_kwargs(BASE)  # no actuator in the nominal env: one channel fewer
    lags.check_env_kwargs({**BASE, "actuator_time_constant": 0.01})
    Randomization.from_entry({"sensor_noise": [0.0, 0.03]}).check_env_kwargs(BASE)


def _lag_groups_yaml(path, **env_kwargs):
    """A hyperparameter file with lag groups over ``BASE`` + ``env_kwargs`` (no nominal lag)."""
    import yaml

    entry = {"n_envs": 4, "n_timesteps": 1000, "env_kwargs": dict(BASE, v0=[5.0, 15.0])}
    entry["env_kwargs"].update(env_kwargs)
    extras = {"randomize": {"actuator_time_constant": [0.002, 0.01]}}
    path.write_text(yaml.safe_dump({qcar_gym.ENV_ID: entry, "qcar-gym": extras}))
    return path


def test_a_run_config_with_such_groups_is_refused_before_any_file(tmp_path):
    from agents.experiment.config import RunConfig

    path = _lag_groups_yaml(tmp_path / "lag.yml")
    with pytest.raises(ValueError, match="nominal actuator_time_constant"):
        RunConfig.from_options(algo="ppo", hyperparams=path, out=tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_an_ideal_actuator_group_against_a_lagged_nominal_env_is_refused():
    ideal = Randomization.from_entry({"actuator_time_constant": [0.0]})
    with pytest.raises(ValueError, match="use lags > 0 in randomize"):
        ideal.check_env_kwargs({**BASE, "actuator_time_constant": 0.01})


def test_a_sweep_checks_the_groups_against_its_base_env(tmp_path):
    from agents.sweep.settings import SweepSettings

    path = _lag_groups_yaml(tmp_path / "lag.yml")
    with pytest.raises(ValueError, match="nominal actuator_time_constant"):
        SweepSettings.from_options(hyperparams=path, seeds=(0, 1), timesteps=1000)
    path = _lag_groups_yaml(tmp_path / "bad.yml", no_such_argument=1)
    with pytest.raises(ValueError, match="no_such_argument"):
        SweepSettings.from_options(hyperparams=path, seeds=(0, 1), timesteps=1000)


def test_a_sweep_checks_the_distillation_envs_against_the_groups(tmp_path):
    """A warm start whose envs do not divide into the groups is refused before any trial."""
    import yaml

    from agents.sweep.settings import SweepSettings

    entry = {"n_envs": 4, "n_timesteps": 1000, "env_kwargs": dict(BASE, v0=[5.0, 15.0])}
    extras = {"randomize": {"road": ["flat", "iso_b"]}, "distill": {"envs": 3}}
    path = tmp_path / "groups.yml"
    path.write_text(yaml.safe_dump({qcar_gym.ENV_ID: entry, "qcar-gym": extras}))
    with pytest.raises(ValueError, match="envs = 3 do not divide into the 2 groups"):
        SweepSettings.from_options(hyperparams=path, seeds=(0, 1), timesteps=1000)


def test_a_command_line_value_of_a_randomized_argument_is_refused(tmp_path):
    """``--road flat`` with ``randomize: road`` would change the validation env only (the
    training cars keep the groups' roads): refused before any file, naming both."""
    import yaml

    from agents.experiment.config import RunConfig

    entry = {"n_envs": 4, "n_timesteps": 1000, "env_kwargs": dict(BASE, v0=[5.0, 15.0])}
    extras = {"randomize": {"road": ["flat", "iso_b"]}}
    path = tmp_path / "roads.yml"
    path.write_text(yaml.safe_dump({qcar_gym.ENV_ID: entry, "qcar-gym": extras}))
    message = r"--road 'flat' would set the validation env only.*road = \['flat', 'iso_b'\]"
    with pytest.raises(ValueError, match=message):
        RunConfig.from_options(
            algo="ppo", hyperparams=path, out=tmp_path / "run", env_overrides={"road": "flat"}
        )
    assert not (tmp_path / "run").exists()
    config = RunConfig.from_options(
        algo="ppo", hyperparams=path, out=tmp_path / "run", env_overrides={"surface": "dry"}
    )
    assert config.env_kwargs["surface"] == "dry"
