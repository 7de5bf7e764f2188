"""The one registry of controller blocks: ``register(name, factory)``, used by the built-ins too.

A *slot* is the scenario parameter a block fills: ``roll_controller`` (C_roll
of Fig. 4), ``controller`` (the whole controller of Fig. 4, or a user's own
that replaces it). A slot's value may be

* a registered name (``"lateral-accel"``, ``"roll-angle"``, ...);
* ``"FILE.py:NAME"``, NAME a class, a factory or an instance in a user's file;
* in Python, the object itself: an instance, a class (called with no
  argument) or a factory (called with a :class:`~pr_sim.interface.BuildContext`
  if it takes one argument, else with none).

A factory takes the :class:`~pr_sim.interface.BuildContext` and returns the
block. Registering a name twice replaces it (so a user may override a built-in).
"""
from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pr_sim.controllers.guard import guard
from pr_sim.errors import InputError, closest, one_line
from pr_sim.interface import Block, BuildContext, Controller, RollController
from pr_sim.userfile import is_file_ref, load_ref

SLOTS: dict[str, tuple[type, str]] = {
    "controller": (Controller, "reset(robot) / update(meas, ref, out)"),
    "roll_controller": (RollController, "reset(robot) / update(meas, theta_ref)"),
    "follower": (Block, "reset(robot) / update(meas, references) -> References"),
}
"""Each slot's protocol, and the methods it needs (for messages)."""


@dataclass(frozen=True)
class Entry:
    """A registered block."""

    name: str
    slot: str
    factory: Callable[[BuildContext], Any]
    description: str = ""


_REGISTRY: dict[tuple[str, str], Entry] = {}


def register(name: str, factory: Callable[[BuildContext], Any], *, slot: str = "roll_controller",
             description: str = "") -> Callable[[BuildContext], Any]:
    """Register ``factory`` under ``name`` for ``slot``; returns the factory (usable as a decorator's body)."""
    if slot not in SLOTS:
        raise InputError(f"unknown controller slot '{slot}'{closest(slot, SLOTS)}; accepted: {', '.join(SLOTS)}")
    if not name or ":" in name:
        raise InputError(f"a registered controller name must be non-empty and hold no ':', got {name!r}")
    _REGISTRY[(slot, name)] = Entry(name, slot, factory, description or (inspect.getdoc(factory) or "").split("\n")[0])
    return factory


def names(slot: str = "roll_controller") -> tuple[str, ...]:
    """The names registered for ``slot``, in registration order."""
    _builtins()
    return tuple(n for (s, n) in _REGISTRY if s == slot)


def entries(slot: str) -> list[Entry]:
    _builtins()
    return [e for (s, _), e in _REGISTRY.items() if s == slot]


def check_name(slot: str, value: object) -> None:
    """Refuse a slot value that names nothing (without importing a user's file)."""
    if not isinstance(value, str) or is_file_ref(value):
        return
    if (slot, value) not in _REGISTRY and value not in names(slot):
        accepted = ", ".join(names(slot))
        raise InputError(f"unknown {slot} '{value}'{closest(value, names(slot))}; accepted: {accepted}, "
                         "or FILE.py:NAME")


def build(slot: str, value: object, ctx: BuildContext) -> Any:
    """The block ``value`` names or is, for ``slot``, checked against the slot's protocol.

    A block that is not registered (a user's file or object) is wrapped in a
    guard (:mod:`pr_sim.controllers.guard`) so that whatever it does ends the
    run cleanly.
    """
    proto, needs = SLOTS[slot]
    what = slot.replace("_", " ")
    label = value if isinstance(value, str) else type(value).__name__
    registered = isinstance(value, str) and not is_file_ref(value)
    if isinstance(value, str):
        check_name(slot, value)
        value = load_ref(value, what) if is_file_ref(value) else _REGISTRY[(slot, value)].factory
    is_block = isinstance(value, proto) and not isinstance(value, type)
    obj = value if is_block else _call(value, ctx, what, label)
    if not isinstance(obj, proto):
        raise InputError(f"{what} {label} lacks {needs}")
    return obj if registered else guard(slot, obj, str(label))


def _call(factory: Any, ctx: BuildContext, what: str, label: object) -> Any:
    """Instantiate a class or call a factory (with the context if it takes one argument)."""
    if not callable(factory):
        raise InputError(f"{what} {label} is neither a block, a class nor a factory")
    try:
        sig = inspect.signature(factory)
        n_req = sum(1 for p in sig.parameters.values()
                    if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD))
        takes_ctx = n_req >= 1 or any(p.kind == p.VAR_POSITIONAL for p in sig.parameters.values())
    except (TypeError, ValueError):
        takes_ctx = False
    try:
        return factory(ctx) if takes_ctx else factory()
    except (InputError, KeyboardInterrupt):
        raise
    except BaseException as exc:  # Exception, SystemExit, GeneratorExit, a user's BaseException subclass
        text = one_line(exc)
        raise InputError(f"{what} {label} failed to construct: {type(exc).__name__}{': ' + text if text else ''}") \
            from None


_LOADED = False


def _builtins() -> None:
    """Import the built-in blocks once; each registers itself here."""
    global _LOADED
    if not _LOADED:
        _LOADED = True
        from pr_sim.controllers import builtin  # noqa: F401  (registers on import)
