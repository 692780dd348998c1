"""The result tables: in the terminal, as Markdown, CSV and JSON.

Files (all written atomically): ``episodes.csv`` (one row per stop), ``summary.csv``,
``summary.json`` (``grid``, ``episodes``, ``seed``, ``model``, ``conditions``, ``controllers``
(each one's label, env arguments and details, such as a policy's model file and fail-safe),
``summary``, ``statistics`` and ``robustness``) and ``summary.md``
(means per surface and controller), and ``r13h.json`` (ε per surface and the μ-jump tests per
controller).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from qcar_gym.evaluation.summary import ordered
from qcar_gym.files import atomic_write_bytes
from qcar_gym.reporting import print_table

if TYPE_CHECKING:
    from qcar_gym.evaluation.result import EvaluationResult

TABLE_FILES = ("episodes.csv", "summary.csv", "summary.json", "summary.md", "r13h.json")
SUMMARY_TITLE = "Emergency stops: mean per surface (d_ideal = v0²/(2 μ_peak g))"
SUMMARY_COLUMNS = (
    "surface",
    "controller",
    "d/d_ideal",
    "distance [m]",
    "ε",
    "RMS λ err",
    "locked [s]",
)
MARKDOWN_COLUMNS = (
    "surface",
    "controller",
    "d / d_ideal",
    "stopping distance [m]",
    "ε",
    "RMS λ error",
    "locked [s]",
)
CHECKS_TITLE = "UN R13-H style checks (docs/model.md §8)"
CHECKS_COLUMNS = (
    "controller",
    "ε ≥ 0.75 on every surface",
    "high→low: no lock",
    "low→high: decel rises",
)


def summary_cells(result: EvaluationResult) -> list[list[str]]:
    """The summary rows as strings, in the grid's surface and the controllers' order."""
    return [
        [
            entry["surface"],
            result.label(entry["controller"]),
            f"{entry['distance_ratio']:.3f}",
            f"{entry['stopping_distance']:.1f}",
            f"{entry['adhesion_utilisation']:.3f}",
            f"{entry['rms_slip_error']:.3f}",
            f"{entry['time_locked']:.2f}",
        ]
        for entry in ordered(result.summary, result.grid.surfaces, result.names)
    ]


def _verdict(passed: bool) -> str:
    return "PASS" if passed else "FAIL"


def check_cells(result: EvaluationResult) -> list[list[str]]:
    """The UN R13-H verdicts per controller, with the figures behind them."""
    rows = []
    for name, checks in result.r13h.items():
        epsilon = ", ".join(f"{s} {v:.2f}" for s, v in checks["epsilon"].items())
        h2l, l2h = checks["mu_jump"]["high_to_low"], checks["mu_jump"]["low_to_high"]
        rows.append(
            [
                result.label(name),
                f"{_verdict(checks['epsilon_pass'])} ({epsilon})",
                f"{_verdict(h2l['pass'])} (longest lock {h2l['longest_lock_after_jump']:.2f} s)",
                f"{_verdict(l2h['pass'])} ({l2h['deceleration_before']:.1f} → "
                f"{l2h['deceleration_after']:.1f} m/s²)",
            ]
        )
    return rows


STATISTICS_TITLE = (
    "d/d_ideal over all stops: mean and interquartile mean, 95 % stratified-bootstrap CIs"
)


def statistics_cells(result: EvaluationResult) -> tuple[list[str], list[list[str]]]:
    """(columns, rows): per controller its mean and IQM of d/d_ideal with their CIs, its
    worst stop and the share of grid cells where it stops shorter than each other one."""
    names = result.names
    columns = ["controller", "mean [95 % CI]", "IQM [95 % CI]", "worst stop"]
    columns += [f"cells won vs {result.label(n)}" for n in names]
    rows = []
    for name in names:
        entry = result.statistics[name]
        mean, iqm = entry["mean"], entry["iqm"]
        cells = [
            result.label(name),
            f"{mean['value']:.3f} [{mean['ci_low']:.3f}, {mean['ci_high']:.3f}]",
            f"{iqm['value']:.3f} [{iqm['ci_low']:.3f}, {iqm['ci_high']:.3f}]",
            f"{entry['worst']:.3f}",
        ]
        cells += [
            "-" if other == name else f"{100 * entry['better_cells'][other]:.0f} %"
            for other in names
        ]
        rows.append(cells)
    return columns, rows


ROBUSTNESS_TITLE = "Robustness: mean d/d_ideal under sensor noise × actuator lag"


def _robustness_table(result: EvaluationResult) -> tuple[list[str], list[list[str]]] | None:
    if result.robustness is None:
        return None
    from qcar_gym.evaluation.robustness import robustness_cells

    labels = {c.name: c.label for c in result.controllers}
    return robustness_cells(result.robustness, labels)


def print_tables(result: EvaluationResult, plain: bool = False) -> None:
    """Print the summary table, the statistics, the UN R13-H checks and the robustness table."""
    print_table(_summary_title(result), SUMMARY_COLUMNS, summary_cells(result), plain=plain)
    if result.statistics:
        print_table(STATISTICS_TITLE, *statistics_cells(result), plain=plain)
    print_table(CHECKS_TITLE, CHECKS_COLUMNS, check_cells(result), plain=plain)
    table = _robustness_table(result)
    if table is not None:
        print_table(ROBUSTNESS_TITLE, *table, plain=plain)


def _summary_title(result: EvaluationResult) -> str:
    if not result.conditions:
        return SUMMARY_TITLE
    shown = ", ".join(f"{k} = {v:g}" for k, v in result.conditions.items())
    return f"{SUMMARY_TITLE}; every controller with {shown}"


def _markdown_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _markdown(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return [_markdown_row(columns), "|" + "---|" * len(columns), *map(_markdown_row, rows)]


def markdown_table(result: EvaluationResult) -> str:
    """Per surface and controller: mean d/d_ideal, distance, ε, RMS slip error, time locked;
    then the statistics and (if run) the robustness table, each under a heading."""
    lines = _markdown(MARKDOWN_COLUMNS, summary_cells(result))
    if result.statistics:
        lines += ["", f"**{STATISTICS_TITLE}**", "", *_markdown(*statistics_cells(result))]
    table = _robustness_table(result)
    if table is not None:
        lines += ["", f"**{ROBUSTNESS_TITLE}**", "", *_markdown(*table)]
    return "\n".join(lines) + "\n"


def csv_bytes(rows: Sequence[dict[str, Any]]) -> bytes:
    """``rows`` as CSV with a header (the first row's keys)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue().encode()


def _json_bytes(data: Any) -> bytes:
    return json.dumps(data, indent=2).encode()


def summary_document(result: EvaluationResult, model: str | None) -> dict[str, Any]:
    """The content of ``summary.json``."""
    grid = result.grid
    return {
        "grid": {"controllers": result.names, **grid.as_dict()},
        "episodes": grid.episodes,
        "seed": grid.seed,
        "model": model,
        "conditions": result.conditions,
        "controllers": {spec.name: spec.record() for spec in result.controllers},
        "summary": result.summary,
        "statistics": result.statistics,
        "robustness": result.robustness,
    }


def write_tables(result: EvaluationResult, out: Path, model: str | None) -> None:
    """Write :data:`TABLE_FILES` into ``out``; ``model`` is recorded in ``summary.json``."""
    contents = {
        "episodes.csv": csv_bytes(result.rows),
        "summary.csv": csv_bytes(result.summary),
        "summary.json": _json_bytes(summary_document(result, model)),
        "summary.md": markdown_table(result).encode(),
        "r13h.json": _json_bytes(result.r13h),
    }
    for name in TABLE_FILES:
        atomic_write_bytes(out / name, contents[name])
