"""A cache of the C_WIP / C_omega LQR gains across processes, keyed on everything the design reads.

:func:`pr_sim.design.lqr.design_wheel_gains` costs about 5-15 ms per run
(the mass matrix, finite differences of the bias forces, two Riccati
solutions). Its result depends only on the nominal model, the control
period, the weights and the code that computes it, so it is kept in a
small JSON file per key under :func:`cache_dir` and read back on the next
run. The key is a SHA-256 of

* every numeric field of the compiled ``MjModel`` (its arrays and sizes, and
  every field of ``m.opt``), except ``tex_data`` (texture pixels, which no
  dynamics reads; 5 MB of the default scene);
* the control period ``dt`` and the weights (``repr``: exact);
* the source of :mod:`pr_sim.design.lqr` and :mod:`pr_sim.sim.model`
  (a change in the design code invalidates every entry);
* the numpy and MuJoCo versions.

Values are stored as ``float.hex`` strings, so a cached result is the
computed one bit for bit (``tests/test_startup_cache.py`` checks a run's
trace with and without the cache). Any problem with the cache (a
read-only home, a corrupt or foreign file) is ignored: the gains are
then computed as without it.

``PR_SIM_CACHE=0`` (or ``off``, ``no``, ``false``) turns the cache off;
``PR_SIM_CACHE_DIR`` sets its folder (default ``$XDG_CACHE_HOME/pr-sim``,
else ``~/.cache/pr-sim``).
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

SKIPPED_FIELDS = frozenset({"tex_data"})
"""Model fields left out of the key: they cannot change the dynamics."""

VERSION = 1
"""Format of an entry (part of the key)."""

_SOURCES = ("pr_sim.design.lqr", "pr_sim.sim.model")
_source_digest: str | None = None


def enabled() -> bool:
    """False when ``PR_SIM_CACHE`` turns the cache off."""
    return os.environ.get("PR_SIM_CACHE", "1").strip().lower() not in ("0", "off", "no", "false")


def cache_dir() -> Path:
    """The cache's folder: ``PR_SIM_CACHE_DIR``, else ``$XDG_CACHE_HOME/pr-sim``, else ``~/.cache/pr-sim``."""
    given = os.environ.get("PR_SIM_CACHE_DIR")
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pr-sim"


def _sources() -> str:
    """SHA-256 of the design code's source files (once per process)."""
    global _source_digest
    if _source_digest is None:
        import importlib.util

        h = hashlib.sha256()
        for name in _SOURCES:
            spec = importlib.util.find_spec(name)
            origin = spec.origin if spec is not None else None
            h.update(name.encode())
            h.update(Path(origin).read_bytes() if origin and os.path.isfile(origin) else b"?")
        _source_digest = h.hexdigest()
    return _source_digest


def _update(h: Any, name: str, value: Any) -> None:
    if isinstance(value, np.ndarray):
        h.update(f"{name}:{value.dtype.str}:{value.shape}".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (bool, int, float)):
        h.update(f"{name}={value!r};".encode())


def model_digest(m: mujoco.MjModel) -> str:
    """SHA-256 of every numeric field of ``m`` and ``m.opt`` but :data:`SKIPPED_FIELDS` (about 2 ms)."""
    h = hashlib.sha256()
    for name in sorted(a for a in dir(type(m)) if not a.startswith("_")):
        if name not in SKIPPED_FIELDS:
            _update(h, name, getattr(m, name))
    opt = m.opt
    for name in sorted(a for a in dir(type(opt)) if not a.startswith("_")):
        _update(h, "opt." + name, getattr(opt, name))
    return h.hexdigest()


def key(m: mujoco.MjModel, *parts: Any) -> str:
    """The cache key of a design of ``m`` with the arguments ``parts`` (compared by ``repr``)."""
    h = hashlib.sha256()
    h.update(f"v{VERSION};numpy {np.__version__};mujoco {mujoco.__version__};".encode())
    h.update(_sources().encode())
    h.update(model_digest(m).encode())
    for p in parts:
        h.update(repr(p).encode())
    return h.hexdigest()


def _encode(x: Any) -> Any:
    if isinstance(x, float):
        return {"f": x.hex()}
    if isinstance(x, (tuple, list)):
        return [_encode(v) for v in x]
    raise TypeError(f"cannot cache a {type(x).__name__}")


def _decode(x: Any) -> Any:
    if isinstance(x, dict):
        return float.fromhex(x["f"])
    if isinstance(x, list):
        return tuple(_decode(v) for v in x)
    raise ValueError("not a cache entry")


def cached(name: str, k: str, compute: Callable[[], tuple[Any, ...]]) -> tuple[Any, ...]:
    """``compute()`` (a tuple of floats and tuples of floats), or its value stored under ``name``/``k`` by an earlier call."""
    if not enabled():
        return compute()
    path = cache_dir() / name / f"{k}.json"
    try:
        entry = json.loads(path.read_text(encoding="utf-8"))
        if entry.get("key") == k:
            return _decode(entry["value"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    value = compute()
    try:
        text = json.dumps({"key": k, "value": _encode(value)})
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{k[:16]}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.replace(tmp, path)  # whole or not at all, even with two runs writing at once
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except (OSError, TypeError, ValueError):
        pass
    return value
