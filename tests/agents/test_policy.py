"""agents.policy: the shipped policies by name and what their configurations say."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.policy import (
    PRETRAINED,
    PRETRAINED_DIR,
    PolicyLoadError,
    load_policy,
    resolve_model_path,
)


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
