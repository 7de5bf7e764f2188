"""What the command line does about its environment and about errors nothing else caught: one line, never a traceback.

* ``MUJOCO_GL`` set to a value MuJoCo refuses (MuJoCo raises at import):
  refused before anything else, exit 2.
* stdout closed early (``pr-sim list --params | head -1``): quiet, exit 141
  (128 + SIGPIPE, as a command killed by SIGPIPE would give).
* stdout full (``>/dev/full``), the working folder deleted, any other
  ``OSError``: one line naming the file, exit 1 (the run's files, if it got
  that far, are complete: they are committed before anything is printed).
* ``MemoryError`` (or a library that fails to load for want of memory): one
  line, exit 1.
"""
from __future__ import annotations

import errno
import os
import signal
import sys

from pr_sim.errors import InputError, one_line

_GL_VALUES = ("", "disable", "disabled", "off", "false", "0", "enable", "enabled", "on", "true", "1", "glfw",
              "glx", "egl", "osmesa")


def check_environment() -> None:
    """Refuse environment variables that would make a library raise at import."""
    gl = os.environ.get("MUJOCO_GL")
    if gl is not None and gl.lower().strip() not in _GL_VALUES:
        raise InputError(f"environment variable MUJOCO_GL = '{one_line(gl)[:40]}' is not one MuJoCo accepts "
                         "(egl, osmesa, glfw, glx, disable); unset it or use MUJOCO_GL=egl")


def _quiet_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def last_resort(exc: BaseException) -> int:
    """The exit status and one line on stderr for an error no subcommand turned into a message."""
    if isinstance(exc, BrokenPipeError) or (isinstance(exc, OSError) and exc.errno == errno.EPIPE):
        _quiet_stdout()
        return 128 + signal.SIGPIPE
    if isinstance(exc, MemoryError) or (isinstance(exc, ImportError) and "memory" in str(exc).lower()):
        msg = "out of memory" + (f" ({one_line(exc)})" if str(exc) else "")
    elif isinstance(exc, OSError):
        where = f" {exc.filename}" if exc.filename else ""
        if exc.errno in (errno.ENOSPC, errno.EBADF, errno.EIO) and not exc.filename:
            _quiet_stdout()
            where = " (standard output)"
        msg = f"{exc.strerror or type(exc).__name__}{':' if where else ''}{where}"
    else:
        msg = f"{type(exc).__name__}: {one_line(exc)}"
    try:
        print(f"pr-sim: error: {msg}", file=sys.stderr)
    except OSError:
        pass
    return 1
