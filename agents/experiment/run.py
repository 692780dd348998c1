"""A training run from its configuration to its saved folder: :class:`Experiment`, the learn
loop and the :class:`RunResult`."""

from __future__ import annotations

import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv

from agents.actuator_input import wants_actuator_input
from agents.distillation import DistillationConfig, distill
from agents.estimation import wants_estimates
from agents.experiment.builders import build_envs, build_model
from agents.experiment.callbacks import EvaluationLog, SignalStop
from agents.experiment.config import RunConfig
from agents.experiment.folders import _now, check_folder, check_resume_unchanged
from agents.experiment.randomization import Randomization
from agents.training import frame_stack, save_json
from qcar_gym.files import locked_folder, remove_temporaries


def _package() -> ModuleType:
    """:mod:`agents.experiment`, through which :meth:`Experiment.run` calls ``build_callbacks``
    and ``save_run_files``: replacing them there (as the fault tests do) takes effect."""
    return sys.modules[__name__.rpartition(".")[0]]


def learn(
    model: BaseAlgorithm,
    timesteps: int,
    callbacks: BaseCallback | None,
    *,
    progress: bool,
    resumed: bool,
) -> bool:
    """Train ``model`` for ``timesteps`` more env steps; True if a ``KeyboardInterrupt``
    stopped it. A resumed model continues its step count (and so its schedules)."""
    try:
        model.learn(
            total_timesteps=timesteps,
            callback=callbacks,
            progress_bar=progress,
            reset_num_timesteps=not resumed,
        )
    except KeyboardInterrupt:
        print("\ninterrupted: saving the model and the normaliser", file=sys.stderr)
        return True
    return False


@dataclass(frozen=True)
class RunResult:
    """How a run ended: its step count, wall time [s] and the signal that stopped it (if any)."""

    folder: Path
    num_timesteps: int
    wall_time_s: float
    stop_signal: int | None = None  # SIGINT (Ctrl-C) or SIGTERM; None: it finished
    start_timesteps: int = 0  # the resumed model's steps

    @property
    def interrupted(self) -> bool:
        return self.stop_signal is not None

    def record(self) -> dict[str, Any]:
        """The keys added to ``config.json`` at the end of the run."""
        return {
            "finished": _now(),
            "wall_time_s": round(self.wall_time_s, 1),
            "num_timesteps": self.num_timesteps,
            "interrupted": self.interrupted,
        }

    def summary(self) -> str:
        """One line: steps, wall time, throughput of this run's new steps and the folder."""
        new = self.num_timesteps - self.start_timesteps
        rate = new / max(self.wall_time_s, 1e-9)
        resumed = f" ({new:,} new)" if self.start_timesteps else ""
        return (
            f"{'interrupted' if self.interrupted else 'done'}: {self.num_timesteps:,} steps"
            f"{resumed} in {self.wall_time_s:.0f} s ({rate:,.0f} steps/s); saved {self.folder}"
        )

    @property
    def exit_code(self) -> int:
        """128 + the signal number as a shell reports it (130 SIGINT, 143 SIGTERM), else 0."""
        return 128 + self.stop_signal if self.stop_signal is not None else 0


def freeze_normalizer(model: BaseAlgorithm) -> None:
    """Stop the training normaliser's statistics where they are.

    The distilled actor was fitted to observations normalised with these statistics; letting
    the policy-gradient rollouts move them (their exploration visits other states) shifts every
    input of the actor, and in our runs that alone undid the warm start within 65k steps with
    the learning rate at 0 (validation return -0.22 → -2.44); frozen, PPO improves on it.
    """
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        normalizer.training = False


class Experiment:
    """A configured run with its envs and model; :meth:`run` trains and writes the folder."""

    def __init__(
        self,
        config: RunConfig,
        venv: VecEnv,
        eval_env: VecEnv,
        model: BaseAlgorithm,
        history: EvaluationLog | None = None,
    ):
        self.config = config
        self.folder = config.folder
        self.venv = venv
        self.eval_env = eval_env
        self.model = model
        self.history = history or EvaluationLog()

    @classmethod
    def create(cls, config: RunConfig) -> Experiment:
        """Build the envs and the model and read the folder's validation log (in place);
        writes nothing (``ValueError`` for bad env arguments or unusable resume files)."""
        history = EvaluationLog.read(config.folder.evaluations) if config.in_place else None
        venv, eval_env = build_envs(config)
        return cls(config, venv, eval_env, build_model(config, venv), history)

    def run(self, *, progress: bool = True) -> RunResult:
        """Train in the locked run folder, saving on SIGINT/SIGTERM too (see the module doc).

        Raises :class:`~qcar_gym.files.FolderLockedError` when another process holds the folder,
        :class:`~agents.experiment.folders.RunFolderError` when, once locked, it fails the checks
        of :meth:`RunConfig.from_options` (another run wrote into it since): nothing is written.
        """
        config, folder = self.config, self.folder
        stop = SignalStop()
        with locked_folder(folder.path), stop.installed():
            check_folder(folder.path, config.resume, held=True)
            if config.in_place:
                check_resume_unchanged(config.resume)
            remove_temporaries(folder.path)
            record = config.record()
            if not config.in_place:
                save_json(folder.config, record)
            start_steps = int(self.model.num_timesteps)
            folder.log_attempt("start", **self._attempt(start_steps))
            own = _package().build_callbacks(config, self.eval_env, self.history, record=record)
            callbacks = CallbackList([own, stop])
            start = time.perf_counter()
            if config.resume is None:
                self._distill(progress)
            interrupted = learn(
                self.model,
                config.timesteps - start_steps,
                callbacks,
                progress=progress,
                resumed=config.resume is not None,
            )
            _package().save_run_files(self.model, folder.path)
            stopped = stop.signal or (signal.SIGINT if interrupted else None)
            result = RunResult(
                folder.path,
                int(self.model.num_timesteps),
                time.perf_counter() - start,
                int(stopped) if stopped is not None else None,
                start_steps,
            )
            save_json(folder.config, {**record, **result.record()})  # after the model files
            folder.log_attempt("end", **result.record(), start_timesteps=start_steps)
        return result

    def _distill(self, progress: bool) -> None:
        """The teacher-student warm start of the hyperparameters' ``distill`` entry, if any
        (:mod:`agents.distillation`); its rounds go to runs.jsonl. The observation normaliser
        is frozen afterwards (:func:`freeze_normalizer`)."""
        config = self.config
        settings = DistillationConfig.from_entry(config.hyperparams.get("distill"))
        if settings is None:
            return
        randomization = Randomization.from_entry(config.hyperparams.get("randomize"))
        records = distill(
            self.model,
            config.env_kwargs,
            settings,
            normalizer=self.model.get_vec_normalize_env(),
            frames=frame_stack(config.hyperparams),
            groups=randomization.groups() if randomization else ({},),
            speed_estimate=wants_estimates(config.hyperparams),
            actuator_input=wants_actuator_input(config.hyperparams),
            seed=config.seed,
            progress=progress,
        )
        for record in records:
            self.folder.log_attempt("distillation", **record)
        freeze_normalizer(self.model)

    def _attempt(self, start_steps: int) -> dict[str, Any]:
        """What runs.jsonl records of an attempt at its start."""
        resume = self.config.resume
        return {
            "command": [sys.executable, *sys.argv],
            "timesteps": self.config.timesteps,
            "start_timesteps": start_steps,
            "resumed_from": resume.source if resume else None,
            "resumed_model": str(resume.model) if resume else None,
        }
