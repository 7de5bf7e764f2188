"""Looking at a path a user gave without letting an OSError escape as a traceback.

``Path.exists()`` and ``Path.is_file()`` raise for a name longer than the
file system allows or inside a folder the user may not read (ENAMETOOLONG,
EACCES); here every such error becomes a one-line :class:`InputError`.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

from pr_sim.errors import InputError


def shown(path: object, limit: int = 80) -> str:
    """A path as text for a message, shortened in the middle beyond ``limit`` characters."""
    s = str(path)
    return s if len(s) <= limit else f"{s[:limit // 2]}...{s[-(limit // 2 - 3):]}"


def probe(path: str | os.PathLike[str], what: str) -> os.stat_result | None:
    """``os.stat(path)``; None if it does not exist; :class:`InputError` for any other error."""
    if not str(os.fspath(path)):
        raise InputError(f"{what} path is empty")
    try:
        return os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        raise InputError(f"{what} {shown(path)}: {exc.strerror or exc}") from None
    except ValueError as exc:  # an embedded NUL byte
        raise InputError(f"{what} {shown(path)}: {exc}") from None


def existing_file(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` if it is a readable regular file, else a one-line :class:`InputError`."""
    st = probe(path, f"{what} file")
    if st is None:
        raise InputError(f"{what} file not found: {shown(path)}")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what} file {shown(path)} is not a file")
    if not os.access(path, os.R_OK):
        raise InputError(f"{what} file {shown(path)}: Permission denied")
    return Path(path)


def is_dir(path: str | os.PathLike[str], what: str) -> bool:
    """True if ``path`` is a folder, False if it does not exist or is something else; errors as InputError."""
    st = probe(path, what)
    return st is not None and stat.S_ISDIR(st.st_mode)
