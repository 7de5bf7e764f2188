"""How a run ended: one enum for every place that sets or reads a run's status."""
from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """The status of a run (``metrics.json`` stores the value; a ``Status`` compares equal to its text)."""

    OK = "ok"
    """Reached its planned end with no fault (its bounds are judged separately)."""
    FELL = "fell"
    """Tipped beyond ``fall_angle``, or the upper body touched the ground."""
    DIVERGED = "diverged"
    """A MuJoCo warning (MuJoCo would reset the state silently) or a non-finite state or sensor value."""
    CONTROLLER_ERROR = "controller-error"
    """The controller raised, returned something that is not a finite number, or could not be called."""
    INTERRUPTED = "interrupted"
    """SIGINT or SIGTERM ended the run; everything up to that step is kept."""
    NOT_RUN = "not-run"
    """A run of a sweep or study that never started (the study was stopped first)."""
    ERROR = "error"
    """A run of a sweep or study that could not be built or raised outside its loop (its reason says why)."""
    WORKER_DIED = "worker-died"
    """The process running a run of a sweep or study died (killed, out of memory) before it returned."""
