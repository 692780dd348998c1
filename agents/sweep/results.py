"""The outputs of a sweep from its trials: ``results.csv``, ``best.yml``, ``best/``, the study.

:class:`TrialRow` is one trial as the sweep reports it (built from Tune's records by
:func:`agents.sweep.runner.collect`); the functions here write the files of
:data:`~agents.sweep.settings.SWEEP_FILES` from a list of them, each atomically
(:mod:`qcar_gym.files`), and print the tables (:mod:`qcar_gym.reporting`). Nothing here imports
Ray: a row's checkpoint is any object with Tune's ``as_directory()``.

The best trial is the finished trial (trained its whole budget) with the lowest final
validation d/d_ideal, the value Tune's searcher and scheduler compare; trials stopped early by
ASHA, failed or unfinished ones are never the best.
"""

from __future__ import annotations

import csv
import io
import math
import shutil
from collections.abc import Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from agents.sweep.settings import (
    SweepSettings,
)
from agents.sweep.space import write_entry
from qcar_gym.evaluation.statistics import BOOTSTRAP_RESAMPLES, Interval, stratified_bootstrap
from qcar_gym.files import atomic_write_bytes, check_unlocked, file_set, write_json
from qcar_gym.reporting import print_table

#: A trial's status in ``results.csv``.
STATUSES = {
    "finished": "trained its whole budget; its run folder is kept",
    "stopped": "stopped early by the scheduler (ASHA)",
    "failed": "raised an error (after Tune's retries); see the error column",
    "interrupted": "was running when the sweep stopped: --resume trains it again",
    "pending": "had not started when the sweep stopped: --resume runs it",
}
#: The columns of ``results.csv`` around the configuration's (which come after ``seed``).
LEADING_COLUMNS = ("trial", "status", "default", "seed")
TRAILING_COLUMNS = (
    "best_distance_ratio",
    "final_distance_ratio",
    "timesteps",
    "validations",
    "wall_time_s",
    "node",
    "host",
    "error",
)


class CheckpointLike(Protocol):
    """What a row needs of a Tune checkpoint: its folder, as a local path."""

    def as_directory(self) -> AbstractContextManager[str]: ...


@dataclass(frozen=True)
class TrialRow:
    """One trial of a sweep. d/d_ideal values are validation means [-] (NaN: none yet)."""

    trial: str  # Tune's trial id
    status: str  # a key of STATUSES
    seed: int
    config: dict[str, Any]  # dotted name → sampled value
    default: bool = False  # the base configuration (the first trial of a search)
    best_distance_ratio: float = math.nan  # the lowest over its validations
    final_distance_ratio: float = math.nan  # its last validation
    timesteps: int = 0  # env steps trained (at its last report)
    validations: int = 0
    wall_time_s: float = math.nan  # Tune's time of the trial, to its last report
    node: str = ""  # Ray node id of its last report
    host: str = ""
    error: str = ""  # "Type: message" of a failed trial
    checkpoint: CheckpointLike | None = field(default=None, compare=False, repr=False)

    def as_csv(self, names: Sequence[str]) -> list[str]:
        """The row's cells, in the order of :func:`columns`."""
        values: list[Any] = [self.trial, self.status, int(self.default), self.seed]
        values += [_cell(self.config.get(name)) for name in names if name != "seed"]
        values += [
            _cell(self.best_distance_ratio),
            _cell(self.final_distance_ratio),
            self.timesteps,
            self.validations,
            _cell(round(self.wall_time_s, 1) if math.isfinite(self.wall_time_s) else math.nan),
            self.node,
            self.host,
            self.error,
        ]
        return [str(value) for value in values]


def _cell(value: Any) -> Any:
    """A CSV cell: empty for NaN or None, a float's repr (round-trips), else the value."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return repr(value) if isinstance(value, float) else value


def columns(names: Sequence[str]) -> list[str]:
    """The header of ``results.csv`` for a sweep whose configurations have ``names``."""
    return [*LEADING_COLUMNS, *(n for n in names if n != "seed"), *TRAILING_COLUMNS]


def write_results(rows: Sequence[TrialRow], names: Sequence[str], path: Path) -> None:
    """``results.csv``: a header and one row per trial (in the order given), atomically."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns(names))
    writer.writerows(row.as_csv(names) for row in rows)
    atomic_write_bytes(path, buffer.getvalue().encode("utf-8"))


def best_row(rows: Sequence[TrialRow]) -> TrialRow | None:
    """The finished trial with the lowest final d/d_ideal (the first on a tie); None if no
    trial finished."""
    finished = [
        r
        for r in rows
        if r.status == "finished" and math.isfinite(r.final_distance_ratio) and r.checkpoint
    ]
    return min(finished, key=lambda r: r.final_distance_ratio, default=None)


def write_best_hyperparams(
    settings: SweepSettings, best: TrialRow, default: TrialRow | None, path: Path
) -> dict[str, Any]:
    """``best.yml``: the best trial's entry in the Zoo layout, with the sweep's budget and
    cars (``n_timesteps``, ``n_envs``) so that ``train.py --hyperparams best.yml --seed <its
    seed>`` trains that trial again; returns the entry."""
    entry = settings.trial_entry(best.config)
    compared = ""
    if default is not None and math.isfinite(default.final_distance_ratio):
        compared = (
            f"; the default configuration (trial {default.trial}, {default.status} at "
            f"{default.timesteps} steps): {default.final_distance_ratio:.4f}"
        )
    header = (
        f"{settings.algo} for QuarterCarBrake-v0: the best trial ({best.trial}, seed {best.seed})"
        f" of a sweep of {settings.trials} trials.\n"
        f"Final validation mean d/d_ideal {best.final_distance_ratio:.4f}{compared}.\n"
        f"train.py --hyperparams {path.name} --seed {best.seed} trains it again "
        f"({settings.timesteps} steps on {settings.n_envs} cars; --timesteps for more)."
    )
    write_entry(path, entry, header=header)
    return entry


def copy_run_folder(checkpoint: CheckpointLike, out: Path) -> None:
    """Replace ``out`` by a copy of the run folder that ``checkpoint`` holds, as one set
    (:func:`qcar_gym.files.file_set`): a failure keeps the old ``out``. Hidden files (the
    run's ``.lock``) are not copied. Raises :class:`~qcar_gym.files.FolderLockedError` when a
    run writes into ``out`` (e.g. ``train.py --resume`` of it)."""
    check_unlocked(out)
    with checkpoint.as_directory() as source:
        entries = [p for p in sorted(Path(source).iterdir()) if not p.name.startswith(".")]
        names = {p.name for p in entries}
        if out.is_dir():  # the old copy is replaced as a whole
            names |= {p.name for p in out.iterdir()}
        with file_set(out, names) as stage:
            for entry in entries:
                if entry.is_dir():
                    shutil.copytree(entry, stage / entry.name)
                else:
                    shutil.copy2(entry, stage / entry.name)


@dataclass(frozen=True)
class StudySummary:
    """A multi-seed study: the interquartile mean over the seeds that finished of their final
    and of their best validation d/d_ideal, each with its 95 % bootstrap interval
    (:func:`qcar_gym.evaluation.statistics.stratified_bootstrap`, one stratum: the seeds)."""

    seeds: tuple[int, ...]
    finished: tuple[int, ...]  # the seeds that trained to the end
    final: Interval
    best: Interval

    def as_dict(self) -> dict[str, Any]:
        return {
            "seeds": list(self.seeds),
            "finished_seeds": list(self.finished),
            "final_distance_ratio_iqm": self.final.as_dict(),
            "best_distance_ratio_iqm": self.best.as_dict(),
            "method": "interquartile mean over the finished seeds (25 % cut at each end) with "
            f"the 2.5/97.5 % percentiles of {BOOTSTRAP_RESAMPLES} bootstrap resamples of the "
            "seeds (seed 0)",
        }


def study_summary(settings: SweepSettings, rows: Sequence[TrialRow]) -> StudySummary | None:
    """The study's IQMs over its finished seeds; None when no seed finished."""
    done = [r for r in rows if r.status == "finished" and math.isfinite(r.final_distance_ratio)]
    if not done:
        return None
    one_stratum = [0] * len(done)
    return StudySummary(
        seeds=settings.seeds,
        finished=tuple(r.seed for r in done),
        final=stratified_bootstrap([r.final_distance_ratio for r in done], one_stratum),
        best=stratified_bootstrap([r.best_distance_ratio for r in done], one_stratum),
    )


def write_study(summary: StudySummary, rows: Sequence[TrialRow], path: Path) -> None:
    """``study.json``: the summary and each seed's d/d_ideal."""
    per_seed = {
        str(r.seed): {
            "status": r.status,
            "final_distance_ratio": _json_number(r.final_distance_ratio),
            "best_distance_ratio": _json_number(r.best_distance_ratio),
        }
        for r in rows
    }
    write_json(path, {**summary.as_dict(), "per_seed": per_seed})


def _json_number(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _ratio(value: float) -> str:
    return f"{value:.4f}" if math.isfinite(value) else "-"


def print_trials(rows: Sequence[TrialRow], *, plain: bool = False) -> None:
    """The trials, the best first: status, d/d_ideal, steps, wall time, node and seed."""
    order = {status: i for i, status in enumerate(STATUSES)}

    def key(row: TrialRow) -> tuple[int, float]:
        final = row.final_distance_ratio
        return order[row.status], final if math.isfinite(final) else math.inf

    header = ["trial", "status", "final d/d_ideal", "best d/d_ideal", "steps", "wall [s]"]
    table = []
    for row in sorted(rows, key=key):
        wall = f"{row.wall_time_s:.0f}" if math.isfinite(row.wall_time_s) else "-"
        cells = [row.trial + (" (default)" if row.default else ""), row.status]
        cells += [_ratio(row.final_distance_ratio), _ratio(row.best_distance_ratio)]
        cells += [f"{row.timesteps:,}", wall, row.node[:8], str(row.seed)]
        table.append(cells)
    print_table(f"sweep: {len(rows)} trials", [*header, "node", "seed"], table, plain=plain)


def print_best(
    settings: SweepSettings, best: TrialRow, default: TrialRow | None, *, plain: bool = False
) -> None:
    """The best trial's configuration beside the default one, and their d/d_ideal."""
    names = [n for n in settings.names if n != "seed"]
    header = ["", f"best ({best.trial})"]
    if default is not None:
        header.append(f"default ({default.trial})")
    trials = (best, default) if default is not None else (best,)
    table = [["final d/d_ideal", *(_ratio(row.final_distance_ratio) for row in trials)]]
    table += [["status", *(row.status for row in trials)]]
    table += [["steps", *(f"{row.timesteps:,}" for row in trials)]]
    table += [[name, *(_short(row.config.get(name)) for row in trials)] for name in names]
    print_table("the best configuration", header, table, plain=plain)


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _interval(interval: Interval) -> str:
    return f"{interval.value:.4f} [{interval.low:.4f}, {interval.high:.4f}]"


def print_study(summary: StudySummary, *, plain: bool = False) -> None:
    """The study's IQMs with their 95 % intervals."""
    rows = [
        ["final validation d/d_ideal", _interval(summary.final)],
        ["best validation d/d_ideal", _interval(summary.best)],
    ]
    seeds = ",".join(map(str, summary.finished))
    title = f"multi-seed study: IQM [95 % CI] over {len(summary.finished)} seeds ({seeds})"
    print_table(title, ["", "IQM [95 % CI]"], rows, plain=plain)
