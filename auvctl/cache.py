"""Where numba caches auvctl's compiled kernels.

numba checks only the timestamp of the file that holds a cached function, not of the
functions inlined into it from other files: edit ``kinetics.py`` and ``kernel.py``'s cache
would go on serving the old model. So auvctl keys the cache directory by a hash of its own
sources (the files that use numba): any change to them compiles afresh, an unchanged package (a second process,
a later session) starts in well under a second. ``NUMBA_CACHE_DIR`` set by the user wins.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parent


def source_digest(root: Path = PACKAGE_ROOT) -> str:
    """A short hash of the package's compiled code: every ``.py`` file that uses numba."""
    digest = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        content = path.read_bytes()
        if b"njit" in content:
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(content)
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "auvctl" / "numba" / source_digest()


def configure() -> None:
    """Point numba's cache at :func:`cache_dir` unless ``NUMBA_CACHE_DIR`` is already set."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    path = str(cache_dir())
    os.environ["NUMBA_CACHE_DIR"] = path
    numba = sys.modules.get("numba")
    if numba is not None:  # numba already imported: its config has read the environment
        numba.config.CACHE_DIR = path
