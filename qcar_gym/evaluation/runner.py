"""The evaluation loop: every controller on every stop of the grid, then its μ-jump tests."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from qcar_gym import reporting
from qcar_gym.evaluation.controllers import ControllerSpec, check_controllers
from qcar_gym.evaluation.grid import Cell, EvaluationGrid
from qcar_gym.evaluation.protocol import (
    Stop,
    epsilon_per_surface,
    mu_jump_tests,
    r13h_checks,
    run_stop,
)
from qcar_gym.evaluation.result import EvaluationResult
from qcar_gym.evaluation.robustness import robustness as run_robustness
from qcar_gym.evaluation.robustness import robustness_grid
from qcar_gym.evaluation.summary import aggregate, controller_statistics

#: Stops per controller besides the grid: the high→low and the low→high μ-jump tests.
JUMP_STOPS = 2


def episode_row(controller: ControllerSpec, cell: Cell, stop: Stop) -> dict[str, Any]:
    """One row of ``episodes.csv``: the stop's grid cell and its metrics."""
    return {
        "controller": controller.name,
        "surface": cell.surface,
        "v0_kmh": cell.speed_kmh,
        "road": cell.road,
        "episode": cell.episode,
        "seed": cell.seed,
        **stop.metrics,
    }


def _evaluate_one(
    controller: ControllerSpec, grid: EvaluationGrid, bar: reporting.ProgressBar
) -> tuple[list[dict[str, Any]], dict[tuple[str, str], Stop], dict[str, Any]]:
    """One controller's rows, kept time histories and ``r13h.json`` entry."""
    rows: list[dict[str, Any]] = []
    histories: dict[tuple[str, str], Stop] = {}
    for cell in grid.cells():
        stop = run_stop(controller, cell.reset_options(), cell.seed)
        rows.append(episode_row(controller, cell, stop))
        if grid.keeps_history(cell):
            histories[(cell.surface, controller.name)] = stop
        bar.advance()
    jumps = mu_jump_tests(controller, grid.seed)
    bar.advance(JUMP_STOPS)
    epsilon = epsilon_per_surface(rows, controller.name, grid.surfaces)
    return rows, histories, r13h_checks(epsilon, jumps)


def evaluate(
    controllers: Sequence[ControllerSpec],
    grid: EvaluationGrid,
    progress: bool = True,
    *,
    conditions: Mapping[str, float] | None = None,
    robustness: bool = False,
) -> EvaluationResult:
    """Run every controller on every stop of ``grid`` and on the two μ-jump tests.

    Args:
        controllers: the controllers, at least one, with distinct names (their order is the
            order of the tables and plots).
        grid: the surfaces, speeds, roads and episodes.
        progress: show a progress bar over the stops (on standard error).
        conditions: env arguments every controller runs under, replacing its own (e.g.
            ``{"sensor_noise": 0.01, "actuator_time_constant": 0.01}``); None: each its own.
        robustness: also run the robustness table (sensor noise × actuator lag,
            :mod:`qcar_gym.evaluation.robustness`) on its own small grid.

    Returns:
        The :class:`EvaluationResult`; ``result.write(out)`` writes the files.

    Raises:
        ValueError: no controllers, a non-:class:`ControllerSpec` or a repeated name.
    """
    check_controllers(list(controllers))
    conditions = dict(conditions or {})
    specs = [spec.under(conditions) for spec in controllers]
    rows: list[dict[str, Any]] = []
    histories: dict[tuple[str, str], Stop] = {}
    r13h: dict[str, Any] = {}
    total = (grid.size + JUMP_STOPS) * len(specs)
    with reporting.progress(total, "stops", disable=not progress) as bar:
        for spec in specs:
            spec_rows, spec_histories, r13h[spec.name] = _evaluate_one(spec, grid, bar)
            rows += spec_rows
            histories.update(spec_histories)
    table = None
    if robustness:
        table = run_robustness(list(controllers), robustness_grid(grid), progress=progress)
    statistics = controller_statistics(rows, [spec.name for spec in specs])
    return EvaluationResult(
        grid, tuple(specs), rows, aggregate(rows), r13h, histories, statistics, conditions, table
    )
