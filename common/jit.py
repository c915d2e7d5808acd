"""numba, with a cache directory that can be written: import ``njit`` from here.

The compiled functions (``memory.kernel``, ``sim.simulation``'s frame conversion) use
``@njit(cache=True)``: compiled once per machine, the machine code kept beside each module
in its ``__pycache__``. Where that directory cannot be written (a read-only install) numba
uses its user-wide cache (``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba``); where neither
can be written, this module sets ``NUMBA_CACHE_DIR`` to a directory in the system's
temporary directory before numba is imported. A ``NUMBA_CACHE_DIR`` that is set and
writable is left alone. Numba writes its cache files through a temporary file and a
rename, so two processes compiling at once (pytest-xdist workers) do not corrupt it.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["njit", "numba"]

#: The packages whose modules hold compiled functions (their __pycache__ is numba's first choice).
_PACKAGES = ("common", "memory", "sim")


def _writable(directory: Path) -> bool:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass
        return True
    except OSError:
        return False


def _ensure_cache_dir() -> None:
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given and _writable(Path(given)):
        return
    root = Path(__file__).resolve().parent.parent
    in_tree = all(_writable(root / name / "__pycache__") for name in _PACKAGES)
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba"
    if not given and (in_tree or _writable(home)):
        return
    os.environ["NUMBA_CACHE_DIR"] = str(Path(tempfile.gettempdir()) / f"robot-team-numba-{os.getuid()}")


_ensure_cache_dir()

import numba  # noqa: E402  (after the cache directory is settled: numba reads it on import)
from numba import njit  # noqa: E402

if os.environ.get("NUMBA_CACHE_DIR") and numba.config.CACHE_DIR != os.environ["NUMBA_CACHE_DIR"]:
    numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]  # numba was imported before us
