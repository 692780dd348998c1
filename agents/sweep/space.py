"""The search space of a sweep: a YAML file next to the hyperparameters, read with safe_load.

The file mirrors a Zoo hyperparameter entry (``agents/hyperparams/<algo>.yml``): under the env
id, every key names a hyperparameter of the entry, and ``env_kwargs``, ``policy_kwargs`` and
``normalize`` hold the keys of those mappings. Each leaf is a distribution::

    QuarterCarBrake-v0:
      learning_rate: {loguniform: [5.0e-5, 1.0e-3], schedule: lin}   # lin_<x>, x log-uniform
      gamma: {uniform: [0.95, 0.995]}
      n_epochs: {choice: [5, 10, 20]}
      ent_coef: {fixed: 0.0}                                        # or plainly: ent_coef: 0.0
      env_kwargs:
        control_period: {choice: [0.006, 0.01, 0.02]}              # multiples of 0.002 s

* ``loguniform: [low, high]``: ``0 < low < high``, sampled uniformly in log(x);
* ``uniform: [low, high]``: ``low < high``, sampled uniformly;
* ``choice: [a, b, ...]``: one of distinct numbers, strings, booleans or null (what Optuna's
  categorical distribution takes);
* ``fixed: value`` or a plain value (a list too, e.g. ``net_arch: [128, 128]``): the same for
  every trial;
* ``schedule: lin`` (with a numeric distribution): the entry gets ``lin_<x>``, the Zoo's
  schedule falling linearly from x to 0.

Bounds may be written ``5e-5`` (PyYAML reads that as a string; it is converted). Not searched
here: ``n_timesteps`` and ``n_envs`` (the sweep's ``--timesteps`` and ``--n-envs``), ``policy``
and ``seed`` (``--seeds``). :meth:`SearchSpace.check` tries every bound and choice against the
checks ``train.py`` applies (:func:`agents.training.load_hyperparams`, the env's argument
checks) before any trial runs. A trial's configuration is a flat mapping of dotted names
(``env_kwargs.control_period``) to values; :meth:`SearchSpace.apply` writes it into the entry.
"""

from __future__ import annotations

import contextlib
import copy
import inspect
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import qcar_gym
from agents.training import (
    ALGORITHMS,
    HYPERPARAMS_DIR,
    load_hyperparams,
    normalize_arguments,
)

DISTRIBUTIONS = ("loguniform", "uniform", "choice", "fixed")
SCHEDULES = ("lin",)
#: Mappings of the entry whose keys a space may search.
SECTIONS = ("env_kwargs", "policy_kwargs", "normalize")
#: Entry keys a space may not hold (set by the sweep's own options).
NOT_SEARCHED = ("n_timesteps", "n_envs", "policy", "seed")
#: Types a ``choice`` may hold (Optuna's categorical distribution takes only these).
CHOICE_TYPES = (type(None), bool, int, float, str)


def space_path(algo: str, path: str | os.PathLike[str] | None = None) -> Path:
    """The space file: ``path`` if given, else ``agents/hyperparams/<algo>_space.yml``."""
    return Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}_space.yml"


def _number(source: str, name: str, value: Any) -> float:
    """A finite bound: an int, float or numeric string (PyYAML's ``5e-5``)."""
    if isinstance(value, str):
        with contextlib.suppress(ValueError):
            value = float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{source}: {name}: bound {value!r} must be a finite number")
    return float(value)


def _plain(value: Any) -> Any:
    """A NumPy scalar as the Python number it holds (what YAML and JSON write)."""
    return value.item() if isinstance(value, np.generic) else value


def same_value(a: Any, b: Any) -> bool:
    """Equal numbers (1 and 1.0, not True), or equal values of one type."""
    numbers = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b))
    return bool(a == b) if numbers else type(a) is type(b) and bool(a == b)


@dataclass(frozen=True)
class Dimension:
    """One hyperparameter of the space: its dotted name and its distribution."""

    name: str  # e.g. "learning_rate", "env_kwargs.control_period"
    kind: str  # one of DISTRIBUTIONS
    low: float = math.nan  # loguniform, uniform
    high: float = math.nan
    choices: tuple[Any, ...] = ()  # choice
    value: Any = None  # fixed
    schedule: str | None = None  # "lin": the entry holds lin_<value>

    @property
    def path(self) -> tuple[str, ...]:
        return tuple(self.name.split("."))

    @property
    def searched(self) -> bool:
        return self.kind != "fixed"

    @property
    def log_scale(self) -> bool:
        return self.kind == "loguniform"

    def candidates(self) -> tuple[Any, ...]:
        """The values checked before the sweep: both bounds, every choice or the fixed value."""
        if self.kind in ("loguniform", "uniform"):
            return (self.low, self.high)
        return self.choices if self.kind == "choice" else (self.value,)

    def entry_value(self, value: Any) -> Any:
        """What the hyperparameter entry holds for the sampled ``value``."""
        value = _plain(value)
        return f"lin_{value!r}" if self.schedule == "lin" else value

    def admits(self, value: Any) -> bool:
        """Whether ``value`` (a sampled value, not ``lin_<x>``) lies in the distribution."""
        if self.kind in ("loguniform", "uniform"):
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            return number and self.low <= value <= self.high
        if self.kind == "choice":
            return any(same_value(value, c) for c in self.choices)
        return same_value(value, self.value)

    def describe(self) -> str:
        """``loguniform [5e-05, 0.001] (lin_)``, ``choice [5, 10]``, ``fixed 0.0``."""
        if self.kind in ("loguniform", "uniform"):
            text = f"{self.kind} [{self.low:g}, {self.high:g}]"
        elif self.kind == "choice":
            text = f"choice {list(self.choices)}"
        else:
            text = f"fixed {self.value!r}"
        return f"{text} (lin_)" if self.schedule else text

    def tune_domain(self) -> Any:
        """This dimension as a Ray Tune search-space domain (imports ray)."""
        from ray import tune

        if self.kind == "loguniform":
            return tune.loguniform(self.low, self.high)
        if self.kind == "uniform":
            return tune.uniform(self.low, self.high)
        if self.kind == "choice":
            return tune.choice(list(self.choices))
        raise ValueError(f"{self.name} is fixed ({self.value!r}), not a search dimension")

    def as_dict(self) -> dict[str, Any]:
        """The distribution as the YAML leaf it was read from (for ``sweep.json``)."""
        if self.kind in ("loguniform", "uniform"):
            leaf: dict[str, Any] = {self.kind: [self.low, self.high]}
        elif self.kind == "choice":
            leaf = {"choice": list(self.choices)}
        else:
            leaf = {"fixed": self.value}
        return {**leaf, "schedule": self.schedule} if self.schedule else leaf


def _dimension(source: str, name: str, leaf: Any) -> Dimension:
    """The dimension of one YAML leaf; ``ValueError`` naming the file, the name and the rule."""
    if not isinstance(leaf, Mapping):
        return Dimension(name, "fixed", value=leaf)
    kinds = [key for key in leaf if key in DISTRIBUTIONS]
    extra = sorted(set(leaf) - set(DISTRIBUTIONS) - {"schedule"})
    if len(kinds) != 1 or extra:
        raise ValueError(
            f"{source}: {name} = {dict(leaf)!r}: give exactly one of {list(DISTRIBUTIONS)} "
            "(and optionally schedule: lin)"
        )
    kind, spec = kinds[0], leaf[kinds[0]]
    schedule = leaf.get("schedule")
    if schedule is not None and schedule not in SCHEDULES:
        raise ValueError(f"{source}: {name}: schedule {schedule!r}; allowed: {list(SCHEDULES)}")
    if kind in ("loguniform", "uniform"):
        if not isinstance(spec, (list, tuple)) or len(spec) != 2:
            raise ValueError(f"{source}: {name}: {kind} takes [low, high], got {spec!r}")
        low, high = (_number(source, name, bound) for bound in spec)
        if not low < high or (kind == "loguniform" and low <= 0.0):
            rule = "0 < low < high" if kind == "loguniform" else "low < high"
            raise ValueError(f"{source}: {name}: {kind} [{low:g}, {high:g}] needs {rule}")
        return Dimension(name, kind, low=low, high=high, schedule=schedule)
    if kind == "choice":
        if not isinstance(spec, (list, tuple)) or not spec:
            raise ValueError(f"{source}: {name}: choice takes a non-empty list, got {spec!r}")
        bad = [c for c in spec if not isinstance(c, CHOICE_TYPES)]
        if bad:
            raise ValueError(
                f"{source}: {name}: choice values {bad!r} are not numbers, strings, booleans or "
                "null (use fixed for a list)"
            )
        if len({(type(c), c) for c in spec}) != len(spec):
            raise ValueError(f"{source}: {name}: choice {list(spec)!r} repeats a value")
        numeric = all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in spec)
        if schedule and not numeric:
            raise ValueError(f"{source}: {name}: schedule: lin needs numeric choices")
        return Dimension(name, kind, choices=tuple(spec), schedule=schedule)
    if schedule and (isinstance(spec, bool) or not isinstance(spec, (int, float))):
        raise ValueError(f"{source}: {name}: schedule: lin needs a number, got {spec!r}")
    return Dimension(name, "fixed", value=spec, schedule=schedule)


def _is_leaf(value: Any) -> bool:
    return not isinstance(value, Mapping) or any(key in DISTRIBUTIONS for key in value)


@dataclass(frozen=True)
class SearchSpace:
    """The dimensions of a sweep, read from ``source`` (a file name, for messages)."""

    dimensions: tuple[Dimension, ...]
    source: str = "<space>"

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SearchSpace:
        """Read a space file (``yaml.safe_load``); ``ValueError`` naming the file and the
        problem for a missing file, bad YAML or a bad distribution."""
        file = Path(path)
        if not file.is_file():
            raise ValueError(f"search space {str(file)!r} does not exist")
        try:
            content = yaml.safe_load(file.read_text())
        except yaml.YAMLError as error:
            raise ValueError(f"{file}: not valid YAML ({error})") from None
        if not isinstance(content, Mapping) or not isinstance(
            content.get(qcar_gym.ENV_ID), Mapping
        ):
            raise ValueError(f"{file}: needs a top-level mapping {qcar_gym.ENV_ID!r}")
        return cls.from_mapping(content[qcar_gym.ENV_ID], str(file))

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], source: str = "<space>") -> SearchSpace:
        """The space of the mapping under the env id (see the module doc)."""
        dimensions = []
        for key, value in mapping.items():
            if not isinstance(key, str) or "." in key:
                raise ValueError(f"{source}: key {key!r} must be a name without dots")
            if key in NOT_SEARCHED:
                raise ValueError(
                    f"{source}: {key} is not searched (set by the sweep's options: "
                    "--timesteps, --n-envs, --seeds)"
                )
            if _is_leaf(value):
                dimensions.append(_dimension(source, key, value))
                continue
            if key not in SECTIONS:
                raise ValueError(
                    f"{source}: {key} = {dict(value)!r}: a distribution takes exactly one of "
                    f"{list(DISTRIBUTIONS)}, and only {list(SECTIONS)} hold keys of their own"
                )
            for inner, leaf in value.items():
                if not isinstance(inner, str) or "." in inner or not _is_leaf(leaf):
                    raise ValueError(f"{source}: {key}.{inner} must be a distribution")
                dimensions.append(_dimension(source, f"{key}.{inner}", leaf))
        if not dimensions:
            raise ValueError(f"{source}: the space holds no hyperparameter")
        return cls(tuple(dimensions), source)

    @property
    def searched(self) -> tuple[Dimension, ...]:
        """The dimensions that vary between trials (not ``fixed``)."""
        return tuple(d for d in self.dimensions if d.searched)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.searched)

    def apply(self, entry: Mapping[str, Any], config: Mapping[str, Any]) -> dict[str, Any]:
        """A copy of the hyperparameter ``entry`` with the fixed values and the sampled ones of
        ``config`` (dotted name → value; every searched name must be there)."""
        result = copy.deepcopy(dict(entry))
        for dimension in self.dimensions:
            if dimension.searched:
                if dimension.name not in config:
                    raise ValueError(f"trial configuration {dict(config)!r} lacks {dimension.name}")
                value = config[dimension.name]
            else:
                value = dimension.value
            _set(result, dimension.path, dimension.entry_value(value), self.source)
        return result

    def check(self, algo: str, entry: Mapping[str, Any]) -> None:
        """Every bound, choice and fixed value, applied alone to ``entry``, passes the checks
        of ``train.py`` (:func:`~agents.training.load_hyperparams`, the env's arguments);
        ``ValueError`` naming the space file, the dimension and the value otherwise."""
        from agents.experiment import check_env_kwargs

        fixed = self.apply(entry, {d.name: d.candidates()[0] for d in self.searched})
        with tempfile.TemporaryDirectory() as folder:
            file = Path(folder) / "trial.yml"
            for dimension in self.dimensions:
                for value in dimension.candidates():
                    trial = copy.deepcopy(fixed)
                    _set(trial, dimension.path, dimension.entry_value(value), self.source)
                    write_entry(file, trial)
                    try:
                        checked = load_hyperparams(algo, file)
                        check_env_kwargs(checked.get("env_kwargs") or {})
                    except ValueError as error:
                        reason = str(error).removeprefix(f"{file}: ")
                        raise ValueError(
                            f"{self.source}: {dimension.name} = {value!r} cannot be trained: "
                            f"{reason}"
                        ) from None

    def default_point(
        self, algo: str, entry: Mapping[str, Any]
    ) -> tuple[dict[str, Any] | None, str]:
        """(the trial configuration of ``entry``'s own values, "") when each lies in its
        dimension, else (None, the reason). A value the entry leaves out is its default: the
        env's, the policy's or the algorithm's."""
        point: dict[str, Any] = {}
        for dimension in self.searched:
            value = _entry_default(algo, entry, dimension.path)
            if dimension.schedule == "lin":
                if not (isinstance(value, str) and value.startswith("lin_")):
                    return None, f"{dimension.name} = {value!r} is not a lin_ schedule"
                value = float(value.removeprefix("lin_"))
            if not dimension.admits(value):
                return None, f"{dimension.name} = {value!r} is outside {dimension.describe()}"
            if dimension.kind == "choice":  # the space's own value (10.0 for 10, say)
                value = next(c for c in dimension.choices if same_value(c, value))
            point[dimension.name] = value
        return point, ""

    def tune_space(self) -> dict[str, Any]:
        """The searched dimensions as Ray Tune domains (imports ray)."""
        return {d.name: d.tune_domain() for d in self.searched}

    def as_dict(self) -> dict[str, Any]:
        """The space as the nested mapping of its file (for ``sweep.json``)."""
        nested: dict[str, Any] = {}
        for dimension in self.dimensions:
            *sections, key = dimension.path
            target = nested
            for section in sections:
                target = target.setdefault(section, {})
            target[key] = dimension.as_dict()
        return nested


def _set(entry: dict[str, Any], path: tuple[str, ...], value: Any, source: str) -> None:
    """``entry[path[0]]...[path[-1]] = value``; a section that is None or ``true`` (normalize
    with its defaults) becomes a mapping, one that is ``false`` is an error."""
    *sections, key = path
    target = entry
    for section in sections:
        inner = target.get(section)
        if inner is None or inner is True:
            inner = {}
        elif not isinstance(inner, dict):
            raise ValueError(
                f"{source}: {'.'.join(path)} is searched, but the hyperparameters set "
                f"{section} = {inner!r}"
            )
        target[section] = inner
        target = inner
    target[key] = value


def _entry_default(algo: str, entry: Mapping[str, Any], path: tuple[str, ...]) -> Any:
    """The value at ``path`` in ``entry``, else the default the training uses for it."""
    from agents.experiment import check_env_kwargs

    section, key = (path[0], path[1]) if len(path) == 2 else (None, path[0])
    values = entry.get(section) if section else entry
    if isinstance(values, Mapping) and key in values:
        return values[key]
    if section == "env_kwargs":
        return check_env_kwargs(entry.get("env_kwargs") or {}).arguments.get(key)
    if section == "normalize":
        return (normalize_arguments(dict(entry)) or {}).get(key, _signature_default(key))
    algorithm = ALGORITHMS[algo]
    if section == "policy_kwargs":
        policy = algorithm.policy_aliases.get(str(entry.get("policy", "MlpPolicy")))
        return _signature_default(key, policy) if policy else None
    return _signature_default(key, algorithm)


def _signature_default(key: str, owner: Any = None) -> Any:
    """The default of the argument ``key`` of ``owner.__init__`` (VecNormalize's when None)."""
    if owner is None:
        from stable_baselines3.common.vec_env import VecNormalize

        owner = VecNormalize
    parameter = inspect.signature(owner.__init__).parameters.get(key)
    if parameter is None or parameter.default is inspect.Parameter.empty:
        return None
    return parameter.default


def write_entry(path: str | os.PathLike[str], entry: Mapping[str, Any], header: str = "") -> None:
    """Write ``entry`` as a Zoo hyperparameter file (``{env id: entry}``, and the project's
    own keys, ``agents.training.PROJECT_KEYS``, in the ``qcar-gym`` section), ``header`` as
    leading comment lines; atomically."""
    from agents.training import PROJECT_KEYS, PROJECT_SECTION
    from qcar_gym.files import atomic_write_bytes

    comments = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    # the project's own keys (agents.training.PROJECT_KEYS) in their section, which the
    # Zoo ignores
    document: dict[str, Any] = {
        qcar_gym.ENV_ID: {k: v for k, v in entry.items() if k not in PROJECT_KEYS}
    }
    extras = {k: entry[k] for k in PROJECT_KEYS if k in entry}
    if extras:
        document[PROJECT_SECTION] = extras
    body = yaml.safe_dump(document, sort_keys=False)
    atomic_write_bytes(path, (comments + body).encode("utf-8"))
