"""Holding SIGINT/SIGTERM while outputs are written, so a Ctrl-C then does not lose a finished run."""
from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any


class Interrupted(KeyboardInterrupt):
    """SIGINT/SIGTERM arrived while the outputs were written; raised once they are complete."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    def __reduce__(self) -> tuple[type, tuple[int]]:  # picklable (process pools)
        return (type(self), (self.signum,))


class _Hold:
    def __init__(self, deferring: bool) -> None:
        self.deferring = deferring
        self.caught: list[int] = []

    def defer(self) -> None:
        """From now on, hold SIGINT/SIGTERM until the block ends."""
        self.deferring = True

    def handler(self, signum: int, frame: object) -> None:
        if not self.deferring:
            raise Interrupted(signum)
        self.caught.append(signum)


@contextlib.contextmanager
def handling(handler: Callable[[int, Any], None]) -> Iterator[None]:
    """SIGINT and SIGTERM go to ``handler`` inside the block, the previous handlers after it.

    Only in the main thread (Python's rule for signal handlers); elsewhere a no-op.
    """
    old: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


@contextlib.contextmanager
def hold_signals(defer: bool = True) -> Iterator[_Hold]:
    """Defer SIGINT/SIGTERM until the block is done, then raise :class:`Interrupted`.

    Used while outputs are written, so a Ctrl-C then does not lose the run.
    With ``defer=False`` a signal raises :class:`Interrupted` at once until
    ``.defer()`` is called (e.g. when the simulation loop, which handles
    signals itself, has ended). Only in the main thread; elsewhere a no-op.
    """
    hold = _Hold(defer)
    with handling(hold.handler):
        yield hold
    if hold.caught:
        raise Interrupted(hold.caught[0])
