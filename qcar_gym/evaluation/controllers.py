"""Controllers as data: what the evaluation needs to know about one controller.

The evaluation library never imports the controllers themselves (``agents`` builds on
``qcar_gym``, not the other way round): a caller describes each one by a :class:`ControllerSpec`,
e.g. from :func:`agents.comparison.default_controllers`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any, Protocol

import numpy as np

from qcar_gym.envs import QuarterCarBrakeEnv
from qcar_gym.evaluation.grid import check_distinct


class Predictor(Protocol):
    """Anything with Stable-Baselines3's ``predict``: a trained model or a hand-written ABS."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


#: The keys :meth:`ControllerSpec.record` writes besides the details.
_RECORDED = ("label", "env_kwargs")


def _json_value(value: Any) -> Any:
    """``value`` as what JSON can hold: mappings and sequences element by element."""
    if isinstance(value, Mapping):
        return {str(key): _json_value(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(item) for item in value]
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of an evaluation.

    Attributes:
        name: its key in ``episodes.csv``, ``summary.*`` and ``r13h.json`` (e.g. ``"oracle"``).
        label: its name in tables and plots (e.g. ``"slip oracle"``).
        env_kwargs: the ``QuarterCarBrakeEnv`` arguments it runs with (stored read-only).
        make: ``make(env)`` returns the :class:`Predictor` that drives ``env``; it is called once
            per stop with a fresh env.
        color: its matplotlib colour in the plots; None: ``"C<i>"``, i its place in the list.
        details: what else ``summary.json`` records of it under ``"controllers"``, beside its
            label and env arguments (e.g. a policy's model file and whether its fail-safe was
            on; stored read-only; values JSON cannot hold are recorded as their ``repr``).
    """

    name: str
    label: str
    env_kwargs: Mapping[str, Any]
    make: Callable[[QuarterCarBrakeEnv], Predictor]
    color: str | None = None
    details: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for attribute in ("name", "label"):
            value = getattr(self, attribute)
            if not isinstance(value, str) or not value:
                raise ValueError(
                    f"ControllerSpec {attribute} = {value!r} must be a non-empty string"
                )
        if not isinstance(self.env_kwargs, Mapping):
            raise ValueError(
                f"ControllerSpec {self.name!r}: env_kwargs = {self.env_kwargs!r} must be a mapping"
            )
        if not callable(self.make):
            raise ValueError(f"ControllerSpec {self.name!r}: make = {self.make!r} is not callable")
        if not isinstance(self.details, Mapping) or set(self.details) & set(_RECORDED):
            raise ValueError(
                f"ControllerSpec {self.name!r}: details = {self.details!r} must be a mapping "
                f"without the keys {list(_RECORDED)}"
            )
        object.__setattr__(self, "env_kwargs", MappingProxyType(dict(self.env_kwargs)))
        object.__setattr__(self, "details", MappingProxyType(dict(self.details)))

    def record(self) -> dict[str, Any]:
        """What ``summary.json`` records of this controller: its label, env arguments and
        details, as JSON values (mappings as objects, sequences as lists, NumPy scalars as
        numbers, anything else as its ``repr``)."""
        recorded = {"label": self.label, "env_kwargs": self.env_kwargs, **self.details}
        return {key: _json_value(value) for key, value in recorded.items()}

    def under(self, conditions: Mapping[str, Any]) -> ControllerSpec:
        """This controller with ``conditions`` (env arguments such as ``sensor_noise`` or
        ``actuator_time_constant``) replacing its own; itself when there are none."""
        if not conditions:
            return self
        return replace(self, env_kwargs={**self.env_kwargs, **conditions})

    def make_env(self) -> QuarterCarBrakeEnv:
        """A fresh env with this controller's arguments."""
        return QuarterCarBrakeEnv(**self.env_kwargs)


def check_controllers(controllers: list[ControllerSpec]) -> None:
    """``ValueError`` if the list is empty, holds a non-spec or two specs share a name."""
    if not controllers:
        raise ValueError("the evaluation needs at least one ControllerSpec")
    for spec in controllers:
        if not isinstance(spec, ControllerSpec):
            raise ValueError(f"{spec!r} is not a ControllerSpec")
    check_distinct("controllers", [spec.name for spec in controllers])
