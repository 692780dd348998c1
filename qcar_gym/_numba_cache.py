"""Point numba's on-disk cache at a folder keyed by the package's source.

numba's ``cache=True`` keys a cached function by its own file only: after an edit of a function
it calls in another module, the caller's cache would still hold the old code. Keying the whole
cache folder by a hash of every source file of the package makes any edit start a fresh cache.
An explicit ``NUMBA_CACHE_DIR`` in the environment is left alone.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

_KEEP = 3  # newest cache folders kept; older ones are removed


def configure() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    import numba

    package = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for source in sorted(package.rglob("*.py")):
        digest.update(str(source.relative_to(package)).encode())
        digest.update(source.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "qcar-gym" / "numba"
    folder = base / digest.hexdigest()[:16]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # not writable: numba's default (next to the sources) applies
    numba.config.CACHE_DIR = str(folder)
    old = sorted((p for p in base.iterdir() if p.is_dir() and p != folder), key=os.path.getmtime)
    for stale in old[: max(len(old) - (_KEEP - 1), 0)]:
        shutil.rmtree(stale, ignore_errors=True)
