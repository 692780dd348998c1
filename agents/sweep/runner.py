"""Run a sweep on Ray Tune: an embedded local Ray by default, any Ray cluster by address.

:func:`run_sweep` starts (or joins) Ray, builds a ``tune.Tuner`` over
:func:`~agents.sweep.trainable.train_trial` (or restores the one in the sweep folder), runs it
and writes the outputs from what Tune recorded (:func:`collect`, :mod:`agents.sweep.results`).
The sweep folder is locked while a sweep runs in it (:func:`qcar_gym.files.locked_folder`).

Tune's pieces, by option: searcher ``optuna`` (Optuna's TPE, multivariate, with the constant
liar for trials that run at once) or ``random`` (Tune's random sampler), both seeded with the
sweep's seed and trying the base configuration first; a study is a grid over its seeds.
Scheduler ``fifo`` (every trial trains its whole budget) or ``asha`` (asynchronous successive
halving on the env steps trained: rungs at grace, 3 grace, 9 grace, ... with grace =
max(eval_freq, timesteps / 10); a trial below the best third at a rung is stopped).

Faults: ``max_failures`` retries of a trial that failed, whatever the cause: Tune cannot tell a
node that died from a Python exception in the trial (both end the trial's actor with an error),
so a trial that raises runs 1 + ``max_failures`` times before it is recorded as failed with its
error; give ``max_failures=0`` where no node can die on its own (one machine). SIGINT (Ctrl-C)
is Tune's: the running trials stop, the experiment state is saved, and the outputs are written
from every trial that ended; SIGTERM is turned into the same. ``resume`` continues the sweep
with Tune's ``Tuner.restore``: finished and failed trials stay as they are, the interrupted
ones train again from their start, the pending ones run.

Tune keeps its experiment state as pickles (``tuner.pkl``, the searcher's state): resume only
sweep folders you made yourself.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import socket
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import ray
from ray import tune

from agents.sweep import results as out_files
from agents.sweep.plots import plot_objective
from agents.sweep.results import StudySummary, TrialRow
from agents.sweep.settings import (
    BEST_HYPERPARAMS,
    BEST_RUN,
    PLOT_FILE,
    RESULTS_FILE,
    STUDY_FILE,
    TUNE_DIR,
    SweepSettings,
    settings_file,
)
from agents.sweep.space import same_value
from agents.sweep.trainable import METRIC, MODE, TIME_ATTR, train_trial
from qcar_gym.files import locked_folder, write_json
from qcar_gym.reporting import ProgressBar, progress

#: A trial's function: (its configuration, the sweep's settings) -> None.
Trainable = Callable[[dict[str, Any], SweepSettings], None]
#: The statuses of trials that ended (the others train on a --resume).
ENDED = ("finished", "stopped", "failed")
#: ASHA's reduction factor: a third of the trials at a rung go on to the next.
ASHA_REDUCTION = 3


class SweepFolderError(ValueError):
    """A sweep folder that cannot be used as asked (holds another sweep, or none to resume)."""


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep left: its trials, the best (None if none finished), the default trial, a
    study's summary, and how many trials did not end (interrupted or pending)."""

    settings: SweepSettings
    out: Path
    rows: tuple[TrialRow, ...]
    best: TrialRow | None
    default: TrialRow | None
    study: StudySummary | None
    unfinished: int
    written: tuple[str, ...]  # the outputs written, by name
    stop_signal: int | None = None  # SIGINT or SIGTERM when a signal stopped the sweep
    wall_time_s: float = math.nan  # of this run of the sweep (a resume: since it resumed)

    @property
    def interrupted(self) -> bool:
        return self.unfinished > 0

    @property
    def failed(self) -> int:
        return sum(row.status == "failed" for row in self.rows)

    @property
    def ended(self) -> int:
        """The trials that finished, were stopped early or failed."""
        return sum(row.status in ENDED for row in self.rows)


# --- the folder --------------------------------------------------------------------------------
def experiment_path(out: Path) -> Path:
    """Where Tune keeps the sweep's experiment (``<out>/tune``)."""
    return out.expanduser().resolve() / TUNE_DIR


def check_out(out: Path, *, resume: bool) -> None:
    """A new sweep needs a folder without ``sweep.json``; a resume one with it.

    Raises :class:`SweepFolderError` (a ``ValueError``) otherwise; creates nothing."""
    if out.exists() and not out.is_dir():
        raise SweepFolderError(f"--out {str(out)!r} is a file, not a sweep folder")
    held = settings_file(out).is_file()
    if resume and not held:
        raise SweepFolderError(
            f"--resume: {str(out)!r} holds no sweep ({settings_file(out).name} is missing)"
        )
    if not resume and held:
        raise SweepFolderError(
            f"--out {str(out)!r} already holds a sweep: continue it with --resume, or choose "
            "another --out (or delete the folder to start afresh)"
        )


# --- Tune's pieces -----------------------------------------------------------------------------
def trial_dirname(trial: Any) -> str:
    """The folder of a trial in the experiment: ``trial_<id>`` (Tune's default names hold the
    whole configuration)."""
    return f"trial_{trial.trial_id}"


def _searcher(settings: SweepSettings, point: dict[str, Any] | None) -> Any:
    points = [point] if point else None
    if settings.search == "optuna":
        import optuna
        from ray.tune.search.optuna import OptunaSearch

        # a third of the trials at random before TPE models (2 to Optuna's default 10)
        startup = min(10, max(2, settings.trials // 3))
        with warnings.catch_warnings():  # multivariate and constant_liar are "experimental"
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            sampler = optuna.samplers.TPESampler(
                seed=settings.seed,
                n_startup_trials=startup,
                multivariate=True,
                constant_liar=True,
            )
        return OptunaSearch(sampler=sampler, points_to_evaluate=points)
    from ray.tune.search.basic_variant import BasicVariantGenerator

    return BasicVariantGenerator(points_to_evaluate=points, random_state=settings.seed)


def _scheduler(settings: SweepSettings) -> Any:
    if settings.scheduler == "fifo":
        return None
    from ray.tune.schedulers import ASHAScheduler

    # max_t beyond any report, so that a run's last validation and final report (at most one
    # rollout past `timesteps`) are never cut by ASHA's own budget: the rungs decide alone.
    return ASHAScheduler(
        time_attr=TIME_ATTR,
        max_t=2 * settings.timesteps,
        grace_period=max(settings.eval_freq, settings.timesteps // 10),
        reduction_factor=ASHA_REDUCTION,
    )


class TrialProgress(tune.Callback):
    """Advances the sweep's progress bar as trials end (the bar is the module's current one:
    Tune pickles its callbacks into the experiment state, a bar cannot be)."""

    def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        _advance(f"trial {trial.trial_id} done")

    def on_trial_error(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        _advance(f"trial {trial.trial_id} failed")


_BAR: ProgressBar | None = None


def _advance(text: str) -> None:
    if _BAR is not None:
        _BAR.describe(text)
        _BAR.advance(1)


def _tuner(settings: SweepSettings, out: Path, restore: bool, function: Trainable) -> tune.Tuner:
    trainable = tune.with_resources(
        tune.with_parameters(function, settings=settings), {"cpu": settings.cpus_per_trial}
    )
    path = experiment_path(out)
    if restore:
        return tune.Tuner.restore(
            str(path),
            trainable,
            resume_unfinished=True,
            resume_errored=False,
            restart_errored=False,
        )
    point, note = settings.default_point()
    if settings.default_trial and point is None:
        print(f"note: no default trial ({note})")
    if settings.study:
        space: dict[str, Any] = {"seed": tune.grid_search(list(settings.seeds))}
        samples = 1
    else:
        space = settings.space.tune_space() if settings.space else {}
        samples = settings.trials
    return tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(
            metric=METRIC,
            mode=MODE,
            search_alg=None if settings.study else _searcher(settings, point),
            scheduler=_scheduler(settings),
            num_samples=samples,
            trial_dirname_creator=trial_dirname,
        ),
        run_config=tune.RunConfig(
            name=TUNE_DIR,
            storage_path=str(path.parent),
            failure_config=tune.FailureConfig(max_failures=settings.max_failures),
            checkpoint_config=tune.CheckpointConfig(num_to_keep=None),
            callbacks=[TrialProgress()],
            verbose=0,
        ),
    )


# --- what Tune recorded ------------------------------------------------------------------------
@contextlib.contextmanager
def _quiet(name: str) -> Iterator[None]:
    """Silence the warnings of one logger (Tune's notes on trials that never reported)."""
    logger = logging.getLogger(name)
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _error_text(error: BaseException | None) -> str:
    """``Type: message`` of the exception the trial raised (one line, at most 500 chars)."""
    if error is None:
        return ""
    cause = getattr(error, "cause", None)
    if isinstance(cause, BaseException):
        text = f"{type(cause).__name__}: {cause}"
    else:
        lines = [line for line in str(error).splitlines() if line.strip()]
        text = lines[-1] if lines else type(error).__name__
    return " ".join(text.split())[:500]


def _status(trial_status: str, metrics: Mapping[str, Any], checkpoint: Any) -> str:
    """The row's status from Tune's (``TERMINATED``, ``ERROR``, ...). A trial's only checkpoint
    is its final report, so a trial with one trained its whole budget, even when the sweep
    stopped before Tune marked it terminated (a resume then reports it again, untrained)."""
    if trial_status == "ERROR":
        return "failed"
    if checkpoint is not None:
        return "finished"
    if trial_status == "TERMINATED":
        return "stopped"
    return "interrupted" if metrics else "pending"


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _order(trial: Any) -> tuple[int, str]:
    """A trial's place in the sweep: the number Tune puts at the start of its experiment tag
    (``3_gamma=...``: the third trial created), then its id."""
    number = str(getattr(trial, "experiment_tag", "")).partition("_")[0]
    return (int(number) if number.isdigit() else 0, str(trial.trial_id))


def collect(settings: SweepSettings, out: Path) -> list[TrialRow]:
    """The trials of the sweep in ``out`` as Tune recorded them, in the order Tune created
    them ([] before Tune saved any)."""
    from ray.tune import ExperimentAnalysis, ResultGrid

    path = experiment_path(out)
    if not any(path.glob("experiment_state-*.json")):
        return []
    with _quiet("ray.tune.analysis.experiment_analysis"), _quiet("ray.tune.result_grid"):
        analysis = ExperimentAnalysis(str(path), default_metric=METRIC, default_mode=MODE)
        grid = ResultGrid(analysis)
        results = [grid[i] for i in range(len(grid))]
    point, _ = settings.default_point()
    pairs = sorted(zip(analysis.trials, results, strict=True), key=lambda p: _order(p[0]))
    rows = []
    for trial, result in pairs:
        metrics = dict(result.metrics or {})
        frame = result.metrics_dataframe
        reported = frame[METRIC].dropna() if frame is not None and METRIC in frame else None
        sampled = dict(trial.config or {})  # (a failed trial's Result holds no config)
        config = {name: sampled.get(name) for name in settings.names}
        status = _status(trial.status, metrics, result.checkpoint)
        rows.append(
            TrialRow(
                trial=trial.trial_id,
                status=status,
                seed=settings.trial_seed(sampled),
                config=config,
                default=point is not None
                and all(same_value(point[n], config.get(n)) for n in settings.names),
                best_distance_ratio=_float(reported.min()) if reported is not None else math.nan,
                final_distance_ratio=_float(metrics.get(METRIC)),
                timesteps=int(metrics.get(TIME_ATTR, 0) or 0),
                validations=int(metrics.get("validations", 0) or 0),
                wall_time_s=_float(metrics.get("time_total_s")),
                node=str(metrics.get("node", "")),
                host=str(metrics.get("host", "")),
                error=_error_text(result.error) if status == "failed" else "",
                checkpoint=result.checkpoint if status == "finished" else None,
            )
        )
    return rows


def write_outputs(settings: SweepSettings, out: Path, rows: list[TrialRow]) -> SweepOutcome:
    """``results.csv``, ``best.yml``, ``best/``, ``objective.png`` and (a study)
    ``study.json`` from ``rows``; each file atomically, the old ones kept when there is no
    best trial."""
    out_files.write_results(rows, settings.names, out / RESULTS_FILE)
    written = [RESULTS_FILE]
    best = out_files.best_row(rows)
    default = next((row for row in rows if row.default), None)
    if best is not None and best.checkpoint is not None:
        out_files.write_best_hyperparams(settings, best, default, out / BEST_HYPERPARAMS)
        out_files.copy_run_folder(best.checkpoint, out / BEST_RUN)
        written += [BEST_HYPERPARAMS, f"{BEST_RUN}/"]
    if plot_objective(settings, rows, best, out / PLOT_FILE):
        written.append(PLOT_FILE)
    study = out_files.study_summary(settings, rows) if settings.study else None
    if study is not None:
        out_files.write_study(study, rows, out / STUDY_FILE)
        written.append(STUDY_FILE)
    unfinished = sum(row.status in ("interrupted", "pending") for row in rows)
    unfinished += max(settings.trials - len(rows), 0)  # trials Tune had not created yet
    return SweepOutcome(
        settings, out, tuple(rows), best, default, study, unfinished, tuple(written)
    )


# --- the sweep ---------------------------------------------------------------------------------
#: How long a ``HOST:PORT`` address is given to accept a connection [s].
PROBE_TIMEOUT = 5.0
#: The environment variable of a Ray cluster's address (Ray's own name), read when the
#: sweep is given no address or ``auto`` (:func:`_address`).
RAY_ADDRESS_VARIABLE = "RAY_ADDRESS"


def _probe(address: str, source: str = "--address") -> None:
    """``ConnectionError`` at once when nothing listens at ``HOST:PORT`` (``[IPv6]:PORT`` too;
    Ray itself retries for minutes); ``ValueError`` for an address that is neither that,
    ``auto``, ``local`` nor ``ray://...`` (an ``http://`` one is the dashboard's, not the
    cluster's). Both messages name the address's ``source`` (``--address`` or
    ``RAY_ADDRESS``); ``auto``, ``local`` and ``ray://`` addresses are left to Ray."""
    if address in ("auto", "local") or address.startswith("ray://"):
        return
    host, _, port = address.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if "://" in address or not host or not port.isdigit():
        raise ValueError(f"{source} {address!r}: allowed auto, local, HOST:PORT or ray://HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=PROBE_TIMEOUT).close()
    except OSError as error:
        raise ConnectionError(f"nothing answers at {source} {address} ({error})") from None


def _address(address: str | None) -> tuple[str, str]:
    """The address the sweep's Ray gets and where it came from: ``address`` (``--address``);
    without one, or for ``auto``, the ``RAY_ADDRESS`` environment variable's if it is set (Ray
    reads it so for None and ``auto``); else ``local`` for None, ``auto`` for ``auto``."""
    environment = os.environ.get(RAY_ADDRESS_VARIABLE, "")
    if (not address or address == "auto") and environment:
        return environment, RAY_ADDRESS_VARIABLE
    return address or "local", "--address"


@contextlib.contextmanager
def _ray(address: str | None) -> Iterator[None]:
    """Ray for the sweep: the caller's if it is running, else a connection to the address of
    :func:`_address` (probed first, :func:`_probe`), else, for ``local``, a new embedded local
    Ray (every CPU of this machine) that is shut down afterwards.

    The embedded Ray is asked for by ``address="local"``: a plain ``ray.init()`` would first
    join the latest Ray started on this machine with ``ray start`` (its record
    ``ray_current_cluster`` in Ray's temp folder, ``/tmp/ray`` by default), and after that Ray
    was killed the record stays and the sweep waited on its dead head, Ray retrying for
    minutes. ``auto`` without ``RAY_ADDRESS`` still follows that record, as Ray does. Ray's own
    ``ConnectionError`` is raised again with the address and its source."""
    if ray.is_initialized():
        yield
        return
    address, source = _address(address)
    _probe(address, source)
    try:
        own = {"include_dashboard": False} if address == "local" else {}  # the embedded Ray's
        ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False, **own)
    except ConnectionError as error:
        raise ConnectionError(f"{source} {address}: {error}") from error
    try:
        yield
    finally:
        ray.shutdown()


@contextlib.contextmanager
def _sigterm_as_sigint(received: list[int]) -> Iterator[None]:
    """While the sweep runs, SIGTERM stops it as Ctrl-C does (Tune's SIGINT handler)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handle(signum: int, frame: Any) -> None:
        received.append(signum)
        signal.raise_signal(signal.SIGINT)

    previous = signal.signal(signal.SIGTERM, handle)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_sweep(
    settings: SweepSettings,
    out: str | Path,
    *,
    address: str | None = None,
    resume: bool = False,
    show_progress: bool = True,
    trainable: Trainable = train_trial,
) -> SweepOutcome:
    """Run (or, with ``resume``, continue) the sweep ``settings`` in the folder ``out``.

    ``address``: a Ray cluster (``auto``, ``HOST:PORT``, ``ray://...``); None: the cluster of
    the ``RAY_ADDRESS`` environment variable if it is set (for ``auto`` too, as in Ray);
    ``local`` (or None without that variable): a new embedded local Ray, started and stopped
    here, not the last Ray started on this machine (a Ray this process already runs is used as
    it is).
    A new sweep writes ``sweep.json`` once Ray runs; a resume needs the folder's (pass its
    settings, :func:`agents.sweep.settings.recorded_settings`). Returns when every trial ended or a
    signal stopped the sweep, after writing the outputs. ``trainable(config, settings)`` runs a
    trial (default :func:`~agents.sweep.trainable.train_trial`; a wrapper of it, e.g. to inject
    a fault in a test, must be picklable by cloudpickle). Raises :class:`SweepFolderError` for
    a folder that holds another sweep (or none to resume), ``FolderLockedError`` when a sweep
    runs in it, ``ConnectionError`` when nothing answers at the address.
    """
    global _BAR
    out = Path(out)
    check_out(out, resume=resume)
    received: list[int] = []
    start = time.perf_counter()
    with locked_folder(out), _ray(address):
        if not resume:  # once Ray runs: a wrong address leaves no sweep behind
            write_json(settings_file(out), settings.record(), default=str)
        restore = resume and tune.Tuner.can_restore(str(experiment_path(out)))
        ended = sum(row.status in ENDED for row in collect(settings, out))
        with progress(settings.trials, "trials", disable=not show_progress) as bar:
            bar.advance(ended)
            _BAR = bar
            try:
                with _sigterm_as_sigint(received):
                    _tuner(settings, out, restore, trainable).fit()
            finally:
                _BAR = None
        outcome = write_outputs(settings, out, collect(settings, out))
    stop = received[0] if received else (signal.SIGINT if outcome.interrupted else None)
    return replace(outcome, stop_signal=stop, wall_time_s=time.perf_counter() - start)
