"""The follower on the compiled path: its 1 kHz part in the kernel, its scan and path following in Python.

:class:`~pr_sim.controllers.follower.FollowerBlock` runs odometry, a step of
its speed plan and the references' low-pass every control period
(:mod:`pr_sim.sim.compiled.blocks_follow`, in the kernel), and its Python
methods ``_on_scan`` (a new scan: 20-40 Hz), its kerb watch's ``on_cast`` (a new cast of the downward range
finder, ``leg-tracker-kerb``) and ``_follow`` (every
``update_steps``: 100 Hz) where the Python path calls them: the kernel stops
in that step after the odometry (code ``PAUSE``), :func:`at_pause` writes
the kernel's numbers into the block, calls its own methods exactly as
``FollowerBlock.update`` does (its speed plan's ``predict``, 0.3-0.6 ms of
scalar Python per call, compiled: :class:`CompiledPredict`), and writes
them back. The preview the
follower fills is then replanned by the blocks that read it
(:func:`pr_sim.sim.compiled.twins.sync_previews`).
"""
from __future__ import annotations

from collections import deque
from types import MethodType
from typing import Any

import numpy as np

from pr_sim.controllers.follower import SIGNALS, FollowerBlock
from pr_sim.controllers.speed_plan import SpeedPlan
from pr_sim.interface import Measurements
from pr_sim.sim.compiled import blocks as B
from pr_sim.sim.compiled import blocks_follow as BF

_EMPTY_QUEUE = np.full((1, 3), np.inf)


def pack(f: FollowerBlock, cp: np.ndarray, cs: np.ndarray) -> np.ndarray:
    """Write the follower's settings and state into cp/cs (after its reset); returns the plan's queue array."""
    r, p, plan = f.robot, f.p, f._plan
    cp[[B.FO_ON, B.FO_R, B.FO_DT, B.FO_UPD, B.FO_OUTAL, B.FO_PLAN, B.FO_NPR]] = (
        1.0, r.wheel_radius, r.dt, p.update_steps, f._out_alpha, float(plan is not None), len(SIGNALS))
    if plan is not None:
        q = plan.p
        cp[[B.SP_KV, B.SP_TAUA, B.SP_ACC, B.SP_JERK, B.SP_VMAX, B.SP_RH, B.SP_H]] = (
            q.k_v, q.tau_a, q.accel, q.jerk, q.v_max, q.rate_horizon, plan.dt)
    return pack_state(f, cs)


def pack_state(f: FollowerBlock, cs: np.ndarray) -> np.ndarray:
    """The follower's (and its plan's) state into cs; returns the plan's queue of demands as an (n, 3) array."""
    cs[[B.FO_X, B.FO_Y, B.FO_PSI, B.FO_VODO, B.FO_VODOF, B.FO_K, B.FO_VREF, B.FO_WREF, B.FO_RV, B.FO_RW,
        B.FO_GAP, B.FO_ELAT, B.FO_KFX, B.FO_KFY, B.FO_TRACK, B.FO_LAST]] = (
        f.x, f.y, f.psi, f.v_odo, f.v_odo_f, f._k, f.v_ref, f.omega_ref, f.ref.v_ref, f.ref.omega_ref,
        f.gap, f.e_lat, f.kf_x[0], f.kf_x[1], float(f.tracking), f.last_seen)
    plan = f._plan
    if plan is None:
        return _EMPTY_QUEUE
    cs[[B.SP_V, B.SP_A, B.SP_T, B.SP_E0, B.SP_E1, B.SP_E2, B.SP_QH, B.SP_QN]] = (
        plan.v, plan.a, plan._t, *plan._active, 0.0, len(plan._queue))
    return np.array(plan._queue, dtype=float).reshape(-1, 3) if plan._queue else _EMPTY_QUEUE


def unpack_state(f: FollowerBlock, cs: np.ndarray, FQ: np.ndarray) -> None:
    """The kernel's numbers back into the follower (what its 1 kHz part changed)."""
    f.x, f.y, f.psi = float(cs[B.FO_X]), float(cs[B.FO_Y]), float(cs[B.FO_PSI])
    f.v_odo, f.v_odo_f, f._k = float(cs[B.FO_VODO]), float(cs[B.FO_VODOF]), int(cs[B.FO_K])
    f.v_ref = float(cs[B.FO_VREF])
    f.ref.v_ref, f.ref.omega_ref = float(cs[B.FO_RV]), float(cs[B.FO_RW])
    plan = f._plan
    if plan is not None:
        plan.v, plan.a, plan._t = float(cs[B.SP_V]), float(cs[B.SP_A]), float(cs[B.SP_T])
        plan._active = (float(cs[B.SP_E0]), float(cs[B.SP_E1]), float(cs[B.SP_E2]))
        qh, qn = int(cs[B.SP_QH]), int(cs[B.SP_QN])
        plan._queue = deque((float(a), float(b), float(c)) for a, b, c in FQ[qh:qh + qn].tolist())


def unpack_probe(f: FollowerBlock, pr: np.ndarray) -> None:
    f.probe[:] = pr[:len(SIGNALS)].tolist()


class CompiledPredict:
    """``SpeedPlan.predict`` compiled (:func:`~pr_sim.sim.compiled.blocks_follow.plan_predict`, the same bits): the
    driver sets it on the plan for the span of one ``_follow`` call (an instance attribute over the method)."""

    def __init__(self, plan: SpeedPlan) -> None:
        self.plan = plan

    def __call__(self, out: np.ndarray, dt_p: float, substeps: int = 4) -> None:
        pl = self.plan
        p, q = pl.p, pl._queue
        pending = np.array(q, dtype=float).reshape(-1, 3) if q else _EMPTY_QUEUE
        e0, d0, r0 = pl._active
        BF.plan_predict(pl.v, pl.a, pl._t, e0, d0, r0, pending, len(q), p.k_v, p.accel, p.jerk, p.tau_a, p.v_max,
                        p.rate_horizon, out, dt_p, substeps)


def at_pause(f: FollowerBlock, s: Measurements, cs: np.ndarray, FQ: np.ndarray) -> np.ndarray:
    """The Python part of ``FollowerBlock.update`` at a step the kernel stopped in; returns the new queue array."""
    unpack_state(f, cs, FQ)
    g = s.ground
    if f._kerb is not None and g is not None and g.seq:  # a new cast (the watch skips one it has seen)
        f._kerb.on_cast(g, s.att_pitch, f._pose_at(g.stamp))
    sc = s.scan
    if sc is not None and sc.seq != f._seq:
        f._seq = sc.seq
        f._on_scan(s)
    if (f._k - 1) % f.p.update_steps == 0:
        plan = f._plan
        if plan is None or type(plan) is not SpeedPlan or type(plan.predict) is not MethodType:
            f._follow(s.t)
        else:
            plan.predict = CompiledPredict(plan)  # type: ignore[method-assign]
            try:
                f._follow(s.t)
            finally:
                del plan.predict
    return pack_state(f, cs)


def scan_due(f: FollowerBlock, s: Measurements) -> bool:
    """A new scan for the follower at this step, or a new cast of the downward range finder for its kerb watch
    (the kernel must stop in it). Both arrive at a world tick, so at the first step of a kernel call."""
    sc = s.scan
    if sc is not None and sc.seq != f._seq:
        return True
    g, kw = s.ground, f._kerb
    return bool(kw is not None and g is not None and g.seq and g.seq != kw._seq)
