"""The registry of compiled twins: each built-in block class, and how its numbers go to and from the kernel.

A twin is registered against its Python block's *exact* class
(:func:`register_twin`): a subclass, a wrapped block or an unknown block has
no twin, and a run whose controller holds one runs the Python path (saying
which block). ``pack`` copies the block's parameters and state (after its
``reset``) into the kernel's vectors; ``unpack`` writes the state back after
each :meth:`~pr_sim.sim.loop.ClosedLoop.advance`, so the Python objects stay
what the Python path would have left (``Simulation.step`` users read them).
tests/test_compiled_twins.py steps every registered twin against its block on
the same inputs and requires the same bits.

A user's C_roll opts in by carrying ``fast_kernel`` (a numba ``njit``
function ``(state, mv, theta_ref) -> tau``) and ``fast_state`` (a float64
array it owns); see docs/performance.md.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pr_sim.controllers.fig4 import Fig4Controller
from pr_sim.controllers.mixer import Mixer
from pr_sim.controllers.reference import ReferenceGenerator
from pr_sim.controllers.roll_angle import RollAngleController
from pr_sim.controllers.roll_lateral_accel import LateralAccelRollController
from pr_sim.controllers.roll_none import NoRollTorque
from pr_sim.controllers.roll_preview import PreviewRollController
from pr_sim.controllers.follower import FollowerBlock
from pr_sim.controllers.wip import WipController
from pr_sim.controllers.yaw_rate import YawRateController
from pr_sim.interface import signals_of
from pr_sim.sim.compiled import blocks as B
from pr_sim.sim.compiled.structure import TWINNED, unsupported_config, unsupported_diagram


@dataclass(frozen=True)
class Twin:
    """How one block class maps to the kernel's vectors."""

    pack: Callable[[Any, np.ndarray, np.ndarray, dict[str, np.ndarray]], None]
    """(block, cp, cs, arrays): write its parameters and state (arrays: 'M', 'buf' for the state space)."""
    unpack: Callable[[Any, np.ndarray, dict[str, np.ndarray]], None]
    """(block, cs, arrays): write the kernel's state back into the block."""
    slot: str
    """'R', 'wip', 'yaw', 'mixer', 'roll' or 'follower'."""
    step: Callable[..., Any]
    """(cp, cs, arrays, mv, u, probe) -> the block's output: one call of the twin, as the kernel makes it
    (for the tests that hold each twin to its block)."""
    preview: Callable[[Any, Any, np.ndarray, dict[str, np.ndarray]], None] | None = None
    """(block, preview, cs, arrays): for a block that reads the references to come, what its ``_future`` does
    on a new preview (it plans with the block's own ``_plan``); called after ``pack`` and whenever the preview
    may have changed (a follower's step)."""


TWINS: dict[type, Twin] = {}


def register_twin(cls: type, twin: Twin) -> None:
    """Register ``twin`` for blocks of exactly class ``cls``."""
    TWINS[cls] = twin


def twin_of(block: Any) -> Twin | None:
    return TWINS.get(type(block))


# --- R ---
def _pack_r(b: ReferenceGenerator, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    cp[B.R_G] = b._g


def _unpack_r(b: ReferenceGenerator, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    pass


# --- C_WIP ---
def _pack_wip(b: WipController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    _pack_wip_core(b, b._plan, cp, cs)


def _pack_wip_core(b: WipController, plan: Any, cp: np.ndarray, cs: np.ndarray) -> None:
    """C_WIP's numbers with its pitch plan ``plan`` (a PitchPlan or None)."""
    p = b.p
    cp[[B.W_ALPHA, B.W_DT, B.W_R, B.W_KP, B.W_KW, B.W_KPR, B.W_KI, B.W_ILIM]] = (
        b._alpha, p.dt, p.wheel_radius, p.k_pitch, p.k_wheel_rate, p.k_pitch_rate, p.k_int, p.int_limit)
    cs[[B.W_PITCH, B.W_V, B.W_INT, B.W_INIT, B.W_ROLL, B.W_COS, B.W_SIN]] = (
        b.pitch, b.v, b._int, float(b._init), b._roll, b._cos, b._sin)
    cp[B.W_FF] = float(plan is not None)
    cp[B.W_NPR] = len(WipController.signals)
    if plan is not None:
        ff = plan.ff
        cp[[B.WF_A, B.WF_C, B.WF_AL, B.WF_SM, B.WF_W, B.WF_LPA, B.WF_M11, B.WF_M12, B.WF_D]] = (
            plan._a, plan._c, plan._alpha, ff.smoothing, ff.w, ff.lean_per_alpha, ff.m11, ff.m12, ff.d)
        cs[[B.WF_PAST, B.WF_XPREV, B.WF_VPREV, B.WF_FUTF, B.WF_XF, B.WF_PSI, B.WF_PSID, B.WF_UFF]] = (
            plan._past, plan._x_prev, plan._v_prev, plan._fut_f, plan._x_f, plan.psi_ref, plan.psi_dot_ref,
            plan.u_ff)


def _unpack_wip(b: WipController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    _unpack_wip_core(b, b._plan, cs)


def _unpack_wip_core(b: WipController, plan: Any, cs: np.ndarray) -> None:
    b.pitch, b.v, b._int = float(cs[B.W_PITCH]), float(cs[B.W_V]), float(cs[B.W_INT])
    b._init = bool(cs[B.W_INIT])
    b._roll, b._cos, b._sin = float(cs[B.W_ROLL]), float(cs[B.W_COS]), float(cs[B.W_SIN])
    b.probe[0], b.probe[1] = b.v, b.pitch
    if plan is not None:
        plan._past, plan._x_prev, plan._v_prev = float(cs[B.WF_PAST]), float(cs[B.WF_XPREV]), float(cs[B.WF_VPREV])
        plan._fut_f, plan._x_f = float(cs[B.WF_FUTF]), float(cs[B.WF_XF])
        plan.psi_ref, plan.psi_dot_ref, plan.u_ff = float(cs[B.WF_PSI]), float(cs[B.WF_PSID]), float(cs[B.WF_UFF])


def _preview_wip(b: WipController, pv: Any, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    _preview_pitch(b._plan, pv, cs, arr)


def _preview_pitch(plan: Any, pv: Any, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    """PitchPlan._future's choice and plan (wip_feedforward.py) for C_WIP's pitch plan ``plan`` (or None)."""
    if plan is None:
        return
    on = not (pv is None or pv.version == 0 or pv.n < 2 or pv.v_ref is None)
    cs[B.WF_ON] = float(on)
    if on:
        if pv.version != plan._version or pv is not plan._pv:
            plan._plan(pv)
        if arr.get("_WF") is not plan._F:
            arr["_WF"], arr["WF"], arr["WX"] = plan._F, np.array(plan._F, dtype=float), np.array(plan._X, dtype=float)
        cs[B.WF_PT0], cs[B.WF_PDT] = plan._pt0, plan._pdt


# --- C_omega ---
def _pack_yaw(b: YawRateController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    p = b.p
    slip = p.slip_threshold is not None
    cp[[B.Y_K, B.Y_SLIP, B.Y_THR, B.Y_HOLD, B.Y_KR, B.Y_KI, B.Y_DT, B.Y_ILIM, B.Y_NPR, B.YH_ON]] = (
        b._k, float(slip), p.slip_threshold if slip else 0.0, p.slip_hold, p.k_rate, p.k_int, p.dt, p.int_limit,
        len(YawRateController.signals), 0.0)
    ok = not (math.isnan(b._att[0]) or math.isnan(b._att[1]))
    cs[[B.Y_OMEGA, B.Y_INT, B.Y_SLIPPING, B.Y_TRUST, B.Y_ATT_OK, B.Y_ATT_R, B.Y_ATT_P, B.Y_W0, B.Y_W1, B.Y_W2]] = (
        b.omega, b._int, float(b.slipping), b._trust_at, float(ok), b._att[0], b._att[1], *b._w)


def _unpack_yaw(b: YawRateController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    b.omega, b._int = float(cs[B.Y_OMEGA]), float(cs[B.Y_INT])
    b.slipping, b._trust_at = bool(cs[B.Y_SLIPPING]), float(cs[B.Y_TRUST])
    if cs[B.Y_ATT_OK]:
        b._att = (float(cs[B.Y_ATT_R]), float(cs[B.Y_ATT_P]))
        b._w = (float(cs[B.Y_W0]), float(cs[B.Y_W1]), float(cs[B.Y_W2]))
    b.probe[0] = b.omega


# --- Q ---
def _pack_mixer(b: Mixer, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    cp[B.Q_K] = b._k


# --- C_roll: the paper's ---
def _pack_lateral(b: LateralAccelRollController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    guard = b._guard_rate is not None
    cp[[B.ROLL_KIND, B.L_N, B.L_LIM, B.L_GUARD, B.L_GRATE, B.L_GALPHA, B.L_GHOLD]] = (
        B.ROLL_LATERAL, b._n, b._lim, float(guard), b._guard_rate if guard else 0.0, b._guard_alpha,
        b._p.lift_guard_hold)
    cs[[B.L_CUR, B.L_TAU, B.L_HRATE, B.L_GUNTIL, B.L_REJ, B.L_GSTEPS]] = (
        b._cur, b._tau, b.housing_rate, b._guard_until, b.rejected, b.guard_steps)
    arr["M"] = b._M
    arr["buf"] = np.array(b._buf)


def _unpack_lateral(b: LateralAccelRollController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    b._cur, b._tau = int(cs[B.L_CUR]), float(cs[B.L_TAU])
    b.housing_rate, b._guard_until = float(cs[B.L_HRATE]), float(cs[B.L_GUNTIL])
    b.rejected, b.guard_steps = int(cs[B.L_REJ]), int(cs[B.L_GSTEPS])
    b._buf[0][:] = arr["buf"][0]
    b._buf[1][:] = arr["buf"][1]


# --- C_roll: the paper's with the preview feed-forward ---
def _pack_preview(b: PreviewRollController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    _pack_lateral(b, cp, cs, arr)
    cp[[B.ROLL_KIND, B.P_A, B.P_C, B.P_TF, B.P_AL, B.P_W0SQ, B.P_J]] = (
        B.ROLL_PREVIEW, b._a, b._c, b._tf, b._alpha, b._w0sq, b._p.J)
    cs[[B.P_PAST, B.P_THPREV, B.P_FUTF, B.P_BALF]] = (b._past, b._th_prev, b._fut_f, b._bal_f)


def _unpack_preview(b: PreviewRollController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    _unpack_lateral(b, cs, arr)
    b._past, b._th_prev = float(cs[B.P_PAST]), float(cs[B.P_THPREV])
    b._fut_f, b._bal_f = float(cs[B.P_FUTF]), float(cs[B.P_BALF])


def _preview_roll(b: PreviewRollController, pv: Any, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    """PreviewRollController._future's choice and plan (roll_preview.py)."""
    on = b.use_preview and pv is not None and pv.version != 0 and pv.n != 0
    cs[B.P_ON] = float(on)
    if on:
        if pv.version != b._version or pv is not b._pv_obj:
            b._plan(pv)
        if arr.get("_PF") is not b._F:
            arr["_PF"], arr["PF"], arr["PB"] = b._F, np.array(b._F, dtype=float), np.array(b._bal, dtype=float)
        cs[B.P_PT0], cs[B.P_PDT] = b._pt0, b._pdt


# --- C_roll: roll angle, none ---
def _pack_angle(b: RollAngleController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    cp[[B.ROLL_KIND, B.A_KP, B.A_KI, B.A_KD, B.A_LIM, B.A_DT, B.A_ILIM]] = (
        B.ROLL_ANGLE, b.kp, b.ki, b.kd, b.limit, b.dt, b.p.int_limit)
    cs[[B.A_INT, B.A_LAST]] = (b._int, b._last)


def _unpack_angle(b: RollAngleController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    b._int, b._last = float(cs[B.A_INT]), float(cs[B.A_LAST])


def _pack_none(b: NoRollTorque, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    cp[B.ROLL_KIND] = B.ROLL_NONE


def _nothing(b: Any, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    pass


_NO_PLAN = np.zeros(1)
_NO_TURN = np.zeros((3, 1))
"""WT of a C_WIP without the turn compensation."""


def _plan_arrays(arr: dict[str, np.ndarray], *names: str) -> tuple[np.ndarray, ...]:
    return tuple(arr.get(n, _NO_PLAN) for n in names)


def _step_wip(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: float,
              pr: np.ndarray) -> float:
    return B.wip(cp, cs, mv, u, pr, *_plan_arrays(arr, "WF", "WX"), arr.get("WT", _NO_TURN))


def _step_r(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: Any,
            pr: np.ndarray) -> float:
    out = B.reference(cp, u.v_ref, u.omega_ref)  # u: References
    pr[0] = out
    return out


def _step_roll(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: float,
               pr: np.ndarray) -> float:
    kind = int(cp[B.ROLL_KIND])
    if kind == B.ROLL_LATERAL:
        return B.lateral_accel(cp, cs, arr["M"], arr["buf"], mv, u, pr)
    if kind == B.ROLL_ANGLE:
        return B.roll_angle(cp, cs, mv, u)
    if kind == B.ROLL_PREVIEW:
        return B.preview_roll(cp, cs, arr["M"], arr["buf"], *_plan_arrays(arr, "PF", "PB"), mv, u, pr)
    return 0.0


def _register_more() -> None:
    """The twins in their own modules (their blocks were changing in the same wave)."""
    from pr_sim.controllers.roll_robust import RobustLateralAccelController
    from pr_sim.sim.compiled import twins_robust

    register_twin(RobustLateralAccelController, Twin(twins_robust.pack, twins_robust.unpack, "roll", twins_robust.step))
    from pr_sim.controllers.roll_adaptive import AdaptiveLateralAccelController
    from pr_sim.controllers.wip_robust import ScheduledWipController
    from pr_sim.sim.compiled import twins_adaptive as TA

    register_twin(AdaptiveLateralAccelController, Twin(TA.pack, TA.unpack, "roll", TA.step))
    register_twin(ScheduledWipController, Twin(TA.pack_scheduled, TA.unpack_scheduled, "wip", TA.step_scheduled,
                                               _preview_wip))
    from pr_sim.controllers.yaw_heading import HeadingHoldController
    from pr_sim.sim.compiled import twins_yaw as TY

    register_twin(HeadingHoldController, Twin(TY.pack, TY.unpack, "yaw", TY.step))
    from pr_sim.controllers.yaw_grip import GripMixer, GripYawController

    register_twin(GripYawController, Twin(TY.pack_grip, TY.unpack_grip, "yaw", TY.step_grip))
    register_twin(GripMixer, Twin(TY.pack_grip_mixer, _nothing, "mixer", TY.step_grip_mixer))
    from pr_sim.controllers.wip_coriolis import CoriolisWipController
    from pr_sim.sim.compiled import twins_coriolis as TC

    register_twin(CoriolisWipController, Twin(TC.pack, TC.unpack, "wip", TC.step, TC.preview))


def _pack_follower(b: FollowerBlock, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    from pr_sim.sim.compiled import follow

    arr["FQ"] = follow.pack(b, cp, cs)
    arr["HIST"] = b._hist


def _unpack_follower(b: FollowerBlock, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    from pr_sim.sim.compiled import follow

    follow.unpack_state(b, cs, arr["FQ"])


def _step_follower(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: Any,
                   pr: np.ndarray) -> Any:
    """One control period of the follower as the kernel and the driver run it (u: (block, Measurements))."""
    from pr_sim.sim.compiled import blocks_follow as BF, follow

    b, meas = u
    fk = BF.follow_pre(cp, cs, mv, arr["HIST"], arr["FQ"])
    if (fk - 1) % int(cp[B.FO_UPD]) == 0 or follow.scan_due(b, meas):
        arr["FQ"] = follow.at_pause(b, meas, cs, arr["FQ"])
    BF.follow_post(cp, cs, mv, pr)
    return float(cs[B.FO_RV]), float(cs[B.FO_RW])


register_twin(ReferenceGenerator, Twin(_pack_r, _unpack_r, "R", _step_r))
register_twin(WipController, Twin(_pack_wip, _unpack_wip, "wip", _step_wip, _preview_wip))
register_twin(YawRateController, Twin(_pack_yaw, _unpack_yaw, "yaw",
                                      lambda cp, cs, a, mv, u, pr: B.yaw(cp, cs, mv, u, pr)))
register_twin(Mixer, Twin(_pack_mixer, _nothing, "mixer", lambda cp, cs, a, mv, u, pr: B.mixer(cp, u[0], u[1])))
register_twin(LateralAccelRollController, Twin(_pack_lateral, _unpack_lateral, "roll", _step_roll))
register_twin(RollAngleController, Twin(_pack_angle, _unpack_angle, "roll", _step_roll))
register_twin(NoRollTorque, Twin(_pack_none, _nothing, "roll", _step_roll))
register_twin(PreviewRollController, Twin(_pack_preview, _unpack_preview, "roll", _step_roll, _preview_roll))
register_twin(FollowerBlock, Twin(_pack_follower, _unpack_follower, "follower", _step_follower))
_register_more()
if {cls: tw.slot for cls, tw in TWINS.items()} != TWINNED:  # the numba-free precheck must know every twin
    raise ImportError("pr_sim.sim.compiled.structure.TWINNED is out of step with the twins registered here")


def user_roll(block: Any) -> Any | None:
    """The block a guard wraps, if it opted into the compiled path (``fast_kernel`` and ``fast_state``)."""
    inner = getattr(block, "inner", None)
    if inner is not None and callable(getattr(inner, "fast_kernel", None)) and \
            isinstance(getattr(inner, "fast_state", None), np.ndarray):
        return inner
    return None


def roll_probe_start(cp: np.ndarray, po: int) -> int:
    """Where C_roll's signals start in the diagram's probe: after the follower's (``po``), R's, C_WIP's and C_omega's
    (as the kernel's ``prl``)."""
    return po + 1 + int(cp[B.W_NPR]) + int(cp[B.Y_NPR])


@dataclass
class Packed:
    """Fig. 4's blocks as the kernel's vectors."""

    cp: np.ndarray
    cs: np.ndarray
    M: np.ndarray
    buf: np.ndarray
    us: np.ndarray
    pr: np.ndarray
    user: Any | None
    """The user's C_roll (its ``fast_kernel`` runs), or None."""
    arr: dict[str, np.ndarray]
    """Every block's arrays: 'M', 'buf' (C_roll's state space), 'PF', 'PB' (the preview C_roll's plan), 'WF', 'WX'
    (C_WIP's feed-forward plan), 'WT' (its turn compensation's plan), 'HIST', 'FQ' (the follower's odometry history
    and its plan's queue)."""
    po: int = 0
    """Where R's signal starts in the diagram's probe (after the follower's)."""

    @property
    def roll_probe(self) -> np.ndarray:
        """C_roll's part of the diagram's probe (a view)."""
        prl = roll_probe_start(self.cp, self.po)
        return self.pr[prl:prl + max(0, len(self.pr) - prl)]

    def plans(self) -> tuple[np.ndarray, ...]:
        """(PF, PB, WF, WX, WT, HIST, FQ, SNAP) for the kernel."""
        a = self.arr
        return (*(a.get(n, _NO_PLAN) for n in ("PF", "PB", "WF", "WX")), a.get("WT", _NO_TURN),
                *(a.get(n, _NO_PLAN2) for n in ("HIST", "FQ")), a.get("SNAP", _NO_PLAN))


_NO_PLAN2 = np.zeros((1, 3))


def fig4_blocks(c: Any) -> tuple[list[Any], str]:
    """Fig. 4's blocks in kernel order (R, C_WIP, C_omega, Q, C_roll[, follower]), or ([], why the kernel cannot
    run them)."""
    if type(c) is not Fig4Controller:
        return [], f"controller {type(c).__name__} has no compiled twin"
    why = unsupported_diagram(c)
    if why:
        return [], why
    blocks = [c.reference, c.wip, c.yaw, c.mixer, c.roll]
    slots = ["R", "wip", "yaw", "mixer", "roll"]
    if c.follower is not None:
        blocks.append(c.follower)
        slots.append("follower")
    for b, slot in zip(blocks, slots):
        tw = twin_of(b)
        if tw is None and not (slot == "roll" and user_roll(b) is not None):
            return [], f"{slot} block {type(b).__name__} has no compiled twin"
        if tw is not None and tw.slot != slot:
            return [], f"{type(b).__name__} is not a {slot} block"
        why = unsupported_config(b)
        if why:
            return [], why
    return blocks, ""


def diagram_preview(c: Fig4Controller, loop_ref: Any) -> Any:
    """The preview Fig. 4 hands its blocks: the follower's, or the loop's (the scenario's timeline)."""
    return c.follower.ref.preview if c.follower is not None else loop_ref.preview


def sync_previews(c: Fig4Controller, blocks: list[Any], pk: Packed, pv: Any) -> None:
    """Each preview-reading block takes ``pv`` as its update would (``c.wip.preview = ref.preview``), planning anew
    if it changed; its plan's arrays go to the kernel."""
    for b in blocks:
        tw = twin_of(b)
        if tw is not None and tw.preview is not None:
            b.preview = pv
            tw.preview(b, pv, pk.cs, pk.arr)


def pack(c: Fig4Controller, blocks: list[Any], loop_ref: Any = None) -> Packed:
    """The vectors of Fig. 4's blocks (after their reset)."""
    cp, cs, arr = np.zeros(B.NCP), np.zeros(B.NCS), {"M": np.zeros((1, 1)), "buf": np.zeros((2, 1))}
    for b in blocks[:4] + blocks[5:]:
        TWINS[type(b)].pack(b, cp, cs, arr)
    roll = blocks[4]
    user = None
    if twin_of(roll) is not None:
        TWINS[type(roll)].pack(roll, cp, cs, arr)
    else:
        user = user_roll(roll)
        cp[B.ROLL_KIND] = B.ROLL_USER
    pr = np.array(c.probe, dtype=float)
    us = user.fast_state if user is not None else np.zeros(1)
    arr["M"], arr["buf"] = np.ascontiguousarray(arr["M"]), np.ascontiguousarray(arr["buf"])
    po = len(signals_of(c.follower)) if c.follower is not None else 0
    pk = Packed(cp, cs, arr["M"], arr["buf"], us, pr, user, arr, po)
    if loop_ref is not None:
        sync_previews(c, blocks, pk, diagram_preview(c, loop_ref))
    return pk


def unpack(c: Fig4Controller, blocks: list[Any], pk: Packed) -> None:
    """Write the kernel's state back into the blocks and the diagram's probe."""
    arr = pk.arr
    for b in blocks:
        tw = twin_of(b)
        if tw is not None:
            tw.unpack(b, pk.cs, arr)
    c.probe[:] = pk.pr.tolist()
    po = pk.po
    if c.follower is not None:
        c.follower.probe[:] = c.probe[:po]
    c.reference.probe[0] = c.probe[po]
    roll = blocks[4]
    n = len(getattr(roll, "probe", None) or ())
    prl = roll_probe_start(pk.cp, po)
    if n and isinstance(roll.probe, list):
        roll.probe[:] = c.probe[prl:prl + n]
