"""The nominal model a run's controller is designed from, and a per-process cache of it.

:func:`pr_sim.experiment.assembly.build` compiles two models per run: the
*nominal* one (the robot's data sheet: :class:`~pr_sim.interface.RobotInfo`,
the model facts, the wheel-gain design) and the plant (with the run's
mismatches). The nominal model depends only on the model file, the timestep
and the tyre's collision shape: the tyre's stiffness, damping and friction
change contact rows only, which neither the facts (masses, inertias,
geometry) nor the design (mass matrix, joint damping, gravity stiffness at
rest) read. So a process running many runs (a study worker) keeps it, with
the designed wheel gains, and compiles only the plant per run.

The cache is off by default (a long-lived process would not see a model file
edited meanwhile unless its size or modification time changed: the key holds
both, for the file and the files beside it that it may include); study workers
turn it on (:func:`pr_sim.experiment.study.worker.warm`). :data:`COMPILES`
counts the nominal compiles of this process (tests count them).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco

from pr_sim.interface import RobotInfo
from pr_sim.sim.model import Handles, ModelFacts, compile_spec, model_facts, robot_info

CACHE = False
"""Keep the nominal model between builds (study workers set it)."""
COMPILES = 0
"""Nominal models compiled by this process so far."""
_CACHED: dict[tuple, Nominal] = {}


@dataclass
class Nominal:
    """A compiled nominal model and what is derived from it."""

    model: mujoco.MjModel
    handles: Handles
    facts: ModelFacts
    robot: RobotInfo
    gains: list[Any] = field(default_factory=list)
    """The designed wheel gains once a controller asked for them (one element), shared by the runs."""


def cache_key(path: Path, p: dict[str, Any]) -> tuple:
    """What the compiled nominal model depends on: the model files (path, size, mtime), timestep, tyre shape."""
    path = path.resolve()
    files = [path, *sorted(f for f in path.parent.glob("*.xml") if f != path)]
    stats = tuple((str(f), f.stat().st_size, f.stat().st_mtime_ns) for f in files if f.is_file())
    return stats, float(p["timestep"]), str(p["tyre_shape"])


def nominal(spec: mujoco.MjSpec, path: Path, p: dict[str, Any], control_dt: float) -> Nominal:
    """The nominal model of ``spec`` (already configured for ``p``), from the cache when it is on.

    ``finish`` work (tyre solref) is the caller's: :func:`pr_sim.sim.plant.finish_model` is applied once,
    on a compile.
    """
    global COMPILES
    key = cache_key(path, p) if CACHE else None
    if key is not None and key in _CACHED:
        return _CACHED[key]
    m = compile_spec(spec)
    COMPILES += 1
    from pr_sim.sim.model import check_simulable
    from pr_sim.sim import plant

    check_simulable(m)  # before any user file is imported (build_controller)
    h = Handles.resolve(m)
    plant.finish_model(m, h, p)
    out = Nominal(m, h, model_facts(m, h), robot_info(m, control_dt, h))
    if key is not None:
        _CACHED.clear()  # one model per process: a study has one nominal model
        _CACHED[key] = out
    return out


def clear() -> None:
    """Forget the cached nominal model."""
    _CACHED.clear()
