"""Where the closed loop's time goes: a per-block attribution profile, and a cProfile table.

:func:`profile_loop` times an ordinary :meth:`Simulation.run` with
:class:`~pr_sim.bench.instrument.Timers` wrappers around each Python block
(sensors, the controller and its Fig. 4 blocks, the actuator limits) and
around *every* C function of the ``mujoco`` module, wherever pr_sim can reach
it by name (so whatever MuJoCo calls the loop makes, and however it spells
them, are timed). The MuJoCo wrappers are installed before the simulation is
built, so functions bound at construction are timed too. The wrappers' own
cost is calibrated and subtracted; what is left of the loop is its
bookkeeping.
"""
from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pr_sim.bench.instrument import Node, Patches, Timers, mujoco_functions, patch_functions

if TYPE_CHECKING:
    from pr_sim.experiment.assembly import Simulation
    from pr_sim.sim.loop import RunResult

PHYSICS = "physics: "
"""Label prefix of the MuJoCo calls."""
SENSORS = "sensors (SensorSuite.sample)"
CONTROLLER = "controller (whole update)"
LIMITS = "actuator limits (wheel_torque)"
GLUE = "  Fig. 4 glue (probe, attributes)"
BOOKKEEPING = "loop bookkeeping (record arrays, refs, checks, events)"
LOOP_TOTAL = "loop total (Simulation.run)"
PHYSICS_TOTAL = "= physics (MuJoCo calls)"
PYTHON_TOTAL = "= Python (sensors, controller, limits, bookkeeping)"
TRACE = "truth.trace_columns (after the run)"
METRICS = "metrics.compute (after the run)"

Part = tuple[str, float, float | None]
"""(label, µs per control step, calls per control step or None)."""


def calibrate(n: int = 200_000) -> tuple[float, float]:
    """(inside, outside) cost of one timing wrapper [ns]: inside its measured interval, and the rest."""
    f = math.fabs
    timers = Timers()
    w = timers.wrap(f, "calibration")
    best_plain = best_wrapped = best_inside = math.inf
    for _ in range(3):
        t0 = time.perf_counter_ns()
        for _ in range(n):
            f(1.0)
        best_plain = min(best_plain, (time.perf_counter_ns() - t0) / n)
        timers.reset()
        t0 = time.perf_counter_ns()
        for _ in range(n):
            w(1.0)
        best_wrapped = min(best_wrapped, (time.perf_counter_ns() - t0) / n)
        best_inside = min(best_inside, timers.root.kids["calibration"].ns / n)
    inside = max(0.0, best_inside - best_plain)
    outside = max(0.0, best_wrapped - best_plain - inside)
    return inside, outside


def python_blocks(sim: Simulation) -> list[tuple[object, str, str]]:
    """(owner, attribute, label) of the Python blocks of the loop that the profile times."""
    import pr_sim.sim.sensors as sensors_mod
    from pr_sim.sim.actuators import ActuatorLimits

    ctl = sim.controller
    ctl_cls = type(ctl)
    out: list[tuple[object, str, str]] = []
    suite = getattr(sensors_mod, "SensorSuite", None)
    if suite is not None and "sample" in vars(suite):
        out.append((suite, "sample", SENSORS))
    if "update" in vars(ctl_cls):
        out.append((ctl_cls, "update", CONTROLLER))
    roles = {getattr(ctl, "reference", None): "R (eq. 2)", getattr(ctl, "wip", None): "C_WIP",
             getattr(ctl, "yaw", None): "C_omega", getattr(ctl, "mixer", None): "Q mixer (eq. 1)",
             getattr(ctl, "roll", None): "C_roll"}
    seen: set[type] = set()
    for blk in getattr(ctl, "blocks", ()):  # the blocks of a diagram (Fig. 4), each one's update
        cls = type(blk)
        if cls not in seen and "update" in vars(cls):
            seen.add(cls)
            out.append((cls, "update", f"{roles.get(blk, 'block')} ({cls.__name__}.update)"))
    if "wheel_torque" in vars(ActuatorLimits):
        out.append((ActuatorLimits, "wheel_torque", LIMITS))
    return out


def instrumented_run(scenario: str, overrides: dict[str, Any],
                     timers: Timers) -> tuple[Simulation, dict[str, Any], RunResult, int]:
    """Build and run one closed loop with every MuJoCo function and Python block timed by ``timers``.

    Returns (sim, params, result, wall time of the run [ns]); ``timers`` then holds the run's calls only.
    """
    from pr_sim.experiment.runner import prepare

    with Patches() as p:
        patch_functions(p, mujoco_functions().values(), lambda f: timers.wrap(f, PHYSICS + f.__name__))
        _, params, sim = prepare(scenario, overrides)
        for owner, attr, label in python_blocks(sim):
            p.set(owner, attr, timers.wrap(vars(owner)[attr], label))
        timers.reset()
        gc.collect()
        t0 = time.perf_counter_ns()
        res = sim.run()
        total_ns = time.perf_counter_ns() - t0
    return sim, params, res, total_ns


class _Attribution:
    """The call tree of one run, each node's time less the wrappers' cost [ns]."""

    def __init__(self, timers: Timers, inside: float, outside: float) -> None:
        self.order = timers.order
        self.inside, self.full = inside, inside + outside

    def own(self, node: Node) -> float:
        """``node``'s time without its wrappers: ``inside`` per own call, the full cost per nested call."""
        return max(0.0, node.ns - node.calls * self.inside - node.nested * self.full)

    def children(self, node: Node) -> list[tuple[str, Node]]:
        """The called kids of ``node``: Python blocks in the order they were wrapped, then MuJoCo calls,
        costliest first."""
        kids = [(label, k) for label, k in node.kids.items() if k.calls]
        return sorted(kids, key=lambda lk: (1, -self.own(lk[1])) if lk[0].startswith(PHYSICS)
                      else (0, self.order[lk[0]]))

    def parts(self, node: Node, steps: int, depth: int = 0) -> list[Part]:
        """Rows of the call tree below ``node``, depth-first, each Python block's own rest after its kids."""
        out: list[Part] = []
        indent = "  " * depth
        for label, kid in self.children(node):
            out.append((indent + label, self.own(kid) / steps / 1e3, kid.calls / steps))
            out += self.parts(kid, steps, depth + 1)
            if kid.kids and not label.startswith(PHYSICS):
                rest = self.own(kid) - sum(self.own(k) for k in kid.kids.values())
                name = GLUE if label == CONTROLLER else f"{indent}  rest of {label}"
                out.append((name, max(0.0, rest) / steps / 1e3, None))
        return out

    def physics(self, node: Node) -> float:
        """Time of the MuJoCo calls below ``node`` (outermost ones only)."""
        return sum(self.own(k) if label.startswith(PHYSICS) else self.physics(k) for label, k in node.kids.items())


def attribute(timers: Timers, total_ns: int, steps: int, inside: float, outside: float) -> list[Part]:
    """The parts of one run [µs per control step], the wrappers' cost subtracted.

    Each call path loses ``inside`` per own call and the full cost of every timed
    call nested in it; the loop total loses the full cost of every timed call.
    """
    a = _Attribution(timers, inside, outside)
    loop_ns = total_ns - timers.calls * a.full
    top = sum(a.own(k) for k in timers.root.kids.values())
    physics = a.physics(timers.root)
    us = lambda ns: ns / steps / 1e3  # noqa: E731
    return a.parts(timers.root, steps) + [
        (BOOKKEEPING, max(0.0, us(loop_ns - top)), None), (LOOP_TOTAL, us(loop_ns), None),
        (PHYSICS_TOTAL, us(physics), None), (PYTHON_TOTAL, us(loop_ns - physics), None)]


def _after_run(sim: Simulation, params: dict[str, Any], res: RunResult, steps: int) -> list[Part]:
    """Time of the trace and the metrics of ``res`` [µs per control step]."""
    from pr_sim.experiment.metrics import compute
    from pr_sim.sim.truth import trace_columns

    t0 = time.perf_counter_ns()
    cols = trace_columns(res, sim.handles, sim.facts.cg_height, sim.facts.imu_height, sim.robot.g)
    t_trace = time.perf_counter_ns() - t0
    t0 = time.perf_counter_ns()
    compute(cols, params, res.status, sim.facts.tread, sim.robot.g, sim.facts.roll_stop)
    t_metrics = time.perf_counter_ns() - t0
    return [(TRACE, t_trace / steps / 1e3, None), (METRICS, t_metrics / steps / 1e3, None)]


def profile_loop(scenario: str, overrides: dict[str, Any], repeat: int) -> dict[str, Any]:
    """Where the closed loop's time goes: µs per control step of each part (the run of median total)."""
    from pr_sim.experiment.runner import prepare

    inside, outside = calibrate()
    runs: list[list[Part]] = []
    steps = 1
    for _ in range(repeat):
        timers = Timers()
        sim, params, res, total_ns = instrumented_run(scenario, overrides, timers)
        steps = max(1, res.n)
        runs.append(attribute(timers, total_ns, steps, inside, outside)
                    + _after_run(sim, params, res, steps))
    # Parts of one run add up; medians of parts over runs would not: report the run of median total.
    totals = [next(us for label, us, _ in parts if label == LOOP_TOTAL) for parts in runs]
    chosen = runs[sorted(range(len(runs)), key=totals.__getitem__)[len(runs) // 2]]
    table = [{"part": label, "us_per_step": us, "calls_per_step": cps} for label, us, cps in chosen]
    _, _, sim = prepare(scenario, overrides)
    return {"parts": table, "bookkeeping_estimate": record_cost(sim),
            "wrapper_cost_ns": {"inside": inside, "outside": outside}, "runs": repeat,
            "steps": steps, "loop_total_us_per_step_all_runs": totals}


def record_cost(sim: Simulation, n: int = 20_000) -> dict[str, float]:
    """Micro-benchmark [µs per step] of the loop's per-step array traffic, on arrays of the run's shapes.

    An estimate of what part of the bookkeeping the preallocated record and the control writes take
    (the loop does the same assignments; see :func:`pr_sim.sim.loop.simulate`).
    """
    from pr_sim.sim.sensors import MEAS_FIELDS

    m, d = sim.model, sim.data
    Q, V, S = np.zeros((n, m.nq)), np.zeros((n, m.nv)), np.zeros((n, m.nsensordata))
    U, MEAS, P = np.zeros((n, 3)), np.zeros((n, len(MEAS_FIELDS))), np.zeros((n, 4))
    qpos, qvel, sd, ctrl = d.qpos, d.qvel, d.sensordata, d.ctrl
    meas = [0.1] * len(MEAS_FIELDS)
    probe = np.zeros(4)
    pc = time.perf_counter_ns

    def best(fn: Callable[[], None]) -> float:
        b = math.inf
        for _ in range(3):
            t0 = pc()
            fn()
            b = min(b, (pc() - t0) / n / 1e3)
        return b

    def state() -> None:
        for k in range(n):
            Q[k] = qpos
            V[k] = qvel
            S[k] = sd

    def rest() -> None:
        for k in range(n):
            U[k] = (0.1, 0.2, 0.3)
            MEAS[k] = meas
            P[k] = probe

    def writes() -> None:
        for k in range(n):
            ctrl[0] = 0.1
            ctrl[1] = 0.2
            ctrl[2] = 0.3

    def empty() -> None:
        for k in range(n):
            pass

    base = best(empty)
    return {"record qpos, qvel, sensordata rows": max(0.0, best(state) - base),
            "record tau, measurements, probe rows": max(0.0, best(rest) - base),
            "three d.ctrl element writes": max(0.0, best(writes) - base)}


def cprofile_loop(scenario: str, overrides: dict[str, Any], top: int = 15) -> list[dict[str, Any]]:
    """cProfile of one :meth:`Simulation.run`: the functions with the most own time (profiler cost included)."""
    import cProfile
    import pstats

    from pr_sim.experiment.runner import prepare

    _, _, sim = prepare(scenario, overrides)
    pr = cProfile.Profile()
    pr.enable()
    res = sim.run()
    pr.disable()
    steps = max(1, res.n)
    st = pstats.Stats(pr)
    rows = []
    for (file, line, func), (cc, nc, tt, ct, _callers) in st.stats.items():  # type: ignore[attr-defined]
        where = func if file == "~" else f"{Path(file).name}:{line}({func})"
        rows.append({"function": where, "calls_per_step": nc / steps, "own_us_per_step": tt / steps * 1e6,
                     "cum_us_per_step": ct / steps * 1e6})
    rows.sort(key=lambda r: -r["own_us_per_step"])
    return rows[:top]
