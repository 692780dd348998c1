"""The run folder of ``train.py``: its files, the checks before a run writes into it, and the
point a ``--resume`` continues from.

:class:`RunFolder` names the files (:data:`RUN_FILES`); :func:`check_folder` refuses a folder
that another process holds or that holds another run; :class:`ResumePoint` finds the newest
complete state of a run (read as data, nothing is unpickled).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from agents.policy import (
    BEST_DIR,
    CHECKPOINTS_DIR,
    CONFIG_FILE,
    MODEL_FILE,
    checkpoint_normalizer,
    read_run_config,
    resolve_model_path,
)
from agents.serialization import read_model_data
from agents.training import normalize_arguments
from qcar_gym.files import append_line, check_unlocked

TENSORBOARD_DIR = "tb"
EVALUATIONS_FILE = "evaluations.npz"
VALIDATIONS_FILE = "validations.csv"
RUNS_LOG = "runs.jsonl"
CHECKPOINT_NAME = re.compile(rf"{re.escape(Path(MODEL_FILE).stem)}_(\d+)_steps\.zip")

#: The files of a run folder and what they hold (``train.py --help``).
RUN_FILES = {
    CONFIG_FILE: "the configuration, versions, seed; at the end steps and wall time",
    f"{MODEL_FILE}, vecnormalize.npz": "the final model and its normaliser (data, no pickles)",
    f"{BEST_DIR}/": "the model with the best return on the validation scenarios, its config",
    f"{CHECKPOINTS_DIR}/": "periodic checkpoints model_<n>_steps.zip and their normalisers",
    EVALUATIONS_FILE: "the validation log (SB3's EvalCallback layout), continued on resume",
    VALIDATIONS_FILE: "per validation: env steps, wall time [s], mean return, mean d/d_ideal "
    "and slip error, d/d_ideal per surface (the learning curve)",
    RUNS_LOG: "one JSON line at the start and at the end of every attempt",
    f"{TENSORBOARD_DIR}/": "TensorBoard logs when tensorboard is installed (--no-tb: none)",
}


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


@dataclass(frozen=True)
class RunFolder:
    """The files of a run (:data:`RUN_FILES`); nothing is created until a save."""

    path: Path

    @property
    def config(self) -> Path:
        return self.path / CONFIG_FILE

    @property
    def final_model(self) -> Path:
        return self.path / MODEL_FILE

    @property
    def best(self) -> Path:
        return self.path / BEST_DIR

    @property
    def checkpoints(self) -> Path:
        return self.path / CHECKPOINTS_DIR

    @property
    def evaluations(self) -> Path:
        return self.path / EVALUATIONS_FILE

    @property
    def validations(self) -> Path:
        return self.path / VALIDATIONS_FILE

    @property
    def tensorboard(self) -> Path:
        return self.path / TENSORBOARD_DIR

    def checkpoint_models(self) -> list[tuple[int, Path]]:
        """(steps in the name, path) of the checkpoint models, the newest first."""
        found = [
            (int(match.group(1)), path)
            for path in self.checkpoints.glob("*_steps.zip")
            if (match := CHECKPOINT_NAME.fullmatch(path.name))
        ]
        return sorted(found, reverse=True)

    def holds_run(self) -> bool:
        """Whether a model (final, best or checkpoint) of a run is in the folder."""
        best = self.best / MODEL_FILE
        return self.final_model.is_file() or best.is_file() or bool(self.checkpoint_models())

    def log_attempt(self, event: str, **fields: Any) -> None:
        """Append one line ``{"event": ..., "time": ..., "pid": ..., **fields}`` to runs.jsonl."""
        line = {"event": event, "time": _now(), "pid": os.getpid(), **fields}
        append_line(self.path / RUNS_LOG, json.dumps(line, default=str))


def _same_folder(a: Path, b: Path) -> bool:
    return a.expanduser().resolve() == b.expanduser().resolve()


class RunFolderError(ValueError):
    """A run folder a run may not write into: a file, another run's folder, or a folder that
    changed between the configuration of the run and the taking of its lock."""


def check_folder(folder: Path, resume: ResumePoint | None, *, held: bool = False) -> None:
    """A run may write into ``folder``: no other process holds it and no other run is in it.

    ``held``: this process holds the folder's lock (the check under the lock), so the lock is
    not tested. Raises :class:`~qcar_gym.files.FolderLockedError` or :class:`RunFolderError`
    (a ``ValueError``); creates nothing.
    """
    if folder.exists() and not folder.is_dir():
        raise RunFolderError(f"--out {str(folder)!r} is a file, not a run folder")
    if not held:
        check_unlocked(folder)
    if resume is not None and _same_folder(folder, resume.folder):
        return
    if RunFolder(folder).holds_run():
        raise RunFolderError(
            f"run folder {str(folder)!r} already holds a run: continue it with --resume "
            f"{folder}, or choose another --out (or delete the folder to start it afresh)"
        )


# --- what a run continues from ----------------------------------------------------------------
def _read_config(folder: Path) -> dict[str, Any]:
    """A run folder's config.json ({} without one); ``ValueError`` when it is corrupt."""
    return read_run_config(folder / MODEL_FILE, folder) if (folder / CONFIG_FILE).is_file() else {}


def model_steps(path: Path) -> int:
    """The step count saved in an SB3 model zip (read from its data, nothing is unpickled)."""
    steps = read_model_data(path).get("num_timesteps")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise ValueError(f"model file {str(path)!r} holds no valid step count: {steps!r}")
    return steps


def _normalized(config: Mapping[str, Any]) -> bool:
    return normalize_arguments(dict(config.get("hyperparams") or {})) is not None


@dataclass(frozen=True)
class ResumePoint:
    """What a run continues from: a model, its normaliser (or None), its run folder and config."""

    source: str
    model: Path
    normalizer: Path | None
    config: dict[str, Any]
    folder: Path  # the run folder the model belongs to
    num_timesteps: int  # the model's step count

    @classmethod
    def find(cls, source: str) -> ResumePoint:
        """A run folder (its newest complete state) or a model/checkpoint file.

        A folder continues from its newest checkpoint with its normaliser or its final
        ``model.zip``, whichever has more steps; the final model only when ``config.json``
        confirms it (its step count, written after the model files). Never from ``best/``.
        Raises ``FileNotFoundError`` naming ``source`` when there is no such model (or a model
        file's normaliser is missing), ``ValueError`` for a corrupt ``config.json`` or model.
        """
        path = Path(source).expanduser()
        if path.is_dir():
            return cls._newest_in(source, RunFolder(path))
        if not path.is_file():
            raise FileNotFoundError(f"--resume {source!r}: model path {str(path)!r} does not exist")
        model, folder = resolve_model_path(path)
        config = _read_config(folder)
        normalizer = checkpoint_normalizer(model)
        if not normalizer.is_file() and _normalized(config):
            raise FileNotFoundError(
                f"--resume {source!r}: its normaliser {str(normalizer)!r} is missing"
            )
        known = normalizer if normalizer.is_file() else None
        return cls(source, model, known, config, folder, model_steps(model))

    @classmethod
    def _newest_in(cls, source: str, folder: RunFolder) -> ResumePoint:
        config = _read_config(folder.path)
        candidates = []  # (steps, final first on a tie, model)
        final_steps = _readable_steps(folder.final_model)
        if final_steps is not None and final_steps == config.get("num_timesteps"):
            candidates.append((final_steps, 1, folder.final_model))
        for _, model in folder.checkpoint_models():
            steps = _readable_steps(model)
            if steps is not None and (
                checkpoint_normalizer(model).is_file() or not _normalized(config)
            ):
                candidates.append((steps, 0, model))
                break
        if not candidates:
            raise FileNotFoundError(
                f"--resume {source!r}: no final model.zip confirmed by config.json and no "
                f"complete checkpoint in the run folder {str(folder.path)!r} (best/ is never "
                "resumed from; pass best/model.zip itself to start from it)"
            )
        steps, _, model = max(candidates)
        normalizer = checkpoint_normalizer(model)
        known = normalizer if normalizer.is_file() else None
        return cls(source, model, known, config, folder.path, steps)


def check_resume_unchanged(point: ResumePoint) -> None:
    """:class:`RunFolderError` unless ``point.source`` still resumes from ``point``'s model at
    its step count (another run may have continued the folder since ``point`` was found)."""
    try:
        now = ResumePoint.find(point.source)
    except (FileNotFoundError, ValueError) as error:
        now_text = f"cannot be resumed any more ({error})"
    else:
        if (now.model, now.num_timesteps) == (point.model, point.num_timesteps):
            return
        now_text = f"now continues from {str(now.model)!r} ({now.num_timesteps} steps)"
    raise RunFolderError(
        f"run folder {str(point.folder)!r} changed since this run was configured: --resume "
        f"{point.source!r} {now_text}, not {str(point.model)!r} ({point.num_timesteps} steps); "
        "another run wrote into it: start this one again"
    )


def _readable_steps(path: Path) -> int | None:
    """The step count of a model file, None if it is missing or cannot be read."""
    if not path.is_file():
        return None
    try:
        return model_steps(path)
    except ValueError:
        return None
