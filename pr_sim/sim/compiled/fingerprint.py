"""Fingerprints of Python blocks' code, so that a block changed after its compiled twin was checked never runs the
stale twin.

:func:`fingerprint` hashes the source text of every function a class (and
each class of its MRO, and the helper classes its twin also copies) defines,
and its ``signals``: a change to any of those methods (their arithmetic, their
order, a comment inside them) changes it; a change elsewhere in the module
(a docstring of the module, an analysis function) does not. It reads the
lines through :mod:`linecache` from each code object's first to its last line
(``co_positions``), without parsing the module: about 0.1 ms per class.
:mod:`pr_sim.sim.compiled.structure` holds the fingerprint each twin was
checked against; the compiled path falls back to Python when they differ.
"""
from __future__ import annotations

import hashlib
import linecache
from types import CodeType, FunctionType
from typing import Any

_CACHE: dict[tuple[type, ...], str] = {}


def _source(code: CodeType) -> str:
    lines = linecache.getlines(code.co_filename)
    last = max((e for _, e, _, _ in code.co_positions() if e is not None), default=code.co_firstlineno)
    return "".join(lines[code.co_firstlineno - 1:last])


def _functions(cls: type) -> list[tuple[str, FunctionType]]:
    out = []
    for name, v in vars(cls).items():
        if isinstance(v, (staticmethod, classmethod)):
            v = v.__func__
        if isinstance(v, property):
            out += [(f"{name}.{k}", f) for k, f in (("get", v.fget), ("set", v.fset)) if isinstance(f, FunctionType)]
        elif isinstance(v, FunctionType):
            out.append((name, v))
    return sorted(out, key=lambda x: x[0])


def fingerprint(cls: type, *helpers: Any) -> str:
    """16 hex digits over the methods' source of ``cls``'s MRO (without ``object``) and of ``helpers`` (classes, their
    MRO, or functions)."""
    key = (cls, *helpers)
    if key in _CACHE:
        return _CACHE[key]
    h = hashlib.sha256()
    for f in helpers:
        if isinstance(f, FunctionType):
            h.update(f"{f.__module__}.{f.__qualname__}\n".encode())
            h.update(_source(f.__code__).encode())
    classes = [k for hc in (cls, *helpers) if isinstance(hc, type) for k in hc.__mro__ if k is not object]
    for c in classes:
        h.update(f"{c.__module__}.{c.__qualname__}\n".encode())
        h.update(repr(vars(c).get("signals", None)).encode())
        for name, f in _functions(c):
            h.update(name.encode())
            h.update(_source(f.__code__).encode())
    _CACHE[key] = fp = h.hexdigest()[:16]
    return fp


def describe(obj: Any) -> str:
    return f"{type(obj).__module__}.{type(obj).__qualname__}"
