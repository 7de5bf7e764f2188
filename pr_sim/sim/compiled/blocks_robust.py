"""``lateral-accel-robust`` (core ``"balance"``) as numba functions, operation for operation.

:class:`~pr_sim.controllers.roll_robust.RobustLateralAccelController`'s
``_update_balance`` with its helpers: the contact checks (the housing's roll
rate, :class:`~pr_sim.controllers.wheel_load.WheelLoadEstimator`), the
balance-angle and external-torque observers
(:mod:`pr_sim.controllers.roll_balance`) and the recovery roll-angle PID
(:func:`pr_sim.sim.compiled.blocks.roll_angle`, its numbers at the ``A_*``
indices), the turn feed-forward (``turn_ff``, a study option). The numbers
are at the ``RB_*``, ``LD_*``, ``BO_*``, ``PO_*`` indices of
:mod:`pr_sim.sim.compiled.blocks`.
"""
from __future__ import annotations

import math

from numba import njit

from pr_sim.sim.compiled import blocks as B
from pr_sim.sim.compiled.blocks import (BO_AD, BO_AL, BO_DT, BO_G, BO_GXP, BO_K, BO_OFF, BO_SHARE, LD_AL, LD_D,
                                        LD_DT, LD_FY, LD_GXP, LD_H, LD_K, LD_LEFT, LD_M, LD_MB, LD_R, LD_RIGHT,
                                        LD_SF, LD_ST, LD_TOT, LD_TR, LD_WB, M_AY, M_AZ, M_GX, M_RJA, M_RJS, M_ROLL,
                                        M_T, M_WSL, M_WSR, PO_A1, PO_A2, PO_B, PO_D, PO_DT, PO_GXP, PO_J, PO_MH,
                                        PO_X1, PO_X2, PO_Y1, PO_Y2, RB_ALPHA, RB_BRAKE, RB_FLOOR, RB_GPD, RB_HOLDT,
                                        RB_HSTEPS, RB_HUNTIL, RB_HZERO, RB_LIM, RB_MGHJ, RB_MODE, RB_OFF, RB_ON,
                                        RB_PUSH, RB_R, RB_RSTEPS, RB_SENT, RB_TAU, RB_W, M_GY, M_GZ, M_PITCH,
                                        RB_FFATTOK, RB_FFATTP, RB_FFATTR, RB_FFGATE, RB_FFHOLD, RB_FFMH,
                                        RB_FFVMIN, RB_G, RB_RD, RB_SLIP, RB_WZ0, RB_WZ1, RB_WZ2)

LOOP, HOLD, RECOVER = 0.0, 1.0, 2.0


@njit(cache=True, nogil=True)
def wheel_load(cp, cs, acc_y, acc_z, gyro_x, roll, tau_prev):
    """WheelLoadEstimator.update: the smaller estimated wheel load [N]."""
    gp = cs[LD_GXP]
    thdd = 0.0 if gp != gp else (gyro_x - gp) / cp[LD_DT]
    cs[LD_GXP] = gyro_x
    a_d = acc_y + cp[LD_K] * thdd
    fy = a_d - cp[LD_H] * thdd
    cs[LD_FY] = fy
    c, s = math.cos(roll), math.sin(roll)
    f_lat = fy * c - acc_z * s
    f_axle = a_d * c - acc_z * s
    f_vert = acc_z * c + fy * s
    M = cp[LD_M]
    dF = (cp[LD_ST] * tau_prev + cp[LD_SF] * cp[LD_R] * (M * f_lat + cp[LD_MB] * f_axle)) / cp[LD_D]
    tot = M * f_vert + cp[LD_WB]
    a = cp[LD_AL]
    cs[LD_TR] += a * (dF - cs[LD_TR])
    cs[LD_TOT] += a * (tot - cs[LD_TOT])
    left = 0.5 * cs[LD_TOT] + cs[LD_TR]
    right = 0.5 * cs[LD_TOT] - cs[LD_TR]
    cs[LD_LEFT], cs[LD_RIGHT] = left, right
    return left if left < right else right


@njit(cache=True, nogil=True)
def balance(cp, cs, acc_y, gyro_x, roll, theta_ref, frozen):
    """BalanceObserver.update."""
    gp = cs[BO_GXP]
    cs[BO_GXP] = gyro_x
    thdd = 0.0 if gp != gp else (gyro_x - gp) / cp[BO_DT]
    a_d = acc_y + cp[BO_K] * thdd
    cs[BO_AD] = a_d
    if frozen or not (math.isfinite(a_d) and math.isfinite(roll) and math.isfinite(theta_ref)):
        return cs[BO_OFF]
    s = a_d / cp[BO_G]
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    est = roll - math.asin(s) - theta_ref
    off = cs[BO_OFF] + cp[BO_AL] * (est - cs[BO_OFF])
    lim = cp[BO_SHARE] * abs(theta_ref)
    off = lim if off > lim else (-lim if off < -lim else off)
    cs[BO_OFF] = off
    return off


@njit(cache=True, nogil=True)
def push(cp, cs, gyro_x, a_d, tau_prev, frozen):
    """TorqueObserver.update."""
    gp = cs[PO_GXP]
    cs[PO_GXP] = gyro_x
    if frozen or gp != gp:
        return cs[PO_D]
    x = cp[PO_J] * (gyro_x - gp) / cp[PO_DT] - tau_prev - cp[PO_MH] * a_d
    if not math.isfinite(x):
        return cs[PO_D]
    y = cp[PO_B] * (x + 2.0 * cs[PO_X1] + cs[PO_X2]) - cp[PO_A1] * cs[PO_Y1] - cp[PO_A2] * cs[PO_Y2]
    cs[PO_X2], cs[PO_X1], cs[PO_Y2], cs[PO_Y1] = cs[PO_X1], x, cs[PO_Y1], y
    cs[PO_D] = y
    return y


@njit(cache=True, nogil=True)
def robust_roll(cp, cs, mv, theta_ref, pr):
    """RobustLateralAccelController._update_balance (with _contact_lost and _out); probe: its 7 signals."""
    gx = mv[M_GX]
    # _contact_lost
    w = cs[RB_W]
    w += cp[RB_ALPHA] * (gx - mv[M_RJS] - w)
    cs[RB_W] = w
    v = 0.5 * cp[RB_R] * abs(mv[M_WSL] + mv[M_WSR])
    fmin = wheel_load(cp, cs, mv[M_AY], mv[M_AZ], gx, mv[M_ROLL], cs[RB_TAU])
    pr[4] = fmin
    pr[5] = w
    lost = abs(w) > cp[RB_FLOOR] + v * cp[RB_GPD] or fmin <= 0.0
    t = mv[M_T]
    if lost:
        cs[RB_HUNTIL] = t + cp[RB_HOLDT]
    on_stop = abs(mv[M_RJA]) >= (cp[RB_OFF] if cs[RB_MODE] == RECOVER else cp[RB_ON])
    mode = RECOVER if on_stop else (HOLD if t <= cs[RB_HUNTIL] else LOOP)
    if mode == RECOVER and cs[RB_MODE] != RECOVER:
        cs[RB_SENT] += 1.0
    cs[RB_MODE] = mode
    off = balance(cp, cs, mv[M_AY], gx, mv[M_ROLL], theta_ref, mode != LOOP)
    pr[0] = cs[BO_AD]
    pr[6] = off
    if mode == HOLD:
        cs[RB_HSTEPS] += 1.0
        if cp[RB_HZERO] != 0.0:
            B.roll_angle(cp, cs, mv, theta_ref + off)
            cs[RB_TAU] = 0.0
            pr[3] = mode
            return 0.0
    elif mode == RECOVER:
        cs[RB_RSTEPS] += 1.0
    target = theta_ref + off
    tau = B.roll_angle(cp, cs, mv, target)
    lim = cp[RB_LIM]
    brake = cp[RB_BRAKE]
    if brake > 0.0 and (tau >= lim or tau <= -lim):
        x, wr = mv[M_ROLL] - target, gx
        if x * wr < 0.0 and wr * wr > brake * abs(x) + cp[RB_MGHJ] * x * x:
            tau = -lim if wr > 0.0 else lim
    if cp[RB_PUSH] != 0.0:
        d = push(cp, cs, gx, cs[BO_AD], cs[RB_TAU], mode != LOOP)
        pr[1] = d
        if mode == LOOP:
            tau -= d
            tau = lim if tau > lim else (-lim if tau < -lim else tau)
    if cp[RB_FFMH] > 0.0:
        tau = turn_ff(cp, cs, mv, theta_ref, tau, pr)
    cs[RB_TAU] = tau
    pr[3] = mode
    return tau


@njit(cache=True, nogil=True)
def turn_ff(cp, cs, mv, theta_ref, tau, pr):
    """RobustLateralAccelController._turn_ff: ``tau`` minus M h a_u, clamped; probe[2]: -M h a_u."""
    ar, ap = mv[M_ROLL], mv[M_PITCH]
    if cs[RB_FFATTOK] == 0.0 or ar != cs[RB_FFATTR] or ap != cs[RB_FFATTP]:  # 100 Hz attitude: recompute only then
        cs[RB_FFATTOK] = 1.0
        cs[RB_FFATTR] = ar
        cs[RB_FFATTP] = ap
        cr, sr = math.cos(ar), math.sin(ar)
        cq, sq = math.cos(ap), math.sin(ap)
        cs[RB_WZ0] = -sq
        cs[RB_WZ1] = sr * cq
        cs[RB_WZ2] = cr * cq
    omega_z = cs[RB_WZ0] * mv[M_GX] + cs[RB_WZ1] * mv[M_GY] + cs[RB_WZ2] * mv[M_GZ]
    wl, wr = mv[M_WSL], mv[M_WSR]
    gate = cp[RB_FFGATE]
    if gate != 0.0 and abs(cp[RB_RD] * (wr - wl) - omega_z) > cp[RB_SLIP]:
        ff = cs[RB_FFHOLD] if gate == 1.0 else 0.0  # a tyre slides: v omega_z is no turn
    else:
        r = cp[RB_R]
        if cp[RB_FFVMIN] != 0.0:
            v = r * (wl if abs(wl) < abs(wr) else wr)
        else:
            v = 0.5 * r * (wl + wr)
        ff = cp[RB_FFMH] * (v * omega_z + cp[RB_G] * math.tan(theta_ref))
    cs[RB_FFHOLD] = ff
    pr[2] = -ff
    tau -= ff
    lim = cp[RB_LIM]
    return lim if tau > lim else (-lim if tau < -lim else tau)
