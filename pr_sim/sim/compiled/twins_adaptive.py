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
          B.AD_MH, B.AD_SCALE, B.AD_HOLDREF, B.AD_FBSTEPS, B.FB_INT, B.FB_LAST, B.AD_BALLP, B.AD_KPNOW)
_TRIM = (B.TR_ASTAT, B.TR_O2S, B.TR_GZ, B.TR_TAUS, B.TR_TAUOFF, B.TR_OFFLIVE, B.TR_OFFMARK, B.TR_STRT, B.TR_LEV0,
         B.TR_LEV1, B.TR_DELTA, B.TR_O2, B.TR_S0, B.TR_S0 + 1, B.TR_S0 + 2, B.TR_S0 + 3, B.TR_I1, B.TR_I2, B.TR_CNT,
         B.TR_FULL)
_FALLBACK_REF = {"held": 0.0, "balance": 1.0, "auto": 2.0, "upright": 3.0, "auto-held": 4.0}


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
    cp[[B.AD_DCAP, B.AD_EULER, B.AD_FBREF, B.AD_FTR2, B.AD_G]] = (
        a.dither_cap, float(a.damping_rate != "washout"), _FALLBACK_REF[a.fallback_ref], a.fallback_turn_rate ** 2,
        b._robot.g)
    r0 = B.NCS + arr["buf"].size + 20  # after the snapshot (cs, buf, probe) and the rings' four saved entries
    trim = b._trim
    n_ring = 0
    if trim is not None:
        tp, m = trim.p, trim._means
        n_ring = 2 * (m.n1 + m.n2)
        cp[[B.TR_ON, B.TR_N1, B.TR_N2, B.TR_R0, B.TR_DT, B.TR_G, B.TR_STR2, B.TR_TURN2, B.TR_AR, B.TR_AOFF, B.TR_AST,
            B.TR_HOLD, B.TR_STOL, B.TR_SETTLE, B.TR_TC, B.TR_MAXL, B.TR_MINMH]] = (
            1.0, m.n1, m.n2, r0, trim.dt, trim.g, trim._straight2, trim._turn2, trim._a_rate, trim._a_off,
            trim._a_steady, tp.offset_hold, tp.steady_tol, tp.settle_tol, tp.time_constant, tp.max_lever, tp.min_mh)
    arr["SNAP"] = np.zeros(r0 + n_ring)
    pack_state(b, cp, cs, arr)


def pack_state(b: AdaptiveLateralAccelController, cp: np.ndarray, cs: np.ndarray,
               arr: dict[str, np.ndarray]) -> None:
    """The state a Python step may change: the estimator's, the schedule's (Kp in use), the balance trim's (its
    rings in arr['SNAP']), the fallback loop's (and its gains)."""
    est, ang = b._est, b._angle
    cs[list(_STATE)] = (b._t0, b._gx_prev, b._guard_seen, b._roll_lp, b._next_retune, b._sat_steps, b._fb_until,
                        b._gx_lp, b.load_estimate, b.Mh_estimate, b.scale, getattr(b, "_hold_ref", 0.0),
                        b.fallback_steps, ang._int if ang else 0.0, ang._last if ang else 0.0, b._bal_lp, b._p.Kp)
    trim = b._trim
    if trim is not None:
        m = trim._means
        cs[list(_TRIM)] = (trim.a_d_static, trim.omega2_slow, trim.gz, trim.tau_static, trim.tau_offset,
                           trim._off_live, trim._off_mark, trim._straight_t, *trim.lever, trim.delta, trim.omega2,
                           *m.sums, m.i1, m.i2, m.count, float(m.full))
        r0 = int(cp[B.TR_R0])
        arr["SNAP"][r0:r0 + 2 * (m.n1 + m.n2)] = [x for ring in m.rings for x in ring]
    cs[B.AD_PH:B.AD_PH + 4] = [x for ph in est._ph for x in ph]
    cs[B.AD_Z:B.AD_Z + 24] = [x for z in est._z for x in z]
    if ang is not None:
        cp[[B.FB_KP, B.FB_KI, B.FB_KD, B.FB_LIM, B.FB_DT, B.FB_ILIM]] = (ang.kp, ang.ki, ang.kd, ang.limit, ang.dt,
                                                                         ang.p.int_limit)


def unpack(b: AdaptiveLateralAccelController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    from pr_sim.sim.compiled.twins import _unpack_lateral

    _unpack_lateral(b, cs, arr)
    (t0, gxp, gseen, rlp, nxt, sat, fbu, gxlp, J, mh, scale, href, fbs, i, last, bal, _) = cs[list(_STATE)].tolist()
    b._bal_lp = bal
    b._t0, b._gx_prev, b._guard_seen, b._roll_lp, b._next_retune = t0, gxp, int(gseen), rlp, nxt
    b._sat_steps, b._fb_until, b._gx_lp = int(sat), fbu, gxlp
    b.load_estimate, b.Mh_estimate, b.scale, b.fallback_steps = J, mh, scale, int(fbs)
    if b._angle is not None:
        b._hold_ref = href
        b._angle._int, b._angle._last = i, last
    ph, z = cs[B.AD_PH:B.AD_PH + 4].tolist(), cs[B.AD_Z:B.AD_Z + 24].tolist()
    b._est._ph = [ph[0:2], ph[2:4]]
    b._est._z = [z[0:12], z[12:24]]
    trim = b._trim
    if trim is not None:
        vals = cs[list(_TRIM)].tolist()
        (trim.a_d_static, trim.omega2_slow, trim.gz, trim.tau_static, trim.tau_offset, trim._off_live, trim._off_mark,
         trim._straight_t, l0, l1, trim.delta, trim.omega2, s0, s1, s2, s3, i1, i2, cnt, full) = vals
        trim.lever = [l0, l1]
        m = trim._means
        m.sums = [s0, s1, s2, s3]
        m.i1, m.i2, m.count, m.full = int(i1), int(i2), int(cnt), bool(full)
        r0, n1, n2 = int(arr_r0(b, arr)), m.n1, m.n2
        flat = arr["SNAP"][r0:r0 + 2 * (n1 + n2)].tolist()
        m.rings = (flat[0:n1], flat[n1:2 * n1], flat[2 * n1:2 * n1 + n2], flat[2 * n1 + n2:])


def arr_r0(b: AdaptiveLateralAccelController, arr: dict[str, np.ndarray]) -> int:
    """Where the trim's rings start in arr['SNAP'] (as :func:`pack` put them)."""
    m = b._trim._means
    return arr["SNAP"].size - 2 * (m.n1 + m.n2)


def python_step(b: AdaptiveLateralAccelController, meas: Measurements, theta_ref: float, cp: np.ndarray,
                cs: np.ndarray, arr: dict[str, np.ndarray], pr: np.ndarray) -> float:
    """The block's own update for this step (the kernel's numbers in, its numbers out); ``pr``: its probe."""
    unpack(b, cs, arr)
    b.probe[:] = pr.tolist()  # what the kernel's steps left (a held guard leaves the paper loop's signals)
    tau = b.update(meas, theta_ref)
    pack_state(b, cp, cs, arr)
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
    from pr_sim.sim.compiled.twins import _NO_TURN, _plan_arrays

    return B.wip(cp, cs, mv, v_ref, pr, *_plan_arrays(arr, "WF", "WX"), _NO_TURN)


def unsupported(b: Any) -> str:
    if type(b) is AdaptiveLateralAccelController and len(b.adaptive.lock_in.freqs) != 2:
        return "lateral-accel-adaptive with other than two dither tones has no compiled twin"
    return ""

