"""C_omega with the heading hold (``yaw_controller = "heading"``) and through the gripping wheel (``"grip"``) as
numba functions, operation for operation.

:class:`~pr_sim.controllers.yaw_heading.HeadingHoldController`'s ``update``: the encoders' yaw rate, the gyro's
about the world vertical (the body gyro rotated with the attitude output, recomputed only when it changes), the
heading error integrated from it, C_omega's slip check and re-synchronisation, the same LQR gains. Its numbers are
C_omega's ``Y_*`` indices of :mod:`pr_sim.sim.compiled.blocks` and ``YH_*`` (``cs[YH_PSI]``: psi_hat - psi_ref).
"""
from __future__ import annotations

import math

from numba import njit

from pr_sim.sim.compiled.blocks import (M_GX, M_GY, M_GZ, M_PITCH, M_ROLL, M_T, M_WSL, M_WSR, Y_ATT_OK, Y_ATT_P,
                                        Y_ATT_R, Y_DT, Y_HOLD, Y_ILIM, Y_K, Y_KI, Y_KR, Y_OMEGA, Y_SLIP, Y_SLIPPING,
                                        Y_THR, Y_TRUST, Y_W0, Y_W1, Y_W2, YH_PSI, YH_SD, YH_WS, M_AX, YG_D, YG_G,
                                        YG_GG, YG_H, YG_R, YG_SIDE, YG_VHAT, YG_VIMU)


@njit(cache=True, nogil=True)
def yaw_heading(cp, cs, mv, omega_ref, pr):
    """HeadingHoldController.update: tau_omega [N m]; probe: omega_est into pr[0], heading_error into pr[1]."""
    omega = cp[Y_K] * (mv[M_WSR] - mv[M_WSL])
    ar, ap = mv[M_ROLL], mv[M_PITCH]
    if cs[Y_ATT_OK] == 0.0 or ar != cs[Y_ATT_R] or ap != cs[Y_ATT_P]:  # 100 Hz attitude: recompute only then
        cs[Y_ATT_OK] = 1.0
        cs[Y_ATT_R] = ar
        cs[Y_ATT_P] = ap
        cr, sr = math.cos(ar), math.sin(ar)
        cq, sq = math.cos(ap), math.sin(ap)
        cs[Y_W0] = -sq
        cs[Y_W1] = sr * cq
        cs[Y_W2] = cr * cq
    omega_gyro = cs[Y_W0] * mv[M_GX] + cs[Y_W1] * mv[M_GY] + cs[Y_W2] * mv[M_GZ]
    psi = cs[YH_PSI] + (omega_gyro - omega_ref) * cp[Y_DT]
    cs[YH_PSI] = psi
    lim = cp[Y_ILIM]
    held = lim if psi > lim else (-lim if psi < -lim else psi)
    if cp[Y_SLIP] != 0.0:
        t = mv[M_T]
        if abs(omega - omega_gyro) > cp[Y_THR]:
            cs[Y_SLIPPING] = 1.0
            cs[Y_TRUST] = t + cp[Y_HOLD]
        elif cs[Y_SLIPPING] != 0.0 and t >= cs[Y_TRUST]:
            cs[Y_SLIPPING] = 0.0
    pr[1] = psi
    if cs[Y_SLIPPING] != 0.0:
        cs[Y_OMEGA] = omega_gyro
        pr[0] = omega_gyro
        h = cp[Y_KI] * held if cp[YH_WS] != 0.0 else 0.0
        sd = cp[YH_SD]  # slip_damping: 0 wheels (C_omega's rule), 1 gyro, 2 saturated (a study option)
        if sd == 1.0 or (sd == 2.0 and held != psi):
            return -(cp[Y_KR] * (omega_gyro - omega_ref) + h)
        return -(cp[Y_KR] * (omega - omega_gyro) + h)
    cs[Y_OMEGA] = omega
    pr[0] = omega
    return -(cp[Y_KR] * (omega - omega_ref) + cp[Y_KI] * held)


@njit(cache=True, nogil=True)
def _attitude(cs, mv):
    """World z in the body frame from the attitude output, recomputed only when it changes (100 Hz)."""
    ar, ap = mv[M_ROLL], mv[M_PITCH]
    if cs[Y_ATT_OK] == 0.0 or ar != cs[Y_ATT_R] or ap != cs[Y_ATT_P]:
        cs[Y_ATT_OK] = 1.0
        cs[Y_ATT_R] = ar
        cs[Y_ATT_P] = ap
        cr, sr = math.cos(ar), math.sin(ar)
        cq, sq = math.cos(ap), math.sin(ap)
        cs[Y_W0] = -sq
        cs[Y_W1] = sr * cq
        cs[Y_W2] = cr * cq


@njit(cache=True, nogil=True)
def yaw_grip(cp, cs, mv, omega_ref, pr):
    """GripYawController.update: (tau_yaw_L, tau_yaw_R) [N m]; probe: omega_est, heading_error, grip_side, v_hat."""
    r = cp[YG_R]
    gy = mv[M_GY]
    wl = mv[M_WSL] + gy
    wr = mv[M_WSR] + gy
    omega = cp[Y_K] * (wr - wl)
    _attitude(cs, mv)
    wx = cs[Y_W0]
    omega_gyro = wx * mv[M_GX] + cs[Y_W1] * gy + cs[Y_W2] * mv[M_GZ]
    psi = cs[YH_PSI] + (omega_gyro - omega_ref) * cp[Y_DT]
    cs[YH_PSI] = psi
    lim = cp[Y_ILIM]
    held = lim if psi > lim else (-lim if psi < -lim else psi)
    if cp[Y_SLIP] != 0.0:
        t = mv[M_T]
        if abs(omega - omega_gyro) > cp[Y_THR]:
            cs[Y_SLIPPING] = 1.0
            cs[Y_TRUST] = t + cp[Y_HOLD]
        elif cs[Y_SLIPPING] != 0.0 and t >= cs[Y_TRUST]:
            cs[Y_SLIPPING] = 0.0
    pr[1] = psi
    if cs[Y_SLIPPING] == 0.0:
        v_hat = 0.5 * r * (wl + wr)
        cs[YG_VHAT] = v_hat
        cs[YG_VIMU] = v_hat + gy * cp[YG_H]
        cs[YG_SIDE] = 0.0
        cs[Y_OMEGA] = omega
        pr[0], pr[2], pr[3] = omega, 0.0, v_hat
        out = -(cp[Y_KR] * (omega - omega_ref) + cp[Y_KI] * held)
        return out, out
    cs[YG_VIMU] += (mv[M_AX] - cp[YG_G] * wx) * cp[Y_DT]
    v_hat = cs[YG_VIMU] - gy * cp[YG_H]
    cs[YG_VHAT] = v_hat
    half = 0.5 * omega_gyro * cp[YG_D]
    err_l = abs(r * wl - (v_hat - half))
    err_r = abs(r * wr - (v_hat + half))
    side = -1.0 if err_l < err_r else 1.0
    cs[YG_SIDE] = side
    cs[Y_OMEGA] = omega_gyro
    pr[0], pr[2], pr[3] = omega_gyro, side, v_hat
    damp = -cp[YG_GG] * (cp[Y_KR] * (omega_gyro - omega_ref) + cp[Y_KI] * held)
    sync = -cp[Y_KR] * (omega - omega_gyro)
    if side < 0.0:
        return damp, sync
    return sync, damp
