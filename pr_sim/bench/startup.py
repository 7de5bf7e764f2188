"""Start-up probes: fresh interpreters importing what a run needs, ``prepare()`` split into its parts, and the
fixed cost of a whole ``pr-sim run`` (:func:`run_fixed_cost`)."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from pr_sim.bench.instrument import Patches, Timers
from pr_sim.bench.timing import spread, timed

STARTUP_COMMANDS = (
    ("python interpreter", "pass"),
    ("import pr_sim.cli.main + parser()", "import pr_sim.cli.main as c; c.parser()"),
    ("imports for a run (pr_sim.experiment.runner, pr_sim.experiment.assembly, pr_sim.controllers)",
     "import pr_sim.experiment.runner, pr_sim.experiment.assembly, pr_sim.controllers.fig4, pr_sim.controllers.roll_lateral_accel"),
    ("imports for the recording (pr_sim.io.recording, rerun)", "import pr_sim.io.recording"),
)
"""(label, code) of the ``python -c CODE`` probes."""

OTHER = "other (terrain, MjData, references, events)"
TOTAL = "total prepare()"
RESET = "controller reset (C_roll discretisation, at loop start)"


def startup_imports(repeat: int) -> list[dict[str, Any]]:
    """Wall time of fresh ``python -c CODE`` subprocesses (interpreter start included).

    MuJoCo is imported as ``pr-sim run`` imports it: without its OpenGL probe
    unless ``MUJOCO_GL`` is set (:func:`pr_sim.cli.exit.headless_mujoco`).
    """
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "disable")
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


def _prepare_targets() -> dict[str, list[tuple[object, str]]]:
    """label -> the (module, attribute) functions of ``prepare()`` timed under it."""
    import pr_sim.experiment.assembly as build
    import pr_sim.experiment.runner as runner

    return {
        "scenario file + parameters": [(runner, "load"), (runner, "resolve")],
        "MJCF parse (load_spec)": [(build, "load_spec")],
        "compile (nominal + plant)": [(build, "compile_spec")],
        "model facts, robot info": [(build, "model_facts"), (build, "robot_info")],
        "C_WIP/C_omega LQR design": [(build, "design_wheel_gains")],
        "controller construction": [(build, "make_controller")],
    }


def _prepare_once(scenario: str, overrides: dict[str, Any]) -> dict[str, float]:
    """One warm ``prepare()``: seconds per part, the rest, the total and the controller's reset."""
    import pr_sim.experiment.runner as runner

    targets = _prepare_targets()
    timers = Timers()
    with Patches() as p:
        for label, where in targets.items():
            for mod, attr in where:
                if hasattr(mod, attr):
                    p.set(mod, attr, timers.wrap(getattr(mod, attr), label))
        (_, _, sim), total = timed(lambda: runner.prepare(scenario, overrides))
    out = {label: timers.top_level_ns(label) * 1e-9 for label in targets}
    out[OTHER] = max(0.0, total - sum(out.values()))
    out[TOTAL] = total
    _, out[RESET] = timed(lambda: sim.controller.reset(sim.robot))
    return out


def prepare_parts(scenario: str, overrides: dict[str, Any], repeat: int) -> dict[str, Any]:
    """Spread over ``repeat`` warm :func:`pr_sim.experiment.runner.prepare` calls of each part, and of the controller's reset."""
    runs = [_prepare_once(scenario, overrides) for _ in range(repeat)]
    return {k: spread([r[k] for r in runs]) for k in runs[0]}


def pr_sim_command() -> list[str]:
    """The ``pr-sim`` console script beside this interpreter, or ``python -m pr_sim`` (the same entry point)."""
    script = Path(sys.executable).with_name("pr-sim")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "pr_sim"]


def run_fixed_cost(repeat: int = 5, scenario: str = "flat-turn", duration_s: float = 0.01,
                   recording: bool = True, warmup: int = 1, command: list[str] | None = None,
                   env: dict[str, str] | None = None) -> dict[str, Any]:
    """Fixed start-up cost [s] of ``pr-sim run`` with its outputs: the whole process's wall time minus its loop time.

    Each of ``repeat`` counted runs (after ``warmup`` uncounted ones, which
    fill the caches: bytecode, the gain cache, the page cache) is a fresh
    ``pr-sim run SCENARIO --set duration=DURATION_S --out TMP --overwrite``
    (with recording.rrd unless ``recording`` is false), timed from before its
    process starts to after it has been reaped; its loop time is the
    ``wall_time_s`` of the metrics.json it wrote. Returns
    ``{"median", "min", "max", "q1", "q3", "n"}`` of the fixed cost [s] (a
    :func:`~pr_sim.bench.timing.spread`), plus ``"wall_s"`` and ``"loop_s"``,
    the spreads of the two figures it is the difference of, and
    ``"command"``, the command line of one run. ``command`` replaces the
    ``pr-sim`` program (default :func:`pr_sim_command`; e.g. another
    checkout's ``python -m pr_sim``), ``env`` the environment.
    """
    import json
    import tempfile

    if repeat < 1:
        raise ValueError(f"repeat must be at least 1, got {repeat}")
    with tempfile.TemporaryDirectory(prefix="pr-sim-startup-") as tmp:
        out = Path(tmp) / "out"
        cmd = (command or pr_sim_command()) + ["run", scenario, "--set", f"duration={duration_s!r}", "--out",
                                                str(out), "--overwrite"] + ([] if recording else ["--no-recording"])
        walls, loops = [], []
        for i in range(warmup + repeat):
            t0 = time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True, env=env)
            wall = time.perf_counter() - t0
            if r.returncode not in (0, 1) or not (out / "metrics.json").is_file():
                raise RuntimeError(f"{' '.join(cmd)} failed (exit {r.returncode}): {r.stderr.strip()[-300:]}")
            if i >= warmup:
                walls.append(wall)
                loops.append(float(json.loads((out / "metrics.json").read_text())["wall_time_s"]))
    fixed = [w - lp for w, lp in zip(walls, loops)]
    return {**spread(fixed), "wall_s": spread(walls), "loop_s": spread(loops), "command": cmd}
