"""Where a study's runs run: the local process pool (default) or a Dask cluster. Same runs, same results.

An engine's ``run(tasks, on_result, stop)`` runs the tasks (see
:func:`pr_sim.experiment.study.worker.run_task`), calls ``on_result(row)``
in the calling thread as each one returns, and returns when all are done or
``stop`` says so. Tasks it never reports were not run.

- :class:`LocalPool`: N persistent worker processes forked from a
  ``forkserver`` that imported the simulator once. A worker that dies
  (SIGKILL, out of memory) is reported as that run's ``worker-died`` and
  replaced; the other runs go on. On stop, each busy worker gets SIGINT (its
  closed loop ends the run as ``interrupted`` and returns it), is killed
  after a grace period or on a second signal, and every process is reaped,
  the fork server too.
- :class:`DaskEngine`: an existing scheduler (``tcp://HOST:PORT``) or a
  ``LocalCluster`` of N single-threaded worker processes bound to
  127.0.0.1. A task whose worker dies is retried by Dask on another worker
  up to ``distributed.scheduler.allowed-failures`` times, then reported as
  ``worker-died``. On stop, pending tasks are cancelled and a LocalCluster is
  closed (its workers with it).
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from pr_sim.errors import InputError
from pr_sim.experiment.study.worker import WARM_MODULES, result_row, run_task, serve, warm_dask
from pr_sim.status import Status

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
GRACE_S = 10.0
"""How long busy workers get to end their runs as ``interrupted`` after a stop [s]."""
DASK_HINT = "--engine dask needs Dask: pip install 'pr-sim[cluster]'"

OnResult = Callable[[dict[str, Any]], None]


@dataclass
class Stop:
    """Set by the study's signal handlers: ``signum`` on the first SIGINT/SIGTERM, ``forced`` on the second."""

    signum: int = 0
    forced: bool = False

    def __bool__(self) -> bool:
        return self.signum != 0


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """One BLAS thread in the processes started meanwhile (a variable the user set is left as it is)."""
    added = [v for v in BLAS_THREAD_VARS if v not in os.environ]
    for v in added:
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)


def reap_helpers() -> None:
    """Stop multiprocessing's fork server and resource tracker, if running (they restart on demand).

    Both would exit with this process anyway; stopping them here means no helper outlives a study that a
    longer-lived process (a notebook, a test session) ran. There is no public API for it.
    """
    from multiprocessing import active_children, forkserver, resource_tracker

    if active_children():  # another user's processes (an in-process Dask cluster) still need them
        return
    for helper in (forkserver._forkserver, resource_tracker._resource_tracker):  # noqa: SLF001
        with contextlib.suppress(Exception):
            helper._stop()  # noqa: SLF001


# ---------------------------------------------------------------------------------------------
# The local pool


PREFETCH = 2
"""Tasks handed to a local worker ahead of its results: it starts its next run while the client writes the
last one's files (the client's serial work, hidden)."""


@dataclass
class _Worker:
    proc: Any
    conn: Any
    tasks: list[dict[str, Any]] = field(default_factory=list)
    """Handed to it and not yet returned, in order (the first is the one running)."""
    started: float = field(default_factory=time.monotonic)


def _death(proc: Any) -> str:
    code = proc.exitcode
    if code is not None and code < 0:
        with contextlib.suppress(ValueError):
            return f"worker process died of {signal.Signals(-code).name}"
    return f"worker process died (exit status {code})"


class LocalPool:
    """N worker processes on this machine (default: one per CPU)."""

    name = "local"
    spools = True
    """Workers write a run's files into the study's spool folder (:func:`~pr_sim.experiment.study.execute.run_study`)
    instead of sending their bytes through the pipe (5 MB a 16 s run): the client then only renames them."""

    def __init__(self, workers: int | None = None) -> None:
        n = workers if workers is not None else (os.cpu_count() or 1)
        if n < 1:
            raise InputError(f"--workers must be >= 1, got {n}")
        self.workers = n
        methods = multiprocessing.get_all_start_methods()
        self.ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        self._started = False

    def describe(self) -> str:
        return f"local pool of {self.workers} worker(s)"

    def start(self) -> None:
        """Start the fork server now (it imports the simulator while the parent validates)."""
        if self._started or self.ctx.get_start_method() != "forkserver":
            return
        self._started = True
        with contextlib.suppress(Exception):  # an optimisation only: the first worker starts it anyway
            self.ctx.set_forkserver_preload(["pr_sim.experiment.study.worker", *WARM_MODULES])
            from multiprocessing import forkserver

            old = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                with single_threaded_blas():
                    forkserver.ensure_running()
            finally:
                signal.signal(signal.SIGINT, old)

    def ready(self) -> None:
        pass

    def close(self) -> None:
        """Stop the fork server (the workers are closed by :meth:`run`)."""
        reap_helpers()
        self._started = False

    def _spawn(self) -> _Worker:
        parent, child = self.ctx.Pipe(duplex=True)
        with single_threaded_blas():
            proc = self.ctx.Process(target=serve, args=(child,), daemon=True, name="pr-sim-study-worker")
            proc.start()
        child.close()
        return _Worker(proc, parent)

    def run(self, tasks: list[dict[str, Any]], on_result: OnResult, stop: Stop) -> None:
        self.start()
        queue = list(reversed(tasks))
        pool: list[_Worker] = []
        try:
            self._loop(queue, pool, on_result, stop)
        finally:
            self._close(pool)

    def _loop(self, queue: list[dict[str, Any]], pool: list[_Worker], on_result: OnResult, stop: Stop) -> None:
        from multiprocessing.connection import wait

        n = min(self.workers, len(queue))
        pool.extend(self._spawn() for _ in range(n))
        deadline = None
        while True:
            for _ in range(3 if not stop else 0):  # again for the new workers that replace idle dead ones
                retired = False
                for w in list(pool):
                    while len(w.tasks) < PREFETCH and queue:
                        t = queue.pop()
                        try:
                            w.conn.send(t)
                        except OSError:  # its pipe closed: the worker died (_collect reports its run in flight)
                            queue.append(t)
                            if not w.tasks:  # it died idle: nothing to report, a new worker takes its place
                                self._retire(w, pool, queue, stop)
                                retired = True
                            break
                        w.tasks.append(t)
                if not retired:
                    break
            busy = [w for w in pool if w.tasks]
            if not busy:
                return
            if stop and deadline is None:
                deadline = time.monotonic() + GRACE_S
                for w in busy:
                    with contextlib.suppress(OSError):
                        os.kill(w.proc.pid, signal.SIGINT)  # its loop ends the run as 'interrupted'
            if stop.forced or (deadline is not None and time.monotonic() > deadline):
                for w in busy:
                    w.proc.kill()
            wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=0.2)
            for w in busy:
                self._collect(w, pool, queue, on_result, stop)

    def _collect(self, w: _Worker, pool: list[_Worker], queue: list, on_result: OnResult, stop: Stop) -> None:
        """Hand on a finished worker's result, or report its death and replace it."""
        got = False
        try:
            while w.tasks and w.conn.poll():  # every result already there
                res = w.conn.recv()
                w.tasks = [t for t in w.tasks if t["index"] != res["index"]]
                on_result(res)
                got = True
        except (EOFError, OSError):
            pass
        if got or w.proc.is_alive():
            return
        w.proc.join()
        running, rest = w.tasks[0], w.tasks[1:]
        w.tasks = []
        status = Status.INTERRUPTED if stop else Status.WORKER_DIED
        on_result(result_row(running["index"], status.value, _death(w.proc)))
        queue.extend(reversed(rest))  # handed on but never started: run elsewhere (or reported not run)
        self._retire(w, pool, queue, stop)

    def _retire(self, w: _Worker, pool: list[_Worker], queue: list, stop: Stop) -> None:
        """A worker gone (its run, if any, already reported): joined, closed, and replaced while runs are left."""
        w.proc.join(1.0)
        if w.proc.is_alive():
            w.proc.kill()
            w.proc.join()
        with contextlib.suppress(OSError):
            w.conn.close()
        pool.remove(w)
        if queue and not stop:
            pool.append(self._spawn())

    def _close(self, pool: list[_Worker]) -> None:
        """Every worker told to stop, then joined (killed if it does not go), and the fork server stopped."""
        for w in pool:
            with contextlib.suppress(OSError, ValueError):
                w.conn.send(None)
        t_end = time.monotonic() + 2.0
        for w in pool:
            w.proc.join(max(0.0, t_end - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join()
            with contextlib.suppress(OSError):
                w.conn.close()
        pool.clear()
        reap_helpers()
        self._started = False


# ---------------------------------------------------------------------------------------------
# Dask


def _dask() -> Any:
    try:
        import distributed
    except ImportError:
        raise InputError(DASK_HINT) from None
    return distributed


def parse_cluster(text: str) -> int:
    """``local:N`` -> N."""
    kind, _, n = text.partition(":")
    if kind != "local" or not n.isdigit() or int(n) < 1:
        raise InputError(f"--cluster expects local:N (N >= 1 workers on this machine, bound to 127.0.0.1), "
                         f"got '{text}'")
    return int(n)


class DaskEngine:
    """A Dask cluster: the scheduler at ``scheduler``, or a LocalCluster of ``local_workers`` on 127.0.0.1."""

    name = "dask"

    def __init__(self, scheduler: str | None = None, local_workers: int | None = None) -> None:
        _dask()  # refused before anything runs if Dask is missing
        if (scheduler is None) == (local_workers is None):
            raise InputError("--engine dask needs --scheduler tcp://HOST:PORT or --cluster local:N")
        if scheduler is not None and "://" not in scheduler:
            raise InputError(f"--scheduler expects an address such as tcp://HOST:PORT, got '{scheduler}'")
        self.scheduler, self.local_workers = scheduler, local_workers
        self.workers = local_workers or 0
        self.spools = local_workers is not None
        """A LocalCluster's workers share this machine's file system: they spool a run's files like the local
        pool's; a remote cluster's workers return the bytes (no shared file system needed)."""

    def describe(self) -> str:
        if self.scheduler:
            return f"Dask cluster at {self.scheduler} ({self.workers} worker(s))"
        return f"Dask LocalCluster of {self.local_workers} worker(s) on 127.0.0.1"

    def start(self) -> None:
        """Connect (or start the LocalCluster) and warm the workers in a thread, while the client validates."""
        import threading

        self._client: Any = None
        self._cluster: Any = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._connect, name="pr-sim-dask-connect", daemon=True)
        self._thread.start()

    def _connect(self) -> None:
        import logging

        import dask

        distributed = _dask()
        try:
            if self.local_workers is not None:
                with dask.config.set({"distributed.worker.profile.enabled": False}):
                    self._cluster = distributed.LocalCluster(
                        n_workers=self.local_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=None, silence_logs=logging.ERROR,
                        env={v: "1" for v in BLAS_THREAD_VARS if v not in os.environ})
                self._client = distributed.Client(self._cluster)
            else:
                try:
                    self._client = distributed.Client(self.scheduler, timeout="10s")
                except (OSError, TimeoutError) as exc:
                    raise InputError(f"cannot reach the Dask scheduler at {self.scheduler}: {exc}") from None
            self.workers = len(self._client.scheduler_info().get("workers", {})) or self.workers
            self._client.run(warm_dask)  # every worker imports the simulator once, before its first run
        except BaseException as exc:  # handed to the main thread by ready()
            self._error = exc

    def ready(self) -> None:
        """Wait for the connection; raise what it raised (an unreachable scheduler: InputError)."""
        if getattr(self, "_thread", None) is None:
            self.start()
        self._thread.join()
        if self._error is not None:
            raise self._error

    def close(self) -> None:
        """Close the client, and the LocalCluster with its workers."""
        if getattr(self, "_thread", None) is None:
            return
        self._thread.join()
        with contextlib.suppress(Exception):
            if self._client is not None:
                self._client.close()
        with contextlib.suppress(Exception):
            if self._cluster is not None:
                self._cluster.close()
        if self._cluster is not None:
            reap_helpers()
        self._client = self._cluster = self._thread = None

    def run(self, tasks: list[dict[str, Any]], on_result: OnResult, stop: Stop) -> None:
        distributed = _dask()
        self.ready()
        client = self._client
        futures = {client.submit(run_task, t, key=f"pr-sim-run-{t['fingerprint'][:12]}-{t['index']}",
                                 pure=False): t for t in tasks}
        pending = set(futures)
        while pending and not stop:
            try:
                done, pending = distributed.wait(list(pending), timeout=0.3, return_when="FIRST_COMPLETED")
            except (TimeoutError, distributed.TimeoutError):
                continue
            pending = set(pending)
            for fut in done:
                on_result(self._row(fut, futures[fut]))
        if pending:
            client.cancel(list(pending), force=True)

    @staticmethod
    def _row(fut: Any, task: dict[str, Any]) -> dict[str, Any]:
        if fut.status == "finished":
            return fut.result()
        exc = fut.exception()
        status = Status.WORKER_DIED if type(exc).__name__ == "KilledWorker" else Status.ERROR
        return result_row(task["index"], status.value, f"{type(exc).__name__}: {exc}")


def batch_engine(threads: int | None = None) -> Any:
    """Batch mode: the runs' compiled loops on ``threads`` threads of this process (:mod:`.batch`)."""
    from pr_sim.experiment.study.batch import BatchEngine

    return BatchEngine(threads)
