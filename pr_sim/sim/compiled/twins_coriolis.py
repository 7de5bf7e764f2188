"""The twin of C_WIP with the turn compensation (``wip_coriolis = true``, controllers/wip_coriolis.py).

:class:`~pr_sim.controllers.wip_coriolis.CoriolisWipController` is C_WIP (the
:class:`~pr_sim.controllers.wip.WipController` twin, unchanged) whose plan is a
``_CompensatedPlan``: its pitch plan (a PitchPlan, or None without
``wip_feedforward``) and a TurnPlan. The kernel steps both
(:func:`pr_sim.sim.compiled.blocks.wip`: ``turn_plan``, then ``pitch_plan``, their
sums as ``_CompensatedPlan.update`` forms them). As for the PitchPlan, the turn
plan's work on a new preview is the block's own Python (``TurnPlan._plan``, run
by :func:`preview` when the preview changed); its anticausal half, quasi-static
lean and Q_wheel go to the kernel as the rows of ``arr['WT']``.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from pr_sim.controllers.wip_coriolis import CoriolisWipController, TurnPlan
from pr_sim.sim.compiled import blocks as B

_STATE = (B.CW_PAST, B.CW_XPREV, B.CW_FUTF, B.CW_XF, B.CW_PSI, B.CW_PSID, B.CW_UFF, B.CW_QW)


def pack(b: CoriolisWipController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    from pr_sim.sim.compiled.twins import _pack_wip_core

    cplan = b._plan
    _pack_wip_core(b, cplan.plan, cp, cs)
    tp: TurnPlan = cplan.turn
    ff = tp.ff
    cp[[B.CW_ON, B.CW_A, B.CW_C, B.CW_AL, B.CW_SM, B.CW_W, B.CW_M12, B.CW_D]] = (
        1.0, tp._a, tp._c, tp._alpha, ff.smoothing, ff.w, ff.m12, ff.d)
    cs[list(_STATE)] = (tp._past, tp._x_prev, tp._fut_f, tp._x_f, tp.psi_ref, tp.psi_dot_ref, tp.u_ff, tp._qw)
    cs[B.CW_PON] = 0.0


def unpack(b: CoriolisWipController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    from pr_sim.sim.compiled.twins import _unpack_wip_core

    cplan = b._plan
    _unpack_wip_core(b, cplan.plan, cs)
    tp = cplan.turn
    (tp._past, tp._x_prev, tp._fut_f, tp._x_f, tp.psi_ref, tp.psi_dot_ref, tp.u_ff,
     tp._qw) = cs[list(_STATE)].tolist()
    psi, psi_dot, u = tp.psi_ref, tp.psi_dot_ref, tp.u_ff  # _CompensatedPlan.update's sums
    pp = cplan.plan
    if pp is not None:
        psi, psi_dot, u = pp.psi_ref + psi, pp.psi_dot_ref + psi_dot, pp.u_ff + u
    cplan.psi_ref, cplan.psi_dot_ref, cplan.u_ff = psi, psi_dot, u


def preview(b: CoriolisWipController, pv: Any, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    """What the pitch plan's and TurnPlan._future do on a new preview: the choice (planned or not) and the plan."""
    from pr_sim.sim.compiled.twins import _preview_pitch

    cplan = b._plan
    _preview_pitch(cplan.plan, pv, cs, arr)
    tp = cplan.turn
    on = not (pv is None or pv.version == 0 or pv.n < 2 or pv.v_ref is None or pv.omega_ref is None)
    cs[B.CW_PON] = float(on)
    if on:
        if pv.version != tp._version or pv is not tp._pv:
            tp._plan(pv)
        if arr.get("_WT") is not tp._F:
            arr["_WT"], arr["WT"] = tp._F, np.array([tp._F, tp._X, tp._W], dtype=float)
        cs[B.CW_PT0], cs[B.CW_PDT] = tp._pt0, tp._pdt


def step(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: float,
         pr: np.ndarray) -> float:
    from pr_sim.sim.compiled.twins import _NO_TURN, _plan_arrays

    return B.wip(cp, cs, mv, u, pr, *_plan_arrays(arr, "WF", "WX"), arr.get("WT", _NO_TURN))
