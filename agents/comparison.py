"""The controllers ``evaluate.py`` compares, as :class:`~qcar_gym.evaluation.ControllerSpec`.

======================  ================  ====================================================
name                    label             runs on
======================  ================  ====================================================
``"policy"``            "PPO policy"      the env arguments it was trained with
                        (its algorithm)   (:func:`agents.load_policy`)
``"policy_sensors"``    "PPO policy       the shipped sensors-only policy's arguments
                        (sensors)"        (``load_policy("sensors")``)
``"locked"``            "locked wheel"    the default env (:class:`agents.LockedWheel`)
``"rule_based"``        "rule-based ABS"  ``observation="sensors"`` (:class:`agents.RuleBasedABS`)
``"oracle"``            "slip oracle"     the default env (:class:`agents.OracleSlipController`)
======================  ================  ====================================================

``default_controllers(["policy", "oracle"], model_path)`` builds the list for
:func:`qcar_gym.evaluation.evaluate`. The policies run behind their fail-safe (with
``fail_safe=False`` their labels say "without fail-safe") and with their actuator matched (with
``match_actuator=False`` their labels say "without actuator matching").
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

from agents.baselines import LockedWheel, OracleSlipController, RuleBasedABS
from qcar_gym.evaluation import ControllerSpec
from qcar_gym.evaluation.grid import check_distinct

CONTROLLER_NAMES = ("policy", "policy_sensors", "locked", "rule_based", "oracle")


def policy_controller(
    model_path: str | Path | None = None,
    *,
    trust: bool = False,
    name: str = "policy",
    color: str = "C0",
    fail_safe: bool = True,
    match_actuator: bool = True,
) -> ControllerSpec:
    """The trained policy at ``model_path`` (a run folder or model .zip, or a shipped policy's
    name; None: the shipped full-observation one), as the controller ``name``.

    Its label names its algorithm and, for the production sensors, the observation ("PPO
    policy", "PPO policy (sensors)", ...). ``trust`` loads old-format (pickled) files, which
    executes code from them (:func:`agents.load_policy`). Each env gets the policy behind its
    fail-safe (:class:`agents.policy.FailSafe`), without it for ``fail_safe=False`` (then its
    label says "without fail-safe"), and with its actuator matched where the env's is faster
    than its nominal one (:class:`agents.policy.CommandLag`) unless not ``match_actuator`` (then
    its label says "without actuator matching"); its ``details`` (``summary.json``) record the
    model file it loaded (``model_file``, the resolved path, also for a shipped policy),
    ``fail_safe`` and ``actuator_matching``. Raises
    :class:`agents.policy.PolicyLoadError` (a ``ValueError``) for a missing or corrupt model.
    """
    from agents.policy import load_policy  # the training stack, only when a policy is asked for

    policy = load_policy(model_path, trust=trust)
    label = f"{policy.config.get('algo', 'ppo').upper()} policy"
    if policy.env_kwargs.get("observation") == "sensors":
        label += " (sensors)"
    if not fail_safe:
        label += " without fail-safe"
    if not match_actuator:
        label += " without actuator matching"
    make = functools.partial(policy.for_env, fail_safe=fail_safe, match_actuator=match_actuator)
    details = {
        "model_file": str(policy.path),
        "fail_safe": fail_safe,
        "actuator_matching": match_actuator,
    }
    return ControllerSpec(name, label, dict(policy.env_kwargs), make, color, details)


BASELINES = {
    "locked": ControllerSpec("locked", "locked wheel", {}, LockedWheel, "C3"),
    "rule_based": ControllerSpec(
        "rule_based", "rule-based ABS", {"observation": "sensors"}, RuleBasedABS, "C2"
    ),
    "oracle": ControllerSpec("oracle", "slip oracle", {}, OracleSlipController, "C1"),
}


def default_controllers(
    names: Sequence[str] = CONTROLLER_NAMES,
    model_path: str | Path | None = None,
    *,
    trust: bool = False,
    sensors_model_path: str | Path | None = None,
    fail_safe: bool = True,
    match_actuator: bool = True,
) -> list[ControllerSpec]:
    """The specs of ``names`` (out of :data:`CONTROLLER_NAMES`), in that order.

    All names are checked before the policies (if named) are loaded: ``"policy"`` from
    ``model_path``, ``"policy_sensors"`` from ``sensors_model_path`` (default: the shipped
    sensors policy); with ``trust`` old-format pickled files too, executing code from them;
    behind their fail-safe unless not ``fail_safe``, with their actuator matched unless not
    ``match_actuator``.

    Raises:
        ValueError: an unknown or repeated name, or no name; ``PolicyLoadError`` (a
            ``ValueError``) for a model that cannot be loaded.
    """
    names = list(names)
    for name in names:
        if name not in CONTROLLER_NAMES:
            raise ValueError(f"unknown controller {name!r}; allowed: {list(CONTROLLER_NAMES)}")
    if not names:
        raise ValueError(f"name at least one controller of {list(CONTROLLER_NAMES)}")
    check_distinct("controllers", names)
    specs = {}
    if "policy" in names:
        specs["policy"] = policy_controller(
            model_path, trust=trust, fail_safe=fail_safe, match_actuator=match_actuator
        )
    if "policy_sensors" in names:
        specs["policy_sensors"] = policy_controller(
            sensors_model_path or "sensors",
            trust=trust,
            name="policy_sensors",
            color="C4",
            fail_safe=fail_safe,
            match_actuator=match_actuator,
        )
    return [specs[n] if n in specs else BASELINES[n] for n in names]
