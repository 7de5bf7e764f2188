"""Batch mode: many robots of one study stepped together in this process, on threads, by the compiled loop.

Each run is built here (one nominal design for all, as in a pool worker) and
its closed loop runs through the compiled kernel (:mod:`pr_sim.sim.compiled`),
which releases the GIL (numba ``nogil``) for the steps between two Python
instants: ``threads`` robots then advance at once, each in its own MjData,
with no process start-up, no pickling and no copy of the model per worker.
What a run computes is exactly what it computes alone (the same code: the
pool worker's :func:`~pr_sim.experiment.study.worker.run_task`), so results
are identical per seed to single runs (tests/test_batch.py). Runs the
compiled path does not support still run (the Python loop, holding the GIL).

:class:`BatchEngine` has the study engines' interface
(:mod:`pr_sim.experiment.study.engines`): ``pr-sim study --engine batch``.
:func:`shares_model` tells whether a study's runs share one plant (the
condition under which a study picks batch mode on its own:
:func:`preferred_engine`).
"""
from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import Any

from pr_sim.errors import InputError

PLANT_FREE = frozenset({
    "seed", "duration", "engine", "controller", "roll_controller", "follower", "preview", "preview_horizon",
    "wip_feedforward", "noise", "accel_noise", "gyro_noise", "attitude_noise", "accel_bias", "accel_bias_sigma",
    "gyro_bias_sigma", "imu_bandwidth", "encoder_counts", "Kp", "Kd", "k", "J_nominal", "omega_ob", "zeta_ob",
    "omega_a", "omega_b", "zeta_b", "omega_r", "zeta_r", "lift_guard_rate", "roll_angle_omega_c",
    "steady_start", "window_start", "window_end", "transient_start", "transient_end", "v_ref", "omega_ref",
    "v_ramp_start", "v_ramp_end", "omega_ramp_start", "omega_ramp_end", "pose_stride",
})
"""Parameters that change the controller, the sensors, the references or the metrics, not the plant's model."""


def shares_model(tasks: Sequence[dict[str, Any]]) -> bool:
    """True if the runs differ only in :data:`PLANT_FREE` parameters (one model, many robots)."""
    keys = {k for t in tasks for k in t.get("overrides", {})}
    return len({t.get("scenario") if isinstance(t.get("scenario"), str) else id(t.get("scenario"))
                for t in tasks}) <= 1 and keys <= PLANT_FREE


class BatchEngine:
    """The study's runs on ``threads`` threads of this process (default: the number of CPUs)."""

    name = "batch"

    def __init__(self, threads: int | None = None, slots: int | None = None) -> None:
        from pr_sim.sim.compiled.many import SLOTS

        n = threads if threads is not None else (os.cpu_count() or 1)
        if n < 1:
            raise InputError(f"--workers must be >= 1, got {n}")
        self.workers = n
        self.slots = slots or SLOTS

    def describe(self) -> str:
        return (f"batch of robots on {self.workers} thread(s) (compiled loop, one call per segment for up to "
                f"{self.slots} robots per thread)")

    def start(self) -> None:
        """Import the simulator (and register the built-in blocks) before any thread builds a run."""
        from pr_sim.controllers import registry
        from pr_sim.experiment.study.worker import warm

        warm()
        registry.names()  # the registry loads the built-ins lazily, which is not thread-safe
        load_kernel()
        from pr_sim.sim.compiled import capi

        capi.layout()  # probed once here: the probe misreads while other threads step MuJoCo (then cached)

    def ready(self) -> None:
        pass

    def close(self) -> None:
        pass

    def run(self, tasks: list[dict[str, Any]], on_result: Callable[[dict[str, Any]], None], stop: Any,
            on_start: Callable[[dict[str, Any]], None] | None = None) -> None:
        """Run every task (until ``stop``), calling ``on_result`` in this thread as each one returns
        (and ``on_start`` as each one is handed to a thread)."""
        from pr_sim.experiment import nominal
        from pr_sim.experiment.study.worker import run_task

        from pr_sim.sim.compiled.many import Gang

        was = nominal.CACHE  # the worker's nominal-model cache, on for this study only (this is the caller's process)
        try:
            self.start()
            queue = list(reversed(tasks))
            pending: set[Future] = set()
            in_flight = self.workers * self.slots  # every slot of the gang busy, and one run being built per thread
            with Gang(self.workers, self.slots) as gang, \
                    ThreadPoolExecutor(in_flight + self.workers, thread_name_prefix="pr-sim-batch") as pool:
                while queue or pending:
                    while queue and len(pending) < in_flight + self.workers and not stop:
                        task = queue.pop()
                        if on_start is not None:
                            on_start(task)
                        pending.add(pool.submit(run_task, task))
                    if stop:
                        gang.interrupt()  # the robots stepping end as 'interrupted' at their next segment
                    if not pending:
                        return
                    done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                    for f in done:
                        on_result(f.result())
        finally:
            nominal.CACHE = was
            if not was:
                nominal.clear()


def load_kernel() -> None:
    """Load the compiled kernel in this process (from numba's cache; compiled on the very first use), so that
    ``engine = auto`` runs take it whatever their length."""
    from pr_sim.experiment.runner import prepare
    from pr_sim.sim.compiled import kernel_loaded

    if not kernel_loaded():
        prepare("stand-still", {"duration": 0.002, "engine": "compiled"}, from_text=False)[2].run()


def preferred_engine(tasks: Sequence[dict[str, Any]], workers: int | None = None) -> BatchEngine | None:
    """Batch mode for runs that share a model (None: keep the pool); ``PR_SIM_BATCH=0`` turns it off."""
    if os.environ.get("PR_SIM_BATCH", "1") == "0" or len(tasks) < 2 or not shares_model(tasks):
        return None
    return BatchEngine(workers)


def run_robots(sims: Sequence[Any], threads: int, method: str = "gang") -> float:
    """Run built simulations' loops (``Simulation.run``) on ``threads`` threads; the wall time [s].

    What the bench's batch rows time: the closed loops alone, many robots at once. ``method``: ``gang`` (one
    compiled call per segment for up to :data:`~pr_sim.sim.compiled.many.SLOTS` robots per thread,
    :mod:`pr_sim.sim.compiled.many`) or ``threads`` (each robot's own kernel calls, on ``threads`` threads).
    """
    if method == "gang":
        from pr_sim.sim.compiled.many import Gang, _entry

        _entry()
        for sim in sims:
            sim._loop()  # started (and its engine chosen) before the clock starts, as for the other method
        ts = [threading.Thread(target=sim.run, name="pr-sim-robot") for sim in sims]
        t0 = time.perf_counter()
        with Gang(threads):
            for t in ts:
                t.start()
            for t in ts:
                t.join()
        return time.perf_counter() - t0
    lock = threading.Lock()
    queue = list(sims)

    def worker() -> None:
        while True:
            with lock:
                if not queue:
                    return
                sim = queue.pop()
            sim.run()

    ts = [threading.Thread(target=worker, name="pr-sim-batch") for _ in range(max(1, threads))]
    t0 = time.perf_counter()
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    return time.perf_counter() - t0
