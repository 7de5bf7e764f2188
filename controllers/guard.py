"""Guards around blocks that are not built in: whatever a user's block does ends the run cleanly.

The loop already ends a run as ``controller-error`` on any exception; a guard
adds what it cannot tell: a ``reset`` that failed (reported at the first
step, with the run's files written), a result that is not a number, and
``SystemExit`` / ``KeyboardInterrupt`` raised by the user's code (never the
real Ctrl-C, which the loop turns into ``interrupted`` by a flag).
"""
from __future__ import annotations

import inspect
import numbers
import reprlib
from typing import Any

from pr_sim.errors import InputError, describe
from pr_sim.interface import Command, Measurements, References, RobotInfo, signals_of


class UserControllerError(RuntimeError):
    """A user's block broke its contract (reset raised, a non-number result, SystemExit)."""


def _number(x: Any, what: str) -> float:
    if isinstance(x, numbers.Real) and not isinstance(x, bool):
        return float(x)
    raise UserControllerError(f"{what} is {type(x).__name__} {reprlib.repr(x)}, not a number")


def check_signature(obj: Any, label: str, n_update: int, update_sig: str) -> None:
    """Refuse, before the run, a block whose reset/update cannot take the loop's arguments."""
    for name, n, sig in (("reset", 1, "reset(robot)"), ("update", n_update, update_sig)):
        try:
            inspect.signature(getattr(obj, name)).bind(*([None] * n))
        except TypeError:
            raise InputError(f"{label}: {name}() must take {sig.partition('(')[2][:-1]} "
                             f"(def {sig.replace('(', '(self, ', 1)})") from None
        except ValueError:  # no signature (a builtin): let the run tell
            pass


class _Guard:
    """Base: the wrapped block's signals and probe pass through."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.signals = signals_of(inner)
        self.probe = getattr(inner, "probe", None) if self.signals else None
        self._failed: str | None = None

    def reset(self, robot: RobotInfo) -> None:
        self._failed = None
        try:
            self.inner.reset(robot)
        except BaseException as exc:  # reported at the first step, as a controller error
            self._failed = f"reset(robot) raised {describe(exc)}"
        if self.signals:
            self.probe = getattr(self.inner, "probe", None)


class GuardedRoll(_Guard):
    """A user's C_roll: ``update(meas, theta_ref)`` must return a number."""

    def update(self, meas: Measurements, theta_ref: float) -> float:
        if self._failed:
            raise UserControllerError(self._failed)
        try:
            v = self.inner.update(meas, theta_ref)
        except (SystemExit, KeyboardInterrupt, GeneratorExit) as exc:
            raise UserControllerError(f"update raised {type(exc).__name__}") from None
        return v if type(v) is float else _number(v, "the roll controller's update() result")


class GuardedController(_Guard):
    """A user's whole controller: ``update(meas, ref, out)`` must leave numbers in ``out``."""

    def update(self, meas: Measurements, ref: References, out: Command) -> None:
        if self._failed:
            raise UserControllerError(self._failed)
        try:
            self.inner.update(meas, ref, out)
        except (SystemExit, KeyboardInterrupt, GeneratorExit) as exc:
            raise UserControllerError(f"update raised {type(exc).__name__}") from None
        if type(out.tau_left) is not float:
            out.tau_left = _number(out.tau_left, "out.tau_left")
        if type(out.tau_right) is not float:
            out.tau_right = _number(out.tau_right, "out.tau_right")
        if type(out.tau_roll) is not float:
            out.tau_roll = _number(out.tau_roll, "out.tau_roll")


class GuardedFollower(_Guard):
    """A user's follower: ``update(meas, references)`` must return References whose v_ref and omega_ref are numbers
    (their ``preview``, if it fills one, passes through)."""

    def update(self, meas: Measurements, ref: References) -> References:
        if self._failed:
            raise UserControllerError(self._failed)
        try:
            out = self.inner.update(meas, ref)
        except (SystemExit, KeyboardInterrupt, GeneratorExit) as exc:
            raise UserControllerError(f"update raised {type(exc).__name__}") from None
        if not isinstance(out, References):
            raise UserControllerError(f"the follower's update() returned {type(out).__name__} "
                                      f"{reprlib.repr(out)}, not References")
        if type(out.v_ref) is not float:
            out.v_ref = _number(out.v_ref, "the follower's v_ref")
        if type(out.omega_ref) is not float:
            out.omega_ref = _number(out.omega_ref, "the follower's omega_ref")
        return out


GUARDS = {"controller": (GuardedController, 3, "update(meas, ref, out)"),
          "roll_controller": (GuardedRoll, 2, "update(meas, theta_ref)"),
          "follower": (GuardedFollower, 2, "update(meas, references)")}


def guard(slot: str, block: Any, label: str) -> Any:
    """``block`` checked (signatures) and wrapped for ``slot``."""
    cls, n, sig = GUARDS[slot]
    check_signature(block, label, n, sig)
    return cls(block)
