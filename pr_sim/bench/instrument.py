"""Timing wrappers and temporary patches: the instruments of the start-up and loop profiles.

:class:`Timers` wraps functions so that each call adds its wall time to the
node of its *call path* (the labels of the timed calls it runs inside): a
tree, so a MuJoCo call made from a timed Python block is counted under that
block, and each node knows how many timed calls ran inside it (their
wrappers' cost is in its interval). :class:`Patches` installs wrappers on modules and classes
and puts the originals back. :func:`mujoco_functions` and :func:`bindings`
find every MuJoCo C function and every place in pr_sim that holds one.
"""
from __future__ import annotations

import sys
import time
import types
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import mujoco


class Node:
    """What the timed calls of one call path (the labels of the timed calls they ran inside, and their own)
    added up to, and the nodes of the timed calls made inside them."""

    __slots__ = ("ns", "calls", "kids")

    def __init__(self) -> None:
        self.ns = 0
        """Wall time inside the calls [ns], timed calls nested in them included."""
        self.calls = 0
        self.kids: dict[str, Node] = {}
        """The nodes of the timed calls made directly inside these, by label."""

    @property
    def nested(self) -> int:
        """Timed calls that ran inside these calls, at any depth."""
        return sum(k.calls + k.nested for k in self.kids.values())


class Timers:
    """Timing wrappers that add each call's wall time to the node of its call path."""

    def __init__(self) -> None:
        self.root = Node()
        """The calls made outside any timed call are its kids."""
        self.order: dict[str, int] = {}
        """The labels in the order they were first given to :meth:`wrap`."""
        self._stack = [self.root]

    @property
    def calls(self) -> int:
        """Timed calls completed since the last :meth:`reset`."""
        return self.root.nested

    def reset(self) -> None:
        """Forget every call so far (not while a timed call is running)."""
        self.root.kids.clear()

    def wrap(self, fn: Callable[..., Any], label: str) -> Callable[..., Any]:
        """``fn`` with its calls timed under ``label``."""
        self.order.setdefault(label, len(self.order))
        stack, pc = self._stack, time.perf_counter_ns

        def wrapper(*args: Any, **kw: Any) -> Any:
            parent = stack[-1]
            node = parent.kids.get(label)
            if node is None:
                node = parent.kids[label] = Node()
            stack.append(node)
            t0 = pc()
            try:
                return fn(*args, **kw)
            finally:
                node.ns += pc() - t0
                node.calls += 1
                stack.pop()

        wrapper.__wrapped__ = fn  # type: ignore[attr-defined]
        return wrapper

    def top_level_ns(self, label: str) -> int:
        """Wall time of the calls of ``label`` made outside any other timed call [ns]."""
        node = self.root.kids.get(label)
        return node.ns if node else 0


_MISSING = object()


class Patches:
    """Set attributes on modules and classes; put the originals back on exit."""

    def __init__(self) -> None:
        self._saved: list[tuple[object, str, object]] = []

    def set(self, owner: object, name: str, value: object) -> None:
        """``owner.name = value`` until :meth:`restore`."""
        self._saved.append((owner, name, vars(owner)[name] if name in vars(owner) else _MISSING))
        setattr(owner, name, value)

    def restore(self) -> None:
        """Put back what :meth:`set` replaced, last first."""
        for owner, name, old in reversed(self._saved):
            if old is _MISSING:
                delattr(owner, name)
            else:
                setattr(owner, name, old)
        self._saved.clear()

    def __enter__(self) -> Patches:
        return self

    def __exit__(self, *exc: object) -> None:
        self.restore()


def mujoco_functions() -> dict[str, Callable[..., Any]]:
    """Every C function of the ``mujoco`` module (``mj_*``, ``mju_*``, ``mjd_*``, ...) by name."""
    return {name: f for name, f in vars(mujoco).items()
            if name.startswith("mj") and isinstance(f, types.BuiltinFunctionType)}


def bindings(fns: Iterable[Callable[..., Any]]) -> Iterator[tuple[object, str, Callable[..., Any]]]:
    """(owner, name, fn) for each place ``fn`` is reachable by name at run time.

    The ``mujoco`` module itself (what ``mujoco.mj_step(...)`` looks up), and any
    global of an imported pr_sim module bound to the same function (``from
    mujoco import mj_step``, or a module-level alias).
    """
    wanted = {id(f): f for f in fns}
    mods = [mujoco] + [mod for name, mod in list(sys.modules.items())
                       if mod is not None and (name == "pr_sim" or name.startswith("pr_sim."))]
    for mod in mods:
        for name, value in list(vars(mod).items()):
            if id(value) in wanted and wanted[id(value)] is value:
                yield mod, name, value

def patch_functions(p: Patches, fns: Iterable[Callable[..., Any]],
                    make: Callable[[Callable[..., Any]], Callable[..., Any]]) -> None:
    """Replace each of ``fns`` by ``make(fn)`` wherever :func:`bindings` finds it (one wrapper per function)."""
    made: dict[int, Callable[..., Any]] = {}
    for owner, name, f in bindings(fns):
        w = made.get(id(f))
        if w is None:
            w = made[id(f)] = make(f)
        p.set(owner, name, w)
