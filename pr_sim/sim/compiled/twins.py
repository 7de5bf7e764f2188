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
from pr_sim.controllers.wip import WipController
from pr_sim.controllers.yaw_rate import YawRateController
from pr_sim.sim.compiled import blocks as B
from pr_sim.sim.compiled.structure import TWINNED


@dataclass(frozen=True)
class Twin:
    """How one block class maps to the kernel's vectors."""

    pack: Callable[[Any, np.ndarray, np.ndarray, dict[str, np.ndarray]], None]
    """(block, cp, cs, arrays): write its parameters and state (arrays: 'M', 'buf' for the state space)."""
    unpack: Callable[[Any, np.ndarray, dict[str, np.ndarray]], None]
    """(block, cs, arrays): write the kernel's state back into the block."""
    slot: str
    """'R', 'wip', 'yaw', 'mixer' or 'roll'."""
    step: Callable[..., Any]
    """(cp, cs, arrays, mv, u, probe) -> the block's output: one call of the twin, as the kernel makes it
    (for the tests that hold each twin to its block)."""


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
    p = b.p
    cp[[B.W_ALPHA, B.W_DT, B.W_R, B.W_KP, B.W_KW, B.W_KPR, B.W_KI, B.W_ILIM]] = (
        b._alpha, p.dt, p.wheel_radius, p.k_pitch, p.k_wheel_rate, p.k_pitch_rate, p.k_int, p.int_limit)
    cs[[B.W_PITCH, B.W_V, B.W_INT, B.W_INIT, B.W_ROLL, B.W_COS, B.W_SIN]] = (
        b.pitch, b.v, b._int, float(b._init), b._roll, b._cos, b._sin)


def _unpack_wip(b: WipController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    b.pitch, b.v, b._int = float(cs[B.W_PITCH]), float(cs[B.W_V]), float(cs[B.W_INT])
    b._init = bool(cs[B.W_INIT])
    b._roll, b._cos, b._sin = float(cs[B.W_ROLL]), float(cs[B.W_COS]), float(cs[B.W_SIN])
    b.probe[0], b.probe[1] = b.v, b.pitch


# --- C_omega ---
def _pack_yaw(b: YawRateController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    p = b.p
    slip = p.slip_threshold is not None
    cp[[B.Y_K, B.Y_SLIP, B.Y_THR, B.Y_HOLD, B.Y_KR, B.Y_KI, B.Y_DT, B.Y_ILIM]] = (
        b._k, float(slip), p.slip_threshold if slip else 0.0, p.slip_hold, p.k_rate, p.k_int, p.dt, p.int_limit)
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
    return 0.0


register_twin(ReferenceGenerator, Twin(_pack_r, _unpack_r, "R", _step_r))
register_twin(WipController, Twin(_pack_wip, _unpack_wip, "wip", lambda cp, cs, a, mv, u, pr: B.wip(cp, cs, mv, u, pr)))
register_twin(YawRateController, Twin(_pack_yaw, _unpack_yaw, "yaw",
                                      lambda cp, cs, a, mv, u, pr: B.yaw(cp, cs, mv, u, pr)))
register_twin(Mixer, Twin(_pack_mixer, _nothing, "mixer", lambda cp, cs, a, mv, u, pr: B.mixer(cp, u[0], u[1])))
register_twin(LateralAccelRollController, Twin(_pack_lateral, _unpack_lateral, "roll", _step_roll))
register_twin(RollAngleController, Twin(_pack_angle, _unpack_angle, "roll", _step_roll))
register_twin(NoRollTorque, Twin(_pack_none, _nothing, "roll", _step_roll))
if {cls: tw.slot for cls, tw in TWINS.items()} != TWINNED:  # the numba-free precheck must know every twin
    raise ImportError("pr_sim.sim.compiled.structure.TWINNED is out of step with the twins registered here")


def user_roll(block: Any) -> Any | None:
    """The block a guard wraps, if it opted into the compiled path (``fast_kernel`` and ``fast_state``)."""
    inner = getattr(block, "inner", None)
    if inner is not None and callable(getattr(inner, "fast_kernel", None)) and \
            isinstance(getattr(inner, "fast_state", None), np.ndarray):
        return inner
    return None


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


def fig4_blocks(c: Any) -> tuple[list[Any], str]:
    """Fig. 4's blocks in kernel order (R, C_WIP, C_omega, Q, C_roll), or ([], why the kernel cannot run them)."""
    if type(c) is not Fig4Controller:
        return [], f"controller {type(c).__name__} has no compiled twin"
    if c.follower is not None:
        return [], f"follower {type(c.follower).__name__} has no compiled twin"
    blocks = [c.reference, c.wip, c.yaw, c.mixer, c.roll]
    for b, slot in zip(blocks, ("R", "wip", "yaw", "mixer", "roll")):
        tw = twin_of(b)
        if tw is None and not (slot == "roll" and user_roll(b) is not None):
            return [], f"{slot} block {type(b).__name__} has no compiled twin"
        if tw is not None and tw.slot != slot:
            return [], f"{type(b).__name__} is not a {slot} block"
    if c.wip._plan is not None:
        return [], "C_WIP's reference feed-forward (wip_feedforward) has no compiled twin"
    return blocks, ""


def pack(c: Fig4Controller, blocks: list[Any]) -> Packed:
    """The vectors of Fig. 4's blocks (after their reset)."""
    cp, cs, arr = np.zeros(B.NCP), np.zeros(B.NCS), {"M": np.zeros((1, 1)), "buf": np.zeros((2, 1))}
    for b in blocks[:4]:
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
    return Packed(cp, cs, np.ascontiguousarray(arr["M"]), np.ascontiguousarray(arr["buf"]), us, pr, user)


def unpack(c: Fig4Controller, blocks: list[Any], pk: Packed) -> None:
    """Write the kernel's state back into the blocks and the diagram's probe."""
    arr = {"M": pk.M, "buf": pk.buf}
    for b in blocks:
        tw = twin_of(b)
        if tw is not None:
            tw.unpack(b, pk.cs, arr)
    c.probe[:] = pk.pr.tolist()
    c.reference.probe[0] = c.probe[0]
    roll = blocks[4]
    n = len(getattr(roll, "probe", None) or ())
    if n and isinstance(roll.probe, list):
        roll.probe[:] = c.probe[4:4 + n]
