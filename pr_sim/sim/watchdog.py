"""SIGINT/SIGTERM during the loop, including while a controller spins, sleeps or ignores them.

The loop checks a flag once per control step, so a controller that never
returns (``while True: pass``, ``time.sleep(10)``) would keep a run alive
forever. While the loop runs (:class:`Watchdog`, main thread only):

1. The first SIGINT/SIGTERM sets the flag: a step that returns ends the run
   as ``interrupted`` at the next step boundary, as before.
2. If the step has not ended :data:`GRACE_S` after the signal, a timer
   (``setitimer``, SIGALRM) raises :class:`ControllerHung` inside whatever
   Python code is running (the controller), and again every
   ``GRACE_S / 2`` if the controller swallows it. The loop ends the run as
   ``interrupted`` with the steps so far; the command then writes them.
   A second SIGINT/SIGTERM raises it at once.
3. If the loop still has not returned :data:`DEADLINE_S` after the first
   signal (a controller that catches every exception, or hangs in C code),
   the process exits with status 128 + signal number after one line on
   stderr, writing no run (the earlier files in the folder are untouched:
   nothing is committed before the loop has returned).

While the loop runs ``os._exit`` is replaced by a function that raises
:class:`ControllerExit` (main thread only): a controller calling it ends the
run as ``controller-error`` instead of ending the process with status 0 and
no files. ``posix._exit`` and ``os.kill`` remain reachable in-process; only
``--isolate`` protects the run from them (docs/errors.md).
"""
from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable

GRACE_S = 0.5
"""How long a step may go on after SIGINT/SIGTERM before the controller is stopped [s]."""
DEADLINE_S = 5.0
"""How long after the signal the process exits whatever the controller does [s]."""

_REAL_EXIT = os._exit
FORCED_EXIT_HOOKS: list[Callable[[], None]] = []
"""Called (best effort) just before a forced exit, e.g. to remove an output folder's lock note."""


class ControllerHung(BaseException):
    """Raised inside a controller that did not return after SIGINT/SIGTERM (see the module doc)."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(f"the controller did not return within {GRACE_S:g} s of {signal.Signals(signum).name}")
        self.signum = signum


class ControllerExit(BaseException):
    """Raised by ``os._exit`` while the loop runs."""


def _refused_exit(status: int = 0) -> None:
    raise ControllerExit(f"os._exit({status}) called during the run")


class Watchdog:
    """The loop's signal handling; ``hit`` is the flag it checks once per step."""

    def __init__(self) -> None:
        self.hit = False
        self.signum = 0
        self.stopped: ControllerHung | None = None
        """Set when a :class:`ControllerHung` ended the block outside the controller call (it is not re-raised)."""
        self._old: dict[int, object] = {}
        self._timer: threading.Timer | None = None
        self._main = threading.current_thread() is threading.main_thread()

    def __enter__(self) -> Watchdog:
        if not self._main:
            return self
        for sig, handler in ((signal.SIGINT, self._signal), (signal.SIGTERM, self._signal),
                             (signal.SIGALRM, self._alarm)):
            self._old[sig] = signal.signal(sig, handler)
        os._exit = _refused_exit
        return self

    def _signal(self, signum: int, frame: object) -> None:
        if self.hit:  # a second signal: stop the controller now
            raise ControllerHung(signum)
        self.hit, self.signum = True, signum
        signal.setitimer(signal.ITIMER_REAL, GRACE_S, GRACE_S / 2)
        self._timer = threading.Timer(DEADLINE_S, self._force_exit)
        self._timer.daemon = True
        self._timer.start()

    def _alarm(self, signum: int, frame: object) -> None:
        raise ControllerHung(self.signum or signal.SIGINT)

    def _force_exit(self) -> None:
        name = signal.Signals(self.signum or signal.SIGINT).name
        try:
            for hook in FORCED_EXIT_HOOKS:
                hook()
            sys.stderr.write(f"pr-sim: error: the controller did not stop within {DEADLINE_S:g} s of {name}; "
                             "exiting without writing the run\n")
            sys.stderr.flush()
        finally:
            _REAL_EXIT(128 + (self.signum or signal.SIGINT))

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: object) -> bool:
        if not self._main:
            return False
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        if self._timer is not None:
            self._timer.cancel()
        os._exit = _REAL_EXIT
        for sig, old in self._old.items():
            signal.signal(sig, old)
        if isinstance(exc, ControllerHung):
            self.stopped = exc
            return True
        return False
