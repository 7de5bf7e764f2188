"""``lateral-accel-adaptive`` as a numba function, operation for operation, with Python at its rare steps.

:class:`~pr_sim.controllers.roll_adaptive.AdaptiveLateralAccelController`'s
``update`` runs here on the steps that are scalar arithmetic: the lock-in
(:class:`~pr_sim.controllers.load_estimator.LoadEstimator`'s ``update``,
``dither``, ``advance``), the paper's step
(:func:`pr_sim.sim.compiled.blocks.lateral_accel`, on the block's own matrix,
which a retune rewrites in place), the washed-out rate damping, the
saturation/guard watch and a fallback already holding. Two things stay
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
from pr_sim.sim.compiled.blocks import (AD_AMP, AD_DT, AD_FB, AD_FBSTEPS, AD_FBUNTIL, AD_GSEEN, AD_GXLP, AD_GXP,
                                        AD_HOLDREF, AD_HOLDT, AD_J, AD_K, AD_LA, AD_MH, AD_NEXT, AD_PH, AD_RD,
                                        AD_REFAL, AD_ROLLLP, AD_ROT0C, AD_SAT, AD_SATT, AD_SCALE, AD_T0, AD_WARM,
                                        AD_WASHAL, AD_Z, FB_DT, FB_ILIM, FB_INT, FB_KD, FB_KI, FB_KP, FB_LAST, FB_LIM,
                                        L_GSTEPS, L_LIM, L_TAU, M_AY, M_GX, M_ROLL, M_T)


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
def adaptive_roll(cp, cs, M, buf, snap, mv, theta_ref, pr):
    """AdaptiveLateralAccelController.update; returns (tau, python): python True (state untouched) when this step
    is one for the block's own Python code (a retune, a fallback's start)."""
    gx, ay, t = mv[M_GX], mv[M_AY], mv[M_T]
    t0 = cs[AD_T0]
    if t >= cs[AD_NEXT] and t - (t if math.isnan(t0) else t0) > cp[AD_WARM]:
        return 0.0, True
    fb = cp[AD_FB] != 0.0
    if fb:
        _save(cs, buf, pr, snap)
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
    guard_before = cs[L_GSTEPS]
    tau = B.lateral_accel(cp, cs, M, buf, mv, theta_ref, pr[0:3])
    pr[3] = cs[AD_J]
    pr[4] = cs[AD_MH]
    pr[5] = cs[AD_SCALE]
    if fb:  # _degrade
        sat = cs[AD_SAT] + 1.0 if abs(tau) >= cp[L_LIM] - 1e-9 else 0.0
        cs[AD_SAT] = sat
        if sat * cp[AD_DT] >= cp[AD_SATT] or cs[L_GSTEPS] != guard_before:
            if t > cs[AD_FBUNTIL]:  # a new fallback: the block's own code makes its roll-angle loop
                _restore(cs, buf, pr, snap)
                return 0.0, True
            cs[AD_FBUNTIL] = t + cp[AD_HOLDT]
        if t <= cs[AD_FBUNTIL]:
            tau = fallback_pid(cp, cs, mv, cs[AD_HOLDREF])
            cs[L_TAU] = tau
            advance(cp, cs)
            cs[AD_FBSTEPS] += 1.0
            pr[6] = 1.0
            return tau, False
    pr[6] = 0.0
    if cs[L_GSTEPS] == cs[AD_GSEEN]:  # no dither, no damping while the wheel-lift guard holds 0
        lim = cp[L_LIM]
        dither = cs[AD_SCALE] * cp[AD_AMP] * (0.0 + cs[AD_PH + 1] + cs[AD_PH + 3])
        if not math.isfinite(gx):
            washed = 0.0
        else:
            if math.isnan(cs[AD_GXLP]):
                cs[AD_GXLP] = gx
            cs[AD_GXLP] += cp[AD_WASHAL] * (gx - cs[AD_GXLP])
            washed = gx - cs[AD_GXLP]
        tau += dither - cp[AD_RD] * cs[AD_J] * washed
        tau = lim if tau > lim else (-lim if tau < -lim else tau)
        cs[L_TAU] = tau
    advance(cp, cs)
    return tau, False
