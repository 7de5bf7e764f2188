"""Writing run outputs atomically: a reader never sees a half-written file.

Each file is written to a hidden temporary name in the destination folder,
flushed to disk and renamed into place (``os.replace``, atomic on POSIX).
A run's files are first all staged that way and then committed together
(:func:`commit`), ``metrics.json`` last: a folder holding ``metrics.json``
holds one complete run, never a mix of two.
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pr_sim.errors import InputError, OutputError

OUTPUT_FILES = ("metrics.json", "trace.parquet", "recording.rrd")
TEMP_SUFFIX = ".tmp"


def _current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_current_umask()
"""Mode of the files written (what ``open()`` would give); mkstemp alone would make them 0600."""


def stale_temporaries(out: Path) -> list[Path]:
    """Hidden temporaries of output files left by a killed run (``.metrics.json.XXXX.tmp``,
    ``..recording.rrd.XXXX.tmp.PID.tmp`` from a recording staged inside a staged file, ...)."""
    return [p for name in OUTPUT_FILES for p in out.glob(f".*{name}.*{TEMP_SUFFIX}")]


def prepare_dir(out: Path, overwrite: bool, locked: bool = False) -> None:
    """Create the output folder; refuse to mix with an earlier run's files unless ``overwrite``.

    Raises :class:`InputError` (exit status 2) if the folder cannot be created
    or written, or already holds a run and ``overwrite`` is false. Nothing in
    the folder is changed when it refuses. ``locked``: the caller holds the
    folder's lock (:func:`pr_sim.io.lock.lock_dir`), so temporaries left by a
    killed run are removed even without ``overwrite`` (no other writer can own them).
    """
    from pr_sim.paths import is_dir, probe

    if probe(out, "output folder") is not None and not is_dir(out, "output folder"):
        raise InputError(f"output folder {out} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output folder {out}: {exc.strerror or exc}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"output folder {out} is not writable")
    existing = [f for f in OUTPUT_FILES if (out / f).exists()]
    if existing and not overwrite:
        raise InputError(f"output folder {out} already holds a run ({', '.join(existing)}); "
                         "use --overwrite to replace it or choose another --out")
    try:  # os.access is not enough (read-only mounts, /proc, ...): really create a file
        fd, probe = tempfile.mkstemp(prefix=".pr-sim-write-test.", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"output folder {out} is not writable: {exc.strerror or exc}") from None
    if overwrite or locked:  # temporaries left by an earlier run that was killed (SIGKILL, power loss)
        for stale in stale_temporaries(out):
            stale.unlink(missing_ok=True)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def stage(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a hidden temporary file next to ``path``; return ``tmp`` (flushed to disk).

    The caller renames it into place (:func:`commit`) or deletes it. If
    ``write`` fails (or is interrupted), the temporary is removed and the
    exception propagates; ``path`` itself is never touched.
    """
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        os.chmod(tmp_path, _FILE_MODE)
        _fsync_file(tmp_path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return tmp_path


def commit(out: Path, staged: Mapping[str, Path], remove: Iterable[str] = ()) -> None:
    """Move staged files (name -> temporary) into ``out``, ``metrics.json`` last.

    ``metrics.json`` is deleted first and renamed into place last, so the
    folder never shows an old ``metrics.json`` beside a new trace; ``remove``
    names earlier files that the new run does not replace (a stale
    ``recording.rrd``), deleted before the renames.
    """
    marker = "metrics.json"
    if marker in staged:
        (out / marker).unlink(missing_ok=True)
    for name in remove:
        if name not in staged:
            (out / name).unlink(missing_ok=True)
    for name, tmp in staged.items():
        if name != marker:
            os.replace(tmp, out / name)
    if marker in staged:
        os.replace(staged[marker], out / marker)
    _fsync_dir(out)


def discard(staged: Mapping[str, Path]) -> None:
    """Delete staged temporaries that were not committed."""
    for tmp in staged.values():
        tmp.unlink(missing_ok=True)


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` on a temporary file next to ``path``, then rename it into place."""
    tmp = stage(path, write)
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def json_text(data: dict[str, Any]) -> str:
    """The JSON text written by :func:`write_json` (NaN/inf as null)."""
    return json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n"


def write_json(path: Path, data: dict[str, Any]) -> None:
    """JSON with NaN/inf written as null."""
    text = json_text(data)
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))
