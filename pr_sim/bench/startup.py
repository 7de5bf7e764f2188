"""Start-up probes: fresh interpreters importing what a run needs, and ``prepare()`` split into its parts."""
from __future__ import annotations

import os
import subprocess
import sys
import time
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
    """Wall time of fresh ``python -c CODE`` subprocesses (interpreter start included)."""
    env = dict(os.environ)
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
