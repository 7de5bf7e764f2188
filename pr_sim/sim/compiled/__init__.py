"""The compiled fast path of the closed loop (numba), bit-identical to the Python reference path.

:func:`select` decides, when a :class:`~pr_sim.sim.loop.ClosedLoop` starts,
which engine runs it: ``compiled`` when the scenario parameter ``engine`` is
``auto`` or ``compiled`` and every block of the controller has a compiled
twin (:mod:`pr_sim.sim.compiled.twins`) and the scenario's features are supported;
otherwise ``python``, with the reason (metrics.json ``engine`` and
``engine_note``, and ``pr-sim bench``). See docs/performance.md.

Supported: Fig. 4 with every built-in block (R, C_WIP with or without
the feed-forward and the scheduled gains, C_omega or its heading hold, Q,
each built-in C_roll, the followers) or a user's C_roll with a twin; sensors without transport
delay, faults or a slower accelerometer/gyro refresh (the attitude output's
refresh and the internal low-pass are supported); events (pushes, payload,
actuator faults) and the world tick (person, range finder), run by Python
between kernel calls; recording in chunks (long runs). A block whose code
changed since its twin was checked runs the Python path
(:mod:`pr_sim.sim.compiled.structure`).
"""
from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING, Any

from pr_sim.sim.compiled import cache as _cache  # noqa: F401  (NUMBA_CACHE_DIR, before numba is imported)

if TYPE_CHECKING:
    from pr_sim.sim.loop import ClosedLoop

ENGINES = ("auto", "python", "compiled")
"""Values of the scenario parameter ``engine``."""

AUTO_MIN_STEPS = 40_000
"""``auto`` in a process that has not loaded the kernel yet takes the compiled path from this many control
steps on. Loading it costs numba's import and set-up, about 0.5 s on a quiet 2-core machine (1 s under load),
once per process; it saves about 12 us per step (Python loop about 24 us, compiled about 12 us): it pays
from about 40 s of simulated time. Once loaded (a study, a batch, the bench, a notebook) every run takes it."""


def kernel_loaded() -> bool:
    """True once this process has the built-in kernel (compiled or loaded from the cache)."""
    k = sys.modules.get("pr_sim.sim.compiled.kernel")
    return bool(k is not None and getattr(k, "segment", None) is not None and k.segment.signatures)


def _unsupported(loop: ClosedLoop) -> str:
    """Why the compiled path cannot run this loop ('' if it can)."""
    s = loop.sensors
    if s._general:
        return "sensor transport delay, faults or a slower accelerometer/gyro refresh (the general sensor path)"
    if any(e.label.startswith("sensor") for e in loop.events):
        return "sensor fault events"
    return ""


def select(loop: ClosedLoop) -> tuple[Any | None, str, str]:
    """(driver or None, engine, note) for a started loop (its controller reset)."""
    want = getattr(loop.cfg, "engine", "auto")
    if want == "python":
        return None, "python", "engine = python"
    if os.environ.get("PR_SIM_ENGINE") == "python":
        return None, "python", "PR_SIM_ENGINE=python"
    why = _unsupported(loop)
    if not why and want == "auto" and not kernel_loaded() and loop.cfg.n_steps < AUTO_MIN_STEPS:
        why = (f"auto: a {loop.cfg.n_steps * loop.cfg.control_dt:g} s run in a process without the kernel loaded: "
               f"loading it (numba, about 0.5 s) costs more than it saves below {AUTO_MIN_STEPS // 1000} s "
               "(engine = compiled forces it)")
    blocks: list[Any] = []
    if not why:
        from pr_sim.sim.compiled.structure import precheck

        why = precheck(loop.controller)  # without importing numba
    if not why:
        try:
            from pr_sim.sim.compiled import twins

            blocks, why = twins.fig4_blocks(loop.controller)
        except ImportError as exc:  # numba not installed
            why = f"numba is not available ({exc})"
    if not why:
        try:
            from pr_sim.sim.compiled.driver import CompiledDriver

            seg = segment_for(blocks)
            drv = CompiledDriver(loop, blocks, seg)
        except Exception as exc:  # a MuJoCo build whose layout we cannot read, a BLAS we cannot find
            why = f"compiled path unavailable: {type(exc).__name__}: {exc}"
    if why:
        if want == "compiled":
            print(f"pr-sim: engine = compiled: running the Python path ({why})", file=sys.stderr, flush=True)
        return None, "python", why
    return drv, "compiled", _note(blocks)


def _note(blocks: list[Any]) -> str:
    return "compiled: " + ", ".join(type(b).__name__ for b in blocks)


_USER_SEGMENTS: dict[Any, Any] = {}


def segment_for(blocks: list[Any]) -> Any:
    """The kernel for these blocks: the built-in one (cached on disk) or one made for a user's C_roll."""
    from pr_sim.sim.compiled import cache, capi, kernel, twins

    capi.load_numba_registries()
    user = twins.user_roll(blocks[4]) if twins.twin_of(blocks[4]) is None else None
    if user is None:
        seg = kernel.segment
        if not seg.signatures and not cache.is_cached(kernel.__file__, "segment"):
            cache.report_compile("built-in blocks")
        return seg
    fn = type(user).fast_kernel if hasattr(type(user), "fast_kernel") else user.fast_kernel
    key = getattr(fn, "py_func", fn)
    if key not in _USER_SEGMENTS:
        cache.report_compile(f"user C_roll {type(user).__name__}", cached=False)
        _USER_SEGMENTS[key] = kernel.make_segment(fn)
    return _USER_SEGMENTS[key]
