"""``lateral-accel-adaptive`` as a numba function, operation for operation, with Python at its rare steps.

:class:`~pr_sim.controllers.roll_adaptive.AdaptiveLateralAccelController`'s
``update`` runs here on the steps that are scalar arithmetic: the lock-in
(:class:`~pr_sim.controllers.load_estimator.LoadEstimator`'s ``update``,
``dither``, ``advance``), the balance trim
(:class:`~pr_sim.controllers.roll_trim.BalanceTrim`, its two running means'
rings in ``snap`` from ``cp[TR_R0]`` on), the paper's step
(:func:`pr_sim.sim.compiled.blocks.lateral_accel`, on the block's own matrix,
which a retune rewrites in place), the rate damping (the Euler rate or the
washed-out gyro), the capped dither, the saturation/guard watch and a
fallback already holding (on the held roll or the sensors' balance angle). Two things stay
Python, on the block's own code: a retune (``_schedule``: a least-squares
fit and new matrices, every ``retune_period``) and the start of a fallback
(a new roll-angle loop from the estimate). :func:`adaptive_roll` returns
``(tau, True)`` at such a step, having left its state as it found it (a
retune is known before anything is changed; a fallback's start is only known
after the paper's step, so the state is restored from ``snap``); the kernel
then stops (``PAUSE_ROLL``) and the driver runs the block's ``update`` for
that step.
"""
from __future__ import annotations

import math

from numba import njit

from pr_sim.sim.compiled import blocks as B
from pr_sim.sim.compiled.blocks import (AD_AMP, AD_BALLP, AD_DCAP, AD_DT, AD_EULER, AD_FB, AD_FBREF, AD_FBSTEPS,
                                        AD_FBUNTIL, AD_FTR2, AD_G, AD_GSEEN, AD_GXLP, AD_GXP, AD_HOLDREF, AD_HOLDT,
                                        AD_J, AD_K, AD_KPNOW, AD_LA, AD_MH, AD_NEXT, AD_PH, AD_RD, AD_REFAL,
                                        AD_ROLLLP, AD_ROT0C, AD_SAT, AD_SATT, AD_SCALE, AD_T0, AD_WARM, AD_WASHAL,
                                        AD_Z, FB_DT, FB_ILIM, FB_INT, FB_KD, FB_KI, FB_KP, FB_LAST, FB_LIM, L_GSTEPS,
                                        L_LIM, L_TAU, M_AY, M_AZ, M_GX, M_GY, M_GZ, M_PITCH, M_ROLL, M_T, TR_AOFF,
                                        TR_AR, TR_AST, TR_ASTAT, TR_CNT, TR_DELTA, TR_DT, TR_FULL, TR_G, TR_GZ,
                                        TR_HOLD, TR_I1, TR_I2, TR_LEV0, TR_MAXL, TR_MINMH, TR_N1, TR_N2, TR_O2,
                                        TR_O2S, TR_OFFLIVE, TR_OFFMARK, TR_ON, TR_R0, TR_S0, TR_SETTLE, TR_STOL,
                                        TR_STR2, TR_STRT, TR_TAUOFF, TR_TAUS, TR_TC, TR_TURN2)


@njit(cache=True, nogil=True)
def lock_in(cp, cs, tau, thdd, ad):
    """LoadEstimator.update: demodulate one sample at both tones."""
    a = cp[AD_LA]
    for j in range(2):
        c, s = cs[AD_PH + 2 * j], cs[AD_PH + 2 * j + 1]
        z0 = AD_Z + 12 * j
        for i in range(6):
            if i == 0:
                x = tau * c
            elif i == 1:
                x = tau * s
            elif i == 2:
                x = thdd * c
            elif i == 3:
                x = thdd * s
            elif i == 4:
                x = ad * c
            else:
                x = ad * s
            cs[z0 + i] += a * (x - cs[z0 + i])
            cs[z0 + 6 + i] += a * (cs[z0 + i] - cs[z0 + 6 + i])


@njit(cache=True, nogil=True)
def advance(cp, cs):
    """LoadEstimator.advance: both tones one control period on."""
    for j in range(2):
        c, s = cp[AD_ROT0C + 2 * j], cp[AD_ROT0C + 2 * j + 1]
        p0, p1 = cs[AD_PH + 2 * j], cs[AD_PH + 2 * j + 1]
        cs[AD_PH + 2 * j], cs[AD_PH + 2 * j + 1] = p0 * c - p1 * s, p0 * s + p1 * c


@njit(cache=True, nogil=True)
def fallback_pid(cp, cs, mv, theta_ref):
    """RollAngleController.update of the fallback (its numbers at FB_*)."""
    e = theta_ref - mv[M_ROLL]
    gx = mv[M_GX]
    if not (math.isfinite(e) and math.isfinite(gx)):
        return cs[FB_LAST]
    il = cp[FB_ILIM]
    i = cs[FB_INT] + e * cp[FB_DT]
    i = i if i < il else il
    i = i if i > -il else -il
    cs[FB_INT] = i
    tau = cp[FB_KP] * e + cp[FB_KI] * i - cp[FB_KD] * gx
    lim = cp[FB_LIM]
    tau = tau if tau < lim else lim
    tau = tau if tau > -lim else -lim
    cs[FB_LAST] = tau
    return tau


@njit(cache=True, nogil=True)
def _restore(cs, buf, pr, snap):
    n = cs.shape[0]
    for i in range(n):
        cs[i] = snap[i]
    w = buf.shape[1]
    for i in range(w):
        buf[0, i] = snap[n + i]
        buf[1, i] = snap[n + w + i]
    for i in range(pr.shape[0]):
        pr[i] = snap[n + 2 * w + i]


@njit(cache=True, nogil=True)
def _save(cs, buf, pr, snap):
    n = cs.shape[0]
    for i in range(n):
        snap[i] = cs[i]
    w = buf.shape[1]
    for i in range(w):
        snap[n + i] = buf[0, i]
        snap[n + w + i] = buf[1, i]
    for i in range(pr.shape[0]):
        snap[n + 2 * w + i] = pr[i]


@njit(cache=True, nogil=True)
def means_push(cp, cs, rings, x, y):
    """roll_trim._Means.push: the two channels' two-stage running means; rings: r0 (n1), r1 (n1), r2 (n2), r3 (n2)."""
    n1, n2 = int(cp[TR_N1]), int(cp[TR_N2])
    c = int(cs[TR_CNT])
    i = int(cs[TR_I1])
    cs[TR_S0] += x - rings[i]
    rings[i] = x
    cs[TR_S0 + 1] += y - rings[n1 + i]
    rings[n1 + i] = y
    cs[TR_I1] = i + 1 if i + 1 < n1 else 0
    k1 = c + 1 if c < n1 else n1
    x = cs[TR_S0] / k1
    y = cs[TR_S0 + 1] / k1
    i = int(cs[TR_I2])
    o = 2 * n1
    cs[TR_S0 + 2] += x - rings[o + i]
    rings[o + i] = x
    cs[TR_S0 + 3] += y - rings[o + n2 + i]
    rings[o + n2 + i] = y
    cs[TR_I2] = i + 1 if i + 1 < n2 else 0
    k2 = c + 1 if c < n2 else n2
    if c < n1 + n2:
        cs[TR_CNT] = c + 1
        cs[TR_FULL] = 1.0 if c + 1 >= max(n1, n2) else 0.0
    return cs[TR_S0 + 2] / k2, cs[TR_S0 + 3] / k2


@njit(cache=True, nogil=True)
def trim_update(cp, cs, rings, tau, a_d, roll, gyro_z, acc_z, mh_hat, adapt):
    """roll_trim.BalanceTrim.update: delta [m/s^2]."""
    x, y = means_push(cp, cs, rings, tau, a_d if math.isfinite(a_d) else cs[TR_ASTAT])
    cs[TR_TAUS] = x
    cs[TR_ASTAT] = y
    if math.isfinite(gyro_z):
        c = math.cos(roll) if math.isfinite(roll) and abs(roll) < 1.0 else 1.0
        cs[TR_GZ] += cp[TR_AR] * (gyro_z / c - cs[TR_GZ])
    gz = cs[TR_GZ]
    w2 = gz * gz
    if w2 >= cp[TR_STR2] and cs[TR_STRT] > 0.0:  # a turn begins: drop this period's learning
        cs[TR_OFFLIVE], cs[TR_STRT] = cs[TR_OFFMARK], 0.0
    cs[TR_O2] = w2
    cs[TR_O2S] += cp[TR_AST] * (w2 - cs[TR_O2S])
    side = 0 if gz >= 0.0 else 1
    g = cp[TR_G]
    f = acc_z if math.isfinite(acc_z) and acc_z > 0.5 * g else g
    if adapt and cs[TR_FULL] != 0.0:
        if w2 < cp[TR_STR2]:
            cs[TR_OFFLIVE] += cp[TR_AOFF] * (x * g / f - cs[TR_OFFLIVE])
            cs[TR_STRT] += cp[TR_DT]
            if cs[TR_STRT] >= cp[TR_HOLD]:
                cs[TR_TAUOFF], cs[TR_OFFMARK], cs[TR_STRT] = cs[TR_OFFMARK], cs[TR_OFFLIVE], 0.0
        elif (w2 > cp[TR_TURN2] and abs(w2 - cs[TR_O2S]) < cp[TR_STOL] * w2
              and abs(y - cs[TR_DELTA]) < cp[TR_SETTLE]):
            e = x - cs[TR_TAUOFF] * f / g
            mn = cp[TR_MINMH]
            lam = cs[TR_LEV0 + side] + cp[TR_DT] * e / ((mn if mn > mh_hat else mh_hat) * w2 * cp[TR_TC])
            lim = cp[TR_MAXL]
            cs[TR_LEV0 + side] = lim if lam > lim else (-lim if lam < -lim else lam)
    cs[TR_DELTA] = w2 * cs[TR_LEV0 + side]
    return cs[TR_DELTA]


@njit(cache=True, nogil=True)
def _damping_rate(cp, cs, mv):
    """AdaptiveLateralAccelController._rate: the Euler roll rate, or gyro_x washed out (0 if not finite)."""
    gx = mv[M_GX]
    if cp[AD_EULER] == 0.0:
        if not math.isfinite(gx):
            return 0.0
        if math.isnan(cs[AD_GXLP]):
            cs[AD_GXLP] = gx
        cs[AD_GXLP] += cp[AD_WASHAL] * (gx - cs[AD_GXLP])
        return gx - cs[AD_GXLP]
    phi, th = mv[M_ROLL], mv[M_PITCH]
    w = gx + (mv[M_GY] * math.sin(phi) + mv[M_GZ] * math.cos(phi)) * math.tan(th)
    return w if math.isfinite(w) else 0.0


@njit(cache=True, nogil=True)
def _fallback_ref(cp, cs):
    """AdaptiveLateralAccelController._fallback_ref: the roll the fallback holds [rad]."""
    mode = cp[AD_FBREF]  # 0 held, 1 balance, 2 auto, 3 upright, 4 auto-held
    turning = cp[TR_ON] != 0.0 and cs[TR_O2S] >= cp[AD_FTR2]
    if (mode == 1.0 or ((mode == 2.0 or mode == 4.0) and turning)) and math.isfinite(cs[AD_BALLP]):
        return cs[AD_BALLP]
    if mode == 2.0 or mode == 3.0:
        return 0.0  # upright: the straight balance
    return cs[AD_HOLDREF]


@njit(cache=True, nogil=True)
def _save_rings(cp, cs, snap):
    """The four ring entries this step's push overwrites (a fallback's start puts them back)."""
    r0, n1, n2 = int(cp[TR_R0]), int(cp[TR_N1]), int(cp[TR_N2])
    i1, i2 = int(cs[TR_I1]), int(cs[TR_I2])
    snap[r0 - 4] = snap[r0 + i1]
    snap[r0 - 3] = snap[r0 + n1 + i1]
    snap[r0 - 2] = snap[r0 + 2 * n1 + i2]
    snap[r0 - 1] = snap[r0 + 2 * n1 + n2 + i2]


@njit(cache=True, nogil=True)
def _restore_rings(cp, cs, snap):
    r0, n1, n2 = int(cp[TR_R0]), int(cp[TR_N1]), int(cp[TR_N2])
    i1, i2 = int(cs[TR_I1]), int(cs[TR_I2])  # as restored
    snap[r0 + i1] = snap[r0 - 4]
    snap[r0 + n1 + i1] = snap[r0 - 3]
    snap[r0 + 2 * n1 + i2] = snap[r0 - 2]
    snap[r0 + 2 * n1 + n2 + i2] = snap[r0 - 1]


@njit(cache=True, nogil=True)
def adaptive_roll(cp, cs, M, buf, snap, mv, theta_ref, pr):
    """AdaptiveLateralAccelController.update; returns (tau, python): python True (state untouched) when this step
    is one for the block's own Python code (a retune, a fallback's start)."""
    gx, ay, t = mv[M_GX], mv[M_AY], mv[M_T]
    t0 = cs[AD_T0]
    if t >= cs[AD_NEXT] and t - (t if math.isnan(t0) else t0) > cp[AD_WARM]:
        return 0.0, True
    fb = cp[AD_FB] != 0.0
    trim = cp[TR_ON] != 0.0
    if fb:
        _save(cs, buf, pr, snap)
        if trim:
            _save_rings(cp, cs, snap)
    if math.isnan(t0):
        cs[AD_T0] = t
    if math.isfinite(gx) and math.isfinite(ay):
        gp = cs[AD_GXP]
        if math.isfinite(gp) and cs[L_GSTEPS] == cs[AD_GSEEN]:
            thdd = (gx - gp) / cp[AD_DT]
            lock_in(cp, cs, cs[L_TAU], thdd, ay + cp[AD_K] * thdd)
        cs[AD_GXP] = gx
    cs[AD_GSEEN] = cs[L_GSTEPS]
    r = mv[M_ROLL]
    if math.isfinite(r):
        lp = cs[AD_ROLLLP]
        cs[AD_ROLLLP] = r if math.isnan(lp) else lp + cp[AD_REFAL] * (r - lp)
    delta = 0.0
    if trim:  # frozen while the fallback or the guard holds, and before the estimate is used
        adapt = t > cs[AD_FBUNTIL] and cs[L_GSTEPS] == cs[AD_GSEEN] and t - cs[AD_T0] > cp[AD_WARM]
        r0 = int(cp[TR_R0])
        delta = trim_update(cp, cs, snap[r0:], cs[L_TAU], pr[0], r, mv[M_GZ], mv[M_AZ], cs[AD_MH], adapt)
    guard_before = cs[L_GSTEPS]
    tau = B.lateral_accel(cp, cs, M, buf, mv, theta_ref, pr[0:3])
    pr[3] = cs[AD_J]
    pr[4] = cs[AD_MH]
    pr[5] = cs[AD_SCALE]
    if trim:
        pr[7] = delta
        pr[8] = cs[TR_TAUS]
    if math.isfinite(r):
        b = r - pr[0] / cp[AD_G]  # the sensors' balance angle
        bl = cs[AD_BALLP]
        cs[AD_BALLP] = b if math.isnan(bl) else bl + cp[AD_REFAL] * (b - bl)
    if fb:  # _degrade
        sat = cs[AD_SAT] + 1.0 if abs(tau) >= cp[L_LIM] - 1e-9 else 0.0
        cs[AD_SAT] = sat
        if sat * cp[AD_DT] >= cp[AD_SATT] or cs[L_GSTEPS] != guard_before:
            if t > cs[AD_FBUNTIL]:  # a new fallback: the block's own code makes its roll-angle loop
                _restore(cs, buf, pr, snap)
                if trim:
                    _restore_rings(cp, cs, snap)
                return 0.0, True
            cs[AD_FBUNTIL] = t + cp[AD_HOLDT]
        if t <= cs[AD_FBUNTIL]:
            tau = fallback_pid(cp, cs, mv, _fallback_ref(cp, cs))
            cs[L_TAU] = tau
            advance(cp, cs)
            cs[AD_FBSTEPS] += 1.0
            pr[6] = 1.0
            return tau, False
    pr[6] = 0.0
    if cs[L_GSTEPS] == cs[AD_GSEEN]:  # no dither, no damping while the wheel-lift guard holds 0
        lim = cp[L_LIM]
        sc, cap = cs[AD_SCALE], cp[AD_DCAP]
        dither = (cap if cap < sc else sc) * cp[AD_AMP] * (0.0 + cs[AD_PH + 1] + cs[AD_PH + 3])
        tau += dither - cp[AD_RD] * cs[AD_J] * _damping_rate(cp, cs, mv) + cs[AD_KPNOW] * delta
        tau = lim if tau > lim else (-lim if tau < -lim else tau)
        cs[L_TAU] = tau
    advance(cp, cs)
    return tau, False
