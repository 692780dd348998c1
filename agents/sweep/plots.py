"""``objective.png``: each trial's validation d/d_ideal against each hyperparameter of the sweep.

One panel per searched hyperparameter (a study: one panel, the seed), drawn on matplotlib's Agg
canvas (no display needed) and saved atomically. Finished trials are blue dots at their final
validation d/d_ideal, trials stopped early by ASHA hollow grey circles at their last one, failed
trials red crosses along the top edge; the best trial is ringed, the default configuration a
star. A range spans its whole search interval (log-uniform on a log axis); a choice has one
place per value, in the order of the space file.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from agents.sweep.results import TrialRow
from agents.sweep.settings import SweepSettings
from agents.sweep.space import Dimension, same_value
from qcar_gym.files import save_figure

PANEL_SIZE = (3.6, 3.0)  # [inch]
COLUMNS = 3
#: How each group of trials is drawn (matplotlib's scatter arguments).
STYLES: dict[str, dict[str, Any]] = {
    "finished": {"color": "tab:blue", "label": "finished"},
    "stopped": {"facecolors": "none", "edgecolors": "grey", "label": "stopped early"},
    "failed": {"marker": "x", "color": "tab:red", "label": "failed"},
}


def _group(row: TrialRow) -> str:
    """ "finished", "stopped" (early, at its last validation), "failed", or "" (not drawn)."""
    if row.status == "failed":
        return "failed"
    if not math.isfinite(row.final_distance_ratio):
        return ""
    return "finished" if row.status == "finished" else "stopped"


def _x(dimension: Dimension | None, value: Any) -> float:
    """Where ``value`` goes on the panel's x axis: a choice's index, else the number."""
    if dimension is not None and dimension.kind == "choice":
        index = [i for i, choice in enumerate(dimension.choices) if same_value(choice, value)]
        return float(index[0]) if index else math.nan
    return float(value)


def _panel(
    axes: Axes,
    rows: Sequence[TrialRow],
    name: str,
    dimension: Dimension | None,
    best: TrialRow | None,
    top: float,
) -> None:
    points: dict[str, tuple[list[float], list[float]]] = {}
    for row in rows:
        group = _group(row)
        x = _x(dimension, row.seed if dimension is None else row.config.get(name))
        if not group or not math.isfinite(x):
            continue
        y = top if group == "failed" else row.final_distance_ratio
        points.setdefault(group, ([], []))
        points[group][0].append(x)
        points[group][1].append(y)
        if row.default and group != "failed":
            axes.scatter([x], [y], marker="*", s=160, color="tab:orange", zorder=4)
        if best is not None and row.trial == best.trial:
            axes.scatter([x], [y], s=140, facecolors="none", edgecolors="black", zorder=5)
    for group, (x_values, y_values) in points.items():
        axes.scatter(x_values, y_values, s=30, zorder=3, **STYLES[group])
    if dimension is not None and dimension.kind == "choice":
        labels = [f"{c:g}" if isinstance(c, float) else str(c) for c in dimension.choices]
        axes.set_xticks(range(len(labels)), labels, rotation=30 if len(labels) > 3 else 0)
        axes.set_xlim(-0.5, len(labels) - 0.5)
    elif dimension is not None:
        if dimension.log_scale:
            axes.set_xscale("log")
        margin = (dimension.high / dimension.low) ** 0.03 if dimension.log_scale else None
        if margin is not None:
            axes.set_xlim(dimension.low / margin, dimension.high * margin)
        else:
            pad = 0.03 * (dimension.high - dimension.low)
            axes.set_xlim(dimension.low - pad, dimension.high + pad)
    axes.set_xlabel(name + (" (lin_ start)" if dimension and dimension.schedule else ""))
    axes.set_ylabel("validation d/d_ideal")
    axes.grid(True, alpha=0.3)


def _legend() -> tuple[list[Line2D], list[str]]:
    """Proxy handles for every kind of mark."""

    def mark(**style: Any) -> Line2D:
        return Line2D([], [], linestyle="none", **style)

    handles = [
        mark(marker="o", color="tab:blue"),
        mark(marker="o", markerfacecolor="none", markeredgecolor="grey"),
        mark(marker="x", color="tab:red"),
        mark(marker="*", color="tab:orange", markersize=11),
        mark(marker="o", markerfacecolor="none", markeredgecolor="black", markersize=11),
    ]
    labels = ["finished", "stopped early", "failed (at the top)", "default", "best"]
    return handles, labels


def plot_objective(
    settings: SweepSettings, rows: Sequence[TrialRow], best: TrialRow | None, path: Path
) -> bool:
    """Draw and save ``objective.png`` (see the module doc); True if saved (nothing is drawn
    when no trial reported a validation)."""
    finite = [r.final_distance_ratio for r in rows if math.isfinite(r.final_distance_ratio)]
    if not finite:
        return False
    dimensions = {d.name: d for d in settings.space.searched} if settings.space else {}
    names = [n for n in settings.names if n in dimensions] or ["seed"]
    low, high = min(finite), max(finite)
    top = high + 0.1 * max(high - low, 0.01)
    columns = min(COLUMNS, len(names))
    lines = math.ceil(len(names) / columns)
    figure = Figure(figsize=(PANEL_SIZE[0] * columns, PANEL_SIZE[1] * lines), layout="constrained")
    FigureCanvasAgg(figure)
    grid = figure.subplots(lines, columns, squeeze=False)
    for index, name in enumerate(names):
        axes = grid[index // columns][index % columns]
        _panel(axes, rows, name, dimensions.get(name), best, top)
    for index in range(len(names), lines * columns):
        grid[index // columns][index % columns].set_visible(False)
    handles, labels = _legend()
    figure.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    kind = "study" if settings.study else "sweep"
    figure.suptitle(f"{settings.algo} {kind}: {len(rows)} trials (lower is better)")
    save_figure(figure, path, dpi=110)
    return True
