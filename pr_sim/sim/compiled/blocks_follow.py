"""The follower's 1 kHz part as numba functions (controllers/follower.py, controllers/speed_plan.py).

:class:`~pr_sim.controllers.follower.FollowerBlock` does three things at
the control rate: odometry (``_odometry``), one step of its speed plan
(``SpeedPlan.step``) and the low-pass of the references it hands to Fig. 4
(with its probe). Those run here, operation for operation. The rest (a new
scan: ``_on_scan``; path following every ``update_steps``: ``_follow``)
stays Python: the kernel stops in the middle of that step, after
:func:`follow_pre`, and :mod:`pr_sim.sim.compiled.follow` runs the block's
own methods on its synced state, then the kernel resumes with
:func:`follow_post`. The numbers live in the kernel's ``cp``/``cs`` at the
``FO_*``/``SP_*`` indices of :mod:`pr_sim.sim.compiled.blocks`; the odometry history
is the block's own array (written in place); the plan's queue of demands is
``FQ`` (rows ``SP_QH`` .. ``SP_QH + SP_QN``).
"""
from __future__ import annotations

import math

from numba import njit

from pr_sim.sim.compiled.blocks import (FO_DT, FO_K, FO_KFX, FO_KFY, FO_LAST, FO_OUTAL, FO_PLAN, FO_PSI, FO_R,
                                        FO_RV, FO_RW, FO_TRACK, FO_VODO, FO_VODOF, FO_VREF, FO_WREF, FO_X, FO_Y,
                                        FO_GAP, FO_ELAT, M_GY, M_GZ, M_PITCH, M_ROLL, M_T, M_WSL, M_WSR, SP_A,
                                        SP_ACC, SP_E0, SP_E1, SP_E2, SP_H, SP_JERK, SP_KV, SP_QH, SP_QN, SP_RH,
                                        SP_T, SP_TAUA, SP_V, SP_VMAX)


@njit(cache=True, nogil=True)
def plan_step(cp, cs, FQ):
    """SpeedPlan.step: the demands due take effect, one step of the reference model; returns v [m/s]."""
    t = cs[SP_T]
    qh, qn = int(cs[SP_QH]), int(cs[SP_QN])
    while qn > 0 and FQ[qh, 0] <= t:
        cs[SP_E0], cs[SP_E1], cs[SP_E2] = FQ[qh, 0], FQ[qh, 1], FQ[qh, 2]
        qh += 1
        qn -= 1
    cs[SP_QH], cs[SP_QN] = qh, qn
    h = cp[SP_H]
    v, a = cs[SP_V], cs[SP_A]
    m = t - cs[SP_E0]
    rh = cp[SP_RH]
    m = rh if rh < m else m  # min(t - e0, rate_horizon)
    demand = cs[SP_E1] + cs[SP_E2] * m
    v_max = cp[SP_VMAX]
    demand = demand if demand < v_max else v_max  # min(v_max, .)
    demand = demand if demand > 0.0 else 0.0  # max(0.0, .)
    acc = cp[SP_ACC]
    a_dem = cp[SP_KV] * (demand - v)
    a_dem = a_dem if a_dem < acc else acc
    a_dem = a_dem if a_dem > -acc else -acc
    tau = cp[SP_TAUA]
    tau = h if h > tau else tau  # max(tau_a, h)
    jh = cp[SP_JERK] * h
    da = (a_dem - a) * h / tau
    da = da if da < jh else jh
    da = da if da > -jh else -jh
    a = a + da
    v = v + a * h
    if v <= 0.0 and a < 0.0:
        v, a = 0.0, 0.0
    elif v >= v_max and a > 0.0:
        v, a = v_max, 0.0
    cs[SP_V], cs[SP_A] = v, a
    cs[SP_T] = t + h
    return v


@njit(cache=True, nogil=True)
def follow_pre(cp, cs, mv, HIST, FQ):
    """FollowerBlock.update up to the scan: ``_odometry`` and the speed plan's step; returns the odometry count."""
    r, dt = cp[FO_R], cp[FO_DT]
    ar = mv[M_ROLL]
    cphi, sphi = math.cos(ar), math.sin(ar)
    gy, gz = mv[M_GY], mv[M_GZ]
    pitch_rate = gy * cphi - gz * sphi
    v = r * (0.5 * (mv[M_WSL] + mv[M_WSR]) + pitch_rate)
    cq = math.cos(mv[M_PITCH])
    den = cq if cq > 0.5 else 0.5  # max(0.5, cos(pitch))
    yaw_rate = (gy * sphi + gz * cphi) / den
    psi = cs[FO_PSI]
    psi_mid = psi + 0.5 * yaw_rate * dt
    x = cs[FO_X] + v * math.cos(psi_mid) * dt
    y = cs[FO_Y] + v * math.sin(psi_mid) * dt
    psi = psi + yaw_rate * dt
    cs[FO_X], cs[FO_Y], cs[FO_PSI] = x, y, psi
    cs[FO_VODO] = v
    cs[FO_VODOF] += 0.05 * (v - cs[FO_VODOF])
    k = int(cs[FO_K])
    j = k % HIST.shape[0]
    HIST[j, 0] = x
    HIST[j, 1] = y
    HIST[j, 2] = psi
    cs[FO_K] = k + 1
    if cp[FO_PLAN] != 0.0:
        cs[FO_VREF] = plan_step(cp, cs, FQ)
    return k + 1


@njit(cache=True, nogil=True)
def follow_post(cp, cs, mv, pr):
    """FollowerBlock.update after the path following: the references' low-pass and the probe."""
    al = cp[FO_OUTAL]
    if cp[FO_PLAN] != 0.0:
        cs[FO_RV] = cs[FO_VREF]
    else:
        cs[FO_RV] += al * (cs[FO_VREF] - cs[FO_RV])
    cs[FO_RW] += al * (cs[FO_WREF] - cs[FO_RW])
    pr[0] = cs[FO_KFX]
    pr[1] = cs[FO_KFY]
    if cs[FO_TRACK] != 0.0:
        age = mv[M_T] - cs[FO_LAST]
        pr[2] = age if age < 60.0 else 60.0  # min(60.0, age)
    else:
        pr[2] = 0.0
    pr[3] = cs[FO_GAP]
    pr[4] = cs[FO_RV]
    pr[5] = cs[FO_RW]
    pr[6] = cs[FO_X]
    pr[7] = cs[FO_Y]
    pr[8] = cs[FO_PSI]
    pr[9] = cs[FO_ELAT]


@njit(cache=True, nogil=True)
def plan_predict(v, a, t, e0, d0, r0, pending, n_pend, k_v, acc, jerk, tau_a, v_max, rh, out, dt_p, substeps):
    """SpeedPlan.predict (the follower's preview of its speed plan, 100 times a second), operation for operation."""
    h = dt_p / substeps
    jerk_h = jerk * h
    tau = h if h > tau_a else tau_a  # max(tau_a, h)
    k = 0
    out[0] = v
    for i in range(1, out.shape[0]):
        for _ in range(substeps):
            while k < n_pend and pending[k, 0] <= t:
                e0, d0, r0 = pending[k, 0], pending[k, 1], pending[k, 2]
                k += 1
            dt_e = t - e0
            demand = d0 + r0 * (dt_e if dt_e < rh else rh)
            demand = 0.0 if demand < 0.0 else (v_max if demand > v_max else demand)
            a_dem = k_v * (demand - v)
            a_dem = -acc if a_dem < -acc else (acc if a_dem > acc else a_dem)
            da = (a_dem - a) * h / tau
            a += -jerk_h if da < -jerk_h else (jerk_h if da > jerk_h else da)
            v += a * h
            if v <= 0.0 and a < 0.0:
                v, a = 0.0, 0.0
            elif v >= v_max and a > 0.0:
                v, a = v_max, 0.0
            t += h
        out[i] = v
