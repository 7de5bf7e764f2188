"""Where numba caches the compiled kernels, and the one line that says a compile is happening.

``NUMBA_CACHE_DIR`` is honoured when set; otherwise the kernels are cached in
``$XDG_CACHE_HOME/pr-sim/numba`` (``~/.cache/pr-sim/numba``), a writable folder of
the user's, not the installed package (which may be read-only). This module is
imported before numba so the setting takes effect.

Within that folder the kernels go in a subfolder named for a digest of this
package's sources (:func:`sources_key`): numba checks a cached function
against its own file only, so ``kernel.segment`` cached before an edit of a
twin in ``blocks*.py`` (a merge, a fix) would otherwise load the old twin's
machine code. ``NUMBA_CACHE_DIR`` is set to that subfolder (a subprocess
inherits it as it is).
"""
from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path


def sources_key(folder: Path | None = None) -> str:
    """``src-`` and 16 hex digits of a digest of every module of this package (the kernel's and the twins' code;
    ``folder``: another copy of it)."""
    h = hashlib.sha256()
    for f in sorted((folder or Path(__file__).parent).glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return "src-" + h.hexdigest()[:16]


_KEY = sources_key()


def cache_dir() -> Path:
    """The folder numba caches compiled kernels in (for this version of the package's sources)."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        base = Path(given)
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pr-sim" / "numba"
    return base if base.name == _KEY else base / _KEY


if os.environ.get("NUMBA_CACHE_DIR") != str(cache_dir()):
    try:
        cache_dir().mkdir(parents=True, exist_ok=True)
        _config = sys.modules.get("numba.core.config")  # numba imported first (a notebook): set it there too
        if _config is None or not getattr(_config, "CACHE_DIR", "") or \
                _config.CACHE_DIR == os.environ.get("NUMBA_CACHE_DIR"):
            if _config is not None:
                _config.CACHE_DIR = str(cache_dir())
            os.environ["NUMBA_CACHE_DIR"] = str(cache_dir())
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
