"""The settings of a sweep (:class:`SweepSettings`) and the files of its folder.

A sweep is either a *search* (``--trials`` configurations drawn from a search space, every
trial trained with one seed) or a *multi-seed study* (one fixed configuration trained with each
of several ``--seeds``). Its settings are checked before Ray starts (``ValueError`` naming the
option, the value and what is allowed) and written to ``sweep.json`` (plain JSON) at the start;
``--resume`` reads them back, so that a resumed sweep trains what it started with.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from agents.experiment.randomization import check_randomized_entry
from agents.sweep.space import SearchSpace, space_path
from agents.training import ALGORITHMS, hyperparams_path, load_hyperparams, package_versions

SEARCHES = ("optuna", "random")
SCHEDULERS = ("fifo", "asha")
DEFAULT_ALGO = "ppo"
DEFAULT_TRIALS = 16
DEFAULT_TIMESTEPS = 300_000
#: Validations of a trial when ``--eval-freq`` is not given (every timesteps / 10 env steps).
DEFAULT_VALIDATIONS = 10
#: Retries of a failed trial (Tune's ``max_failures``; see :mod:`agents.sweep`).
DEFAULT_MAX_FAILURES = 1
#: The largest seed: NumPy's seeding (which SB3 calls) takes [0, 2**32 - 1].
MAX_SEED = 2**32 - 1

SETTINGS_FILE = "sweep.json"
TUNE_DIR = "tune"
RESULTS_FILE = "results.csv"
BEST_HYPERPARAMS = "best.yml"
BEST_RUN = "best"
PLOT_FILE = "objective.png"
STUDY_FILE = "study.json"

#: The files of a sweep folder (``--out``) and what they hold (``sweep.py --help``).
SWEEP_FILES = {
    SETTINGS_FILE: "the sweep's settings, space and base hyperparameters (read by --resume)",
    f"{TUNE_DIR}/": "Ray Tune's experiment: a folder per trial, its results, its run folder",
    RESULTS_FILE: "one row per trial: configuration, d/d_ideal, steps, wall time, node, error",
    BEST_HYPERPARAMS: "the best trial's hyperparameters (Zoo layout: train.py --hyperparams)",
    f"{BEST_RUN}/": "the best trial's run folder (evaluate.py --model, train.py --resume)",
    PLOT_FILE: "the final validation d/d_ideal of each trial against each hyperparameter",
    STUDY_FILE: "multi-seed study: IQM and 95 % bootstrap CI of d/d_ideal over the seeds",
}


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0,1,2"`` as (0, 1, 2); ``ValueError`` naming the text unless it is a comma list of
    distinct whole numbers in [0, 2**32 - 1]."""
    items = [item.strip() for item in text.split(",") if item.strip()]
    try:
        seeds = tuple(int(item) for item in items)
    except ValueError:
        seeds = ()
    if not seeds or any(not 0 <= seed <= MAX_SEED for seed in seeds):
        raise ValueError(
            f"--seeds {text!r}: allowed a comma list of whole numbers in [0, {MAX_SEED}]"
        )
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds {text!r} repeats a seed")
    return seeds


@dataclass(frozen=True)
class SweepSettings:
    """Everything the trials of a sweep share; built by :meth:`from_options`."""

    algo: str
    entry: dict[str, Any]  # the base hyperparameter entry (Zoo layout, checked)
    hyperparams: str  # the file it was read from
    space: SearchSpace | None  # None: the entry as it is (a multi-seed study)
    trials: int
    timesteps: int  # env steps of each trial
    n_envs: int  # cars in each trial's batched env
    eval_freq: int  # env steps between validations (each is a report to Tune)
    seeds: tuple[int, ...]
    search: str  # "optuna", "random"; "grid" for a multi-seed study
    scheduler: str  # "fifo", "asha"
    cpus_per_trial: int
    max_failures: int
    default_trial: bool  # the entry's own configuration is the first trial

    @property
    def study(self) -> bool:
        """A multi-seed study of one configuration (several seeds)."""
        return len(self.seeds) > 1

    @property
    def seed(self) -> int:
        """The seed of every trial of a search, and of its sampler."""
        return self.seeds[0]

    @property
    def names(self) -> tuple[str, ...]:
        """The columns of a trial's configuration: the searched names, or ``seed``."""
        if self.study:
            return ("seed",)
        return self.space.names if self.space else ()

    @classmethod
    def from_options(
        cls,
        *,
        algo: str | None = None,
        hyperparams: str | os.PathLike[str] | None = None,
        space: str | os.PathLike[str] | None = None,
        trials: int | None = None,
        timesteps: float | None = None,
        n_envs: int | None = None,
        eval_freq: int | None = None,
        seeds: Sequence[int] = (0,),
        search: str | None = None,
        scheduler: str | None = None,
        cpus_per_trial: int = 1,
        max_failures: int = DEFAULT_MAX_FAILURES,
        default_trial: bool = True,
    ) -> SweepSettings:
        """The checked settings; ``None`` takes the default.

        ``hyperparams`` is the base Zoo file every trial starts from (default
        ``agents/hyperparams/<algo>.yml``), read by :func:`agents.training.load_hyperparams`
        with its ``qcar-gym`` section: a ``distill`` there is every trial's warm start (the
        shipped ppo.yml's takes minutes per trial; a plain PPO file has none).

        A search (one seed) reads ``space`` (default ``agents/hyperparams/<algo>_space.yml``)
        and draws ``trials`` configurations (default 16) with ``search`` (default optuna) and
        ``scheduler`` (default fifo). A study (several seeds) trains the ``hyperparams`` entry
        with each seed: ``trials`` is the number of seeds, ``search`` and ``scheduler`` may not
        be given, and a ``space`` may hold fixed values only. Raises ``ValueError`` for a bad
        value (before anything runs or is written).
        """
        algo = algo or DEFAULT_ALGO
        if algo not in ALGORITHMS:
            raise ValueError(f"--algo {algo!r}; allowed: {sorted(ALGORITHMS)}")
        entry = load_hyperparams(algo, hyperparams)
        seeds = tuple(seeds)
        if not seeds or any(not 0 <= s <= MAX_SEED for s in seeds) or len(set(seeds)) < len(seeds):
            raise ValueError(f"--seeds {list(seeds)}: allowed distinct seeds in [0, {MAX_SEED}]")
        study = len(seeds) > 1
        if study:
            trials, search, scheduler = _study_options(seeds, trials, search, scheduler)
            loaded = SearchSpace.load(space) if space is not None else None
            if loaded is not None and loaded.searched:
                raise ValueError(
                    f"--seeds {','.join(map(str, seeds))} is a study of one configuration: "
                    f"the space {loaded.source} may hold fixed values only, not "
                    f"{list(loaded.names)}"
                )
        else:
            loaded = SearchSpace.load(space_path(algo, space))
            trials = DEFAULT_TRIALS if trials is None else trials
            search, scheduler = search or "optuna", scheduler or "fifo"
        if loaded is not None:
            loaded.check(algo, entry)
        total = DEFAULT_TIMESTEPS if timesteps is None else timesteps
        counts = {"trials": trials, "cpus-per-trial": cpus_per_trial, "timesteps": total}
        for name, value in counts.items():
            if not math.isfinite(value) or value < 1 or value != int(value):
                raise ValueError(f"--{name} {value!r} must be a whole number, at least 1")
        if not study and search not in SEARCHES:
            raise ValueError(f"--search {search!r}; allowed: {list(SEARCHES)}")
        if scheduler not in SCHEDULERS:
            raise ValueError(f"--scheduler {scheduler!r}; allowed: {list(SCHEDULERS)}")
        if max_failures < 0:
            raise ValueError(f"--max-failures {max_failures} must be at least 0")
        cars = int(n_envs if n_envs is not None else entry.get("n_envs", 64))
        if cars < 1:
            raise ValueError(f"--n-envs {cars} must be at least 1")
        # every trial would fail: say it before any starts
        check_randomized_entry(entry, cars, entry.get("env_kwargs") or {})
        every = (
            int(eval_freq) if eval_freq is not None else max(int(total) // DEFAULT_VALIDATIONS, 1)
        )
        if not 1 <= every <= total:
            raise ValueError(
                f"--eval-freq {every} must lie in [1, --timesteps {int(total)}]: each "
                "validation is a report of the objective to Tune"
            )
        return cls(
            algo=algo,
            entry=entry,
            hyperparams=str(hyperparams_path(algo, hyperparams)),
            space=loaded,
            trials=int(trials),
            timesteps=int(total),
            n_envs=cars,
            eval_freq=every,
            seeds=seeds,
            search=search,
            scheduler=scheduler,
            cpus_per_trial=int(cpus_per_trial),
            max_failures=int(max_failures),
            default_trial=default_trial and not study,
        )

    def trial_entry(self, config: Mapping[str, Any]) -> dict[str, Any]:
        """The hyperparameter entry of a trial's configuration: the space's values applied,
        and the sweep's budget and cars as ``n_timesteps`` and ``n_envs`` (so that the entry
        alone, e.g. ``train.py --hyperparams``, trains what the trial trained)."""
        values = {k: v for k, v in config.items() if k != "seed"}
        entry = self.space.apply(self.entry, values) if self.space else dict(self.entry)
        return {**entry, "n_timesteps": self.timesteps, "n_envs": self.n_envs}

    def trial_seed(self, config: Mapping[str, Any]) -> int:
        """A trial's seed: its configuration's (a study), else the sweep's."""
        return int(config.get("seed", self.seed))

    def default_point(self) -> tuple[dict[str, Any] | None, str]:
        """The configuration of the base entry for the first trial, or (None, why not)."""
        if not self.default_trial or self.space is None or not self.space.searched:
            return None, "no default trial"
        return self.space.default_point(self.algo, self.entry)

    # --- sweep.json -----------------------------------------------------------------------
    def record(self) -> dict[str, Any]:
        """The contents of ``sweep.json``."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["space"] = self.space.as_dict() if self.space else None
        values["space_file"] = self.space.source if self.space else None
        values["seeds"] = list(self.seeds)
        return {
            **values,
            "created": _now(),
            "command": [sys.executable, *sys.argv],
            "versions": {**package_versions(), **_sweep_versions()},
        }

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> SweepSettings:
        """The settings of a ``sweep.json``; ``ValueError`` when it is not one."""
        try:
            space = (
                SearchSpace.from_mapping(record["space"], str(record["space_file"]))
                if record["space"] is not None
                else None
            )
            names = {f.name for f in fields(cls)} - {"space"}
            values = {name: record[name] for name in names}
            values["seeds"] = tuple(int(s) for s in values["seeds"])
            return cls(**values, space=space)
        except (KeyError, TypeError) as error:
            raise ValueError(f"not the record of a sweep (missing or bad {error})") from None

    def differences(self, other: SweepSettings) -> list[str]:
        """The settings in which ``other`` differs from these (for ``--resume``): the names of
        the fields, ``space`` when the dimensions differ (not the file's name)."""
        names = [f.name for f in fields(self) if f.name != "hyperparams"]
        mine, theirs = self._comparable(), other._comparable()
        return [name for name in names if mine[name] != theirs[name]]

    def _comparable(self) -> dict[str, Any]:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["space"] = self.space.dimensions if self.space else None
        return values


def _study_options(
    seeds: tuple[int, ...], trials: int | None, search: str | None, scheduler: str | None
) -> tuple[int, str, str]:
    """(trials, search, scheduler) of a multi-seed study; ``ValueError`` for options that
    belong to a search."""
    listed = ",".join(map(str, seeds))
    if trials is not None and trials != len(seeds):
        raise ValueError(f"--trials {trials}: a study runs one trial per seed of --seeds {listed}")
    if search is not None:
        raise ValueError(f"--search {search}: --seeds {listed} is a study of one configuration")
    if scheduler not in (None, "fifo"):
        raise ValueError(
            f"--scheduler {scheduler}: a study trains every seed to the end (fifo), so that "
            "their results compare"
        )
    return len(seeds), "grid", "fifo"


def _sweep_versions() -> dict[str, str]:
    """The versions of Ray and Optuna (when installed)."""
    from importlib.metadata import PackageNotFoundError, version

    versions = {}
    for package in ("ray", "optuna"):
        with contextlib.suppress(PackageNotFoundError):
            versions[package] = version(package)
    return versions


def settings_file(out: str | os.PathLike[str]) -> Path:
    return Path(out) / SETTINGS_FILE


def recorded_settings(out: str | os.PathLike[str]) -> SweepSettings:
    """The settings of the sweep in the folder ``out`` (its ``sweep.json``, plain JSON);
    ``ValueError`` naming the file when it is missing or not a sweep's record."""
    path = settings_file(out)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{str(path)!r} cannot be read ({error})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{str(path)!r} is not a sweep's record (not a JSON object)")
    try:
        return SweepSettings.from_record(data)
    except ValueError as error:
        raise ValueError(f"{str(path)!r}: {error}") from None


def default_out(algo: str | None, study: bool) -> Path:
    """``runs/sweep_<algo>`` (a search) or ``runs/study_<algo>`` (a study)."""
    return Path("runs") / f"{'study' if study else 'sweep'}_{algo or DEFAULT_ALGO}"
