"""Aggregation of the per-stop rows: means per (surface, controller) and their order."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from qcar_gym.metrics import StopMetrics

#: The per-stop metrics averaged in the summary: the fields of :class:`StopMetrics`, in order.
SUMMARY_KEYS = tuple(field.name for field in fields(StopMetrics))


def finite_mean(values: Iterable[float]) -> float:
    """Mean of ``values`` without the NaNs; NaN (and no warning) when none is finite."""
    array = np.array(list(values), dtype=float)
    return float(np.nanmean(array)) if np.any(np.isfinite(array)) else float("nan")


def aggregate(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Means per (surface, controller) of the episode metrics, in order of first appearance.

    Each entry holds ``surface``, ``controller``, ``episodes`` (the number of rows averaged)
    and the :data:`SUMMARY_KEYS` (:func:`finite_mean`: NaN entries, such as ε below 40 km/h,
    are left out).
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["surface"], row["controller"]), []).append(row)
    summary = []
    for (surface, controller), items in groups.items():
        entry: dict[str, Any] = {"surface": surface, "controller": controller}
        entry["episodes"] = len(items)
        entry.update({key: finite_mean(r[key] for r in items) for key in SUMMARY_KEYS})
        summary.append(entry)
    return summary


def ordered(
    summary: Sequence[dict[str, Any]], surfaces: Sequence[str], controllers: Sequence[str]
) -> list[dict[str, Any]]:
    """The summary entries sorted by the grid's surfaces, then by the controllers' order."""
    return sorted(
        summary, key=lambda e: (surfaces.index(e["surface"]), controllers.index(e["controller"]))
    )


def cell_means(
    rows: Sequence[dict[str, Any]], controller: str, key: str = "distance_ratio"
) -> dict[tuple[str, float, str], float]:
    """``controller``'s mean of ``key`` per grid cell (surface, v0_kmh, road), episodes
    averaged."""
    groups: dict[tuple[str, float, str], list[float]] = {}
    for row in rows:
        if row["controller"] == controller:
            cell = (row["surface"], row["v0_kmh"], row["road"])
            groups.setdefault(cell, []).append(row[key])
    return {cell: finite_mean(values) for cell, values in groups.items()}


def controller_statistics(
    rows: Sequence[dict[str, Any]], controllers: Sequence[str]
) -> dict[str, dict[str, Any]]:
    """Per controller, over its stops' d/d_ideal: ``mean`` and ``iqm`` with 95 % stratified
    bootstrap intervals (strata: the grid cells; :mod:`qcar_gym.evaluation.statistics`), the
    ``worst`` stop, and ``better_cells``: per other controller, the share of grid cells (episodes
    averaged) where this one stops shorter."""
    from qcar_gym.evaluation.statistics import stratified_bootstrap

    means = {name: cell_means(rows, name) for name in controllers}
    result: dict[str, dict[str, Any]] = {}
    for name in controllers:
        own = [r for r in rows if r["controller"] == name]
        scores = [r["distance_ratio"] for r in own]
        strata = [(r["surface"], r["v0_kmh"], r["road"]) for r in own]
        entry: dict[str, Any] = {
            "stops": len(own),
            "mean": stratified_bootstrap(scores, strata, statistic="mean").as_dict(),
            "iqm": stratified_bootstrap(scores, strata, statistic="iqm").as_dict(),
            "worst": float(np.max(scores)),
        }
        entry["better_cells"] = {
            other: float(np.mean([means[name][cell] < means[other][cell] for cell in means[name]]))
            for other in controllers
            if other != name
        }
        result[name] = entry
    return result
