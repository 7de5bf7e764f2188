"""Bare physics: the controls a closed loop applied, replayed open loop by ``mj_step`` or ``mujoco.rollout``.

:func:`capture_controls` records ``d.ctrl`` at each ``mj_step2`` of an
ordinary run (the command the loop holds over that control period);
:func:`bare_physics` replays them with ``mj_step`` from the same initial
state, which retraces the closed loop's trajectory (the benchmark checks the
final state), and :func:`rollout_physics` does the same in one C call.
"""
from __future__ import annotations

import gc
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from pr_sim.bench.instrument import Patches, patch_functions

if TYPE_CHECKING:
    from pr_sim.experiment.assembly import Simulation
    from pr_sim.experiment.runner import Run


def physics_substeps(sim: Simulation) -> int:
    """Physics steps per control period."""
    return max(1, round(sim.config.control_dt / sim.model.opt.timestep))


def capture_controls(run: Callable[[], Run]) -> tuple[Run, np.ndarray | None]:
    """``run()`` (which builds and runs a closed loop) recording ``d.ctrl`` at each ``mj_step2``.

    Returns the run and its controls, one row per control step. The recorder
    is installed before ``run()`` builds the simulation, so it is in place
    however the loop reaches ``mujoco.mj_step2``. The controls are None if
    ``mj_step2`` was not called once per control step.
    """
    ctrls: list[np.ndarray] = []

    def recorder(f: Callable[..., Any]) -> Callable[..., Any]:
        """``mj_step2`` that first keeps a copy of ``d.ctrl``."""
        def step2(m: mujoco.MjModel, d: mujoco.MjData) -> None:
            ctrls.append(d.ctrl.copy())
            f(m, d)
        return step2

    with Patches() as p:
        patch_functions(p, [mujoco.mj_step2], recorder)
        r = run()
    n = r.result.n
    if len(ctrls) == n:
        return r, np.array(ctrls).reshape(n, -1)
    return r, None


def controls_from_torques(sim: Simulation, tau: np.ndarray) -> np.ndarray:
    """Fallback: the controls from the recorded torques (may differ from the loop's in the last bit)."""
    h, lim = sim.handles, sim.limits
    c = np.zeros((len(tau), sim.model.nu))
    c[:, h.act_wheel_left] = tau[:, 0] / lim.wheel_gear
    c[:, h.act_wheel_right] = tau[:, 1] / lim.wheel_gear
    c[:, h.act_roll] = tau[:, 2] / lim.roll_gear
    return c


def bare_physics(sim: Simulation, controls: np.ndarray) -> float:
    """Wall time of ``mj_step`` x (rows of ``controls`` x substeps) from ``sim``'s initial state [s]."""
    m, d = sim.model, sim.data
    ctrl = d.ctrl
    step = mujoco.mj_step
    n_sub = physics_substeps(sim)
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


def rollout_physics(sim: Simulation, controls: np.ndarray) -> float | None:
    """The same physics in one call of ``mujoco.rollout`` (no Python per step) [s], or None if unavailable."""
    try:
        from mujoco import rollout
    except ImportError:
        return None
    m, d = sim.model, sim.data
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    ctl = np.repeat(controls, physics_substeps(sim), axis=0)[None]
    try:
        gc.collect()
        t0 = time.perf_counter()
        rollout.rollout(m, d, state, ctl)
        return time.perf_counter() - t0
    except Exception:
        return None


def loop_physics(sim: Simulation, controls: np.ndarray) -> float | None:
    """Wall time of the loop's own physics calls alone, in a compiled loop replaying ``controls`` [s].

    Per control step: ``mj_objectAcceleration`` (the cg record), ``mj_step2``, the remaining substeps,
    ``mj_step1`` and ``mj_forwardSkip`` (the acceleration stage at the sampling instant), as the compiled
    loop calls them, without sensors, controllers or the record: the floor of the closed loop. None if the
    compiled path is unavailable.
    """
    try:
        from pr_sim.bench.floor import replay_split
    except Exception:  # numba missing, or MuJoCo's library not found
        return None
    m, d = sim.model, sim.data
    mujoco.mj_step1(m, d)
    mujoco.mj_forwardSkip(m, d, int(mujoco.mjtStage.mjSTAGE_VEL), 0)
    acc = np.zeros(6)
    args = (m._address, d._address, np.ascontiguousarray(controls), d.ctrl, acc, physics_substeps(sim),
            sim.handles.upper)
    replay_split(*args[:2], controls[:0], *args[3:])  # load the kernel (not timed)
    gc.collect()
    t0 = time.perf_counter()
    replay_split(*args)
    return time.perf_counter() - t0
