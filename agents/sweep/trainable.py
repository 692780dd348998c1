"""The Ray Tune trainable: one trial is one training run of :mod:`agents.experiment`.

:func:`train_trial` runs in a Tune worker process on some node of the cluster. It applies the
trial's configuration to the sweep's hyperparameter entry, writes it as a Zoo file into a new
run folder in the trial's working directory, and trains exactly as ``train.py --hyperparams
<that file>`` would (:class:`~agents.experiment.RunConfig`, :class:`~agents.experiment.Experiment`),
with the torch and numba thread counts set to the trial's CPUs so that trials sharing a node do
not oversubscribe it.

The objective is the one the run's own validation computes: the mean d/d_ideal of the stops of
:class:`~agents.experiment.ValidationCallback`, which it logs as ``eval/distance_ratio`` at every
validation. :class:`TuneReportWriter`, an output format of the model's SB3 logger, passes each
such validation to Tune (``tune.report``) as it happens, so that ASHA can stop a trial early;
there is no second evaluation. When the run ends, a last report carries the run folder as the
trial's Tune checkpoint, which Tune copies to the sweep's storage (also from another node); it
is the only checkpoint of a trial, so a trial restored from it had ended its run.
"""

from __future__ import annotations

import json
import math
import socket
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numba
import ray
import torch
from ray import tune
from stable_baselines3.common.logger import KVWriter, Logger

from agents.experiment import Experiment, RunConfig
from agents.sweep.settings import SweepSettings
from agents.sweep.space import write_entry
from qcar_gym.files import atomic_write_bytes

#: What Tune minimises: the validation mean stopping distance / d_ideal [-].
METRIC = "distance_ratio"
MODE = "min"
#: Tune's progress measure of a trial (ASHA's time attribute): env steps trained.
TIME_ATTR = "timesteps"
#: The checkpoint interval of a trial's run [env steps]: beyond any trial, so that no periodic
#: checkpoint is written (a trial that fails is retried from its start, its final run folder
#: is the Tune checkpoint).
NO_CHECKPOINTS = 2**62
#: The trial's Zoo hyperparameter file, inside its run folder.
TRIAL_HYPERPARAMS = "hyperparams.yml"
#: The trial's final report to Tune, inside its run folder (reported again on a restore).
FINAL_REPORT = "tune_report.json"
#: The validation's logger keys (:func:`agents.experiment.record_stops`, SB3's EvalCallback).
VALIDATION_KEYS = {
    METRIC: "eval/distance_ratio",
    "slip_error": "eval/slip_error",
    "mean_reward": "eval/mean_reward",
}


def set_threads(cpus: int) -> None:
    """Let torch and numba's thread pool use ``cpus`` threads (numba: at most its pool's size,
    ``NUMBA_NUM_THREADS``, which is the node's core count by default)."""
    torch.set_num_threads(cpus)
    pool = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    numba.set_num_threads(max(1, min(cpus, pool)))


class TuneReportWriter(KVWriter):
    """An SB3 logger output that reports each validation of the run to Ray Tune.

    A logger dump that holds ``eval/distance_ratio`` (written by the validation right after it
    ran) becomes ``tune.report({distance_ratio, slip_error, mean_reward, timesteps, ...})``;
    every other dump (the training's own figures) is ignored. ``last`` is the latest report.
    ``report`` is the function called (``ray.tune.report``; replaceable for a test).
    """

    def __init__(self, report: Any = None) -> None:
        self.report = report if report is not None else tune.report
        self.node = ray.get_runtime_context().get_node_id() if ray.is_initialized() else ""
        self.host = socket.gethostname()
        self.last: dict[str, Any] | None = None
        self.validations = 0

    def write(
        self,
        key_values: dict[str, Any],
        key_excluded: dict[str, tuple[str, ...]],
        step: int = 0,
    ) -> None:
        ratio = key_values.get(VALIDATION_KEYS[METRIC])
        if ratio is None:
            return
        self.validations += 1
        metrics: dict[str, Any] = {
            name: _number(key_values.get(key)) for name, key in VALIDATION_KEYS.items()
        }
        metrics.update(
            {
                TIME_ATTR: int(step),
                "validated_timesteps": int(step),
                "validations": self.validations,
                "node": self.node,
                "host": self.host,
            }
        )
        self.last = metrics
        self.report(metrics)

    def close(self) -> None:
        pass


def _number(value: Any) -> float:
    """A logged value as a float (NaN when missing, e.g. no slip error with w_s = 0)."""
    return math.nan if value is None else float(value)


def run_config(settings: SweepSettings, config: Mapping[str, Any], folder: Path) -> RunConfig:
    """The training run of a trial: the trial's Zoo file (written into ``folder``) with the
    sweep's budget, cars, seed and validation interval, no TensorBoard, no checkpoints."""
    hyperparams = folder / TRIAL_HYPERPARAMS
    write_entry(hyperparams, settings.trial_entry(config), header="a trial of sweep.py")
    return RunConfig.from_options(
        algo=settings.algo,
        hyperparams=hyperparams,
        timesteps=settings.timesteps,
        n_envs=settings.n_envs,
        seed=settings.trial_seed(config),
        out=folder,
        eval_freq=settings.eval_freq,
        checkpoint_freq=NO_CHECKPOINTS,
        tensorboard=False,
    )


def train_trial(config: dict[str, Any], settings: SweepSettings) -> None:
    """Tune's function trainable: train one configuration, report each validation, and end
    with the run folder as the trial's checkpoint.

    Each attempt (Tune retries a failed trial ``max_failures`` times) trains from the start in
    a new run folder ``run_*`` of the trial's working directory, so nothing there is ever
    deleted; an attempt that Tune restores from the trial's checkpoint (the run had ended, but
    the sweep stopped or the node died before Tune recorded the end) reports that run again
    without training. Raises whatever the training raises (Tune records the trial as failed), and
    ``RuntimeError`` when the run ended without a validation.
    """
    checkpoint = tune.get_checkpoint()
    if checkpoint is not None:  # the run had ended: the sweep stopped before Tune knew
        with checkpoint.as_directory() as ended:
            final = json.loads((Path(ended) / FINAL_REPORT).read_text())
        tune.report(final, checkpoint=checkpoint)
        return
    set_threads(settings.cpus_per_trial)
    folder = Path(tempfile.mkdtemp(prefix="run_", dir=Path.cwd()))
    configuration = run_config(settings, config, folder)
    for note in configuration.notes:  # into the worker's log, as train.py prints them
        print(note)
    experiment = Experiment.create(configuration)
    writer = TuneReportWriter()
    experiment.model.set_logger(Logger(folder=None, output_formats=[writer]))
    result = experiment.run(progress=False)
    if writer.last is None:
        raise RuntimeError(
            f"the run ended after {result.num_timesteps} steps without a validation "
            f"(eval_freq {settings.eval_freq}): nothing to report"
        )
    final = {**writer.last, TIME_ATTR: result.num_timesteps, "wall_time_s": result.wall_time_s}
    atomic_write_bytes(folder / FINAL_REPORT, json.dumps(final).encode("utf-8"))
    tune.report(final, checkpoint=tune.Checkpoint.from_directory(str(folder)))
