"""Batch mode with the pool's isolation: the batch runs in a worker process; a death is pinned on its run.

:class:`IsolatedBatch` (the engine ``pr-sim study`` and ``pr-sim sweep``
pick by default when the runs share a model and every run's controller
compiles, :func:`choose`; ``--engine batch`` forces it) starts one worker
process from the local pool's fork server and runs the study's robots in it
on threads (:class:`~pr_sim.experiment.study.batch.BatchEngine`: one
compiled call per segment for several robots). The worker says when it
hands a run to a thread and sends each result; it writes the runs' files
into the study's spool, as a pool worker does.

If the worker dies (SIGKILL, out of memory, a crash in C), the runs it had
started and not returned are run again **one by one** in isolated pool
workers (:class:`~pr_sim.experiment.study.engines.LocalPool`): the run that
kills its process again is reported as that run's ``worker-died``, the
others give their results (the same, bit for bit: runs are deterministic).
The runs it had not started go to a new batch worker.

Signals, as the local pool: on stop the worker gets SIGINT (its robots end
as ``interrupted`` at their next segment, a run being built does not start
its loop, runs not handed to a thread are not run), is killed after
:data:`~pr_sim.experiment.study.engines.GRACE_S` or on a second signal, and
every process is reaped.
"""
from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from pr_sim.errors import InputError
from pr_sim.experiment.study.engines import GRACE_S, LocalPool, Stop, _death, single_threaded_blas
from pr_sim.experiment.study.worker import result_row
from pr_sim.status import Status

OnResult = Callable[[dict[str, Any]], None]


class _ChildStop:
    """The batch worker's stop flag (SIGINT)."""

    hit = False

    def __bool__(self) -> bool:
        return self.hit


def serve_batch(conn: Any, threads: int, slots: int | None) -> None:
    """The batch worker: receive the task list, run it, send ``("start", index)``, ``("result", row)``, ``("end",)``."""
    from pr_sim.experiment.study import worker
    from pr_sim.experiment.study.batch import BatchEngine

    stop = _ChildStop()

    def on_signal(signum: int, frame: object) -> None:
        stop.hit = True
        worker._SIGNALLED = True  # a run being built does not start its loop  # noqa: SLF001

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    engine = BatchEngine(threads, slots)
    engine.start()  # numba and the kernels, while the parent sends the tasks
    try:
        tasks = conn.recv()
    except (EOFError, OSError):
        return
    if not tasks:
        return
    lock = threading.Lock()

    def send(msg: tuple) -> None:
        with lock, contextlib.suppress(BrokenPipeError, OSError):
            conn.send(msg)

    engine.run(tasks, lambda row: send(("result", row)), stop, on_start=lambda t: send(("start", t["index"])))
    send(("end",))


class IsolatedBatch:
    """Batch mode in one worker process on ``threads`` threads (default: the CPUs); see the module's doc."""

    name = "batch"
    spools = True

    def __init__(self, threads: int | None = None, slots: int | None = None, reason: str = "") -> None:
        n = threads if threads is not None else (os.cpu_count() or 1)
        if n < 1:
            raise InputError(f"--workers must be >= 1, got {n}")
        self.workers, self.slots = n, slots
        self.reason = reason
        """Why this engine runs (the study's note: chosen by default, or forced)."""
        self.pool = LocalPool(n)
        self.rerun = 0
        """Runs re-run alone in pool workers after a batch worker died."""
        self._child: tuple[Any, Any] | None = None

    def describe(self) -> str:
        from pr_sim.sim.compiled.many import SLOTS

        why = f"; {self.reason}" if self.reason else ""
        return (f"batch of robots on {self.workers} thread(s) of a worker process (compiled loop, one call per "
                f"segment for up to {self.slots or SLOTS} robots per thread{why})")

    def start(self) -> None:
        """The fork server, and the first batch worker (it loads numba and the kernel while the parent validates)."""
        self.pool.start()
        if self._child is None:
            self._child = self._spawn()

    def ready(self) -> None:
        pass

    def close(self) -> None:
        if self._child is not None:
            self._end(*self._child)
            self._child = None
        self.pool.close()

    def _spawn(self) -> tuple[Any, Any]:
        ctx = self.pool.ctx
        parent, child = ctx.Pipe(duplex=True)
        with single_threaded_blas():
            proc = ctx.Process(target=serve_batch, args=(child, self.workers, self.slots), daemon=True,
                               name="pr-sim-study-batch")
            proc.start()
        child.close()
        return proc, parent

    @staticmethod
    def _end(proc: Any, conn: Any) -> None:
        with contextlib.suppress(OSError, ValueError):
            conn.send(None)
        proc.join(2.0)
        if proc.is_alive():
            proc.kill()
            proc.join()
        with contextlib.suppress(OSError):
            conn.close()

    def run(self, tasks: list[dict[str, Any]], on_result: OnResult, stop: Stop) -> None:
        queue = list(tasks)
        while queue and not stop:
            child, self._child = self._child or self._spawn(), None
            rest, in_flight = self._batch(child, queue, on_result, stop)
            if in_flight and not stop:  # its worker died: each of these again, alone, in an isolated worker
                self.rerun += len(in_flight)
                LocalPool(min(self.workers, len(in_flight))).run(in_flight, on_result, stop)
            queue = rest

    def _batch(self, child: tuple[Any, Any], tasks: list[dict[str, Any]], on_result: OnResult, stop: Stop
               ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """Run ``tasks`` in the batch worker ``child``; ([], []) when it ended, else (not started, in flight)."""
        from multiprocessing.connection import wait

        proc, conn = child
        by_index = {t["index"]: t for t in tasks}
        started: dict[int, dict[str, Any]] = {}
        left = dict(by_index)
        try:
            conn.send(tasks)
        except OSError:
            pass
        deadline = None
        ended = ok = False
        try:
            while not ended:
                if stop and deadline is None:
                    deadline = time.monotonic() + GRACE_S
                    with contextlib.suppress(OSError):
                        os.kill(proc.pid, signal.SIGINT)  # its robots end as 'interrupted'
                if stop.forced or (deadline is not None and time.monotonic() > deadline):
                    proc.kill()
                wait([conn, proc.sentinel], timeout=0.2)
                ended = self._drain(conn, by_index, started, left, on_result)
                if ended is None or (not ended and not proc.is_alive() and not conn.poll()):
                    ended = False
                    break  # its pipe closed or it is gone, with every message read
            ok = True
        finally:
            if ended or not ok:  # done, or an error here: the worker is told to go (killed if it stays)
                self._end(proc, conn)
        if ended:
            return [], []
        proc.join()
        with contextlib.suppress(OSError):
            conn.close()
        in_flight = [started[i] for i in sorted(started)]
        if stop:  # killed while stopping: its runs were interrupted; the others not run
            for t in in_flight:
                on_result(result_row(t["index"], Status.INTERRUPTED.value, _death(proc)))
            return [], []
        rest = [t for i, t in left.items() if i not in started]
        return rest, in_flight

    @staticmethod
    def _drain(conn: Any, by_index: dict[int, dict[str, Any]], started: dict[int, dict[str, Any]],
               left: dict[int, dict[str, Any]], on_result: OnResult) -> bool | None:
        """Hand on every message waiting; True once the worker said it ended, None if its pipe closed."""
        try:
            while conn.poll():
                msg = conn.recv()
                if msg[0] == "start":
                    started[msg[1]] = by_index[msg[1]]
                elif msg[0] == "result":
                    row = msg[1]
                    started.pop(row["index"], None)
                    left.pop(row["index"], None)
                    on_result(row)
                else:
                    return True
        except (EOFError, OSError):
            return None
        return False


def why_not_batch(sc: Any, tasks: Sequence[dict[str, Any]]) -> str:
    """Why the study's runs should not run in batch mode ('' if they share a model and every run compiles).

    One run per distinct model and controller (the runs share a model: they differ only in
    :data:`~pr_sim.experiment.study.batch.PLANT_FREE` parameters) is built and checked without numba.
    """
    from pr_sim.experiment.study.batch import shares_model

    if os.environ.get("PR_SIM_BATCH", "1") == "0":
        return "PR_SIM_BATCH=0"
    if len(tasks) < 2:
        return "a single run"
    if not shares_model(tasks):
        return "the runs do not share a model"
    try:
        import importlib.util

        if importlib.util.find_spec("numba") is None:
            return "numba is not installed"
    except (ImportError, ValueError):
        return "numba is not available"
    from pr_sim.experiment.params import resolve
    from pr_sim.experiment.runner import prepare
    from pr_sim.experiment.study.plan import structural_key

    seen: set[tuple] = set()
    for t in tasks:
        key = structural_key(resolve(sc.params, t["overrides"], from_text=True))
        if key in seen:
            continue
        seen.add(key)
        why = _why_python(prepare(sc, t["overrides"])[2])
        if why:
            return f"{t['name']}: {why}"
    return ""


def _why_python(sim: Any) -> str:
    """Why this built run would take the Python loop ('' if its controller and sensors compile)."""
    from pr_sim.sim.compiled import _unsupported
    from pr_sim.sim.compiled.structure import precheck

    loop = sim._loop()  # started: the controller reset (as the run would)
    why = _unsupported(loop) or precheck(loop.controller)
    if not why and getattr(getattr(loop.controller, "wip", None), "_plan", None) is not None:
        why = "C_WIP's reference feed-forward has no compiled twin"
    return why


class AutoEngine:
    """The default engine: the local pool until :meth:`decide` picks batch mode for runs that share a model.

    It stands for the engine it chose (``describe``, ``workers``, ``spools``, ``run``, ``close``); ``note``
    says why (study.json's ``session.engine_choice``).
    """

    name = "auto"

    def __init__(self, workers: int | None = None) -> None:
        self.pool = LocalPool(workers)
        self.chosen: Any = self.pool
        self.note = "local pool: not decided yet"
        self._wanted = workers
        self._decided = False

    @property
    def workers(self) -> int:
        return int(self.chosen.workers)

    @property
    def spools(self) -> bool:
        return bool(getattr(self.chosen, "spools", False))

    def describe(self) -> str:
        if self._decided:
            return self.chosen.describe()
        return f"{self.pool.describe()} or a batch of robots (decided once the runs are validated)"

    def start(self) -> None:
        self.pool.start()

    def ready(self) -> None:
        self.chosen.ready()

    def decide(self, sc: Any, tasks: Sequence[dict[str, Any]]) -> None:
        """Batch mode if the runs share a model and every run's controller compiles, else the local pool."""
        self._decided = True
        why = why_not_batch(sc, tasks)
        if why:
            self.note = f"local pool: {why}"
            return
        b = IsolatedBatch(self._wanted, reason="chosen as the runs share a model and compile; --engine local "
                                               "for the process pool")
        b.pool = self.pool
        b.start()
        self.chosen, self.note = b, "batch: the runs share a model and every run's controller compiles"

    def run(self, tasks: list[dict[str, Any]], on_result: OnResult, stop: Stop) -> None:
        self.chosen.run(tasks, on_result, stop)

    def close(self) -> None:
        self.chosen.close()
        if self.chosen is not self.pool:
            self.pool.close()
