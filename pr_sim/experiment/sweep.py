"""Parameter sweeps: the Cartesian product of parameter values, run in parallel processes.

``pr-sim sweep SCENARIO --set KEY=V1,V2 --set KEY2=W1,W2`` runs every
combination once, each in a worker process of a
:class:`concurrent.futures.ProcessPoolExecutor`, and writes each run into
its own folder ``DIR/KEY=V,KEY2=W/`` (``metrics.json``, ``trace.parquet``
and, with ``recording=True``, ``recording.rrd``) plus ``DIR/summary.csv``,
one row per run in the order of the product.

Every combination is validated with :func:`pr_sim.experiment.runner.prepare` in the
parent before any run starts, so a bad value is refused (exit 2) with
nothing written. A run is a pure function of its parameters and seed, so
the results do not depend on the number of workers or on which worker ran
what; a run of the sweep is bit for bit the run ``pr-sim run SCENARIO
--set KEY=V --set KEY2=W`` gives.

Workers are started with the ``forkserver`` method where it exists (the
server imports the simulator once, in parallel with the parent's own
validation, and forks each worker from it), else ``spawn``; the worker
function is a top-level function of this module taking only picklable
arguments, so the module is safe under every start method. Each worker's
BLAS is limited to one thread (``OPENBLAS_NUM_THREADS`` and friends, unless
already set): N workers times several BLAS threads each would oversubscribe
the cores (and multithreaded BLAS is slower for the small matrices here
anyway).

Ctrl-C: runs in their closed loop end as ``interrupted`` (and are written, as
`pr-sim run` does), queued runs are not started (``not-run`` in the
summary), ``summary.csv`` is still written, and :class:`KeyboardInterrupt`
propagates (exit 130).
"""
from __future__ import annotations

import contextlib
import csv
import io
import itertools
import math
import multiprocessing
import os
import shutil
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from pr_sim.errors import InputError
from pr_sim.status import Status

SUMMARY_METRICS = ("max_abs_roll", "steady_roll", "steady_roll_balance", "steady_a_y_true", "steady_v",
                   "steady_omega", "min_fz")
"""Metrics copied into ``summary.csv`` and the printed table."""

SUMMARY_FILE = "summary.csv"

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

PRELOAD = ("pr_sim.experiment.sweep", "pr_sim.experiment.runner", "pr_sim.io.atomic", "pr_sim.controllers.fig4",
           "pr_sim.controllers.roll_lateral_accel", "pyarrow.parquet")
"""Modules the forkserver imports once, so that forked workers start warm."""


# ---------------------------------------------------------------------------------------------
# The combinations


def parse_axes(items: Sequence[str]) -> list[tuple[str, list[str]]]:
    """``["KEY=V1,V2", ...]`` -> ``[(KEY, [V1, V2]), ...]`` in the order given (values stay text)."""
    axes: list[tuple[str, list[str]]] = []
    for item in items:
        if "=" not in item:
            raise InputError(f"--set expects KEY=V1,V2,..., got '{item}'")
        key, text = (s.strip() for s in item.split("=", 1))
        if not key:
            raise InputError(f"--set expects KEY=V1,V2,..., got '{item}'")
        if any(k == key for k, _ in axes):
            raise InputError(f"--set {key} is given twice; list all its values in one --set {key}=V1,V2,...")
        values = [v.strip() for v in text.split(",")]
        if any(not v for v in values):
            raise InputError(f"--set {key}: empty value in '{text}'")
        for v in values:
            if values.count(v) > 1:
                raise InputError(f"--set {key}: value '{v}' is listed twice")
        axes.append((key, values))
    if not axes:
        raise InputError("a sweep needs at least one --set KEY=V1,V2,...")
    return axes


def combinations(axes: Sequence[tuple[str, Sequence[str]]]) -> list[dict[str, str]]:
    """The Cartesian product, the first axis varying slowest."""
    keys = [k for k, _ in axes]
    return [dict(zip(keys, vals)) for vals in itertools.product(*(v for _, v in axes))]


def folder_name(combo: dict[str, str]) -> str:
    """``KEY=V,KEY2=W`` (a path separator inside a value becomes ``_``)."""
    def safe(v: str) -> str:
        for sep in {"/", "\\", os.sep}:
            v = v.replace(sep, "_")
        return v

    return ",".join(f"{k}={safe(v)}" for k, v in combo.items())


# ---------------------------------------------------------------------------------------------
# One run, in a worker process


@contextlib.contextmanager
def _single_threaded_blas() -> Iterator[None]:
    """One BLAS thread for the processes started meanwhile (and this one, if numpy is not imported yet).

    A variable the user has set is left as it is; the others are removed again afterwards.
    """
    added = [v for v in BLAS_THREAD_VARS if v not in os.environ]
    for v in added:
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)


_STOP: Any = None
"""In a worker: the parent's event that says "start no more runs" (set on Ctrl-C)."""


def _worker_init(stop: Any) -> None:
    """A worker ignores Ctrl-C, except in the closed loop, which ends the run as ``interrupted`` itself.

    The parent handles Ctrl-C: it sets ``stop``, so queued runs are not started, and waits for the rest.
    """
    global _STOP
    _STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _row(index: int, status: str, reason: str = "") -> dict[str, Any]:
    return {"index": index, "status": status, "passed": False, "reason": reason, "metrics": {}, "t_end": math.nan,
            "wall_s": math.nan}


def run_one(task: dict[str, Any]) -> dict[str, Any]:
    """Run and write one combination; return its summary (never raises: a failure is a row)."""
    if _STOP is not None and _STOP.is_set():
        return _row(task["index"], Status.NOT_RUN, "interrupted before it started")
    t0 = time.perf_counter()
    row = _row(task["index"], "error")
    try:
        os.chdir(task["cwd"])  # relative paths (a user's controller file) as the parent sees them
        from pr_sim.experiment.outputs import write
        from pr_sim.experiment.runner import execute

        run = execute(task["scenario"], task["overrides"])
        row.update(status=run.metrics["status"], passed=run.passed, reason=run.result.reason,
                   metrics={k: run.metrics.get(k, math.nan) for k in SUMMARY_METRICS},
                   t_end=run.metrics["t_end"])
        failed = [f"{r['metric']} {r['op']} {r['limit']}" for r in run.checks if not r["pass"]]
        if failed and not row["reason"]:
            row["reason"] = "bound failed: " + "; ".join(failed)
        try:
            write(run, Path(task["folder"]), overwrite=task["overwrite"], recording=task["recording"])
        except KeyboardInterrupt:
            pass  # runner.write holds a signal until the outputs are complete, then raises it
    except KeyboardInterrupt:
        row.update(status=Status.INTERRUPTED.value, passed=False, reason="interrupted")
    except Exception as exc:  # reported as a failed row; the other runs go on
        row.update(status="error", passed=False, reason=f"{type(exc).__name__}: {exc}")
    row["wall_s"] = time.perf_counter() - t0
    return row


# ---------------------------------------------------------------------------------------------
# Progress on stderr


class Progress:
    """A plain-text progress bar: redrawn in place on a terminal, one line per finished run otherwise."""

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 28) -> None:
        self.total, self.width = total, width
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.done = 0
        self.failed = 0

    def start(self, workers: int) -> None:
        msg = f"sweep: {self.total} run(s) on {workers} worker(s)"
        if self.tty:
            self._draw("")
        else:
            print(msg, file=self.stream, flush=True)

    def _line(self, label: str) -> str:
        el = time.perf_counter() - self.t0
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        eta = el / self.done * (self.total - self.done) if self.done else math.nan
        eta_s = f"{eta:5.1f} s left" if math.isfinite(eta) else "  ... s left"
        fails = f", {self.failed} failed" if self.failed else ""
        return (f"[{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total}{fails} "
                f"{el:6.1f} s, {eta_s}  {label}")

    def _draw(self, label: str) -> None:
        cols = max(20, shutil.get_terminal_size((100, 24)).columns - 1)
        self.stream.write("\r" + self._line(label)[:cols].ljust(cols))
        self.stream.flush()

    def update(self, label: str, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if self.tty:
            self._draw(label)
            if self.done == self.total:
                self.stream.write("\n")
                self.stream.flush()
        else:
            print(self._line(label), file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty and self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


# ---------------------------------------------------------------------------------------------
# The sweep


@dataclass
class SweepResult:
    keys: list[str]
    combos: list[dict[str, str]]
    rows: list[dict[str, Any]]
    """One per combination, in product order (see :func:`run_one`)."""
    workers: int
    wall_s: float
    """Wall time of the whole sweep (validation, runs, summary) [s]."""
    run_wall_s: float
    """Wall time from the first run submitted to the last finished [s]."""
    validate_s: float
    """Wall time of validating every combination with prepare() [s]."""
    startup_s: float
    """Wall time before the first run was submitted (imports, validation, folders) [s]."""
    out: Path

    @property
    def passed(self) -> bool:
        return all(r["passed"] for r in self.rows)


def _context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Processes started meanwhile inherit an ignored SIGINT (no traceback from a Ctrl-C during their imports)."""
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _start_forkserver(ctx: multiprocessing.context.BaseContext) -> None:
    """Start the fork server now, so its imports overlap the parent's validation."""
    if ctx.get_start_method() != "forkserver":
        return
    try:
        ctx.set_forkserver_preload(list(PRELOAD))
        from multiprocessing import forkserver

        with _sigint_ignored():
            forkserver.ensure_running()
    except Exception:  # an optimisation only: the pool starts it anyway
        pass


def _fmt_csv(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)  # shortest text that reads back bit for bit; 'nan' for NaN
    return str(v)


def summary_csv(keys: Sequence[str], combos: Sequence[dict[str, str]], rows: Sequence[dict[str, Any]]) -> str:
    """``summary.csv``: the swept values, status, passed, the main metrics, the reason of a failure."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*keys, "status", "passed", *SUMMARY_METRICS, "reason"])
    for combo, r in zip(combos, rows):
        w.writerow([*(combo[k] for k in keys), r["status"], _fmt_csv(bool(r["passed"])),
                    *(_fmt_csv(r["metrics"].get(m)) for m in SUMMARY_METRICS), r["reason"]])
    return buf.getvalue()


def summary_table(keys: Sequence[str], combos: Sequence[dict[str, str]], rows: Sequence[dict[str, Any]]) -> str:
    """The summary as an aligned text table."""
    def f(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return "" if v is None else str(v)

    head = [*keys, "status", "passed", *SUMMARY_METRICS]
    body = [[*(c[k] for k in keys), r["status"], "yes" if r["passed"] else "NO",
             *(f(r["metrics"].get(m)) for m in SUMMARY_METRICS)] for c, r in zip(combos, rows)]
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    nkeys = len(keys) + 2
    lines = ["  ".join(h.ljust(w) if i < nkeys else h.rjust(w) for i, (h, w) in enumerate(zip(head, widths)))]
    for b in body:
        lines.append("  ".join(c.ljust(w) if i < nkeys else c.rjust(w) for i, (c, w) in enumerate(zip(b, widths))))
    return "\n".join(lines)


def run_sweep(scenario: str, axes: Sequence[tuple[str, Sequence[str]]], out: Path, *,
              fixed: dict[str, str] | None = None, workers: int | None = None, overwrite: bool = False,
              recording: bool = False, progress: TextIO | None = None) -> SweepResult:
    """Validate every combination, then run them all in ``workers`` processes and write the outputs.

    ``axes``: ``[(KEY, [text values])]``; ``fixed``: overrides applied to every run (e.g. the seed).
    Raises :class:`InputError` (before anything runs or is written) on any bad input.

    Workers are new processes: a script calling this must guard its top level with
    ``if __name__ == "__main__":`` (the usual :mod:`multiprocessing` idiom).
    """
    t_start = time.perf_counter()
    fixed = dict(fixed or {})
    combos = combinations(axes)
    keys = [k for k, _ in axes]
    clash = sorted(set(keys) & set(fixed))
    if clash:
        raise InputError(f"'{clash[0]}' is both swept and fixed; give it once")
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    workers = min(workers, len(combos))
    names = [folder_name(c) for c in combos]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputError(f"two combinations map to the same folder '{dup}'")

    with _single_threaded_blas():
        return _run_sweep(scenario, keys, combos, names, Path(out), fixed, workers, overwrite, recording, progress,
                          t_start)


def _claim_folders(out: Path, folders: list[Path], overwrite: bool) -> None:
    """Refuse folders that hold an earlier sweep or run (unless ``overwrite``), then create them."""
    from pr_sim.io.atomic import OUTPUT_FILES, prepare_dir

    if not overwrite:
        if (out / SUMMARY_FILE).exists():
            raise InputError(f"output folder {out} already holds a sweep ({SUMMARY_FILE}); "
                             "use --overwrite to replace it or choose another --out")
        for f in folders:
            existing = [x for x in OUTPUT_FILES if (f / x).exists()]
            if existing:
                raise InputError(f"output folder {f} already holds a run ({', '.join(existing)}); "
                                 "use --overwrite to replace it or choose another --out")
    prepare_dir(out, True)
    for f in folders:
        prepare_dir(f, overwrite)


def _run_sweep(scenario: str, keys: list[str], combos: list[dict[str, str]], names: list[str], out: Path,
               fixed: dict[str, str], workers: int, overwrite: bool, recording: bool, progress: TextIO | None,
               t_start: float) -> SweepResult:
    ctx = _context()
    _start_forkserver(ctx)

    from pr_sim.experiment.runner import prepare
    from pr_sim.io.atomic import atomic_write
    from pr_sim.experiment.scenario import Scenario, load

    # 1. every input problem before anything runs or is written
    sc: Scenario = load(scenario)
    t_val = time.perf_counter()
    for name, combo in zip(names, combos):
        try:
            prepare(sc, {**fixed, **combo})
        except InputError as exc:
            raise InputError(f"{name}: {exc}") from None
    validate_s = time.perf_counter() - t_val
    out = out.absolute()
    folders = [out / n for n in names]
    _claim_folders(out, folders, overwrite)

    # 2. the runs
    cwd = os.getcwd()
    tasks = [{"index": i, "scenario": sc, "overrides": {**fixed, **c}, "folder": str(f), "overwrite": overwrite,
              "recording": recording, "cwd": cwd} for i, (c, f) in enumerate(zip(combos, folders))]
    rows: list[dict[str, Any] | None] = [None] * len(tasks)
    bar = Progress(len(tasks), progress)
    bar.start(workers)
    t_run = time.perf_counter()
    interrupted = False
    stop = ctx.Event()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(stop,)) as pool:
        with _sigint_ignored():  # the workers start here (spawn) and inherit it until _worker_init
            futs: dict[Future, int] = {pool.submit(run_one, t): t["index"] for t in tasks}
        try:
            for fut in as_completed(futs):
                i = futs[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # a worker died (BrokenProcessPool) or could not unpickle
                    row = _row(i, "error", f"{type(exc).__name__}: {exc}")
                rows[i] = row
                verdict = "" if row["passed"] else (" (a bound failed)" if row["status"] == Status.OK else " FAILED")
                bar.update(f"{names[i]}: {row['status']}{verdict}", row["passed"])
        except KeyboardInterrupt:
            interrupted = True
            stop.set()
            for fut in futs:
                fut.cancel()
            pool.shutdown(wait=True, cancel_futures=True)
            for fut, i in futs.items():
                if rows[i] is None and fut.done() and not fut.cancelled():
                    exc = fut.exception()
                    rows[i] = fut.result() if exc is None else _row(i, "error", f"{type(exc).__name__}: {exc}")
    bar.close()
    run_wall = time.perf_counter() - t_run
    done = [r if r is not None else _row(i, Status.NOT_RUN, "interrupted before it started") for i, r in enumerate(rows)]
    for f, r in zip(folders, done):
        if r["status"] == Status.NOT_RUN:
            with contextlib.suppress(OSError):
                f.rmdir()  # only if empty: a run never started leaves no folder behind

    # 3. the summary
    text = summary_csv(keys, combos, done)
    atomic_write(out / SUMMARY_FILE, lambda p: p.write_text(text, encoding="utf-8"))
    if interrupted:
        raise KeyboardInterrupt
    return SweepResult(keys, combos, done, workers, time.perf_counter() - t_start, run_wall, validate_s,
                       t_run - t_start, out)
