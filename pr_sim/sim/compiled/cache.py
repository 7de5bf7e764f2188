"""Where numba caches the compiled kernels, and the one line that says a compile is happening.

``NUMBA_CACHE_DIR`` is honoured when set; otherwise the kernels are cached in
``$XDG_CACHE_HOME/pr-sim/numba`` (``~/.cache/pr-sim/numba``), a writable folder of
the user's, not the installed package (which may be read-only). This module is
imported before numba so the setting takes effect.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path


def cache_dir() -> Path:
    """The folder numba caches compiled kernels in."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return Path(given)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "pr-sim" / "numba"


if "NUMBA_CACHE_DIR" not in os.environ:
    try:
        cache_dir().mkdir(parents=True, exist_ok=True)
        os.environ["NUMBA_CACHE_DIR"] = str(cache_dir())
        _config = sys.modules.get("numba.core.config")  # numba imported first (a notebook): set it there too
        if _config is not None and not getattr(_config, "CACHE_DIR", ""):
            _config.CACHE_DIR = str(cache_dir())
    except OSError:  # no writable cache: numba falls back to its own places, or compiles in each process
        pass

_REPORTED: set[str] = set()


def is_cached(module_file: str, func: str) -> bool:
    """True if numba's cache holds an index for ``func`` of the module at ``module_file``."""
    stem = Path(module_file).stem
    return any(cache_dir().rglob(f"{stem}.{func}-*.nbi"))


def report_compile(what: str, cached: bool = True) -> None:
    """One line on stderr, once per process: a kernel is being compiled (and where it will be cached)."""
    if what in _REPORTED:
        return
    _REPORTED.add(what)
    where = f"once, cached in {cache_dir()}" if cached else "once per process, not cached"
    print(f"pr-sim: compiling the fast path ({what}; {where})", file=sys.stderr, flush=True)
