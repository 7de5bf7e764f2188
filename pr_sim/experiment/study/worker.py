"""One run of a study, in whichever process runs it (a local pool worker or a Dask worker).

:func:`run_task` never raises: it returns the run's status, metrics and
checks, plus the bytes of ``trace.parquet`` and ``metrics.json`` (and of
``recording.rrd`` on request), so the client writes every file and no shared
filesystem is needed. :func:`serve` is the local pool's worker loop: it
receives tasks over a pipe until told to stop or the pipe closes, so a
worker imports the simulator once and runs many runs.
"""
from __future__ import annotations

import hashlib
import math
import os
import signal
import tempfile
import time
from pathlib import Path
from typing import Any

from pr_sim.status import Status

WARM_MODULES = ("pr_sim.experiment.runner", "pr_sim.experiment.assembly", "pr_sim.experiment.nominal", "pr_sim.controllers.builtin",
                "pr_sim.io.trace", "pr_sim.io.atomic", "pyarrow.parquet", "scipy.linalg")
"""What a worker imports once, before its first run."""


def warm() -> int:
    """Import the simulator's modules (once per process); the process id."""
    import importlib

    for name in WARM_MODULES:
        importlib.import_module(name)
    importlib.import_module("pr_sim.experiment.nominal").CACHE = True  # one nominal model and design per worker
    return os.getpid()


def warm_dask(dask_worker: Any = None) -> int:
    """:func:`warm` on a Dask worker, whose statistical profiler is stopped first.

    The profiler samples every thread's stack each 10 ms, taking the GIL: it made the closed loop (pure
    Python) about 2x slower. ``client.run`` passes the worker as ``dask_worker``.
    """
    if dask_worker is not None:
        for name in ("profile", "profile-cycle"):
            pc = getattr(dask_worker, "periodic_callbacks", {}).get(name)
            if pc is not None:
                pc.stop()
    return warm()


def result_row(index: int, status: str, reason: str = "") -> dict[str, Any]:
    """A result with no run behind it (an error before the loop, a dead worker, a run never started)."""
    return {"index": index, "status": str(status), "passed": False, "reason": reason, "metrics": {}, "checks": [],
            "files": {}, "wall_s": math.nan, "pid": os.getpid()}


def parquet_bytes(run: Any) -> bytes:
    """``trace.parquet`` of a run, as the bytes :func:`pr_sim.experiment.outputs.write` puts in the file."""
    import pyarrow as pa

    from pr_sim.experiment.outputs import trace_metadata
    from pr_sim.io.trace import parquet_writer

    sink = pa.BufferOutputStream()
    parquet_writer(run.trace, trace_metadata(run))(sink)
    return sink.getvalue().to_pybytes()


def _recording_bytes(run: Any) -> bytes:
    from pr_sim.experiment.record import record_runs

    with tempfile.TemporaryDirectory(prefix="pr-sim-study-") as d:
        p = Path(d) / "recording.rrd"
        record_runs([run], p)
        return p.read_bytes()


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Run one study run; its result (see the module's docstring)."""
    t0 = time.perf_counter()
    row = result_row(task["index"], "error")
    try:
        if task.get("cwd") and os.path.isdir(task["cwd"]):
            os.chdir(task["cwd"])  # relative paths (a user's controller file) as the client sees them
        from pr_sim.experiment.runner import finish, prepare
        from pr_sim.io.atomic import json_text

        sc, params, sim = prepare(task["scenario"], task["overrides"])
        if _SIGNALLED:  # the study is stopping: do not start the loop
            raise KeyboardInterrupt
        run = finish(sc, dict(task["overrides"]), params, sim)
        trace = parquet_bytes(run)
        run.extra["trace_sha256"] = hashlib.sha256(trace).hexdigest()
        run.extra["study"] = {"index": task["index"], "name": task["name"], "fingerprint": task["fingerprint"]}
        files = {"trace.parquet": trace}
        if task.get("recording"):
            files["recording.rrd"] = _recording_bytes(run)
        files["metrics.json"] = json_text(run.to_record()).encode()
        if task.get("spool"):  # a local pool: the files go to disk here, the client only renames them
            spooled = {}
            for name, data in files.items():
                spooled[name] = path = os.path.join(task["spool"], f"{task['index']}.{name}")
                Path(path).write_bytes(data)
            row["spooled"], files = spooled, {}
        failed = [f"{r['metric']} {r['op']} {r['limit']}" for r in run.checks if not r["pass"]]
        reason = run.result.reason or ("bound failed: " + "; ".join(failed) if failed else "")
        row.update(status=str(run.metrics["status"]), passed=run.passed, reason=reason, metrics=run.metrics,
                   checks=run.checks, files=files)
    except KeyboardInterrupt:
        row.update(status=Status.INTERRUPTED.value, reason="interrupted before its loop")
    except Exception as exc:  # the run's own failure: reported as its row, the other runs go on
        from pr_sim.errors import one_line

        row.update(status=Status.ERROR.value, reason=one_line(f"{type(exc).__name__}: {exc}"))
    row["wall_s"] = time.perf_counter() - t0
    from pr_sim.experiment import nominal

    row["nominal_compiles"] = nominal.COMPILES  # of this process so far (one per worker with the cache on)
    return row


_SIGNALLED = False
"""In a local pool worker: SIGINT arrived outside the closed loop (the study is stopping)."""


def _note_signal(signum: int, frame: object) -> None:
    global _SIGNALLED
    _SIGNALLED = True


def serve(conn: Any) -> None:
    """A local pool worker: ``conn.recv()`` a task, ``conn.send()`` its result, until ``None`` or EOF.

    Tasks may arrive ahead of the results (the pool hands on two at a time); once a run was interrupted
    the later ones are answered ``not-run`` without running.

    Inside the closed loop SIGINT and SIGTERM end the run as ``interrupted`` (the loop's own handler).
    Outside it SIGINT is noted (a run being built then does not start its loop) and SIGTERM ignored:
    the parent decides when the study stops, and kills a worker with SIGKILL.
    """
    signal.signal(signal.SIGINT, _note_signal)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    warm()
    stopping = False  # SIGINT came: the study is stopping; tasks handed on ahead are answered 'not-run'
    while True:
        t_wait = time.perf_counter()
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        t_wait = time.perf_counter() - t_wait  # idle, waiting for the client (0 when a task was handed ahead)
        if task is None:
            return
        stopping = stopping or _SIGNALLED  # a SIGINT between two tasks stops too (the flag is never reset)
        if stopping:
            res = result_row(task["index"], Status.NOT_RUN.value, "the study stopped before it started")
        else:
            res = run_task(task)
            stopping = _SIGNALLED or res["status"] == Status.INTERRUPTED.value
        res["wait_s"] = t_wait
        try:
            conn.send(res)
        except (BrokenPipeError, OSError):
            return
