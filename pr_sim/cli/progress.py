"""Progress on stderr and the output options shared by subcommands (``--progress``, ``--quiet``).

Progress is shown when stderr is a terminal, or always with ``--progress``;
``--quiet`` turns it (and everything else but the verdict) off. A
:class:`Progress` line is redrawn at most :data:`MIN_INTERVAL_S` apart and
only once an operation has lasted :data:`SHOW_AFTER_S`, so short runs print nothing.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import time
from collections.abc import Iterator
from typing import TextIO

MIN_INTERVAL_S = 0.25
"""Shortest time between two progress updates [s] (at most 4 per second)."""
SHOW_AFTER_S = 2.0
"""A progress line appears only once the operation has run this long [s]."""


def add_output_args(p: argparse.ArgumentParser) -> None:
    """``--progress`` and ``--quiet``."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true",
                   help="show progress on stderr even when it is not a terminal")
    g.add_argument("--quiet", "-q", action="store_true",
                   help="print nothing but the verdict (errors still go to stderr)")


def progress_enabled(args: argparse.Namespace, stream: TextIO | None = None) -> bool:
    """True with ``--progress``; False with ``--quiet``; else whether stderr is a terminal."""
    if getattr(args, "quiet", False):
        return False
    if getattr(args, "progress", False):
        return True
    stream = sys.stderr if stream is None else stream
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


@contextlib.contextmanager
def quiet_stdout(enabled: bool) -> Iterator[None]:
    """Swallow stdout while ``enabled`` (``--quiet``: only the verdict is printed, after this block)."""
    if not enabled:
        yield
        return
    with contextlib.redirect_stdout(io.StringIO()):
        yield


class Progress:
    """One self-overwriting progress line on stderr: ``label  42% 6.7/16.0 s``.

    On a terminal the line is redrawn in place; otherwise (``--progress``
    into a file or pipe) each update is its own line. Call :meth:`close`
    (or use it as a context manager) to end the line.
    """

    def __init__(self, label: str, enabled: bool, unit: str = "", stream: TextIO | None = None,
                 show_after_s: float = SHOW_AFTER_S) -> None:
        self.label, self.enabled, self.unit = label, enabled, unit
        self.stream = sys.stderr if stream is None else stream
        self.t0 = time.monotonic()
        self.show_after_s = show_after_s
        self._last = -1e9
        self._shown = False
        try:
            self._tty = self.stream.isatty()
        except (AttributeError, ValueError):
            self._tty = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def update(self, done: float, total: float, note: str = "") -> None:
        """Report ``done`` of ``total`` (cheap when called often: returns at once between redraws)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < MIN_INTERVAL_S or now - self.t0 < self.show_after_s:
            return
        self._last = now
        frac = done / total if total > 0 else 0.0
        unit = f" {self.unit}" if self.unit else ""
        line = (f"{self.label} {100 * frac:3.0f}% {done:.1f}/{total:.1f}{unit} "
                f"({now - self.t0:.0f} s){'  ' + note if note else ''}")
        self._write(line)

    def message(self, text: str) -> None:
        """A stage of a longer command (``reproduce``, ``analyze``, ``bench``): shown at once."""
        if self.enabled:
            self._write(f"{self.label}: {text} ({time.monotonic() - self.t0:.0f} s)")

    def _write(self, line: str) -> None:
        if self._tty:
            width = max(20, _columns() - 1)
            self.stream.write("\r" + line[:width].ljust(width))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
        self._shown = True

    def close(self) -> None:
        """End the progress line (on a terminal: clear it)."""
        if self._shown and self._tty:
            self.stream.write("\r" + " " * max(20, _columns() - 1) + "\r")
            self.stream.flush()
        self._shown = False


def _columns() -> int:
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns
    except (OSError, ValueError, AttributeError):
        return 100
