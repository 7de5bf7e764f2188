"""An output folder belongs to one run: an exclusive lock from the start of the run until its files are in place.

:func:`lock_dir` creates the folder if needed, takes ``flock(LOCK_EX |
LOCK_NB)`` on the folder itself and writes who holds it into
``.pr-sim.lock`` (process id, command, start time), removed again when the
lock is released. A second writer is refused at once with a one-line
:class:`~pr_sim.errors.InputError` naming the holder (exit status 2),
before it runs anything. The kernel drops the lock when its process ends,
however it ends (SIGKILL, ``os._exit``), so a lock never outlives its run.

Only while the lock is held are the folder's contents judged ("already
holds a run") and stale temporaries of a killed earlier run removed: two
writers can no longer both pass the check and then overwrite each other.
Nested ``lock_dir`` calls on the same folder in one process share the lock.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from pr_sim.errors import InputError
from pr_sim.paths import probe, shown
from pr_sim.sim.watchdog import FORCED_EXIT_HOOKS

HOLDER_FILE = ".pr-sim.lock"
"""Who holds the folder (text: pid, start time, command); present only while the lock is held."""

_HELD: dict[str, list[int]] = {}
"""Folders locked by this process: real path -> [fd, depth]."""


def _holder(out: Path) -> str:
    try:
        text = (out / HOLDER_FILE).read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        text = ""
    return " ".join(text.split()) or "another process (it has not said which yet)"


def _create(out: Path) -> list[Path]:
    """Make ``out`` and its missing parents; the folders created, outermost first."""
    created = []
    p = out
    while probe(p, "output folder") is None:
        created.append(p)
        if p.parent == p:
            break
        p = p.parent
    created.reverse()
    for d in created:
        try:
            d.mkdir()
        except FileExistsError:
            pass
        except OSError as exc:
            _remove_created(created)
            raise InputError(f"cannot create output folder {shown(out)}: {exc.strerror or exc}") from None
    return created


def _remove_created(created: list[Path]) -> None:
    for d in reversed(created):
        try:
            d.rmdir()
        except OSError:
            break


@contextlib.contextmanager
def lock_dir(out: Path, overwrite: bool = False) -> Iterator[Path]:
    """Own ``out`` for the block: created if missing, locked, checked; on refusal left as it was.

    Raises :class:`InputError` if the folder is a file, cannot be created or
    written, is held by another run, or already holds a run and
    ``overwrite`` is false. Folders this call created are removed again if
    the block raises and they are still empty (a refused run leaves nothing).
    """
    from pr_sim.io.atomic import prepare_dir

    if not str(out).strip():
        raise InputError("output folder path is empty")
    st = probe(out, "output folder")
    if st is not None and not os.path.isdir(out):
        raise InputError(f"output folder {shown(out)} is a file, not a folder")
    created = _create(out)
    key = os.path.realpath(out)
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield out
        finally:
            _HELD[key][1] -= 1
        return
    try:
        fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        _remove_created(created)
        raise InputError(f"output folder {shown(out)} cannot be opened: {exc.strerror or exc}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise InputError(f"output folder {shown(out)} is in use by {_holder(out)}; wait for it to finish "
                         "or choose another --out") from None
    _HELD[key] = [fd, 1]
    ok = False
    try:
        prepare_dir(out, overwrite, locked=True)  # writable, not holding a run (unless overwrite), no stale temps
        _write_holder(out)
        ok = True
        yield out
    finally:
        (out / HOLDER_FILE).unlink(missing_ok=True)
        del _HELD[key]
        os.close(fd)  # releases the lock
        if not ok or sys.exc_info()[0] is not None:
            _remove_created(created)


def _write_holder(out: Path) -> None:
    cmd = " ".join(os.path.basename(a) if i == 0 else a for i, a in enumerate(sys.argv))[:200]
    text = (f"pr-sim pid {os.getpid()} (started {time.strftime('%Y-%m-%d %H:%M:%S')}, "
            f"command: {cmd or 'python'})\n")
    try:
        (out / HOLDER_FILE).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"output folder {shown(out)} is not writable: {exc.strerror or exc}") from None


def _drop_notes() -> None:
    """Before a forced exit (:mod:`pr_sim.sim.watchdog`): remove the holder notes; the kernel drops the locks."""
    for key in list(_HELD):
        try:
            os.unlink(os.path.join(key, HOLDER_FILE))
        except OSError:
            pass


FORCED_EXIT_HOOKS.append(_drop_notes)


def held(out: Path) -> bool:
    """True if this process holds the lock on ``out``."""
    return os.path.realpath(out) in _HELD
