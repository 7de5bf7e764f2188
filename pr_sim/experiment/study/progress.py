"""Progress of a study on stderr: a line at once, then at least one a second while anything happens.

On a terminal the line is redrawn in place; otherwise (a log file, CI) one
line is printed per finished run, and during validation at most one a second.
"""
from __future__ import annotations

import math
import shutil
import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, stream: TextIO | None = None, width: int = 28) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self.total = self.done = self.failed = self.skipped = 0
        self._t_runs = self.t0

    def note(self, text: str) -> None:
        """A line of its own (never redrawn)."""
        self._end_line()
        print(f"study: {text}", file=self.stream, flush=True)

    def tick(self, phase: str, done: int, total: int) -> None:
        """Validation progress, at most one line a second (the first at once)."""
        now = time.perf_counter()
        if now - self._last < 1.0 and done < total:
            return
        self._last = now
        line = f"study: {phase}: {done}/{total} ({now - self.t0:.1f} s)"
        if self.tty:
            self._draw(line)
        else:
            print(line, file=self.stream, flush=True)

    def start_runs(self, total: int, skipped: int) -> None:
        self._end_line()
        self.total, self.skipped, self.done = total, skipped, skipped
        self._t_runs = time.perf_counter()

    def _line(self, label: str) -> str:
        now = time.perf_counter()
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        ran = self.done - self.skipped
        left = self.total - self.done
        eta = (now - self._t_runs) / ran * left if ran else math.nan
        eta_s = f"{eta:5.1f} s left" if math.isfinite(eta) else "  ... s left"
        fails = f", {self.failed} failed" if self.failed else ""
        return (f"[{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total}{fails} "
                f"{now - self.t0:6.1f} s, {eta_s}  {label}")

    def _draw(self, text: str) -> None:
        cols = max(20, shutil.get_terminal_size((100, 24)).columns - 1)
        self.stream.write("\r" + text[:cols].ljust(cols))
        self.stream.flush()
        self._open = True

    def _end_line(self) -> None:
        if self.tty and getattr(self, "_open", False):
            self.stream.write("\n")
            self.stream.flush()
            self._open = False

    def update(self, label: str, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if self.tty:
            self._draw(self._line(label))
        else:
            print(self._line(label), file=self.stream, flush=True)

    def close(self) -> None:
        self._end_line()
