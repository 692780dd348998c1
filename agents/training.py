"""Training support: Zoo-style hyperparameter files, atomic saves, callbacks, validation set.

The pieces of a run; :mod:`agents.experiment` puts them together for ``train.py``. A
hyperparameter file is checked where it is read (:func:`load_hyperparams`): its keys, and the
values of the common hyperparameters against :data:`HYPERPARAMETER_RANGES`.
"""

from __future__ import annotations

import inspect
import math
import os
import platform
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.utils import LinearSchedule

import qcar_gym
from agents.actuator_input import wants_actuator_input
from agents.estimation import wants_estimates
from agents.policy import CONFIG_FILE, MODEL_FILE, NORMALIZER_FILE, NORMALIZER_SUFFIX
from agents.serialization import save_model, save_normalizer
from qcar_gym.files import file_set, write_json

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC, "td3": TD3}
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"

#: Keys of a hyperparameter entry that are not arguments of the algorithm.
#: A top-level section of a hyperparameter file that the RL Zoo ignores (it reads only the env
#: id's entry): training steps of this project's own, merged into the entry by
#: :func:`load_hyperparams`. ``distill``: the teacher-student warm start
#: (:mod:`agents.distillation`); ``randomize``: groups of cars with other sensor noise, lag
#: and road (:mod:`agents.experiment.randomization`); ``speed_estimate``: the reference-speed
#: and slip estimates as extra inputs (:mod:`agents.estimation`); ``actuator_input``: the
#: actuator's time constant as one more input (:mod:`agents.actuator_input`).
PROJECT_SECTION = "qcar-gym"
PROJECT_KEYS = ("distill", "randomize", "speed_estimate", "actuator_input")

RUN_KEYS = (
    "n_timesteps",
    "policy",
    "n_envs",
    "normalize",
    "env_kwargs",
    "frame_stack",
    *PROJECT_KEYS,
    "noise_type",
    "noise_std",
)
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma")
POLICY_KWARGS_KEYS = ("net_arch", "log_std_init", "activation_fn", "ortho_init", "squash_output")
ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")

#: Surfaces of the validation scenarios.
VALIDATION_SURFACES = ("dry", "wet", "snow", "ice")
#: Initial speeds of the validation scenarios [km/h]: none of the evaluation grid's.
VALIDATION_SPEEDS_KMH = (60.0, 120.0)
#: Fixed validation scenarios of the EvalCallback (best model selection, learning curves):
#: every surface × two speeds on an ISO class A road, seeded 0, 1, ... (ScenarioCycle). Kept
#: apart from the evaluation grid (50/80/110/130 km/h, flat and ISO class B roads, seeds from
#: 1000), so that the policy is never chosen on the stops it is evaluated on.
VALIDATION_SCENARIOS: tuple[dict[str, Any], ...] = tuple(
    {"surface": surface, "v0": v0 / 3.6, "road": "iso_a"}
    for surface in VALIDATION_SURFACES
    for v0 in VALIDATION_SPEEDS_KMH
)


class HyperparameterError(ValueError):
    """A hyperparameter file that cannot be used as it is."""


# --- hyperparameter files ---------------------------------------------------------------------
@dataclass(frozen=True)
class Allowed:
    """The values a hyperparameter may take: a finite number in a range, or one of ``also``."""

    low: float
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    whole: bool = False  # an int (SB3 uses these as sizes and counts)
    also: tuple[Any, ...] = ()

    def admits(self, value: Any) -> bool:
        if any(
            value is other or (type(value) is type(other) and value == other) for other in self.also
        ):
            return True
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.whole and not isinstance(value, int):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return math.isfinite(value) and above and below

    def describe(self) -> str:
        if self.whole:
            text = f"a whole number ≥ {self.low:g}"
        elif math.isinf(self.high):
            text = f"a number {'>' if self.low_open else '≥'} {self.low:g}"
        else:
            left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
            text = f"{left}{self.low:g}, {self.high:g}{right}"
        return " or ".join([text, *(repr(other) for other in self.also)])


POSITIVE = Allowed(0.0, low_open=True)
NON_NEGATIVE = Allowed(0.0)
COUNT = Allowed(1, whole=True)
DISCOUNT = Allowed(0.0, 1.0, low_open=True)  # (0, 1]

#: Ranges of the common hyperparameters (``lin_<x>`` schedules and SAC's ``auto_<x>``: of x).
HYPERPARAMETER_RANGES: dict[str, Allowed] = {
    "n_timesteps": Allowed(1),
    "n_envs": COUNT,
    "frame_stack": COUNT,
    "learning_rate": POSITIVE,
    "n_steps": COUNT,
    "batch_size": COUNT,
    "n_epochs": COUNT,
    "gamma": DISCOUNT,
    "gae_lambda": Allowed(0.0, 1.0),
    "clip_range": POSITIVE,
    "clip_range_vf": Allowed(0.0, low_open=True, also=(None,)),
    "ent_coef": Allowed(0.0, also=("auto",)),
    "vf_coef": NON_NEGATIVE,
    "max_grad_norm": POSITIVE,
    "target_kl": Allowed(0.0, low_open=True, also=(None,)),
    "tau": DISCOUNT,
    "buffer_size": COUNT,
    "learning_starts": Allowed(0, whole=True),
    "train_freq": COUNT,
    "gradient_steps": Allowed(1, whole=True, also=(-1,)),
    "policy_delay": COUNT,
    "target_policy_noise": NON_NEGATIVE,
    "target_noise_clip": NON_NEGATIVE,
    "noise_std": NON_NEGATIVE,
}
NORMALIZE_RANGES = {"clip_obs": POSITIVE, "clip_reward": POSITIVE, "gamma": DISCOUNT}


def _checked_value(key: str, value: Any) -> Any:
    """The number a schedule or ``auto_<x>`` string stands for; a train_freq's count."""
    if isinstance(value, str) and value.startswith(("lin_", "auto_")):
        try:
            return float(value.split("_", 1)[1])
        except ValueError:
            return value
    if key == "train_freq" and isinstance(value, (list, tuple)) and value:
        return value[0]
    return value


def check_hyperparameters(entry: Mapping[str, Any], file: Path) -> None:
    """``HyperparameterError`` (a ``ValueError``) naming ``file``, the key, its value and the
    allowed range, if a value is out of it."""
    groups = [("", entry, HYPERPARAMETER_RANGES)]
    if isinstance(entry.get("normalize"), Mapping):
        groups.append(("normalize.", entry["normalize"], NORMALIZE_RANGES))
    for prefix, values, ranges in groups:
        for key, allowed in ranges.items():
            if key in values and not allowed.admits(_checked_value(key, values[key])):
                raise HyperparameterError(
                    f"{file}: {prefix}{key} = {values[key]!r} is out of range; "
                    f"allowed: {allowed.describe()}"
                )


def hyperparams_path(algo: str, path: str | os.PathLike | None = None) -> Path:
    """The file to read: ``path`` if given, else ``agents/hyperparams/<algo>.yml``."""
    return Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"


def load_hyperparams(algo: str, path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Read and validate the entry for QuarterCarBrake-v0 of a Zoo-format YAML file.

    Unknown keys, string-valued ``policy_kwargs``/``normalize`` (the Zoo's Python snippets,
    which are never evaluated here), unknown activation names and values out of
    :data:`HYPERPARAMETER_RANGES` (:func:`check_hyperparameters`) raise
    :class:`HyperparameterError` naming the key and what is allowed.
    """
    if algo not in ALGORITHMS:
        raise HyperparameterError(f"unknown algorithm {algo!r}; allowed: {list(ALGORITHMS)}")
    file = hyperparams_path(algo, path)
    if not file.is_file():
        raise HyperparameterError(f"hyperparameter file {str(file)!r} does not exist")
    with open(file) as f:
        try:
            content = yaml.safe_load(f)
        except yaml.YAMLError as error:
            raise HyperparameterError(f"{file}: not valid YAML ({error})") from None
    if not isinstance(content, dict) or qcar_gym.ENV_ID not in content:
        raise HyperparameterError(f"{file}: needs a top-level entry {qcar_gym.ENV_ID!r}")
    entry = dict(content[qcar_gym.ENV_ID] or {})
    extras = content.get(PROJECT_SECTION) or {}
    if not isinstance(extras, dict) or set(extras) - set(PROJECT_KEYS):
        raise HyperparameterError(
            f"{file}: the {PROJECT_SECTION!r} section must be a mapping with keys out of "
            f"{list(PROJECT_KEYS)}, not {extras!r}"
        )
    clash = sorted(set(extras) & set(entry))
    if clash:
        raise HyperparameterError(f"{file}: {clash} given both in {qcar_gym.ENV_ID!r} and in "
                                  f"{PROJECT_SECTION!r}")  # fmt: skip
    entry.update(extras)
    run_keys = set(RUN_KEYS) - ({"noise_type", "noise_std"} if algo == "ppo" else set())
    allowed = run_keys | _algorithm_arguments(ALGORITHMS[algo])
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise HyperparameterError(
            f"{file}: unknown key(s) {unknown} for {algo}; allowed: {sorted(allowed)}"
        )
    try:
        wants_estimates(entry)
        wants_actuator_input(entry)
    except ValueError as error:
        raise HyperparameterError(f"{file}: {error}") from None
    for key in ("normalize", "policy_kwargs", "env_kwargs", "distill", "randomize"):
        value = entry.get(key)
        if value is not None and not isinstance(value, (dict, bool)):
            raise HyperparameterError(
                f"{file}: {key} = {value!r} must be a mapping (strings are not evaluated)"
            )
    if isinstance(entry.get("normalize"), dict):
        _check_keys(file, "normalize", entry["normalize"], NORMALIZE_KEYS)
    if isinstance(entry.get("policy_kwargs"), dict):
        _check_keys(file, "policy_kwargs", entry["policy_kwargs"], POLICY_KWARGS_KEYS)
        act = entry["policy_kwargs"].get("activation_fn")
        if act is not None and act not in ACTIVATIONS:
            raise HyperparameterError(
                f"{file}: activation_fn = {act!r}; allowed: {list(ACTIVATIONS)}"
            )
    check_hyperparameters(entry, file)
    return entry


def _check_keys(file: Path, name: str, mapping: dict, allowed: tuple[str, ...]) -> None:
    unknown = sorted(set(mapping) - set(allowed))
    if unknown:
        raise HyperparameterError(
            f"{file}: unknown {name} key(s) {unknown}; allowed: {list(allowed)}"
        )


def _algorithm_arguments(algorithm: type[BaseAlgorithm]) -> set[str]:
    names = set(inspect.signature(algorithm.__init__).parameters)
    internal = {"self", "env", "policy", "tensorboard_log", "verbose", "seed", "device"}
    return {name for name in names - internal if not name.startswith("_")}


def parse_schedule(key: str, value: Any) -> Any:
    """A number, or ``lin_<value>`` (as in the RL Baselines3 Zoo; no eval) as SB3's schedule.

    ``lin_<value>`` falls linearly from ``<value>`` at the start of training (progress
    remaining 1) to 0 at the end: ``LinearSchedule(start=<value>, end=0, end_fraction=1)``
    of ``stable_baselines3.common.utils``, which a model zip pickles by reference, so that
    plain SB3 loads it without this project.
    """
    if isinstance(value, str):
        if value.startswith("lin_"):
            try:
                return LinearSchedule(start=float(value[4:]), end=0.0, end_fraction=1.0)
            except ValueError:
                pass
        raise HyperparameterError(f"{key} = {value!r}: allowed a number or 'lin_<number>'")
    return value


def model_arguments(algo: str, entry: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments for the algorithm's constructor from a validated entry."""
    import torch

    kwargs = {k: v for k, v in entry.items() if k not in RUN_KEYS}
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = parse_schedule(key, kwargs[key])
    policy_kwargs = dict(entry.get("policy_kwargs") or {})
    if "activation_fn" in policy_kwargs:
        policy_kwargs["activation_fn"] = {
            "tanh": torch.nn.Tanh,
            "relu": torch.nn.ReLU,
            "elu": torch.nn.ELU,
            "leaky_relu": torch.nn.LeakyReLU,
        }[policy_kwargs["activation_fn"]]
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    if algo in ("sac", "td3") and entry.get("noise_type") == "normal":
        kwargs["action_noise"] = NormalActionNoise(np.zeros(1), np.full(1, entry["noise_std"]))
    return kwargs


def frame_stack(entry: Mapping[str, Any]) -> int:
    """Observations the policy sees at once (the Zoo's ``frame_stack``; 1: only the newest)."""
    return int(entry.get("frame_stack", 1) or 1)


def stacked_space(space: Any, frames: int) -> Any:
    """``space`` (a 1-D Box) as SB3's ``VecFrameStack`` declares it: the observations lie end
    to end, the oldest first, and the bounds are SB3's ``np.repeat`` of each bound ``frames``
    times (the same set of values; a model's saved space is compared with this one)."""
    if frames == 1:
        return space
    from gymnasium import spaces

    low = np.repeat(space.low, frames, axis=-1)
    high = np.repeat(space.high, frames, axis=-1)
    return spaces.Box(low, high, dtype=space.dtype)


def normalize_arguments(entry: dict[str, Any]) -> dict[str, Any] | None:
    """``VecNormalize`` arguments, or None when the entry does not normalize.

    The reward discount ``gamma`` defaults to the entry's ``gamma`` (SB3's default 0.99).
    """
    value = entry.get("normalize", False)
    if value is False or value is None:
        return None
    arguments = {} if value is True else dict(value)
    arguments.setdefault("gamma", entry.get("gamma", 0.99))
    return arguments


# --- atomic saving (agents.serialization) -----------------------------------------------------
def save_run_files(
    model: BaseAlgorithm,
    folder: str | os.PathLike,
    model_name: str = MODEL_FILE,
    normalizer_name: str | None = NORMALIZER_FILE,
) -> None:
    """Save ``model`` as ``folder/model_name`` and its normaliser as ``folder/normalizer_name``.

    Both atomically, the model first (:func:`agents.serialization.save_model`, SB3's zip),
    then the normaliser as data (:func:`agents.serialization.save_normalizer`, an ``.npz``),
    which is skipped when the model's env is not normalised or ``normalizer_name`` is None.
    ``folder`` is created if needed.
    """
    folder = Path(folder)
    save_model(model, folder / model_name)
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None and normalizer_name is not None:
        save_normalizer(normalizer, folder / normalizer_name)


def save_json(path: str | os.PathLike, data: Any) -> None:
    """A run's JSON record, atomically (values JSON does not know are written as strings)."""
    write_json(path, data, default=str)


class AtomicCheckpointCallback(CheckpointCallback):
    """SB3's CheckpointCallback with atomic saves of the model and its normalizer.

    Files: ``<prefix>_<steps>_steps.zip`` and ``<prefix>_vecnormalize_<steps>_steps.npz``.
    """

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            model_file = Path(self._checkpoint_path(extension="zip"))
            suffix = NORMALIZER_SUFFIX.removeprefix(".")
            normalizer_file = Path(self._checkpoint_path("vecnormalize_", extension=suffix))
            normalizer_name = normalizer_file.name if self.save_vecnormalize else None
            save_run_files(self.model, model_file.parent, model_file.name, normalizer_name)
        return True


class SaveBestCallback(BaseCallback):
    """``callback_on_new_best`` of the EvalCallback: saves model and normalizer as one set.

    Both are written into a temporary folder that then replaces ``folder`` at once
    (:func:`qcar_gym.files.file_set`), so that a failure or a kill between the two saves keeps
    the earlier pair, never a new model beside an older normaliser. With ``record`` (the run's
    config) a ``config.json`` joins the set: the record with the model's ``num_timesteps``, so
    the best model keeps the algorithm and env arguments it was trained with, even after a
    resume with other ones. ``before()``, if given, runs first (e.g. the validation log, so
    that it holds best's score before best/ changes).
    """

    def __init__(
        self,
        folder: str | os.PathLike,
        record: Mapping[str, Any] | None = None,
        before: Callable[[], None] | None = None,
    ):
        super().__init__()
        self.folder = Path(folder)
        self.record = None if record is None else dict(record)
        self.before = before

    def _on_step(self) -> bool:
        if self.before is not None:
            self.before()
        normalized = self.model.get_vec_normalize_env() is not None
        names = (MODEL_FILE, *((NORMALIZER_FILE,) if normalized else ()))
        names += (CONFIG_FILE,) if self.record is not None else ()
        with file_set(self.folder, names) as stage:
            save_run_files(self.model, stage)
            if self.record is not None:
                save_json(stage / CONFIG_FILE, {**self.record, "num_timesteps": self.num_timesteps})
        return True


class ScenarioCycle(gym.Wrapper):
    """Resets walk through a fixed list of ``reset`` options with fixed seeds (validation)."""

    def __init__(self, env: gym.Env, scenarios: tuple[dict[str, Any], ...], seed: int = 0):
        super().__init__(env)
        self.scenarios = scenarios
        self.seed_base = seed
        self.index = 0

    def reset(self, *, seed=None, options=None):
        k = self.index % len(self.scenarios)
        self.index += 1
        return self.env.reset(seed=self.seed_base + k, options=dict(self.scenarios[k]))


def package_versions() -> dict[str, str]:
    """Versions of the packages a run depends on, and the Python/platform."""
    import gymnasium
    import numba
    import stable_baselines3
    import torch

    return {
        "qcar_gym": qcar_gym.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
    }
