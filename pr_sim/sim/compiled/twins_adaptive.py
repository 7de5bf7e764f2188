"""The twins of ``lateral-accel-adaptive`` and the scheduled C_WIP (``wip_design = "scheduled"``).

See :mod:`pr_sim.sim.compiled.blocks_adaptive`. At a step the kernel leaves to
Python (``PAUSE_ROLL``: a retune, a fallback's start), :func:`python_step`
writes the kernel's numbers into the block, runs its own ``update`` and reads
them back (its matrix is shared with the kernel: a retune rewrites it in place).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from pr_sim.controllers import wip_robust
from pr_sim.controllers.roll_adaptive import AdaptiveLateralAccelController
from pr_sim.controllers.wip_robust import ScheduledWipController
from pr_sim.interface import Measurements
from pr_sim.sim.compiled import blocks as B
from pr_sim.sim.compiled import blocks_adaptive as BA

_STATE = (B.AD_T0, B.AD_GXP, B.AD_GSEEN, B.AD_ROLLLP, B.AD_NEXT, B.AD_SAT, B.AD_FBUNTIL, B.AD_GXLP, B.AD_J,
          B.AD_MH, B.AD_SCALE, B.AD_HOLDREF, B.AD_FBSTEPS, B.FB_INT, B.FB_LAST)


def pack(b: AdaptiveLateralAccelController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    from pr_sim.sim.compiled.twins import _pack_lateral

    _pack_lateral(b, cp, cs, arr)
    a, est = b.adaptive, b._est
    cp[B.ROLL_KIND] = B.ROLL_ADAPTIVE
    (c0, s0), (c1, s1) = est._rot
    cp[[B.AD_DT, B.AD_K, B.AD_REFAL, B.AD_WARM, B.AD_FB, B.AD_SATT, B.AD_HOLDT, B.AD_RD, B.AD_WASHAL, B.AD_AMP,
        B.AD_LA, B.AD_ROT0C, B.AD_ROT0S, B.AD_ROT1C, B.AD_ROT1S]] = (
        b._robot.dt, b._base.k, b._ref_alpha, a.warmup, float(a.fallback), a.sat_time, a.hold_time, a.rate_damping,
        b._wash_alpha, est.p.amplitude, est._a, c0, s0, c1, s1)
    pack_state(b, cp, cs)
    arr["SNAP"] = np.zeros(B.NCS + arr["buf"].size + 16)


def pack_state(b: AdaptiveLateralAccelController, cp: np.ndarray, cs: np.ndarray) -> None:
    """The state a Python step may change: the estimator's, the schedule's, the fallback loop's (and its gains)."""
    est, ang = b._est, b._angle
    cs[list(_STATE)] = (b._t0, b._gx_prev, b._guard_seen, b._roll_lp, b._next_retune, b._sat_steps, b._fb_until,
                        b._gx_lp, b.load_estimate, b.Mh_estimate, b.scale, getattr(b, "_hold_ref", 0.0),
                        b.fallback_steps, ang._int if ang else 0.0, ang._last if ang else 0.0)
    cs[B.AD_PH:B.AD_PH + 4] = [x for ph in est._ph for x in ph]
    cs[B.AD_Z:B.AD_Z + 24] = [x for z in est._z for x in z]
    if ang is not None:
        cp[[B.FB_KP, B.FB_KI, B.FB_KD, B.FB_LIM, B.FB_DT, B.FB_ILIM]] = (ang.kp, ang.ki, ang.kd, ang.limit, ang.dt,
                                                                         ang.p.int_limit)


def unpack(b: AdaptiveLateralAccelController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    from pr_sim.sim.compiled.twins import _unpack_lateral

    _unpack_lateral(b, cs, arr)
    (t0, gxp, gseen, rlp, nxt, sat, fbu, gxlp, J, mh, scale, href, fbs, i, last) = cs[list(_STATE)].tolist()
    b._t0, b._gx_prev, b._guard_seen, b._roll_lp, b._next_retune = t0, gxp, int(gseen), rlp, nxt
    b._sat_steps, b._fb_until, b._gx_lp = int(sat), fbu, gxlp
    b.load_estimate, b.Mh_estimate, b.scale, b.fallback_steps = J, mh, scale, int(fbs)
    if b._angle is not None:
        b._hold_ref = href
        b._angle._int, b._angle._last = i, last
    ph, z = cs[B.AD_PH:B.AD_PH + 4].tolist(), cs[B.AD_Z:B.AD_Z + 24].tolist()
    b._est._ph = [ph[0:2], ph[2:4]]
    b._est._z = [z[0:12], z[12:24]]


def python_step(b: AdaptiveLateralAccelController, meas: Measurements, theta_ref: float, cp: np.ndarray,
                cs: np.ndarray, arr: dict[str, np.ndarray], pr: np.ndarray) -> float:
    """The block's own update for this step (the kernel's numbers in, its numbers out); ``pr``: its probe."""
    unpack(b, cs, arr)
    b.probe[:] = pr.tolist()  # what the kernel's steps left (a held guard leaves the paper loop's signals)
    tau = b.update(meas, theta_ref)
    pack_state(b, cp, cs)
    cs[[B.L_CUR, B.L_TAU, B.L_HRATE, B.L_GUNTIL, B.L_REJ, B.L_GSTEPS]] = (
        b._cur, b._tau, b.housing_rate, b._guard_until, b.rejected, b.guard_steps)
    arr["buf"][0][:] = b._buf[0]
    arr["buf"][1][:] = b._buf[1]
    pr[:] = b.probe
    return tau


def step(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: Any,
         pr: np.ndarray) -> float:
    """As the kernel and driver run it (u: (block, Measurements, theta_ref) for the Python steps)."""
    b, meas, theta_ref = u
    tau, in_python = BA.adaptive_roll(cp, cs, arr["M"], arr["buf"], arr["SNAP"], mv, theta_ref, pr)
    if in_python:
        tau = python_step(b, meas, theta_ref, cp, cs, arr, pr)
    return tau


# --- the scheduled C_WIP ---
def pack_scheduled(b: ScheduledWipController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    from pr_sim.sim.compiled.twins import _pack_wip

    _pack_wip(b, cp, cs, arr)
    n, (kp, kw, kd, ki) = b.nominal, wip_robust.ENVELOPE_GAINS
    cp[[B.SW_ON, B.SW_NKP, B.SW_NKW, B.SW_NKPR, B.SW_NKI, B.SW_EKP, B.SW_EKW, B.SW_EKPR, B.SW_EKI, B.SW_JL, B.SW_JH,
        B.SW_STEP, B.W_NPR]] = (1.0, n.k_pitch, n.k_wheel_rate, n.k_pitch_rate, n.k_int, kp, kw, kd, ki,
                                wip_robust.J_LIGHT, wip_robust.J_HEAVY, b.step, len(b.signals))
    cs[B.SW_ALPHA] = b.alpha


def unpack_scheduled(b: ScheduledWipController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    from pr_sim.sim.compiled.twins import _unpack_wip

    a = float(cs[B.SW_ALPHA])
    if a != b.alpha:
        b.alpha = a
        b.p = wip_robust.blend(b.nominal, a)
    _unpack_wip(b, cs, arr)
    b.probe[2] = a  # the block sets it whenever alpha changes


def step_scheduled(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: Any,
                   pr: np.ndarray) -> float:
    """u: (v_ref, J_hat of the C_roll it reads)."""
    v_ref, j = u
    cs[B.AD_J] = j
    from pr_sim.sim.compiled.twins import _plan_arrays

    return B.wip(cp, cs, mv, v_ref, pr, *_plan_arrays(arr, "WF", "WX"))


def unsupported(b: Any) -> str:
    if type(b) is AdaptiveLateralAccelController and len(b.adaptive.lock_in.freqs) != 2:
        return "lateral-accel-adaptive with other than two dither tones has no compiled twin"
    return ""

