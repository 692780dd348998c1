"""The configuration of a training run: :class:`RunConfig`, built from a Zoo-style YAML entry
and the command-line overrides, checked before any file is written."""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import qcar_gym
from agents.actuator_input import wants_actuator_input
from agents.distillation import DistillationConfig
from agents.estimation import wants_estimates
from agents.experiment.checks import check_env_kwargs, check_options
from agents.experiment.folders import ResumePoint, RunFolder, _now, _same_folder, check_folder
from agents.experiment.randomization import check_randomized_entry
from agents.policy import CONFIG_FILE
from agents.training import (
    VALIDATION_SCENARIOS,
    check_hyperparameters,
    load_hyperparams,
    model_arguments,
    normalize_arguments,
    package_versions,
)

DEFAULT_ALGO = "ppo"
DEFAULT_EVAL_FREQ = 500_000  # env steps between validations
DEFAULT_CHECKPOINT_FREQ = 1_000_000  # env steps between checkpoints


@dataclass(frozen=True)
class RunConfig:
    """Everything a training run needs; ``from_options`` builds it from a YAML entry."""

    algo: str
    hyperparams: dict[str, Any]  # the YAML entry or a resumed run's (with its env_kwargs)
    env_kwargs: dict[str, Any]  # QuarterCarBrake-v0 keyword arguments
    n_envs: int  # cars in the batched training env
    timesteps: int  # env steps of the whole run (a resumed run's steps included)
    seed: int
    normalize: dict[str, Any] | None  # VecNormalize arguments, None: no normaliser
    model_kwargs: dict[str, Any]  # keyword arguments of the algorithm
    out: Path
    eval_freq: int = DEFAULT_EVAL_FREQ  # env steps between validations
    checkpoint_freq: int = DEFAULT_CHECKPOINT_FREQ  # env steps between checkpoints
    resume: ResumePoint | None = None
    notes: tuple[str, ...] = ()  # adjustments made to the hyperparameters, for the user
    tensorboard: bool = True  # TensorBoard logs in tb/ (when tensorboard is installed)
    trust: bool = False  # load old-format (pickled) resume files: executes code from them

    @classmethod
    def from_options(
        cls,
        *,
        algo: str | None = None,
        hyperparams: str | Path | None = None,
        timesteps: float | None = None,
        n_envs: int | None = None,
        seed: int = 0,
        env_overrides: Mapping[str, Any] | None = None,
        out: str | Path | None = None,
        resume: str | None = None,
        eval_freq: int = DEFAULT_EVAL_FREQ,
        checkpoint_freq: int = DEFAULT_CHECKPOINT_FREQ,
        tensorboard: bool = True,
        trust: bool = False,
    ) -> RunConfig:
        """The YAML entry of ``algo`` (default: the resumed run's, else ppo) with overrides.

        The entry is read from ``hyperparams`` (default: ``agents/hyperparams/<algo>.yml``),
        except on a resume without ``hyperparams``: then it is the resumed run's
        (``config.json`` ``hyperparams``, when its algo is ``algo``), which its model was
        made with. ``trust`` lets the resume load old-format (pickled) files, which executes
        code from them (:func:`agents.serialization.load_model`). ``None`` keeps the entry's
        value (``n_envs``, ``n_timesteps``; defaults 64 and 1e6); ``env_overrides`` replace
        keys of the entry's ``env_kwargs``, which start from a resumed run's. ``out``
        defaults to the resumed run's folder, else ``runs/<algo>``.

        Raises ``ValueError`` for a bad count, hyperparameter, env argument, run config, a
        ``timesteps`` total the resumed model has already reached or an ``out`` that holds
        another run; :class:`~qcar_gym.files.FolderLockedError` when another process writes
        into ``out``; ``FileNotFoundError`` for a missing resume source.
        """
        check_options(
            timesteps=timesteps,
            n_envs=n_envs,
            seed=seed,
            eval_freq=eval_freq,
            checkpoint_freq=checkpoint_freq,
        )
        point = ResumePoint.find(resume) if resume else None
        resumed = point.config if point else {}
        algo = algo or resumed.get("algo", DEFAULT_ALGO)
        entry = _with_env_kwargs(_entry(algo, hyperparams, point), resumed.get("env_kwargs"))
        n_envs = int(n_envs if n_envs is not None else entry.get("n_envs", 64))
        total = int(timesteps if timesteps is not None else entry.get("n_timesteps", 1e6))
        env_kwargs = {**(entry.get("env_kwargs") or {}), **(env_overrides or {})}
        check_env_kwargs(env_kwargs)
        folder = Path(out) if out else point.folder if point else Path(f"runs/{algo}")
        check_folder(folder, point)
        if point and total <= point.num_timesteps:
            raise ValueError(
                f"--timesteps {total} is the total of the run, and {str(point.model)!r} has "
                f"{point.num_timesteps} steps already: give a larger total to train on"
            )
        DistillationConfig.from_entry(entry.get("distill"))  # ValueError before any file
        wants_estimates(entry)
        wants_actuator_input(entry)
        randomization = check_randomized_entry(entry, n_envs, env_kwargs)  # before any file
        if randomization is not None:
            overrides = dict(env_overrides or {})
            clashes = sorted(set(overrides) & set(randomization.values))
            if clashes:  # the training cars would keep the randomised values
                key = clashes[0]
                raise ValueError(
                    f"--{key.replace('_', '-')} {overrides[key]!r} would set the validation "
                    f"env only: the hyperparameters' randomize gives the training cars {key} = "
                    f"{list(randomization.values[key])}; change that list instead"
                )
        model_kwargs, notes = _fit_batch_size(algo, model_arguments(algo, entry), n_envs)
        config = cls(
            algo=algo,
            hyperparams=entry,
            env_kwargs=env_kwargs,
            n_envs=n_envs,
            timesteps=total,
            seed=seed,
            normalize=normalize_arguments(entry),
            model_kwargs=model_kwargs,
            out=folder,
            eval_freq=eval_freq,
            checkpoint_freq=checkpoint_freq,
            resume=point,
            notes=notes,
            tensorboard=tensorboard,
            trust=trust,
        )
        return config.with_validation_note()

    @property
    def folder(self) -> RunFolder:
        return RunFolder(self.out)

    @property
    def in_place(self) -> bool:
        """Whether the run continues a run in its own folder (``best/``, the log go on)."""
        return self.resume is not None and _same_folder(self.out, self.resume.folder)

    @property
    def start_timesteps(self) -> int:
        """The model's step count at the start: the resumed model's, else 0."""
        return self.resume.num_timesteps if self.resume else 0

    @property
    def same_validation(self) -> bool:
        """Whether the validation measures what the resumed run's did (same env arguments but
        for those the validation scenarios set)."""
        if self.resume is None:
            return False
        scenario_keys = {key for scenario in VALIDATION_SCENARIOS for key in scenario}
        before = dict(self.resume.config.get("env_kwargs") or {})
        return all(
            before.get(key) == self.env_kwargs.get(key)
            for key in (set(before) | set(self.env_kwargs)) - scenario_keys
        )

    def with_validation_note(self) -> RunConfig:
        """This config, noting when an in-place resume cannot keep ``best/``'s bar."""
        if not self.in_place or self.same_validation:
            return self
        note = (
            "note: the env arguments differ from the resumed run's: its best/ is replaced by "
            "this run's first validation (the earlier best was measured on other settings)"
        )
        return replace(self, notes=(*self.notes, note))

    def record(self) -> dict[str, Any]:
        """The contents of ``config.json`` at the start of the run."""
        return {
            "algo": self.algo,
            "env_id": qcar_gym.ENV_ID,
            "env_kwargs": self.env_kwargs,
            "hyperparams": self.hyperparams,
            "n_envs": self.n_envs,
            "timesteps": self.timesteps,
            "seed": self.seed,
            "resumed_from": self.resume.source if self.resume else None,
            "command": [sys.executable, *sys.argv],
            "started": _now(),
            "versions": package_versions(),
        }


def _entry(algo: str, hyperparams: str | Path | None, point: ResumePoint | None) -> dict[str, Any]:
    """The hyperparameter entry: the resumed run's when no file is given and its algo is
    ``algo`` (checked against the ranges), else the file's (:func:`load_hyperparams`)."""
    recorded = point.config.get("hyperparams") if point else None
    same_algo = point is not None and point.config.get("algo", DEFAULT_ALGO) == algo
    if hyperparams is None and same_algo and isinstance(recorded, dict):
        check_hyperparameters(recorded, point.folder / CONFIG_FILE)
        return dict(recorded)
    return load_hyperparams(algo, hyperparams)


def _with_env_kwargs(entry: dict[str, Any], resumed: dict[str, Any] | None) -> dict[str, Any]:
    """The entry with a resumed run's env_kwargs over its own (none: the entry as it is)."""
    if not resumed:
        return entry
    return {**entry, "env_kwargs": {**(entry.get("env_kwargs") or {}), **resumed}}


def _fit_batch_size(
    algo: str, model_kwargs: dict[str, Any], n_envs: int
) -> tuple[dict[str, Any], tuple[str, ...]]:
    """PPO's batch_size capped at its rollout buffer (n_steps * n_envs), with a note if so."""
    if algo != "ppo":
        return model_kwargs, ()
    buffer = int(model_kwargs.get("n_steps", 2048)) * n_envs  # SB3's defaults
    batch_size = int(model_kwargs.get("batch_size", 64))
    if batch_size <= buffer:
        return model_kwargs, ()
    note = f"note: batch_size {batch_size} > n_steps * n_envs = {buffer}; using {buffer}"
    return {**model_kwargs, "batch_size": buffer}, (note,)
