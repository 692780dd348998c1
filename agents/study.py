"""A multi-seed study of one training configuration: train it with several seeds, evaluate each
seed's selected policy on the evaluation grid and report the seeds together.

Each seed trains through the same path as ``train.py`` (:class:`agents.experiment.Experiment`)
into ``<out>/seed_<s>/``; a seed whose run has finished is not trained again, so an interrupted
study continues where it stopped. Each seed's ``best/`` policy (chosen on the validation
scenarios, which are apart from the grid) is then evaluated on the grid, and the study reports

* per seed: the grid mean d/d_ideal (and per surface), its training wall time and steps, and
  its time to quality, the first validation with mean d/d_ideal ≤ :data:`QUALITY_BAR`, in env
  steps and seconds;
* over the seeds: the mean and interquartile mean of d/d_ideal over every (seed, stop) with 95 %
  stratified-bootstrap intervals (strata: the grid cells; :mod:`qcar_gym.evaluation.statistics`),
  per surface too;
* the learning curves ``learning_curves.png``: validation d/d_ideal against env steps and
  against wall-clock time, one line per seed.

Files in ``<out>``: ``study.json``, ``study.md``, ``learning_curves.png`` and the seed folders.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qcar_gym.evaluation import EvaluationGrid, evaluate
from qcar_gym.evaluation.statistics import stratified_bootstrap
from qcar_gym.files import atomic_write_bytes, save_figure

#: Validation mean d/d_ideal that counts as "quality" for the time-to-quality figure.
QUALITY_BAR = 1.10
STUDY_FILES = ("study.json", "study.md", "learning_curves.png")


@dataclass(frozen=True)
class SeedRun:
    """One seed of a study: its run folder, the validation curve and the evaluated stops."""

    seed: int
    folder: Path
    curve: list[dict[str, float]]  # validations.csv rows
    rows: list[dict[str, Any]]  # the evaluation's episodes.csv rows of its policy
    wall_time_s: float
    num_timesteps: int

    @property
    def distance_ratios(self) -> list[float]:
        return [float(r["distance_ratio"]) for r in self.rows]

    def time_to_quality(self, bar: float = QUALITY_BAR) -> dict[str, float | None]:
        """The first validation with mean d/d_ideal ≤ ``bar``: env steps and wall time [s]
        (None when no validation reached it)."""
        for point in self.curve:
            if point["distance_ratio"] <= bar:
                return {"timesteps": point["timesteps"], "wall_time_s": point["wall_time_s"]}
        return {"timesteps": None, "wall_time_s": None}


def read_validations(path: Path) -> list[dict[str, float]]:
    """The rows of a run's ``validations.csv`` as floats (empty if missing)."""
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _finished(folder: Path) -> dict[str, Any] | None:
    """The run's config.json if the run in ``folder`` has finished, else None."""
    config = folder / "config.json"
    if not config.is_file() or not (folder / "model.zip").is_file():
        return None
    record = json.loads(config.read_text())
    return record if "finished" in record and not record.get("interrupted") else None


def train_seed(
    seed: int,
    folder: Path,
    *,
    hyperparams: str | Path | None,
    algo: str,
    timesteps: float | None,
    progress: bool,
) -> dict[str, Any]:
    """Train one seed into ``folder`` through :class:`agents.experiment.Experiment` (unless it
    has finished before); its final ``config.json``."""
    done = _finished(folder)
    if done is not None:
        print(f"seed {seed}: finished before in {folder}, not trained again")
        return done
    import torch

    from agents.experiment import Experiment, RunConfig

    torch.set_num_threads(1)
    resume = str(folder) if (folder / "checkpoints").is_dir() else None
    config = RunConfig.from_options(
        algo=algo,
        hyperparams=hyperparams,
        timesteps=timesteps,
        seed=seed,
        out=folder,
        resume=resume,
    )
    result = Experiment.create(config).run(progress=progress)
    print(result.summary())
    if result.interrupted:
        raise KeyboardInterrupt
    return json.loads((folder / "config.json").read_text())


#: Each seed's evaluation rows, kept in its folder so that a repeated study reads them back.
EVALUATION_FILE = "grid_evaluation.csv"


def evaluate_seed(folder: Path, grid: EvaluationGrid, progress: bool) -> list[dict[str, Any]]:
    """The evaluation rows (one per stop) of the seed's ``best/`` policy on ``grid``, read
    back from ``<folder>/grid_evaluation.csv`` when it holds this grid's stops, else run and
    written there."""
    from agents.comparison import policy_controller
    from qcar_gym.evaluation.report import csv_bytes

    saved = folder / EVALUATION_FILE
    if saved.is_file():
        with open(saved, newline="") as f:
            rows = list(csv.DictReader(f))
        cells = {(c.surface, c.speed_kmh, c.road, c.seed) for c in grid.cells()}
        found = {(r["surface"], float(r["v0_kmh"]), r["road"], int(r["seed"])) for r in rows}
        if found == cells and len(rows) == grid.size:
            for row in rows:
                row["v0_kmh"] = float(row["v0_kmh"])
                row["distance_ratio"] = float(row["distance_ratio"])
            return rows
    result = evaluate([policy_controller(folder)], grid, progress=progress)
    atomic_write_bytes(saved, csv_bytes(result.rows))
    return result.rows


def seed_statistics(runs: Sequence[SeedRun], surfaces: Sequence[str]) -> dict[str, Any]:
    """Mean and IQM of d/d_ideal over the (seed, grid cell) scores, overall and per surface,
    with 95 % stratified-bootstrap intervals as rliable draws them: a seed's score on a cell
    is its mean over the cell's episodes, and each resample draws seeds with replacement
    within every cell (the strata), so the intervals carry the seed-to-seed spread."""

    def scores(rows: list[dict[str, Any]], seed: int) -> dict[tuple, float]:
        cells: dict[tuple, list[float]] = {}
        for r in rows:
            cells.setdefault((r["surface"], r["v0_kmh"], r["road"]), []).append(
                float(r["distance_ratio"])
            )
        return {(seed, *cell): float(np.mean(v)) for cell, v in cells.items()}

    table = {k: v for run in runs for k, v in scores(run.rows, run.seed).items()}

    def interval(keys: list[tuple]) -> dict[str, Any]:
        values = [table[k] for k in keys]
        strata = [k[1:] for k in keys]
        return {
            "mean": stratified_bootstrap(values, strata, statistic="mean").as_dict(),
            "iqm": stratified_bootstrap(values, strata, statistic="iqm").as_dict(),
        }

    keys = list(table)
    result: dict[str, Any] = {"all": interval(keys)}
    for surface in surfaces:
        result[surface] = interval([k for k in keys if k[1] == surface])
    return result


def seed_table(runs: Sequence[SeedRun], surfaces: Sequence[str]) -> list[dict[str, Any]]:
    """One entry per seed: grid mean d/d_ideal, per surface, wall time, steps, time to quality."""
    table = []
    for run in runs:
        entry: dict[str, Any] = {
            "seed": run.seed,
            "distance_ratio": float(np.mean(run.distance_ratios)),
        }
        for surface in surfaces:
            own = [r["distance_ratio"] for r in run.rows if r["surface"] == surface]
            entry[f"distance_ratio_{surface}"] = float(np.mean(own))
        entry["wall_time_s"] = run.wall_time_s
        entry["num_timesteps"] = run.num_timesteps
        quality = run.time_to_quality()
        entry["quality_timesteps"] = quality["timesteps"]
        entry["quality_wall_time_s"] = quality["wall_time_s"]
        table.append(entry)
    return table


def plot_learning_curves(runs: Sequence[SeedRun], path: Path, title: str) -> None:
    """Validation mean d/d_ideal against env steps and against wall-clock time, one line per
    seed, with the quality bar dashed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(11, 4.2), dpi=110)
    FigureCanvasAgg(figure)
    axes = figure.subplots(1, 2, sharey=True)
    for i, run in enumerate(runs):
        steps = [p["timesteps"] / 1e6 for p in run.curve]
        seconds = [p["wall_time_s"] / 60.0 for p in run.curve]
        ratios = [p["distance_ratio"] for p in run.curve]
        axes[0].plot(steps, ratios, marker=".", color=f"C{i}", label=f"seed {run.seed}")
        axes[1].plot(seconds, ratios, marker=".", color=f"C{i}", label=f"seed {run.seed}")
    for ax, label in zip(axes, ("env steps [millions]", "wall-clock time [min]"), strict=True):
        ax.axhline(QUALITY_BAR, color="0.5", linestyle="--", linewidth=1)
        ax.axhline(1.0, color="0.2", linewidth=0.8)
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("validation mean d / d_ideal")
    finite = [p["distance_ratio"] for run in runs for p in run.curve]
    if finite:
        axes[0].set_ylim(0.98, min(max(finite) * 1.02, 2.0))
    axes[0].legend()
    figure.suptitle(title)
    figure.tight_layout()
    save_figure(figure, path)


def _markdown(table: list[dict[str, Any]], statistics: dict[str, Any], shipped: int | None) -> str:
    surfaces = [k[len("distance_ratio_") :] for k in table[0] if k.startswith("distance_ratio_")]
    head = ["seed", "grid mean d/d_ideal", *surfaces, "train time [s]", "steps"]
    head += ["time to quality [steps]", "[s]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in table:
        mark = " (shipped)" if e["seed"] == shipped else ""
        cells = [f"{e['seed']}{mark}", f"{e['distance_ratio']:.3f}"]
        cells += [f"{e['distance_ratio_' + s]:.3f}" for s in surfaces]
        cells += [f"{e['wall_time_s']:.0f}", f"{e['num_timesteps']:,}"]
        q_steps, q_time = e["quality_timesteps"], e["quality_wall_time_s"]
        cells += [f"{q_steps:,.0f}" if q_steps is not None else "never"]
        cells += [f"{q_time:.0f}" if q_time is not None else "-"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| over the seeds | mean [95 % CI] | IQM [95 % CI] |", "|---|---|---|"]
    for key, entry in statistics.items():
        m, q = entry["mean"], entry["iqm"]
        lines.append(
            f"| {key} | {m['value']:.3f} [{m['ci_low']:.3f}, {m['ci_high']:.3f}] | "
            f"{q['value']:.3f} [{q['ci_low']:.3f}, {q['ci_high']:.3f}] |"
        )
    return "\n".join(lines) + "\n"


def run_study(
    seeds: Sequence[int],
    out: str | Path,
    *,
    hyperparams: str | Path | None = None,
    algo: str = "ppo",
    timesteps: float | None = None,
    grid: EvaluationGrid | None = None,
    shipped: int | None = None,
    progress: bool = True,
    train: Callable[..., dict[str, Any]] = train_seed,
) -> dict[str, Any]:
    """Train and evaluate every seed, then write :data:`STUDY_FILES` into ``out``; returns the
    content of ``study.json``. ``shipped`` names the seed that is shipped (marked in the table).

    Raises ``ValueError`` for no or repeated seeds (before anything is trained).
    """
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds {seeds!r} must be distinct and at least one")
    grid = grid or EvaluationGrid()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for seed in seeds:
        folder = out / f"seed_{seed}"
        record = train(
            seed,
            folder,
            hyperparams=hyperparams,
            algo=algo,
            timesteps=timesteps,
            progress=progress,
        )
        rows = evaluate_seed(folder, grid, progress)
        runs.append(
            SeedRun(
                seed,
                folder,
                read_validations(folder / "validations.csv"),
                rows,
                float(record.get("wall_time_s", math.nan)),
                int(record.get("num_timesteps", 0)),
            )
        )
    table = seed_table(runs, grid.surfaces)
    statistics = seed_statistics(runs, grid.surfaces)
    document = {
        "algo": algo,
        "hyperparams": str(hyperparams) if hyperparams else None,
        "grid": {**grid.as_dict(), "episodes": grid.episodes, "seed": grid.seed},
        "quality_bar": QUALITY_BAR,
        "shipped_seed": shipped,
        "seeds": table,
        "statistics": statistics,
    }
    atomic_write_bytes(out / "study.json", json.dumps(document, indent=2).encode())
    atomic_write_bytes(out / "study.md", _markdown(table, statistics, shipped).encode())
    title = f"{algo.upper()} {Path(str(hyperparams)).name if hyperparams else ''}".strip()
    plot_learning_curves(runs, out / "learning_curves.png", f"{title}: validation stops")
    return document
