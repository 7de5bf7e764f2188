"""One scenario run end to end: resolve parameters, build, simulate, derive truth and metrics."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from pr_sim import __version__
from pr_sim.build import Simulation, build
from pr_sim.loop import RunResult
from pr_sim.metrics import check, compute, implicit_bounds
from pr_sim.output import prepare_dir, write_json, write_parquet
from pr_sim.params import resolve
from pr_sim.scenario import Scenario, load
from pr_sim.truth import trace_columns


@dataclass
class Run:
    """A finished run: what was simulated and what came out."""

    scenario: Scenario
    overrides: dict[str, Any]
    params: dict[str, Any]
    sim: Simulation
    result: RunResult
    trace: dict[str, np.ndarray]
    metrics: dict[str, Any]
    checks: list[dict[str, Any]]
    wall_s: float
    """Wall time of the closed loop alone [s]."""

    @property
    def passed(self) -> bool:
        return all(r["pass"] for r in self.checks)

    def record(self) -> dict[str, Any]:
        """The content of metrics.json."""
        return {
            **self.metrics,
            "reason": self.result.reason,
            "scenario": self.scenario.name,
            "seed": self.params["seed"],
            "version": __version__,
            "mujoco_version": mujoco.__version__,
            "wall_time_s": self.wall_s,
            "real_time_factor": (self.metrics["t_end"] / self.wall_s) if self.wall_s > 0 else None,
            "overrides": self.overrides,
            "params": self.params,
            "disturbances": list(self.scenario.disturbances),
            "checks": self.checks,
            "passed": self.passed,
        }


def prepare(scenario: str | Scenario, overrides: dict[str, Any] | None = None,
            from_text: bool = True) -> tuple[Scenario, dict[str, Any], Simulation]:
    """Load, resolve and build: every input problem is raised here, before any simulation."""
    sc = scenario if isinstance(scenario, Scenario) else load(scenario)
    ov = dict(overrides or {})
    params = resolve(sc.params, ov, from_text=from_text)
    return sc, params, build(params, sc.disturbances)


def execute(scenario: str | Scenario, overrides: dict[str, Any] | None = None, from_text: bool = True) -> Run:
    """Run a scenario with overrides (values as text from the command line, or typed)."""
    sc, params, sim = prepare(scenario, overrides, from_text)
    return finish(sc, dict(overrides or {}), params, sim)


def finish(sc: Scenario, overrides: dict[str, Any], params: dict[str, Any], sim: Simulation) -> Run:
    t0 = time.perf_counter()
    res = sim.run()
    wall = time.perf_counter() - t0
    cols = trace_columns(res, sim.handles, sim.facts.cg_height, sim.facts.imu_height, sim.robot.g)
    metrics = compute(cols, params, res.status, sim.facts.tread)
    bounds = {**implicit_bounds(params), **sc.bounds}
    return Run(sc, overrides, params, sim, res, cols, metrics, check(metrics, bounds), wall)


def write(run: Run, out: Path, *, overwrite: bool = False, recording: bool = True,
          spawn: bool = False, connect: str | None = None) -> None:
    """Write metrics.json, trace.parquet and (unless disabled) recording.rrd into ``out``."""
    prepare_dir(out, overwrite)
    write_parquet(out / "trace.parquet", run.trace, {"scenario": run.scenario.name, "seed": str(run.params["seed"])})
    if recording or spawn or connect:
        from pr_sim.recording_bridge import record_runs

        record_runs([run], out / "recording.rrd" if recording else None, spawn=spawn, connect=connect)
    elif (out / "recording.rrd").exists():
        (out / "recording.rrd").unlink()  # an --overwrite without recording must not leave a stale one
    write_json(out / "metrics.json", run.record())
