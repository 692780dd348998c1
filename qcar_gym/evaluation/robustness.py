"""The robustness table: every controller under sensor noise × actuator lag.

Each controller brakes on a small grid (every surface of the evaluation, :data:`SPEEDS_KMH`,
both roads, one episode) under every pair of :data:`NOISE_LEVELS` (``sensor_noise``, std in
observation units on every measured channel) and :data:`LAGS` (``actuator_time_constant`` [s],
a first-order hydraulic lag); the entry is the mean d/d_ideal over those stops, and the count
of stops longer than the locked wheel's under the same condition on the same cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from qcar_gym import reporting
from qcar_gym.evaluation.controllers import ControllerSpec
from qcar_gym.evaluation.grid import EvaluationGrid
from qcar_gym.evaluation.protocol import run_stop

#: Sensor noise std of the table [observation units].
NOISE_LEVELS = (0.0, 0.01, 0.03)
#: Actuator time constants of the table [s].
LAGS = (0.0, 0.01, 0.03)
#: Initial speeds of the table's grid [km/h] (outside the evaluation grid's 50/80/110/130 too).
SPEEDS_KMH = (60.0, 100.0)
#: Name of the controller the "worse than locked" counts compare with.
LOCKED = "locked"


@dataclass(frozen=True)
class Condition:
    """One column of the table: sensor noise std [-] and actuator time constant [s]."""

    sensor_noise: float
    actuator_time_constant: float

    def env_kwargs(self) -> dict[str, float]:
        return {
            "sensor_noise": self.sensor_noise,
            "actuator_time_constant": self.actuator_time_constant,
        }

    @property
    def label(self) -> str:
        return f"noise {self.sensor_noise:g} / lag {1000 * self.actuator_time_constant:g} ms"


CONDITIONS = tuple(Condition(n, t) for n in NOISE_LEVELS for t in LAGS)


def robustness_grid(grid: EvaluationGrid) -> EvaluationGrid:
    """The table's grid: ``grid``'s surfaces and roads, :data:`SPEEDS_KMH`, one episode, and
    seeds after the evaluation's (``grid.seed + grid.episodes``), so no stop repeats one of it."""
    return EvaluationGrid(
        surfaces=grid.surfaces,
        speeds_kmh=SPEEDS_KMH,
        roads=grid.roads,
        episodes=1,
        seed=grid.seed + grid.episodes,
    )


def robustness(
    controllers: Sequence[ControllerSpec],
    grid: EvaluationGrid,
    conditions: Sequence[Condition] = CONDITIONS,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """One row per (controller, condition): ``controller``, ``sensor_noise``,
    ``actuator_time_constant``, ``distance_ratio`` (mean d/d_ideal), ``worst_distance_ratio``,
    ``stops`` and ``worse_than_locked`` (stops longer than the locked wheel's on the same cell
    and condition; None when the locked wheel is not among ``controllers``).

    ``grid`` is the table's own grid (:func:`robustness_grid`).
    """
    cells = list(grid.cells())
    rows: list[dict[str, Any]] = []
    distances: dict[tuple[str, Condition], list[float]] = {}
    total = len(cells) * len(conditions) * len(controllers)
    with reporting.progress(total, "robustness stops", disable=not progress) as bar:
        for spec in controllers:
            for condition in conditions:
                under = spec.under(condition.env_kwargs())
                ratios, metres = [], []
                for cell in cells:
                    stop = run_stop(under, cell.reset_options(), cell.seed)
                    ratios.append(stop.metrics["distance_ratio"])
                    metres.append(stop.metrics["stopping_distance"])
                    bar.advance()
                distances[(spec.name, condition)] = metres
                rows.append(
                    {
                        "controller": spec.name,
                        **condition.env_kwargs(),
                        "distance_ratio": float(np.mean(ratios)),
                        "worst_distance_ratio": float(np.max(ratios)),
                        "stops": len(cells),
                    }
                )
    for row in rows:
        condition = Condition(row["sensor_noise"], row["actuator_time_constant"])
        locked = distances.get((LOCKED, condition))
        own = distances[(row["controller"], condition)]
        row["worse_than_locked"] = (
            None
            if locked is None
            else int(sum(d > lock for d, lock in zip(own, locked, strict=True)))
        )
    return rows


def robustness_cells(
    rows: Sequence[dict[str, Any]], labels: dict[str, str]
) -> tuple[list[str], list[list[str]]]:
    """The table as (columns, rows of strings): a row per controller, a column per condition
    (mean d/d_ideal, with the stops worse than the locked wheel in brackets when any)."""
    conditions = list(
        dict.fromkeys(Condition(r["sensor_noise"], r["actuator_time_constant"]) for r in rows)
    )
    columns = ["controller", *(c.label for c in conditions)]
    table: dict[str, dict[Condition, str]] = {}
    for row in rows:
        condition = Condition(row["sensor_noise"], row["actuator_time_constant"])
        text = f"{row['distance_ratio']:.3f}"
        if row["worse_than_locked"]:
            text += f" ({row['worse_than_locked']} > locked)"
        table.setdefault(row["controller"], {})[condition] = text
    rows_out = [[labels[name], *(cells[c] for c in conditions)] for name, cells in table.items()]
    return columns, rows_out
