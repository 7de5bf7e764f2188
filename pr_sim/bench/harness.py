"""Benchmark of the closed loop against the physics limit (``pr-sim bench``).

Three rows, measured in one process on one scenario (flat-turn by default),
each on a fresh :class:`~pr_sim.experiment.assembly.Simulation` from
:func:`pr_sim.experiment.runner.prepare` per repetition:

* **bare physics**: ``mujoco.mj_step`` on the same compiled model from the
  same initial state, for the same number of control steps times physics
  substeps, no Python controller. The controls are the ones the closed loop
  applied (captured in an untimed warm-up run), replayed open loop, so the
  physics sees the same trajectory and contacts (checked: the replay ends in
  the closed loop's final state). This is the limit.
* **closed loop**: :meth:`Simulation.run` (sensors, controllers, loop
  bookkeeping, physics) plus :func:`pr_sim.sim.truth.trace_columns` plus
  :func:`pr_sim.experiment.metrics.compute` (:func:`pr_sim.experiment.runner.finish`), no output.
* **closed loop + recording**: the same plus the Rerun recording
  (:func:`pr_sim.experiment.record.record_runs`) into a temporary folder.

Each row: microseconds per control step, real-time factor (simulated s per
wall s) and ratio to bare physics; the median over the repetitions with the
min-max and interquartile spread. Separately: start-up (fresh ``python -c
"import ..."`` subprocesses, and :func:`~pr_sim.experiment.runner.prepare` split into
its parts) and, with ``profile=True``, where the closed loop's time goes,
measured by timing wrappers installed around each block of an ordinary run
(sensors, the Fig. 4 blocks, actuator limits, each MuJoCo call), with the
wrappers' own cost calibrated and subtracted.
"""
from __future__ import annotations

import datetime as _dt
import gc
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from pr_sim import __version__

ROWS = ("bare physics", "closed loop", "closed loop + recording")

PHYSICS_CALLS = ("mj_step1", "mj_step2", "mj_step", "mj_fwdActuation", "mj_fwdAcceleration", "mj_fwdConstraint",
                 "mj_sensorAcc", "mj_forward")

ACC_STAGE_CALLS = ("mj_fwdActuation", "mj_fwdAcceleration", "mj_fwdConstraint", "mj_sensorAcc")

GLUE = "  Fig. 4 glue (probe, attributes)"
BOOKKEEPING = "loop bookkeeping (record arrays, refs, checks, events)"
LOOP_TOTAL = "loop total (Simulation.run)"
PHYSICS_TOTAL = "= physics (MuJoCo calls)"
PYTHON_TOTAL = "= Python (sensors, controller, limits, bookkeeping)"


STARTUP_COMMANDS = (
    ("python interpreter", "pass"),
    ("import pr_sim.cli.main + parser()", "import pr_sim.cli.main as c; c.parser()"),
    ("imports for a run (pr_sim.experiment.runner, pr_sim.experiment.assembly, pr_sim.controllers)",
     "import pr_sim.experiment.runner, pr_sim.experiment.assembly, pr_sim.controllers.fig4, pr_sim.controllers.roll_lateral_accel"),
    ("imports for the recording (pr_sim.io.recording, rerun)", "import pr_sim.io.recording"),
)


# ---------------------------------------------------------------------------------------------
# Statistics


def spread(xs: Sequence[float]) -> dict[str, float]:
    """median, min, max and the quartiles of ``xs``."""
    a = sorted(float(x) for x in xs)
    if len(a) >= 2:
        q1, _, q3 = statistics.quantiles(a, n=4, method="inclusive")
    else:
        q1 = q3 = a[0]
    return {"median": statistics.median(a), "min": a[0], "max": a[-1], "q1": q1, "q3": q3, "n": len(a)}


def _row(name: str, walls: Sequence[float], steps: int, sim_s: float, bare: dict[str, float] | None,
         extra: dict[str, Any] | None = None) -> dict[str, Any]:
    w = spread(walls)
    us = {k: (v * 1e6 / steps if k != "n" else v) for k, v in w.items()}
    rtf = {"median": sim_s / w["median"], "min": sim_s / w["max"], "max": sim_s / w["min"],
           "q1": sim_s / w["q3"], "q3": sim_s / w["q1"]}
    ratio = w["median"] / bare["median"] if bare else 1.0
    return {"name": name, "wall_s": w, "us_per_step": us, "real_time_factor": rtf, "ratio_to_bare": ratio,
            **(extra or {})}


# ---------------------------------------------------------------------------------------------
# Patching helpers (timing wrappers, control capture)


class _Acc:
    __slots__ = ("ns", "calls")

    def __init__(self) -> None:
        self.ns = 0
        self.calls = 0


def _timed(fn: Callable, acc: _Acc) -> Callable:
    pc = time.perf_counter_ns

    def wrapper(*args: Any, **kw: Any) -> Any:
        t0 = pc()
        r = fn(*args, **kw)
        acc.ns += pc() - t0
        acc.calls += 1
        return r

    wrapper.__wrapped__ = fn  # type: ignore[attr-defined]
    return wrapper


class _Patches:
    """Set attributes on modules/classes and put the originals back on exit."""

    def __init__(self) -> None:
        self._saved: list[tuple[object, str, object]] = []

    def set(self, owner: object, name: str, value: object) -> None:
        self._saved.append((owner, name, owner.__dict__[name] if name in vars(owner) else _MISSING))
        setattr(owner, name, value)

    def restore(self) -> None:
        for owner, name, old in reversed(self._saved):
            if old is _MISSING:
                delattr(owner, name)
            else:
                setattr(owner, name, old)
        self._saved.clear()

    def __enter__(self) -> _Patches:
        return self

    def __exit__(self, *exc: object) -> None:
        self.restore()


_MISSING = object()


def _loop_modules() -> list[object]:
    """The mujoco module and the loop module (in case it binds MuJoCo's functions at import)."""
    import pr_sim.sim.loop as loop

    return [mujoco, loop]


def _physics_substeps(sim: Any) -> int:
    return max(1, round(sim.config.control_dt / sim.model.opt.timestep))


def capture_controls(sim: Any, finish: Callable[[], Any]) -> tuple[Any, np.ndarray | None]:
    """Run ``finish()`` (the closed loop on ``sim``) recording ``d.ctrl`` at each ``mj_step2``."""
    ctrls: list[np.ndarray] = []
    with _Patches() as p:
        for mod in _loop_modules():
            f = getattr(mod, "mj_step2", None)
            if f is None or (mod is not mujoco and f is not mujoco.mj_step2):
                continue

            def cap(m: Any, d: Any, _f: Callable = f) -> None:
                ctrls.append(d.ctrl.copy())
                _f(m, d)

            p.set(mod, "mj_step2", cap)
        run = finish()
    n = run.result.n
    if len(ctrls) == n:
        return run, np.array(ctrls).reshape(n, -1)
    return run, None


def controls_from_torques(sim: Any, tau: np.ndarray) -> np.ndarray:
    """Fallback: the controls from the recorded torques (may differ from the loop's in the last bit)."""
    h, lim = sim.handles, sim.limits
    c = np.zeros((len(tau), sim.model.nu))
    c[:, h.act_wheel_left] = tau[:, 0] / lim.wheel_gear
    c[:, h.act_wheel_right] = tau[:, 1] / lim.wheel_gear
    c[:, h.act_roll] = tau[:, 2] / lim.roll_gear
    return c


def bare_physics(sim: Any, controls: np.ndarray) -> float:
    """Wall time of ``mj_step`` x (rows of ``controls`` x substeps) from ``sim``'s initial state."""
    m, d = sim.model, sim.data
    ctrl = d.ctrl
    step = mujoco.mj_step
    n_sub = _physics_substeps(sim)
    gc.collect()
    t0 = time.perf_counter()
    if n_sub == 1:
        for u in controls:
            ctrl[:] = u
            step(m, d)
    else:
        for u in controls:
            ctrl[:] = u
            step(m, d, n_sub)
    return time.perf_counter() - t0


def rollout_physics(sim: Any, controls: np.ndarray) -> float | None:
    """The same physics in one call of ``mujoco.rollout`` (no Python per step), or None if unavailable."""
    try:
        from mujoco import rollout
    except ImportError:
        return None
    m, d = sim.model, sim.data
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    ctl = np.repeat(controls, _physics_substeps(sim), axis=0)[None]
    try:
        gc.collect()
        t0 = time.perf_counter()
        rollout.rollout(m, d, state, ctl)
        return time.perf_counter() - t0
    except Exception:
        return None


# ---------------------------------------------------------------------------------------------
# Start-up


def _subprocess_env() -> dict[str, str]:
    return dict(os.environ)


def startup_imports(repeat: int) -> list[dict[str, Any]]:
    """Wall time of fresh ``python -c CODE`` subprocesses (interpreter start included)."""
    env = _subprocess_env()
    rows = []
    for label, code in STARTUP_COMMANDS:
        walls = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
            walls.append(time.perf_counter() - t0)
            if r.returncode != 0:
                raise RuntimeError(f"start-up probe {code!r} failed: {r.stderr.strip().splitlines()[-1:]}")
        rows.append({"name": label, "code": code, "wall_s": spread(walls)})
    return rows


def prepare_parts(scenario: str, overrides: dict[str, Any], repeat: int) -> dict[str, Any]:
    """Median time of the parts of a (warm) :func:`pr_sim.experiment.runner.prepare`, and of the controller's reset."""
    import pr_sim.experiment.assembly as build
    import pr_sim.experiment.runner as runner

    parts = {  # label -> (module, attribute)
        "scenario file + parameters": [(runner, "load"), (runner, "resolve")],
        "MJCF parse (load_spec)": [(build, "load_spec")],
        "compile (nominal + plant)": [(build, "compile_spec")],
        "model facts, robot info": [(build, "model_facts"), (build, "robot_info")],
        "C_WIP/C_omega LQR design": [(build, "design_wheel_gains")],
        "controller construction": [(build, "make_controller")],
    }
    samples: dict[str, list[float]] = {k: [] for k in parts}
    samples["other (terrain, MjData, references, events)"] = []
    samples["total prepare()"] = []
    samples["controller reset (C_roll discretisation, at loop start)"] = []
    for _ in range(repeat):
        accs = {k: _Acc() for k in parts}
        with _Patches() as p:
            for label, targets in parts.items():
                for mod, attr in targets:
                    if hasattr(mod, attr):
                        p.set(mod, attr, _timed(getattr(mod, attr), accs[label]))
            gc.collect()
            t0 = time.perf_counter_ns()
            _, _, sim = runner.prepare(scenario, overrides)
            total = time.perf_counter_ns() - t0
        for k, a in accs.items():
            samples[k].append(a.ns * 1e-9)
        samples["other (terrain, MjData, references, events)"].append(
            max(0.0, total * 1e-9 - sum(a.ns for a in accs.values()) * 1e-9))
        samples["total prepare()"].append(total * 1e-9)
        t0 = time.perf_counter()
        sim.controller.reset(sim.robot)
        samples["controller reset (C_roll discretisation, at loop start)"].append(time.perf_counter() - t0)
    return {k: spread(v) for k, v in samples.items()}


# ---------------------------------------------------------------------------------------------
# Profile


def _calibrate(n: int = 200_000) -> tuple[float, float]:
    """(inside, outside) cost of one timing wrapper [ns]: inside its measured interval, and the rest."""
    f = math.fabs
    acc = _Acc()
    w = _timed(f, acc)
    best_plain = best_wrapped = math.inf
    best_inside = math.inf
    for _ in range(3):
        t0 = time.perf_counter_ns()
        for _ in range(n):
            f(1.0)
        best_plain = min(best_plain, (time.perf_counter_ns() - t0) / n)
        acc.ns = acc.calls = 0
        t0 = time.perf_counter_ns()
        for _ in range(n):
            w(1.0)
        best_wrapped = min(best_wrapped, (time.perf_counter_ns() - t0) / n)
        best_inside = min(best_inside, acc.ns / n)
    inside = max(0.0, best_inside - best_plain)
    outside = max(0.0, best_wrapped - best_plain - inside)
    return inside, outside


def profile_loop(scenario: str, overrides: dict[str, Any], repeat: int) -> dict[str, Any]:
    """Where the closed loop's time goes: µs per control step of each part (median over ``repeat`` runs)."""
    import pr_sim.sim.sensors as sensors_mod
    from pr_sim.sim.actuators import ActuatorLimits
    from pr_sim.experiment.metrics import compute
    from pr_sim.experiment.runner import prepare
    from pr_sim.sim.truth import trace_columns

    inside, outside = _calibrate()
    per_run: list[dict[str, float]] = []
    calls_per_step: dict[str, float] = {}
    steps = 1
    for _ in range(repeat):
        sc, params, sim = prepare(scenario, overrides)
        ctl = sim.controller
        parts: dict[str, _Acc] = {}
        parent: dict[str, str | None] = {}

        def acc(name: str, par: str | None = None) -> _Acc:
            parent[name] = par
            return parts.setdefault(name, _Acc())

        with _Patches() as p:
            suite = getattr(sensors_mod, "SensorSuite", None)
            if suite is not None and "sample" in vars(suite):
                p.set(suite, "sample", _timed(vars(suite)["sample"], acc("sensors (SensorSuite.sample)")))
            ctl_cls = type(ctl)
            if "update" in vars(ctl_cls):
                p.set(ctl_cls, "update", _timed(vars(ctl_cls)["update"], acc("controller (whole update)")))
            blocks = (("wip", "C_WIP"), ("yaw", "C_omega"), ("roll", "C_roll"))
            for attr, label in blocks:
                blk = getattr(ctl, attr, None)
                if blk is not None and "update" in vars(type(blk)):
                    p.set(type(blk), "update", _timed(vars(type(blk))["update"],
                                                      acc(f"  {label} ({type(blk).__name__}.update)",
                                                          "controller (whole update)")))
            cmod = sys.modules.get(ctl_cls.__module__)
            for fname, label in (("roll_reference", "  R (roll_reference, eq. 2)"), ("mix", "  Q mixer (eq. 1)")):
                if cmod is not None and callable(getattr(cmod, fname, None)):
                    p.set(cmod, fname, _timed(getattr(cmod, fname), acc(label, "controller (whole update)")))
            if "wheel_torque" in vars(ActuatorLimits):
                p.set(ActuatorLimits, "wheel_torque",
                      _timed(vars(ActuatorLimits)["wheel_torque"], acc("actuator limits (wheel_torque)")))
            import pr_sim.sim.loop as loop_mod

            stage = getattr(loop_mod, "_acc_stage", None)
            stage_name = "physics: acceleration stage at the sample instant (loop._acc_stage)"
            if callable(stage):
                p.set(loop_mod, "_acc_stage", _timed(stage, acc(stage_name)))
            for name in PHYSICS_CALLS:
                orig = getattr(mujoco, name)
                par = stage_name if callable(stage) and name in ACC_STAGE_CALLS else None
                w = _timed(orig, acc(f"{'  ' if par else ''}physics: {name}", par))
                for mod in _loop_modules():
                    if mod is mujoco or getattr(mod, name, None) is orig:
                        p.set(mod, name, w)
            gc.collect()
            t0 = time.perf_counter_ns()
            res = sim.run()
            total_ns = time.perf_counter_ns() - t0
        steps = max(1, res.n)
        t0 = time.perf_counter_ns()
        cols = trace_columns(res, sim.handles, sim.facts.cg_height, sim.facts.imu_height, sim.robot.g)
        t_trace = time.perf_counter_ns() - t0
        t0 = time.perf_counter_ns()
        compute(cols, params, res.status, sim.facts.tread, sim.facts.roll_stop)
        t_metrics = time.perf_counter_ns() - t0

        # Subtract the wrappers' own cost: each part loses `inside` per own call and the full cost of
        # the wrappers nested in it; the loop total loses the full cost of every wrapper.
        full = inside + outside
        corr: dict[str, float] = {}
        for name, a in parts.items():
            nested = sum(parts[c].calls for c, par in parent.items() if par == name)
            corr[name] = max(0.0, a.ns - a.calls * inside - nested * full)
        all_calls = sum(a.calls for a in parts.values())
        loop_ns = total_ns - all_calls * full
        top = [n for n, par in parent.items() if par is None and parts[n].calls]
        row: dict[str, float] = {}
        for n in top:
            row[n] = corr[n] / steps / 1e3
            kids = [c for c, par in parent.items() if par == n and parts[c].calls]
            for c in kids:
                row[c] = corr[c] / steps / 1e3
            if kids and not n.startswith("physics"):
                row[GLUE] = max(0.0, row[n] - sum(row[c] for c in kids))
        row[BOOKKEEPING] = max(0.0, (loop_ns - sum(corr[n] for n in top)) / steps / 1e3)
        row[LOOP_TOTAL] = loop_ns / steps / 1e3
        row[PHYSICS_TOTAL] = sum(v for n, v in row.items() if n.startswith("physics"))
        row[PYTHON_TOTAL] = row[LOOP_TOTAL] - row[PHYSICS_TOTAL]
        row["truth.trace_columns (after the run)"] = t_trace / steps / 1e3
        row["metrics.compute (after the run)"] = t_metrics / steps / 1e3
        per_run.append(row)
        calls_per_step = {n: parts[n].calls / steps for n in parts if parts[n].calls}

    # Parts of one run add up; medians of parts over runs would not: report the run of median total.
    order = sorted(range(len(per_run)), key=lambda i: per_run[i][LOOP_TOTAL])
    chosen = per_run[order[len(order) // 2]]
    table = [{"part": n, "us_per_step": v, "calls_per_step": calls_per_step.get(n)} for n, v in chosen.items()]
    _, _, sim = prepare(scenario, overrides)
    return {"parts": table, "bookkeeping_estimate": record_cost(sim), "wrapper_cost_ns": {"inside": inside, "outside": outside}, "runs": repeat,
            "steps": steps, "loop_total_us_per_step_all_runs": [r[LOOP_TOTAL] for r in per_run]}


def record_cost(sim: Any, n: int = 20_000) -> dict[str, float]:
    """Micro-benchmark [µs per step] of the loop's per-step array traffic, on arrays of the run's shapes.

    An estimate of what part of the bookkeeping the preallocated record and the control writes take
    (the loop does the same assignments; see :func:`pr_sim.sim.loop.simulate`).
    """
    m, d = sim.model, sim.data
    from pr_sim.sim.sensors import MEAS_FIELDS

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


# ---------------------------------------------------------------------------------------------
# Machine


def machine_info() -> dict[str, Any]:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = list(os.getloadavg())
    except (OSError, AttributeError):
        load = None
    blas = {v: os.environ[v] for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
            if v in os.environ}
    return {"cpu_count": os.cpu_count(), "cpu": cpu, "platform": platform.platform(),
            "python": platform.python_version(), "mujoco": mujoco.__version__, "numpy": np.__version__,
            "pr_sim": __version__, "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "load_average": load, "blas_env": blas}


# ---------------------------------------------------------------------------------------------
# The benchmark


def run_bench(scenario: str = "flat-turn", repeat: int = 5, *, overrides: dict[str, Any] | None = None,
              profile: bool = False, startup: bool = True, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Measure the three rows (and start-up, and optionally the profile); return every figure."""
    from pr_sim.errors import InputError
    from pr_sim.experiment.record import record_runs
    from pr_sim.experiment.runner import finish, prepare

    if repeat < 1:
        raise InputError(f"--repeat must be >= 1, got {repeat}")
    ov = dict(overrides or {})
    say = log or (lambda s: None)
    machine = machine_info()

    # The first prepare() in this process (lazy imports of the controllers included); also validates.
    t0 = time.perf_counter()
    sc, params, sim = prepare(scenario, ov)
    first_prepare = time.perf_counter() - t0

    # Warm-up (untimed): one closed loop, capturing the controls it applied, and one recording.
    say("warm-up: closed loop (capturing the controls) and a recording")
    run, controls = capture_controls(sim, lambda: finish(sc, ov, params, sim))
    exact = controls is not None
    if controls is None:
        controls = controls_from_torques(sim, run.result.tau)
    final_qpos = sim.data.qpos.copy()
    steps = run.result.n
    sim_s = steps * sim.config.control_dt
    with tempfile.TemporaryDirectory(prefix="pr-sim-bench-") as tmp:
        record_runs([run], Path(tmp) / "warmup.rrd")
    del run

    walls: dict[str, list[float]] = {r: [] for r in ROWS}
    loop_only: list[float] = []
    rec_only: list[float] = []
    rollout: list[float] = []
    replay_dev = 0.0
    with tempfile.TemporaryDirectory(prefix="pr-sim-bench-") as tmp:
        for i in range(repeat):
            say(f"repetition {i + 1}/{repeat}")
            # bare physics
            _, _, s = prepare(scenario, ov)
            walls[ROWS[0]].append(bare_physics(s, controls))
            replay_dev = max(replay_dev, float(np.max(np.abs(s.data.qpos - final_qpos))))
            _, _, s = prepare(scenario, ov)
            w = rollout_physics(s, controls)
            if w is not None:
                rollout.append(w)
            # closed loop
            sc, params, s = prepare(scenario, ov)
            gc.collect()
            t0 = time.perf_counter()
            r = finish(sc, ov, params, s)
            walls[ROWS[1]].append(time.perf_counter() - t0)
            loop_only.append(r.wall_s)
            del r
            # closed loop + recording
            sc, params, s = prepare(scenario, ov)
            path = Path(tmp) / f"run{i}.rrd"
            gc.collect()
            t0 = time.perf_counter()
            r = finish(sc, ov, params, s)
            t1 = time.perf_counter()
            record_runs([r], path)
            t2 = time.perf_counter()
            walls[ROWS[2]].append(t2 - t0)
            rec_only.append(t2 - t1)
            path.unlink(missing_ok=True)
            del r

    bare = spread(walls[ROWS[0]])
    rows = [
        _row(ROWS[0], walls[ROWS[0]], steps, sim_s, None,
             {"replay": "captured controls" if exact else "controls from torques",
              "replay_max_qpos_deviation": replay_dev}),
        _row(ROWS[1], walls[ROWS[1]], steps, sim_s, bare,
             {"loop_only_us_per_step": {k: (v * 1e6 / steps if k != "n" else v)
                                        for k, v in spread(loop_only).items()}}),
        _row(ROWS[2], walls[ROWS[2]], steps, sim_s, bare,
             {"recording_only_s": spread(rec_only)}),
    ]
    out: dict[str, Any] = {
        "scenario": sc.name, "overrides": ov, "repeat": repeat, "control_steps": steps,
        "physics_substeps": _physics_substeps(sim), "physics_timestep_s": float(sim.model.opt.timestep),
        "sim_time_s": sim_s, "rows": rows,
        "bare_rollout": (_row("bare physics in C (mujoco.rollout)", rollout, steps, sim_s, bare)
                         if rollout else None),
        "machine": machine,
    }
    su: dict[str, Any] = {"first_prepare_s": first_prepare}
    say("start-up: prepare() parts")
    su["prepare"] = prepare_parts(scenario, ov, repeat)
    if startup:
        say("start-up: fresh interpreters")
        su["subprocess"] = startup_imports(repeat)
    out["startup"] = su
    if profile:
        say("profile: instrumented closed loop")
        out["profile"] = profile_loop(scenario, ov, repeat)
        say("profile: cProfile")
        out["cprofile"] = cprofile_loop(scenario, ov)
    out["machine"]["load_average_end"] = machine_info()["load_average"]
    return out


# ---------------------------------------------------------------------------------------------
# Text output


def _table(head: Sequence[str], body: Sequence[Sequence[str]], left: int = 1) -> str:
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(c.ljust(w) if i < left else c.rjust(w)  # noqa: E731
                                  for i, (c, w) in enumerate(zip(cells, widths)))
    return "\n".join([fmt(head), fmt(["-" * w for w in widths]), *(fmt(b) for b in body)])


def format_report(res: dict[str, Any]) -> str:
    """The benchmark as text tables."""
    m = res["machine"]
    lines = [f"pr-sim bench: {res['scenario']}, {res['control_steps']} control steps "
             f"({res['sim_time_s']:.3f} s simulated, {res['physics_substeps']} physics substep(s) of "
             f"{res['physics_timestep_s'] * 1e3:g} ms), median of {res['repeat']} repetition(s)",
             f"{m['cpu_count']} CPU(s) {m['cpu']}; {m['platform']}; Python {m['python']}; MuJoCo {m['mujoco']}; "
             f"{m['date']}; load average {_load(m.get('load_average'))}", ""]
    body = []
    for r in res["rows"]:
        us, rtf = r["us_per_step"], r["real_time_factor"]
        body.append([r["name"], f"{us['median']:.1f}", f"{us['min']:.1f}-{us['max']:.1f}",
                     f"{us['q1']:.1f}-{us['q3']:.1f}", f"{rtf['median']:.1f}", f"{rtf['min']:.1f}-{rtf['max']:.1f}",
                     f"{r['ratio_to_bare']:.2f}"])
    lines.append(_table(["row", "us/step", "min-max", "IQR", "real-time x", "min-max", "x bare"], body))
    cl = res["rows"][1].get("loop_only_us_per_step")
    if cl:
        lines.append(f"\nclosed loop alone (Simulation.run, without trace and metrics): {cl['median']:.1f} us/step")
    rec = res["rows"][2].get("recording_only_s")
    if rec:
        lines.append(f"recording alone (record_runs): {rec['median']:.3f} s per run "
                     f"({rec['median'] * 1e6 / res['control_steps']:.1f} us/step)")
    ro = res.get("bare_rollout")
    if ro:
        lines.append(f"bare physics in C (mujoco.rollout, no Python per step): {ro['us_per_step']['median']:.1f} "
                     f"us/step, {ro['real_time_factor']['median']:.0f}x real time")
    b = res["rows"][0]
    lines.append(f"bare physics replays the closed loop's controls ({b['replay']}); final qpos deviation "
                 f"{b['replay_max_qpos_deviation']:.3g}")
    su = res["startup"]
    lines += ["", "start-up"]
    body = []
    for r in su.get("subprocess", []):
        w = r["wall_s"]
        body.append([f"fresh python: {r['name']}", f"{w['median'] * 1e3:.0f}", f"{w['min'] * 1e3:.0f}-{w['max'] * 1e3:.0f}"])
    body.append(["first prepare() in the process (lazy imports)", f"{su['first_prepare_s'] * 1e3:.0f}", ""])
    for k, w in su["prepare"].items():
        body.append([f"prepare(): {k}" if not k.startswith("total") and not k.startswith("controller reset")
                     else k, f"{w['median'] * 1e3:.1f}", f"{w['min'] * 1e3:.1f}-{w['max'] * 1e3:.1f}"])
    lines.append(_table(["what", "ms", "min-max"], body))
    if res.get("profile"):
        pf = res["profile"]
        total = next((p["us_per_step"] for p in pf["parts"] if p["part"].startswith("loop total")), None)
        lines += ["", f"profile of the closed loop (timing wrappers, their cost "
                      f"{pf['wrapper_cost_ns']['inside'] + pf['wrapper_cost_ns']['outside']:.0f} ns/call subtracted; "
                      f"median of {pf['runs']} run(s))"]
        body = []
        for p in pf["parts"]:
            share = f"{100 * p['us_per_step'] / total:.0f} %" if total and "after the run" not in p["part"] \
                and not p["part"].startswith("loop total") else ""
            cps = f"{p['calls_per_step']:g}" if p.get("calls_per_step") else ""
            body.append([p["part"], f"{p['us_per_step']:.2f}", share, cps])
        lines.append(_table(["part", "us/step", "of loop", "calls/step"], body))
        est = pf.get("bookkeeping_estimate")
        if est:
            lines.append("of the bookkeeping, by a micro-benchmark of the same assignments: "
                         + "; ".join(f"{k} {v:.2f} us" for k, v in est.items()))
        cl = res["rows"][1].get("loop_only_us_per_step")
        if cl:
            lines.append(f"(the uninstrumented loop: {cl['median']:.1f} us/step)")
    if res.get("cprofile"):
        lines += ["", "cProfile of one closed loop (own time; inflated by the profiler's cost per call)"]
        body = [[r["function"], f"{r['own_us_per_step']:.2f}", f"{r['cum_us_per_step']:.2f}", f"{r['calls_per_step']:g}"]
                for r in res["cprofile"]]
        lines.append(_table(["function", "own us/step", "cum us/step", "calls/step"], body))
    return "\n".join(lines)


def _load(la: Any) -> str:
    return " ".join(f"{x:.2f}" for x in la) if la else "n/a"
