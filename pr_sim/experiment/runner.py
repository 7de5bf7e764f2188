"""One scenario run end to end: resolve parameters, build, simulate, derive truth and metrics."""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from pr_sim.experiment.metrics import check, compute, implicit_bounds
from pr_sim.experiment.params import resolve
from pr_sim.experiment.run import Run
from pr_sim.experiment.scenario import Scenario, load
from pr_sim.sim.truth import trace_columns

if TYPE_CHECKING:
    from pr_sim.experiment.assembly import Simulation

SLOTS = ("controller", "roll_controller", "follower")
"""Parameters that name a controller block (see :mod:`pr_sim.controllers.registry`)."""


def split_blocks(overrides: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(overrides, blocks): controller objects given through the API are taken out of the overrides.

    The parameter then records the object's type (``python:NAME``), which
    ``pr-sim replay`` cannot rebuild.
    """
    ov, blocks = dict(overrides), {}
    for slot in SLOTS:
        if slot in ov and not isinstance(ov[slot], str):
            blocks[slot] = ov[slot]
            obj = ov[slot]
            ov[slot] = f"python:{getattr(obj, '__qualname__', type(obj).__qualname__)}"
    return ov, blocks


def precheck(scenario: str | Scenario, overrides: Mapping[str, Any] | None = None, from_text: bool = True) -> None:
    """The cheap input checks of :func:`prepare` (scenario, parameters, controller names): no model, no user file.

    The command line calls it before it takes the output folder, so a bad
    value is refused before any folder is created or any user file imported.
    """
    sc = scenario if isinstance(scenario, Scenario) else load(scenario)
    ov, blocks = split_blocks(overrides or {})
    for slot in blocks:
        ov.pop(slot)
    params = resolve(sc.params, ov, from_text=from_text)
    from pr_sim.controllers import registry

    for slot in SLOTS:
        if slot not in blocks and not _unset(slot, params):
            registry.check_name(slot, params[slot])


def _unset(slot: str, params: Mapping[str, Any]) -> bool:
    """The follower slot may be empty ("none": the scenario's own references drive Fig. 4)."""
    return slot == "follower" and params[slot] == "none"


def prepare(scenario: str | Scenario, overrides: Mapping[str, Any] | None = None,
            from_text: bool = True) -> tuple[Scenario, dict[str, Any], Simulation]:
    """Load, resolve and build: every input problem is raised here, before any simulation.

    ``overrides`` may give a controller slot as a Python object (instance, class or factory).
    """
    sc = scenario if isinstance(scenario, Scenario) else load(scenario)
    ov, blocks = split_blocks(overrides or {})
    for slot in blocks:
        ov.pop(slot)
    params = resolve(sc.params, ov, from_text=from_text)
    from pr_sim.controllers import registry

    for slot in SLOTS:  # a mistyped name is refused before any file is imported
        if slot not in blocks and not _unset(slot, params):
            registry.check_name(slot, params[slot])
    from pr_sim.experiment.assembly import build  # after the cheap checks: it imports scipy
    from pr_sim.sim.model import check_simulable

    sim = build(params, sc.disturbances, blocks, sc.person, sc.terrain, sc.payload)
    for slot, obj in blocks.items():
        params[slot] = split_blocks({slot: obj})[0][slot]
    check_simulable(sim.model)
    return sc, params, sim


def execute(scenario: str | Scenario, overrides: Mapping[str, Any] | None = None, from_text: bool = True) -> Run:
    """Run a scenario with overrides (values as text from the command line, or typed)."""
    sc, params, sim = prepare(scenario, overrides, from_text)
    return finish(sc, split_blocks(overrides or {})[0], params, sim)


def _run_in_chunks(sim: Simulation, params: Mapping[str, Any], progress: Callable[[float, float], None]) -> Any:
    """``sim.run()`` as chunks of :data:`PROGRESS_CHUNK_S`, calling ``progress`` after each."""
    chunk = max(1, round(PROGRESS_CHUNK_S / sim.config.control_dt))
    duration = float(params["duration"])
    try:
        while not sim.done:
            if sim.step(chunk) == 0:
                break
            progress(sim.t, duration)
    except KeyboardInterrupt:  # a signal between two chunks ends the run as one inside the loop would
        if sim.loop is None:
            raise
        from pr_sim.status import Status

        sim.loop._end(Status.INTERRUPTED, f"interrupted by signal at t = {sim.t:.3f} s")
    return sim.loop.result() if sim.loop is not None else sim.run()


def derive(sim: Simulation, params: Mapping[str, Any], res: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """The trace columns and metrics of a finished loop (ground truth: never seen by a controller)."""
    from pr_sim.sim.model import model_facts

    cols = trace_columns(res, sim.handles, sim.facts.cg_height, sim.facts.imu_height, sim.robot.g, model=sim.model)
    if sim.person_path is not None:
        from pr_sim.sim.person import person_columns

        cols.update(person_columns(sim.person_path, cols["t"], cols["base_x"], cols["base_y"],
                                   params["follow_distance"]))
    if params.get("bag", False):
        from pr_sim.sim.bag import bag_columns

        cols.update(bag_columns(sim.model, res.qpos, cols, sim.facts.imu_height))
    load_t = tuple(e.step * sim.config.control_dt for e in sim.events if e.label.startswith("payload"))
    metrics = compute(cols, dict(params), res.status, sim.facts.tread, sim.robot.g, sim.facts.roll_stop,
                      load_times=load_t)
    as_built = model_facts(sim.model, sim.handles)  # after the run: with any payload loaded
    metrics.update(upper_mass=as_built.upper_mass, cg_height=as_built.cg_height,
                   roll_inertia=as_built.roll_inertia_axis)
    loop = sim.loop  # which engine ran the steps, and why (pr_sim.sim.compiled): the same numbers either way
    metrics.update(engine=getattr(loop, "engine", "python"), engine_note=getattr(loop, "engine_note", ""))
    return cols, metrics


PROGRESS_CHUNK_S = 0.5
"""Simulated time between two progress calls [s] (500 control steps: the loop's set-up per call is negligible)."""


def finish(sc: Scenario, overrides: dict[str, Any], params: dict[str, Any], sim: Simulation,
           after_loop: Callable[[], None] | None = None,
           progress: Callable[[float, float], None] | None = None) -> Run:
    """Simulate a prepared run and derive its trace, metrics and checks.

    ``after_loop`` is called as soon as the simulation loop has returned
    (``pr-sim run`` then holds signals until the outputs are written).
    ``progress(t, duration)`` [s], if given, is called every
    :data:`PROGRESS_CHUNK_S` of simulated time: the loop then runs in chunks
    (the same steps, bit for bit), with no cost inside the loop.
    """
    t0 = time.perf_counter()
    res = sim.run() if progress is None else _run_in_chunks(sim, params, progress)
    wall = time.perf_counter() - t0
    if params.get("isolate"):  # the run is over: its controller's worker process goes now, not at exit
        getattr(sim.controller, "close", lambda: None)()
    if after_loop is not None:
        after_loop()
    cols, metrics = derive(sim, params, res)
    bounds = {**implicit_bounds(params), **sc.bounds}
    from pr_sim.io.trace import Trace

    return Run(sc, overrides, params, sim, res, Trace(cols), metrics, check(metrics, bounds), wall)
