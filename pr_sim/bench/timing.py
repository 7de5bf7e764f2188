"""The benchmark's statistics: spread over repetitions, the rows' figures, and the machine they ran on."""
from __future__ import annotations

import datetime as _dt
import gc
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import mujoco
import numpy as np

from pr_sim import __version__

ROWS = ("bare physics", "Python loop", "compiled loop", "compiled loop + truth, metrics, recording",
        "batch, 1 thread, per robot-step", "batch, 2 threads, per robot-step")
"""The rows of the benchmark, in the order they are measured and reported."""
JSON_KEYS = ("bare_us", "loop_python_us", "loop_compiled_us", "loop_full_us", "batch_us_per_robot_step")
"""Top-level keys of ``pr-sim bench --json`` with each row's median µs per (robot-)step (then ``startup_s``)."""

T = TypeVar("T")


def spread(xs: Sequence[float]) -> dict[str, float]:
    """median, min, max and the quartiles of ``xs`` (and their number ``n``)."""
    a = sorted(float(x) for x in xs)
    if len(a) >= 2:
        q1, _, q3 = statistics.quantiles(a, n=4, method="inclusive")
    else:
        q1 = q3 = a[0]
    return {"median": statistics.median(a), "min": a[0], "max": a[-1], "q1": q1, "q3": q3, "n": len(a)}


def per_step_us(s: dict[str, float], steps: int) -> dict[str, float]:
    """A :func:`spread` of wall times [s] as microseconds per control step (``n`` kept)."""
    return {k: (v * 1e6 / steps if k != "n" else v) for k, v in s.items()}


def make_row(name: str, walls: Sequence[float], steps: int, sim_s: float, bare: dict[str, float] | None,
             extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """One row: wall times, µs per step, real-time factor and ratio to ``bare`` (a :func:`spread`)."""
    w = spread(walls)
    rtf = {"median": sim_s / w["median"], "min": sim_s / w["max"], "max": sim_s / w["min"],
           "q1": sim_s / w["q3"], "q3": sim_s / w["q1"]}
    ratio = w["median"] / bare["median"] if bare else 1.0
    return {"name": name, "wall_s": w, "us_per_step": per_step_us(w, steps), "real_time_factor": rtf,
            "ratio_to_bare": ratio, **(extra or {})}


def timed(fn: Callable[[], T]) -> tuple[T, float]:
    """``fn()`` and its wall time [s], after a garbage collection (so none falls inside)."""
    gc.collect()
    t0 = time.perf_counter()
    r = fn()
    return r, time.perf_counter() - t0


def machine_info() -> dict[str, Any]:
    """CPU, platform, versions, date, load average and BLAS thread settings of this machine."""
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load: list[float] | None = list(os.getloadavg())
    except (OSError, AttributeError):
        load = None
    blas = {v: os.environ[v] for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
            if v in os.environ}
    return {"cpu_count": os.cpu_count(), "cpu": cpu, "platform": platform.platform(),
            "python": platform.python_version(), "mujoco": mujoco.__version__, "numpy": np.__version__,
            "pr_sim": __version__, "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "load_average": load, "blas_env": blas}
