"""Hyperparameter sweeps and multi-seed studies on Ray Tune (``sweep.py``).

A sweep trains many configurations of one algorithm, each trial exactly as ``train.py`` does
(:mod:`agents.experiment`), on an embedded local Ray or on any Ray cluster, and keeps the
trial with the lowest validation mean stopping distance / d_ideal::

    from agents.sweep import SweepSettings, run_sweep

    settings = SweepSettings.from_options(algo="ppo", trials=16, timesteps=300_000,
                                          scheduler="asha")
    outcome = run_sweep(settings, "runs/sweep_ppo")   # results.csv, best.yml, best/, ...
    print(outcome.best.final_distance_ratio)

Modules (only :mod:`~agents.sweep.trainable` and :mod:`~agents.sweep.runner` import Ray, and
they are imported on first use of :func:`run_sweep` and the names that need them, so that
``import agents.sweep`` works without the ``tune`` extra):

* :mod:`~agents.sweep.space`: the search-space YAML (log-uniform, uniform, choice, fixed);
* :mod:`~agents.sweep.settings`: :class:`SweepSettings`, ``sweep.json`` and the folder's files;
* :mod:`~agents.sweep.trainable`: the Tune trainable, one :class:`~agents.experiment.Experiment`;
* :mod:`~agents.sweep.runner`: Ray, the Tuner, searchers and schedulers, faults, resume;
* :mod:`~agents.sweep.results`: ``results.csv``, ``best.yml``, ``best/``, the study;
* :mod:`~agents.sweep.plots`: ``objective.png``.

The interquartile mean of a study and its bootstrap interval come from
:mod:`qcar_gym.evaluation.statistics`, as in the evaluation's own reports.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

from agents.sweep.settings import SWEEP_FILES, SweepSettings, parse_seeds
from agents.sweep.space import Dimension, SearchSpace

#: Names served lazily (they import Ray), and their module.
_LAZY_NAMES = {
    "run_sweep": "agents.sweep.runner",
    "SweepOutcome": "agents.sweep.runner",
    "SweepFolderError": "agents.sweep.runner",
    "train_trial": "agents.sweep.trainable",
}
#: The extra that installs what a sweep needs.
EXTRA_HINT = "pip install 'qcar-gym[tune]'"


def missing_packages(search: str | None = None) -> list[str]:
    """The packages a sweep needs that are not installed: ``ray`` (Ray Tune), and ``optuna``
    for the Optuna searcher (the default of a search: also when ``search`` is None; a study,
    ``"grid"``, and ``"random"`` do without)."""
    needed = ["ray"] + (["optuna"] if search in (None, "optuna") else [])
    return [name for name in needed if importlib.util.find_spec(name) is None]


def __getattr__(name: str) -> Any:
    if name in _LAZY_NAMES:
        return getattr(importlib.import_module(_LAZY_NAMES[name]), name)
    raise AttributeError(f"module 'agents.sweep' has no attribute {name!r}")


__all__ = [
    "EXTRA_HINT",
    "SWEEP_FILES",
    "Dimension",
    "SearchSpace",
    "SweepFolderError",
    "SweepOutcome",
    "SweepSettings",
    "missing_packages",
    "parse_seeds",
    "run_sweep",
    "train_trial",
]
