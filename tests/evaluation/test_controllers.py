"""ControllerSpec validation and the default controllers of agents.comparison."""

from __future__ import annotations

import pytest

from agents import LockedWheel, OracleSlipController, RuleBasedABS
from agents.comparison import CONTROLLER_NAMES, default_controllers
from agents.policy import PolicyLoadError
from qcar_gym.evaluation import ControllerSpec, EvaluationGrid, evaluate


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"name": ""}, "name = '' must be a non-empty string"),
        ({"label": None}, "label = None must be a non-empty string"),
        ({"env_kwargs": [("observation", "sensors")]}, "env_kwargs = .* must be a mapping"),
        ({"make": "LockedWheel"}, "make = 'LockedWheel' is not callable"),
        ({"details": ["fail_safe"]}, r"details = \['fail_safe'\] must be a mapping"),
        ({"details": {"label": "x"}}, r"without the keys \['label', 'env_kwargs'\]"),
    ],
)
def test_a_bad_spec_raises_a_value_error(changes, message):
    fields = {"name": "locked", "label": "locked wheel", "env_kwargs": {}, "make": LockedWheel}
    with pytest.raises(ValueError, match=message):
        ControllerSpec(**{**fields, **changes})


def test_env_kwargs_are_a_read_only_copy():
    kwargs = {"observation": "sensors"}
    spec = ControllerSpec("abs", "ABS", kwargs, RuleBasedABS)
    kwargs["observation"] = "full"
    assert spec.env_kwargs == {"observation": "sensors"}
    with pytest.raises(TypeError):
        spec.env_kwargs["observation"] = "full"  # type: ignore[index]
    assert spec.make_env().observation_mode == "sensors"


def test_details_are_read_only_kept_under_conditions_and_recorded_as_json():
    import json

    import numpy as np

    from qcar_gym.model.parameters import QuarterCarParameters

    details = {"fail_safe": np.bool_(True), "groups": (np.float32(0.5), {"lag": 0.01})}
    spec = ControllerSpec("abs", "ABS", {"v0": (10.0, 20.0)}, RuleBasedABS, details=details)
    details["fail_safe"] = False
    with pytest.raises(TypeError):
        spec.details["fail_safe"] = False  # type: ignore[index]
    under = spec.under({"sensor_noise": np.float64(0.01), "params": QuarterCarParameters()})
    assert under.details == spec.details
    record = under.record()
    assert json.loads(json.dumps(record)) == record  # JSON holds it as it is
    assert record["label"] == "ABS" and record["fail_safe"] is True
    assert record["groups"] == [0.5, {"lag": 0.01}]
    assert record["env_kwargs"]["v0"] == [10.0, 20.0]
    assert record["env_kwargs"]["sensor_noise"] == 0.01
    assert record["env_kwargs"]["params"].startswith("QuarterCarParameters(")


@pytest.mark.parametrize(
    "controllers, message",
    [
        ([], "at least one ControllerSpec"),
        (["locked"], "'locked' is not a ControllerSpec"),
    ],
)
def test_evaluate_rejects_bad_controller_lists(controllers, message):
    with pytest.raises(ValueError, match=message):
        evaluate(controllers, EvaluationGrid(), progress=False)


def test_evaluate_rejects_two_controllers_of_one_name():
    twice = default_controllers(["locked"]) * 2
    with pytest.raises(ValueError, match=r"controllers lists \['locked'\] more than once"):
        evaluate(twice, EvaluationGrid(), progress=False)


def test_default_baselines_have_their_labels_settings_and_classes():
    specs = default_controllers(["oracle", "rule_based", "locked"])
    assert [s.name for s in specs] == ["oracle", "rule_based", "locked"]
    assert [s.label for s in specs] == ["slip oracle", "rule-based ABS", "locked wheel"]
    assert [dict(s.env_kwargs) for s in specs] == [{}, {"observation": "sensors"}, {}]
    assert [s.make for s in specs] == [OracleSlipController, RuleBasedABS, LockedWheel]


def test_the_shipped_policy_is_labelled_by_its_algorithm():
    (spec,) = default_controllers(["policy"])
    assert spec.name == "policy" and spec.label == "PPO policy"
    assert dict(spec.env_kwargs) == {
        "v0": [20 / 3.6, 130 / 3.6],  # trained from 20 km/h (ppo.yml)
        "control_period": 0.004,
        "surface": "random_wide",
        "action_mapping": "log",
        "actuator_time_constant": 0.002,
    }
    env = spec.make_env()
    action, _ = spec.make(env).predict(env.reset(seed=0)[0])
    assert action.shape == (1,)


@pytest.mark.parametrize(
    "names, message",
    [
        (
            ["policy", "magic"],
            r"unknown controller 'magic'; allowed: \['policy', 'policy_sensors', 'locked'",
        ),
        ([], "name at least one controller"),
        (["oracle", "oracle"], r"controllers lists \['oracle'\] more than once"),
    ],
)
def test_default_controllers_reject_bad_names(names, message):
    with pytest.raises(ValueError, match=message):
        default_controllers(names, model_path="/nonexistent/model.zip")  # names checked first


def test_default_controllers_cover_every_name_and_report_a_missing_model(tmp_path):
    assert CONTROLLER_NAMES == ("policy", "policy_sensors", "locked", "rule_based", "oracle")
    with pytest.raises(PolicyLoadError, match="does not exist"):
        default_controllers(["locked", "policy"], model_path=tmp_path / "nothing")
