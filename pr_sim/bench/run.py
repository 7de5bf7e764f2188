"""``run_bench()``: the warm-up, the repetitions of the rows, start-up and the profile, as one result.

Rows (:data:`pr_sim.bench.timing.ROWS`), each measured once per repetition, all in this process:

- bare physics: ``mj_step`` replaying the controls the closed loop applied (the physics limit);
- Python loop: ``Simulation.run`` on the Python reference path (``engine = python``);
- compiled loop: ``Simulation.run`` on the compiled path (``engine = compiled``; the Python path, and the
  row says why, when the scenario's controller has no compiled twin: a user's Python controller's cost);
- compiled loop + truth, metrics, recording: what ``pr-sim run`` computes after its start-up
  (``finish()``: loop, trace columns, metrics, checks; then the Rerun recording);
- batch, 1 and 2 threads: :data:`BATCH_ROBOTS` robots (seeds 0..N-1) run together
  (:func:`pr_sim.experiment.study.batch.run_robots`, :data:`BATCH_METHOD`: one compiled call per segment for
  the robots of a thread, :mod:`pr_sim.sim.compiled.many`), per robot-step.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pr_sim.bench.bare import (bare_physics, capture_controls, controls_from_torques, loop_physics, physics_substeps,
                             rollout_physics)
from pr_sim.bench.timing import JSON_KEYS, ROWS, make_row, machine_info, per_step_us, spread, timed

if TYPE_CHECKING:
    from pr_sim.experiment.runner import Run

BATCH_ROBOTS = 4
"""Robots of the batch rows (their seeds 0..N-1)."""
BATCH_THREADS = (1, 2)
BATCH_METHOD = "gang"
"""How the batch rows step their robots (:func:`pr_sim.experiment.study.batch.run_robots`): ``gang``, one compiled
call per segment for up to :data:`pr_sim.sim.compiled.many.SLOTS` robots per thread (what a study's batch mode
runs)."""


@dataclass
class Replay:
    """What the warm-up gives the bare-physics row: the controls to replay and the state to end in."""

    controls: np.ndarray
    exact: bool
    """True if the controls are those the loop wrote (captured), False if rebuilt from the torques."""
    final_qpos: np.ndarray
    steps: int
    sim_s: float
    engine: str = "python"
    """The engine the compiled rows ran on (``python`` when the scenario has no compiled twin)."""
    engine_note: str = ""
    kernel: dict[str, Any] = field(default_factory=dict)
    """How the compiled kernel got into this process: compiled now or loaded from numba's cache, in how long."""


@dataclass
class Samples:
    """Wall times [s] over the repetitions (batch rows: per robot)."""

    rows: dict[str, list[float]] = field(default_factory=lambda: {r: [] for r in ROWS})
    truth_metrics: list[float] = field(default_factory=list)
    recording_only: list[float] = field(default_factory=list)
    rollout: list[float] = field(default_factory=list)
    floor: list[float] = field(default_factory=list)
    replay_deviation: float = 0.0


def _engine(ov: dict[str, Any], engine: str) -> dict[str, Any]:
    return {**ov, "engine": engine}


def warm_up(scenario: str, ov: dict[str, Any]) -> Replay:
    """Untimed: the Python loop capturing its controls, the compiled kernel loaded, one recording."""
    from pr_sim.experiment.record import record_runs
    from pr_sim.experiment.runner import finish, prepare

    def closed_loop() -> Run:
        sc, params, sim = prepare(scenario, _engine(ov, "python"))
        return finish(sc, ov, params, sim)

    run, controls = capture_controls(closed_loop)
    sim = run.sim
    exact = controls is not None
    if controls is None:
        controls = controls_from_torques(sim, run.result.tau)
    steps = run.result.n
    sc, params, fast = prepare(scenario, _engine(ov, "compiled"))
    fast_run, load_s = timed(lambda: finish(sc, ov, params, fast))  # compiles or loads the kernel (stderr says)
    kernel = _kernel_info(load_s)
    with tempfile.TemporaryDirectory(prefix="pr-sim-bench-") as tmp:
        record_runs([fast_run], Path(tmp) / "warmup.rrd")
    return Replay(controls, exact, sim.data.qpos.copy(), steps, steps * sim.config.control_dt,
                  fast.loop.engine, fast.loop.engine_note, kernel)


def _kernel_info(first_run_s: float) -> dict[str, Any]:
    """Whether this process compiled the built-in kernel or loaded it from the cache (and the first run's time)."""
    import sys

    k = sys.modules.get("pr_sim.sim.compiled.kernel")
    if k is None:
        return {}
    from pr_sim.sim.compiled.cache import cache_dir

    stats = k.segment.stats
    return {"compiled": sum(stats.cache_misses.values()) > 0, "from_cache": sum(stats.cache_hits.values()) > 0,
            "first_run_s": first_run_s, "cache_dir": str(cache_dir())}


def _batch(scenario: str, ov: dict[str, Any], threads: int) -> float:
    """Wall time of :data:`BATCH_ROBOTS` closed loops on ``threads`` threads, per robot [s]."""
    from pr_sim.experiment.runner import prepare
    from pr_sim.experiment.study.batch import run_robots

    sims = [prepare(scenario, {**_engine(ov, "compiled"), "seed": s})[2] for s in range(BATCH_ROBOTS)]
    return run_robots(sims, threads, BATCH_METHOD) / BATCH_ROBOTS


def _method() -> str:
    """The batch rows' method, in words."""
    from pr_sim.sim.compiled.many import SLOTS

    if BATCH_METHOD == "gang":
        return f"one compiled call per segment for up to {SLOTS} robots per thread (pr_sim.sim.compiled.many)"
    return "each robot's own kernel calls, on threads"


def repetition(scenario: str, ov: dict[str, Any], replay: Replay, rrd: Path, out: Samples) -> None:
    """One measurement of each row (and of the rollout), added to ``out``."""
    from pr_sim.experiment.record import record_runs
    from pr_sim.experiment.runner import finish, prepare

    _, _, s = prepare(scenario, ov)
    out.rows[ROWS[0]].append(bare_physics(s, replay.controls))
    out.replay_deviation = max(out.replay_deviation, float(np.max(np.abs(s.data.qpos - replay.final_qpos))))
    _, _, s = prepare(scenario, ov)
    w = rollout_physics(s, replay.controls)
    if w is not None:
        out.rollout.append(w)
    _, _, s = prepare(scenario, ov)
    w = loop_physics(s, replay.controls)
    if w is not None:
        out.floor.append(w)
    for row, engine in ((ROWS[1], "python"), (ROWS[2], "compiled")):
        _, _, s = prepare(scenario, _engine(ov, engine))
        _, wall = timed(s.run)
        out.rows[row].append(wall)
    sc, params, s = prepare(scenario, _engine(ov, "compiled"))
    r, full = timed(lambda: finish(sc, ov, params, s))  # loop, trace columns, metrics, checks
    t0 = time.perf_counter()
    record_runs([r], rrd)
    rec = time.perf_counter() - t0
    out.rows[ROWS[3]].append(full + rec)
    out.truth_metrics.append(full - r.wall_s)
    out.recording_only.append(rec)
    rrd.unlink(missing_ok=True)
    for row, n in zip(ROWS[4:], BATCH_THREADS):
        out.rows[row].append(_batch(scenario, ov, n))


def rows(samples: Samples, replay: Replay) -> list[dict[str, Any]]:
    """The rows of the result."""
    steps, sim_s, walls = replay.steps, replay.sim_s, samples.rows
    bare = spread(walls[ROWS[0]])
    eng = {"engine": replay.engine, "engine_note": replay.engine_note}
    out = [make_row(ROWS[0], walls[ROWS[0]], steps, sim_s, None,
                    {"replay": "captured controls" if replay.exact else "controls from torques",
                     "replay_max_qpos_deviation": samples.replay_deviation}),
           make_row(ROWS[1], walls[ROWS[1]], steps, sim_s, bare, {"engine": "python"}),
           make_row(ROWS[2], walls[ROWS[2]], steps, sim_s, bare, eng),
           make_row(ROWS[3], walls[ROWS[3]], steps, sim_s, bare,
                    {**eng, "truth_metrics_s": spread(samples.truth_metrics),
                     "recording_only_s": spread(samples.recording_only)})]
    for row, n in zip(ROWS[4:], BATCH_THREADS):
        out.append(make_row(row, walls[row], steps, sim_s, bare, {**eng, "threads": n, "robots": BATCH_ROBOTS,
                                                                 "method": _method()}))
    for r in out:  # each repetition's row over its own bare row: robust to the load drifting between rounds
        r["ratio_per_round"] = spread([w / b for w, b in zip(walls[r["name"]], walls[ROWS[0]])])
    return out


def fixed_startup(repeat: int, scenario: str = "flat-turn") -> dict[str, Any]:
    """Fixed start-up cost of ``pr-sim run`` with its outputs [s]: :func:`pr_sim.bench.startup.run_fixed_cost`
    where it exists, else the same measurement here (a fresh process's wall time minus its loop's)."""
    from pr_sim.bench import startup

    fn = getattr(startup, "run_fixed_cost", None)
    if fn is not None:
        return fn(repeat=repeat, scenario=scenario)
    walls, loops = _pr_sim_runs(repeat, scenario, {"duration": "0.01"})
    return {**spread([w - lp for w, lp in zip(walls, loops)]), "wall_s": spread(walls), "loop_s": spread(loops)}


def _pr_sim_runs(repeat: int, scenario: str, sets: dict[str, str]) -> tuple[list[float], list[float]]:
    """(process wall times, loop wall times) of fresh ``pr-sim run`` processes (after one untimed)."""
    walls, loops = [], []
    with tempfile.TemporaryDirectory(prefix="pr-sim-bench-") as tmp:
        out = Path(tmp) / "out"
        cmd = [sys.executable, "-m", "pr_sim.cli.main", "run", scenario, "--out", str(out), "--overwrite"]
        for k, v in sets.items():
            cmd += ["--set", f"{k}={v}"]
        for i in range(repeat + 1):
            t0 = time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if r.returncode not in (0, 1) or not (out / "metrics.json").is_file():
                raise RuntimeError(f"{' '.join(cmd)} failed (exit {r.returncode}): {r.stderr.strip()[-300:]}")
            if i:
                walls.append(wall)
                loops.append(float(json.loads((out / "metrics.json").read_text())["wall_time_s"]))
    return walls, loops


def end_to_end(repeat: int, scenario: str, ov: dict[str, Any]) -> dict[str, Any]:
    """Wall time of a whole fresh ``pr-sim run SCENARIO`` (outputs and recording written) [s]."""
    walls, loops = _pr_sim_runs(repeat, scenario, {k: str(v) for k, v in ov.items()})
    return {**spread(walls), "loop_s": spread(loops)}


def run_bench(scenario: str = "flat-turn", repeat: int = 5, *, overrides: dict[str, Any] | None = None,
              profile: bool = False, startup: bool = True, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Measure the rows (and start-up, and optionally the profile); return every figure."""
    from pr_sim.bench import profile as prof
    from pr_sim.bench.startup import prepare_parts, startup_imports
    from pr_sim.errors import InputError
    from pr_sim.experiment.runner import prepare

    if repeat < 1:
        raise InputError(f"--repeat must be >= 1, got {repeat}")
    ov = dict(overrides or {})
    ov.pop("engine", None)  # the rows choose it
    say = log or (lambda s: None)
    machine = machine_info()
    # The first prepare() in this process (lazy imports of the controllers included); also validates.
    (sc, _, sim), first_prepare = timed(lambda: prepare(scenario, ov))
    say("warm-up: Python loop (capturing the controls), compiled loop, a recording")
    replay = warm_up(scenario, ov)
    samples = Samples()
    with tempfile.TemporaryDirectory(prefix="pr-sim-bench-") as tmp:
        for i in range(repeat):
            say(f"repetition {i + 1}/{repeat}")
            repetition(scenario, ov, replay, Path(tmp) / f"run{i}.rrd", samples)
    bare = spread(samples.rows[ROWS[0]])
    out: dict[str, Any] = {
        "scenario": sc.name, "overrides": ov, "repeat": repeat, "control_steps": replay.steps,
        "physics_substeps": physics_substeps(sim), "physics_timestep_s": float(sim.model.opt.timestep),
        "sim_time_s": replay.sim_s, "rows": rows(samples, replay),
        "bare_rollout": (make_row("bare physics in C (mujoco.rollout)", samples.rollout, replay.steps,
                                  replay.sim_s, bare) if samples.rollout else None),
        "kernel": replay.kernel,
        "loop_physics": (make_row("the loop's physics calls alone (compiled, no sensors/controllers/record)",
                                  samples.floor, replay.steps, replay.sim_s, bare) if samples.floor else None),
        "machine": machine,
    }
    _keys(out)
    say("start-up: prepare() parts")
    out["startup"] = {"first_prepare_s": first_prepare, "prepare": prepare_parts(scenario, ov, repeat)}
    if startup:
        say("start-up: fresh interpreters, fixed cost of pr-sim run, a whole pr-sim run")
        out["startup"]["subprocess"] = startup_imports(repeat)
        out["startup"]["fixed_run_s"] = fixed_startup(repeat)
        out["startup"]["end_to_end_s"] = end_to_end(repeat, scenario, ov)
        out["startup_s"] = out["startup"]["fixed_run_s"]["median"]
    else:
        out["startup_s"] = None
    if profile:
        say("profile: instrumented closed loop (Python path)")
        out["profile"] = prof.profile_loop(scenario, _engine(ov, "python"), repeat)
        say("profile: cProfile")
        out["cprofile"] = prof.cprofile_loop(scenario, _engine(ov, "python"))
    out["machine"]["load_average_end"] = machine_info()["load_average"]
    return out


def _keys(out: dict[str, Any]) -> None:
    """The --json summary keys: each row's median µs per (robot-)step; the batch rows by thread count."""
    med = {r["name"]: r["us_per_step"]["median"] for r in out["rows"]}
    for key, row in zip(JSON_KEYS[:4], ROWS[:4]):
        out[key] = med[row]
    out[JSON_KEYS[4]] = {str(n): med[row] for row, n in zip(ROWS[4:], BATCH_THREADS)}
