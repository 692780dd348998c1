"""What a training run logs and how it stops: the stop figures of its episodes (TensorBoard),
the validations (``best/``, ``evaluations.npz``), checkpoints and SIGINT/SIGTERM."""

from __future__ import annotations

import io
import math
import signal
import sys
import threading
import time
import zipfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv

from agents.experiment.checks import check_env_kwargs
from agents.experiment.config import RunConfig
from agents.experiment.folders import RunFolder
from agents.policy import MODEL_FILE
from agents.training import (
    VALIDATION_SCENARIOS,
    VALIDATION_SURFACES,
    AtomicCheckpointCallback,
    SaveBestCallback,
)
from qcar_gym.files import append_line, atomic_write_bytes
from qcar_gym.model.parameters import SURFACES


@dataclass(frozen=True)
class RewardWeights:
    """The env's reward weights w_d (distance) and w_s (slip) [-]."""

    distance: float
    slip: float
    per_second: bool = False  # reward_normalization="time": the rewards × t_ideal / 1 s

    @classmethod
    def of(cls, env_kwargs: Mapping[str, Any]) -> RewardWeights:
        arguments = check_env_kwargs(env_kwargs).arguments
        return cls(
            arguments["reward_distance_weight"],
            arguments["reward_slip_weight"],
            arguments["reward_normalization"] == "time",
        )


#: The surface name of each named μ_n (the validation scenarios use names).
SURFACE_OF_MU = {mu: name for name, mu in SURFACES.items()}


def stop_figures(info: Mapping[str, Any], weights: RewardWeights) -> tuple[float, float | None]:
    """(stopping distance / d_ideal, mean |λ - λ*| over the stop) of a finished episode.

    From the final ``info`` (``stopping_distance``, ``d_ideal`` [m], ``stopping_time`` [s],
    ``v0``, ``vehicle_speed`` [m/s]) and the return VecMonitor records in ``info["episode"]``:
    by the env's reward contract the return is R = -w_d (d/d_ideal - 1 + v_stop²/v0²) -
    w_s mean|λ - λ*| t_stop/t_ideal with t_ideal = 2 d_ideal / v0, so mean|λ - λ*| =
    (-w_d (d/d_ideal - 1 + v_stop²/v0²) - R) t_ideal / (w_s t_stop) (R divided by t_ideal
    first when the rewards are per second, ``reward_normalization="time"``). The slip error is None
    when w_s = 0 or the return is missing.
    """
    ratio = info["stopping_distance"] / info["d_ideal"]
    episode = info.get("episode")
    if episode is None or weights.slip == 0.0 or info["stopping_time"] <= 0.0:
        return ratio, None
    speed_left = (info["vehicle_speed"] / info["v0"]) ** 2
    distance_return = -weights.distance * (ratio - 1.0 + speed_left)
    t_ideal = 2.0 * info["d_ideal"] / info["v0"]
    episode_return = float(episode["r"]) / (t_ideal if weights.per_second else 1.0)
    slip_return = episode_return - distance_return
    return ratio, -slip_return * t_ideal / (weights.slip * info["stopping_time"])


def record_stops(logger: Logger, prefix: str, infos: list, weights: RewardWeights) -> None:
    """Add the figures of the finished episodes ``infos`` to the means ``<prefix>/distance_ratio``
    and ``<prefix>/slip_error`` that ``logger`` writes at its next dump."""
    for info in infos:
        if "stopping_distance" not in info or "d_ideal" not in info:
            continue
        ratio, slip_error = stop_figures(info, weights)
        logger.record_mean(f"{prefix}/distance_ratio", ratio)
        logger.record_mean(f"{prefix}/slip_error", slip_error)


class StopFiguresCallback(BaseCallback):
    """Logs d/d_ideal and the mean slip error of the training episodes that end
    (``rollout/distance_ratio``, ``rollout/slip_error``: means between two log dumps)."""

    def __init__(self, weights: RewardWeights):
        super().__init__()
        self.weights = weights

    def _on_step(self) -> bool:
        dones = self.locals.get("dones")
        if dones is not None and np.any(dones):
            infos = self.locals["infos"]
            record_stops(
                self.logger, "rollout", [infos[i] for i in np.flatnonzero(dones)], self.weights
            )
        return True


@dataclass(frozen=True)
class EvaluationLog:
    """The validations in a run folder's ``evaluations.npz`` (SB3's EvalCallback layout)."""

    timesteps: tuple[int, ...] = ()
    results: tuple[tuple[float, ...], ...] = ()  # the returns of each validation's episodes
    ep_lengths: tuple[tuple[int, ...], ...] = ()

    @classmethod
    def read(cls, path: Path) -> EvaluationLog:
        """The log at ``path`` (empty if missing); ``ValueError`` if corrupt or of another
        validation (another number of episodes)."""
        if not path.is_file():
            return cls()
        try:
            with np.load(path, allow_pickle=False) as data:
                steps, results, lengths = data["timesteps"], data["results"], data["ep_lengths"]
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as error:
            raise ValueError(
                f"evaluation log {str(path)!r} is corrupt ({error}): move it away to resume here"
            ) from None
        episodes = len(VALIDATION_SCENARIOS)
        if results.shape != (len(steps), episodes) or lengths.shape != results.shape:
            raise ValueError(
                f"evaluation log {str(path)!r} holds results of shape {results.shape}, not "
                f"({len(steps)}, {episodes}) of this validation: resume into another --out"
            )
        return cls(
            tuple(int(s) for s in steps),
            tuple(tuple(float(r) for r in row) for row in results),
            tuple(tuple(int(n) for n in row) for row in lengths),
        )

    @property
    def best_mean_reward(self) -> float:
        """The best mean return of a validation (-inf for an empty log)."""
        return max((float(np.mean(row)) for row in self.results), default=-math.inf)


class ValidationCallback(EvalCallback):
    """SB3's EvalCallback on the validation scenarios of a run folder.

    Continues ``history`` (the folder's earlier validations) and beats ``best`` (the mean return
    that ``best/`` has to be beaten by), saves ``evaluations.npz`` atomically after each
    validation (before a new best is saved by ``SaveBestCallback`` with ``record``, the run's
    ``config.json``), and logs its mean d/d_ideal and slip error (``eval/distance_ratio``,
    ``eval/slip_error``). ``eval_freq`` counts calls of ``env.step``.
    """

    def __init__(
        self,
        eval_env: VecEnv,
        folder: RunFolder,
        eval_freq: int,
        history: EvaluationLog,
        best: float,
        weights: RewardWeights,
        record: Mapping[str, Any],
        on_validation: Callable[[dict[str, Any]], None] | None = None,
        wall_time_before: float = 0.0,
        validate_at_start: bool = False,
    ):
        super().__init__(
            eval_env,
            callback_on_new_best=SaveBestCallback(folder.best, record, self._save_log),
            n_eval_episodes=len(VALIDATION_SCENARIOS),
            eval_freq=eval_freq,
            log_path=str(folder.path),
            deterministic=True,
            verbose=0,
        )
        self.log_file = folder.evaluations
        self.evaluations_timesteps = list(history.timesteps)
        self.evaluations_results = [list(row) for row in history.results]
        self.evaluations_length = [list(row) for row in history.ep_lengths]
        self.best_mean_reward = best
        self.weights = weights
        self.stops: list[dict[str, Any]] = []
        self.validations_file = folder.validations
        self.on_validation = on_validation
        self.wall_time_before = wall_time_before
        self.started = time.perf_counter()  # built just before the run (and its warm start)
        self.validate_at_start = validate_at_start

    def _on_training_start(self) -> None:
        """With ``validate_at_start`` (a warm-started model), validate it before the first
        update, so that ``best/`` keeps it unless training improves on it."""
        super()._on_training_start()
        if self.validate_at_start and self.n_calls == 0:
            self._on_step()

    def validation_record(self) -> dict[str, Any]:
        """The last validation: ``timesteps``, ``wall_time_s`` (of the run, earlier attempts
        included), ``mean_return``, ``distance_ratio`` and ``slip_error`` (means over the
        validation stops) and ``distance_ratio_<surface>`` per validation surface."""
        figures = [stop_figures(info, self.weights) for info in self.stops]
        ratios = [ratio for ratio, _ in figures]
        # by the stop's own μ_n: the cycle of scenarios need not start at the first one
        surfaces = [SURFACE_OF_MU.get(info.get("mu")) for info in self.stops]
        slips = [slip for _, slip in figures if slip is not None]
        record: dict[str, Any] = {
            "timesteps": int(self.num_timesteps),
            "wall_time_s": round(self.wall_time_before + time.perf_counter() - self.started, 2),
            "mean_return": float(np.mean(self.evaluations_results[-1])),
            "distance_ratio": float(np.mean(ratios)) if ratios else math.nan,
            "slip_error": float(np.mean(slips)) if slips else math.nan,
        }
        for surface in VALIDATION_SURFACES:
            own = [r for r, s in zip(ratios, surfaces, strict=True) if s == surface]
            record[f"distance_ratio_{surface}"] = float(np.mean(own)) if own else math.nan
        return record

    def _append_validation(self, record: dict[str, Any]) -> None:
        """One CSV line per validation in ``validations.csv`` (a header first if new)."""
        if not self.validations_file.is_file():
            append_line(self.validations_file, ",".join(record))
        append_line(self.validations_file, ",".join(f"{v}" for v in record.values()))

    def _save_log(self) -> None:
        """Write the log of the validations so far (np.savez's bytes) to evaluations.npz."""
        atomic_write_bytes(self.log_file, self.log_path.getvalue())

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            self.stops.append(locals_["info"])

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        self.stops = []
        self.log_path = io.BytesIO()  # EvalCallback's np.savez goes here, then to the file
        keep_going = super()._on_step()
        self._save_log()
        record = self.validation_record()
        self._append_validation(record)
        if self.on_validation is not None:
            self.on_validation(record)
        record_stops(self.logger, "eval", self.stops, self.weights)
        self.logger.dump(self.num_timesteps)
        return keep_going


class SignalStop(BaseCallback):
    """Stops the training at the next step after SIGINT or SIGTERM, so that it is saved.

    :meth:`installed` sets the handlers (in the main thread; a SIGINT that is ignored, as in a
    background job of a script, stays ignored). A second signal raises ``KeyboardInterrupt``
    at once. ``signal`` is the first signal received (None: none).
    """

    def __init__(self) -> None:
        super().__init__()
        self.signal: int | None = None

    def handle(self, signum: int, frame: Any) -> None:
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signum
        name = signal.Signals(signum).name
        print(f"\n{name}: stopping, saving the model and the normaliser", file=sys.stderr)

    def _on_step(self) -> bool:
        return self.signal is None

    @contextmanager
    def installed(self) -> Iterator[SignalStop]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        wanted = [signal.SIGTERM]
        if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
            wanted.append(signal.SIGINT)
        previous = {signum: signal.signal(signum, self.handle) for signum in wanted}
        try:
            yield self
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)


def _wall_time_before(config: RunConfig) -> float:
    """Wall time [s] of the resumed run's earlier attempts (0 for a new run)."""
    if config.resume is None:
        return 0.0
    value = config.resume.config.get("wall_time_s", 0.0)
    return float(value) if isinstance(value, (int, float)) else 0.0


def build_callbacks(
    config: RunConfig,
    eval_env: VecEnv,
    history: EvaluationLog | None = None,
    *,
    record: Mapping[str, Any] | None = None,
    on_validation: Callable[[dict[str, Any]], None] | None = None,
) -> CallbackList:
    """Validation (best model to ``best/``, log to ``evaluations.npz``), checkpoints and the
    figures of the training stops.

    ``record`` is the run's ``config.json`` saved with each best model (default:
    ``config.record()``). ``on_validation(record)`` is called after each validation with
    :meth:`ValidationCallback.validation_record` (e.g. to report to a tuner).

    ``history`` is the folder's earlier validation log (continued in place, with its best as
    the bar for ``best/`` when the validation is the same). The frequencies are in env steps;
    SB3 counts calls of ``env.step``, each ``n_envs`` steps.
    """
    folder = config.folder
    history = history or EvaluationLog()
    best = history.best_mean_reward if config.same_validation else -math.inf
    weights = RewardWeights.of(config.env_kwargs)
    return CallbackList(
        [
            ValidationCallback(
                eval_env,
                folder,
                max(config.eval_freq // config.n_envs, 1),
                history,
                best,
                weights,
                config.record() if record is None else record,
                on_validation,
                _wall_time_before(config),
                config.resume is None and config.hyperparams.get("distill") not in (None, False),
            ),
            AtomicCheckpointCallback(
                save_freq=max(config.checkpoint_freq // config.n_envs, 1),
                save_path=str(folder.checkpoints),
                name_prefix=Path(MODEL_FILE).stem,
                save_vecnormalize=True,
            ),
            StopFiguresCallback(weights),
        ]
    )
