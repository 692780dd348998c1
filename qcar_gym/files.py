"""Atomic file output: every result file is written to a temporary name, then renamed.

A reader never sees a half-written file, and an interrupted run leaves the previous one intact.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any


def _default_file_mode() -> int:
    """Permission bits a plain ``open()`` would give a new file (mkstemp uses 0o600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp_name, _default_file_mode())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def write_json(path: str | os.PathLike, data: Any, **options: Any) -> None:
    """Write ``data`` as indented JSON (``options`` go to ``json.dumps``), atomically."""
    text = json.dumps(data, indent=2, ensure_ascii=False, **options) + "\n"
    atomic_write_bytes(path, text.encode("utf-8"))


def save_figure(figure: Any, path: str | os.PathLike, **options: Any) -> None:
    """Save a matplotlib figure as PNG (``options`` go to ``savefig``), atomically."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", **options)
    atomic_write_bytes(path, buffer.getvalue())
