"""The outcome of an evaluation, and the one call that writes all its files."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qcar_gym.evaluation import report
from qcar_gym.evaluation.controllers import ControllerSpec
from qcar_gym.evaluation.grid import EvaluationGrid
from qcar_gym.evaluation.protocol import Stop
from qcar_gym.files import file_set

#: The files :meth:`EvaluationResult.write` writes, in this order.
#: The plots (written by :mod:`qcar_gym.evaluation.plots`, which imports matplotlib on use).
PLOT_FILES = ("stopping_distance.png", "time_histories.png")
OUTPUT_FILES = (*report.TABLE_FILES, *PLOT_FILES)
#: What each output file holds (``evaluate.py --help``).
OUTPUT_DESCRIPTIONS = {
    "episodes.csv": "one row per stop: controller, grid cell, seed and its metrics",
    "summary.csv": "means per surface and controller (d/d_ideal, distance, ε, slip error, ...)",
    "summary.json": "the grid, episodes, seed, model, conditions, the controllers (label, env "
    "arguments, a policy's model and fail-safe), the summary rows, the "
    "statistics (mean and IQM of d/d_ideal with 95 % bootstrap CIs, cells won) and robustness",
    "summary.md": "the summary, the statistics and the robustness table in Markdown",
    "r13h.json": "adhesion utilisation ε per surface and the μ-jump tests per controller",
    "stopping_distance.png": "mean stopping distance per surface, speed and controller",
    "time_histories.png": "one stop per surface: speeds, slip with λ*, brake torque",
}
assert tuple(OUTPUT_DESCRIPTIONS) == OUTPUT_FILES


@dataclass(frozen=True)
class EvaluationResult:
    """What :func:`~qcar_gym.evaluation.runner.evaluate` found.

    Attributes:
        grid: the grid evaluated.
        controllers: the controllers, in the order of the tables and plots.
        rows: one dict per stop (the columns of ``episodes.csv``): controller, surface, v0_kmh,
            road, episode, seed and the :class:`~qcar_gym.metrics.StopMetrics`.
        summary: the means per (surface, controller) (``summary.csv``).
        r13h: per controller name, ε per surface, ``epsilon_pass`` and the μ-jump tests
            (``r13h.json``).
        histories: per (surface, controller name) the stop whose time histories are plotted
            (flat road, the speed closest to 110 km/h, episode 0); empty without a flat road.
        statistics: per controller name, the mean and IQM of d/d_ideal with 95 %
            stratified-bootstrap intervals, the worst stop and the share of cells where it beats
            each other controller (:func:`~qcar_gym.evaluation.summary.controller_statistics`).
        conditions: the env arguments every controller ran under (``sensor_noise``,
            ``actuator_time_constant``); empty: each its own.
        robustness: the rows of the robustness table
            (:func:`~qcar_gym.evaluation.robustness.robustness`); None: not run.
    """

    grid: EvaluationGrid
    controllers: tuple[ControllerSpec, ...]
    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    r13h: dict[str, Any]
    histories: dict[tuple[str, str], Stop]
    statistics: dict[str, dict[str, Any]] = field(default_factory=dict)
    conditions: dict[str, float] = field(default_factory=dict)
    robustness: list[dict[str, Any]] | None = None

    @property
    def names(self) -> list[str]:
        """The controllers' names, in order."""
        return [c.name for c in self.controllers]

    def label(self, name: str) -> str:
        """The label of the controller called ``name``."""
        return next(c.label for c in self.controllers if c.name == name)

    def print_tables(self, plain: bool = False) -> None:
        """Print the summary and the UN R13-H checks (``qcar_gym.reporting.print_table``)."""
        report.print_tables(self, plain=plain)

    def write(self, out: str | os.PathLike[str], model: str | None = None) -> list[Path]:
        """Write :data:`OUTPUT_FILES` into the folder ``out`` (created if missing) as one set.

        The files are written into a temporary folder and replace the old ones only when all
        are written (:func:`qcar_gym.files.file_set`): a failure (a full disk, a read-only
        folder) raises ``OSError`` and leaves ``out`` as it was, without temporary files.

        Args:
            out: the output folder.
            model: the model path recorded as ``"model"`` in ``summary.json`` (``evaluate.py``'s
                ``--model``; None for the shipped policy or no policy).

        Returns:
            The paths written.
        """
        from qcar_gym.evaluation import plots

        out = Path(out)
        with file_set(out, OUTPUT_FILES) as stage:
            report.write_tables(self, stage, model)
            plots.write_plots(self, stage)
        return [out / name for name in OUTPUT_FILES]
