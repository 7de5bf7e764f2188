"""The compiled twins of the built-in blocks, as numba functions on flat parameter and state arrays.

Each function repeats its Python block's arithmetic operation for operation,
in the same order (so the same rounding): R (``controllers/reference.py``),
C_WIP without feed-forward (``wip.py``), C_omega (``yaw_rate.py``), Q
(``mixer.py``), the paper's C_roll (``roll_lateral_accel.py``, its state
space stepped by numpy's own BLAS ``dgemv``), the roll-angle loop
(``roll_angle.py``) and ``none``. Python's ``min(a, b)`` / ``max(a, b)`` are
written out as they evaluate (``b if b < a else a``), NaN included.

The parameter vector ``cp`` and state vector ``cs`` hold every block's
numbers at the fixed indices below; :mod:`pr_sim.sim.compiled.twins` fills them from
the Python blocks (after their ``reset``) and writes the state back.
"""
from __future__ import annotations

import math

from numba import njit

from pr_sim.sim.compiled.capi import CBLAS_NO_TRANS, CBLAS_ROW_MAJOR, cblas_dgemv

# --- parameter vector cp ---
R_G = 0
W_ALPHA, W_DT, W_R, W_KP, W_KW, W_KPR, W_KI, W_ILIM = 1, 2, 3, 4, 5, 6, 7, 8
Y_K, Y_SLIP, Y_THR, Y_HOLD, Y_KR, Y_KI, Y_DT, Y_ILIM = 9, 10, 11, 12, 13, 14, 15, 16
Q_K = 17
ROLL_KIND = 18
L_N, L_LIM, L_GUARD, L_GRATE, L_GALPHA, L_GHOLD = 19, 20, 21, 22, 23, 24
A_KP, A_KI, A_KD, A_LIM, A_DT, A_ILIM = 19, 20, 21, 22, 23, 24
# C_WIP's reference feed-forward (wip_feedforward.PitchPlan; W_FF = 0: off)
W_FF, WF_A, WF_C, WF_AL, WF_SM, WF_W, WF_LPA, WF_M11, WF_M12, WF_D = range(25, 35)
# the preview C_roll (roll_preview.py), on top of the L_* numbers of the paper's block
P_A, P_C, P_TF, P_AL, P_W0SQ, P_J = range(35, 41)
# the follower (follower.py) and its speed plan (speed_plan.py); FO_ON = 0: no follower
FO_ON, FO_R, FO_DT, FO_UPD, FO_OUTAL, FO_PLAN, FO_NPR = range(41, 48)
SP_KV, SP_TAUA, SP_ACC, SP_JERK, SP_VMAX, SP_RH, SP_H = range(48, 55)
# lateral-accel-robust, core "balance" (roll_robust.py; its recovery roll-angle PID at the A_* numbers), its
# wheel-load estimate (wheel_load.py), balance-angle and external-torque observers (roll_balance.py)
RB_ALPHA, RB_R, RB_GPD, RB_FLOOR, RB_HOLDT, RB_ON, RB_OFF, RB_HZERO, RB_BRAKE, RB_MGHJ, RB_LIM, RB_PUSH = range(55, 67)
LD_M, LD_H, LD_K, LD_DT, LD_WB, LD_MB, LD_AL, LD_ST, LD_SF, LD_R, LD_D = range(67, 78)
BO_K, BO_G, BO_DT, BO_AL, BO_SHARE = range(78, 83)
PO_J, PO_MH, PO_DT, PO_B, PO_A1, PO_A2 = range(83, 89)
# lateral-accel-adaptive (roll_adaptive.py, on top of the L_* numbers), its lock-in (load_estimator.py, two tones)
# and its roll-angle fallback (FB_*)
(AD_DT, AD_K, AD_REFAL, AD_WARM, AD_FB, AD_SATT, AD_HOLDT, AD_RD, AD_WASHAL, AD_AMP, AD_LA, AD_ROT0C, AD_ROT0S,
 AD_ROT1C, AD_ROT1S) = range(89, 104)
FB_KP, FB_KI, FB_KD, FB_LIM, FB_DT, FB_ILIM = range(104, 110)
# the scheduled C_WIP (wip_robust.py): nominal and envelope gains, the blend's J range; W_NPR: C_WIP's signals
SW_ON, SW_NKP, SW_NKW, SW_NKPR, SW_NKI, SW_EKP, SW_EKW, SW_EKPR, SW_EKI, SW_JL, SW_JH, SW_STEP, W_NPR = range(110, 123)
# C_omega's signals (1: yaw_rate.py; 2: the heading hold, yaw_heading.py); the heading hold (YH_ON = 0: C_omega's
# own PI), its heading term while a wheel slips
Y_NPR, YH_ON, YH_WS = 123, 124, 125
# lateral-accel-adaptive's dither cap, damping rate (1: the Euler rate, 0: the washed-out gyro), fallback reference
# (0 held, 1 balance, 2 auto, 3 upright, 4 auto-held) and its turn rate squared, g; its balance trim (roll_trim.py; TR_ON = 0: none), the
# trim's two running means of TR_N1 and TR_N2 samples in SNAP from TR_R0 on
AD_DCAP, AD_EULER, AD_FBREF, AD_FTR2, AD_G = range(126, 131)
(TR_ON, TR_N1, TR_N2, TR_R0, TR_DT, TR_G, TR_STR2, TR_TURN2, TR_AR, TR_AOFF, TR_AST, TR_HOLD, TR_STOL, TR_SETTLE,
 TR_TC, TR_MAXL, TR_MINMH) = range(131, 148)
# lateral-accel-robust's turn feed-forward (RobustParams.turn_ff; RB_FFMH = 0: off): gate 0 none, 1 hold, 2 zero; v
# 0 mean, 1 min; C_omega's heading hold's rate term while slipping (0 wheels, 1 gyro, 2 saturated)
RB_FFMH, RB_G, RB_RD, RB_SLIP, RB_FFGATE, RB_FFVMIN, YH_SD = range(148, 155)
# C_omega through the gripping wheel (yaw_grip.py; YG_ON = 0: not it): grip gain, the IMU's height, g, r, d
YG_ON, YG_GG, YG_H, YG_G, YG_R, YG_D = range(155, 161)
# C_WIP's turn compensation (wip_coriolis.TurnPlan; CW_ON = 0: none): its smoothing's numbers, m12, d
CW_ON, CW_A, CW_C, CW_AL, CW_SM, CW_W, CW_M12, CW_D = range(161, 169)
NCP = 169
# --- state vector cs ---
W_PITCH, W_V, W_INT, W_INIT, W_ROLL, W_COS, W_SIN = 0, 1, 2, 3, 4, 5, 6
Y_OMEGA, Y_INT, Y_SLIPPING, Y_TRUST, Y_ATT_OK, Y_ATT_R, Y_ATT_P, Y_W0, Y_W1, Y_W2 = 7, 8, 9, 10, 11, 12, 13, 14, 15, 16
L_CUR, L_TAU, L_HRATE, L_GUNTIL, L_REJ, L_GSTEPS = 17, 18, 19, 20, 21, 22
A_INT, A_LAST = 17, 18
WF_PAST, WF_XPREV, WF_VPREV, WF_FUTF, WF_XF, WF_ON, WF_PT0, WF_PDT, WF_PSI, WF_PSID, WF_UFF = range(23, 34)
P_PAST, P_THPREV, P_FUTF, P_BALF, P_ON, P_PT0, P_PDT = range(34, 41)
(FO_X, FO_Y, FO_PSI, FO_VODO, FO_VODOF, FO_K, FO_VREF, FO_WREF, FO_RV, FO_RW, FO_GAP, FO_ELAT, FO_KFX, FO_KFY,
 FO_TRACK, FO_LAST) = range(41, 57)
SP_V, SP_A, SP_T, SP_E0, SP_E1, SP_E2, SP_QH, SP_QN = range(57, 65)
RB_W, RB_MODE, RB_HUNTIL, RB_TAU, RB_HSTEPS, RB_RSTEPS, RB_SENT = range(65, 72)
LD_GXP, LD_TR, LD_TOT, LD_LEFT, LD_RIGHT, LD_FY = range(72, 78)
BO_OFF, BO_AD, BO_GXP = range(78, 81)
PO_X1, PO_X2, PO_Y1, PO_Y2, PO_GXP, PO_D = range(81, 87)
(AD_T0, AD_GXP, AD_GSEEN, AD_ROLLLP, AD_NEXT, AD_SAT, AD_FBUNTIL, AD_GXLP, AD_J, AD_MH, AD_SCALE, AD_HOLDREF,
 AD_FBSTEPS) = range(87, 100)
AD_PH = 100
"""4: the two tones' phasors (cos, sin) ..."""
AD_Z = 104
"""24: ... and their lock-in's 12 low-pass states each."""
FB_INT, FB_LAST = 128, 129
K_TL, K_TR, K_TQ, K_TH = 130, 131, 132, 133
"""The step's wheel torques, roll torque and theta_ref while Python runs C_roll (the kernel's PAUSE_ROLL)."""
SW_ALPHA = 134
YH_PSI = 135
"""The heading hold's psi_hat - psi_ref [rad]."""
AD_BALLP, AD_KPNOW = 136, 137
"""The adaptive C_roll's low-passed balance angle [rad] and its Kp in use (a retune changes it)."""
(TR_ASTAT, TR_O2S, TR_GZ, TR_TAUS, TR_TAUOFF, TR_OFFLIVE, TR_OFFMARK, TR_STRT, TR_LEV0, TR_LEV1, TR_DELTA, TR_O2,
 TR_S0, TR_S1, TR_S2, TR_S3, TR_I1, TR_I2, TR_CNT, TR_FULL) = range(138, 158)
RB_FFATTOK, RB_FFATTR, RB_FFATTP, RB_WZ0, RB_WZ1, RB_WZ2, RB_FFHOLD = range(158, 165)
"""The turn feed-forward's attitude (held at 100 Hz), world z in the body frame and its last value [N m]."""
YG_VHAT, YG_VIMU, YG_SIDE = range(165, 168)
"""The grip block's forward speed [m/s] (and the IMU's) and which wheel grips (0 both, -1 left, +1 right)."""
CW_PAST, CW_XPREV, CW_FUTF, CW_XF, CW_PON, CW_PT0, CW_PDT, CW_PSI, CW_PSID, CW_UFF, CW_QW = range(168, 179)
"""The turn plan's state (as WF_*; CW_PON: planned from a preview) and its Q_wheel now [N m]."""
NCS = 179

ROLL_NONE, ROLL_LATERAL, ROLL_ANGLE, ROLL_USER, ROLL_PREVIEW, ROLL_ROBUST, ROLL_ADAPTIVE = 0, 1, 2, 3, 4, 5, 6
"""C_roll twins (``cp[ROLL_KIND]``); ROLL_USER: a user's kernel (see docs/performance.md)."""

# measurement vector mv: t, then MEAS_FIELDS
M_T, M_AX, M_AY, M_AZ, M_GX, M_GY, M_GZ, M_ROLL, M_PITCH = 0, 1, 2, 3, 4, 5, 6, 7, 8
M_WAL, M_WAR, M_RJA, M_WSL, M_WSR, M_RJS = 9, 10, 11, 12, 13, 14
NMV = 15


@njit(cache=True, nogil=True)
def reference(cp, v_ref, omega_ref):
    """R, eq. (2)."""
    return -math.atan(v_ref * omega_ref / cp[R_G])


@njit(cache=True, nogil=True)
def wip(cp, cs, mv, v_ref, pr, WF, WX, WT):
    """C_WIP, with the reference feed-forward when ``cp[W_FF]`` (its plan WF, WX) and the turn compensation when
    ``cp[CW_ON]`` (its plan WT; wip_coriolis.py); probe: v_est, pitch_est; scheduled on the adaptive C_roll's J_hat
    (``cs[AD_J]``) when ``cp[SW_ON]`` (probe: wip_alpha)."""
    if cp[SW_ON] != 0.0:
        schedule_wip(cp, cs, pr)
    if cs[W_INIT] == 0.0:
        cs[W_PITCH] = mv[M_PITCH]
        cs[W_INIT] = 1.0
    a = cp[W_ALPHA]
    roll = mv[M_ROLL]
    if roll != cs[W_ROLL]:
        cs[W_ROLL] = roll
        cs[W_COS] = math.cos(roll)
        cs[W_SIN] = math.sin(roll)
    dt = cp[W_DT]
    pitch_rate = mv[M_GY] * cs[W_COS] - mv[M_GZ] * cs[W_SIN]
    pitch = a * (cs[W_PITCH] + pitch_rate * dt) + (1.0 - a) * mv[M_PITCH]
    cs[W_PITCH] = pitch
    wheel_rate = 0.5 * (mv[M_WSL] + mv[M_WSR]) + pitch_rate
    r = cp[W_R]
    v = r * wheel_rate
    cs[W_V] = v
    pr[0] = v
    pr[1] = pitch
    i = cs[W_INT] + (v - v_ref) * dt
    lim = cp[W_ILIM]
    i = i if i < lim else lim
    i = i if i > -lim else -lim
    cs[W_INT] = i
    if cp[CW_ON] != 0.0:  # CoriolisWipController's _CompensatedPlan.update: the turn plan, then the pitch plan
        turn_plan(cp, cs, mv[M_T], WT)
        psi, psi_dot, u_ff = cs[CW_PSI], cs[CW_PSID], cs[CW_UFF]
        if cp[W_FF] != 0.0:
            pitch_plan(cp, cs, mv[M_T], v_ref, WF, WX)
            psi, psi_dot, u_ff = cs[WF_PSI] + psi, cs[WF_PSID] + psi_dot, cs[WF_UFF] + u_ff
        return u_ff - (cp[W_KP] * (pitch - psi) + cp[W_KW] * (wheel_rate - v_ref / r)
                       + cp[W_KPR] * (pitch_rate - psi_dot) + cp[W_KI] * i)
    if cp[W_FF] == 0.0:
        return -(cp[W_KP] * pitch + cp[W_KW] * (wheel_rate - v_ref / r) + cp[W_KPR] * pitch_rate + cp[W_KI] * i)
    pitch_plan(cp, cs, mv[M_T], v_ref, WF, WX)
    return cs[WF_UFF] - (cp[W_KP] * (pitch - cs[WF_PSI]) + cp[W_KW] * (wheel_rate - v_ref / r)
                         + cp[W_KPR] * (pitch_rate - cs[WF_PSID]) + cp[W_KI] * i)


@njit(cache=True, nogil=True)
def schedule_wip(cp, cs, pr):
    """ScheduledWipController.update's blend: the gains nominal + alpha (envelope - nominal) when alpha moved."""
    a = (cs[AD_J] - cp[SW_JL]) / (cp[SW_JH] - cp[SW_JL])
    a = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
    al = cs[SW_ALPHA]
    if abs(a - al) > cp[SW_STEP] or (a != al and (a == 0.0 or a == 1.0)):
        cs[SW_ALPHA] = a
        cp[W_KP] = cp[SW_NKP] + a * (cp[SW_EKP] - cp[SW_NKP])
        cp[W_KW] = cp[SW_NKW] + a * (cp[SW_EKW] - cp[SW_NKW])
        cp[W_KPR] = cp[SW_NKPR] + a * (cp[SW_EKPR] - cp[SW_NKPR])
        cp[W_KI] = cp[SW_NKI] + a * (cp[SW_EKI] - cp[SW_NKI])
        pr[2] = a


@njit(cache=True, nogil=True)
def interp2(F, X, t, t0, dt):
    """PitchPlan._future / PreviewRollController._future: (F, X) at time t on the samples t0 + i dt."""
    s = (t - t0) / dt
    if s <= 0.0:
        return F[0], X[0]
    i = int(s)
    n = F.shape[0]
    if i >= n - 1:
        return F[n - 1], X[n - 1]
    f = s - i
    return F[i] + f * (F[i + 1] - F[i]), X[i] + f * (X[i + 1] - X[i])


@njit(cache=True, nogil=True)
def pitch_plan(cp, cs, t, v_ref, WF, WX):
    """PitchPlan.update (wip_feedforward.py): psi_ref, psi_dot_ref, u_ff into cs."""
    if cs[WF_ON] == 0.0:
        vp = cs[WF_VPREV]
        acc = 0.0 if math.isnan(vp) else (v_ref - vp) / cp[W_DT]
        cs[WF_VPREV] = v_ref
        x = cp[WF_LPA] * acc / cp[W_R]
        future = x / (1.0 + cp[WF_A])
    else:
        future, x = interp2(WF, WX, t + cp[WF_SM], cs[WF_PT0], cs[WF_PDT])
    al = cp[WF_AL]
    cs[WF_FUTF] += al * (future - cs[WF_FUTF])
    cs[WF_XF] += al * (x - cs[WF_XF])
    future, x = cs[WF_FUTF], cs[WF_XF]
    past = cp[WF_A] * (cs[WF_PAST] + cp[WF_C] * cs[WF_XPREV])
    cs[WF_PAST] = past
    cs[WF_XPREV] = x
    w = cp[WF_W]
    psi = past + future
    psi_dot = w * (future - past)
    psi_dd = w * w * (psi - x)
    lpa = cp[WF_LPA]
    alpha = x / lpa if lpa != 0.0 else 0.0
    cs[WF_PSI] = psi
    cs[WF_PSID] = psi_dot
    cs[WF_UFF] = cp[WF_M11] * alpha + cp[WF_M12] * psi_dd + cp[WF_D] * (v_ref / cp[W_R] - psi_dot)


@njit(cache=True, nogil=True)
def interp3(WT, t, t0, dt):
    """TurnPlan._future (wip_coriolis.py): (F, X, W) = rows 0-2 of WT at time t on the samples t0 + i dt."""
    s = (t - t0) / dt
    if s <= 0.0:
        return WT[0, 0], WT[1, 0], WT[2, 0]
    i = int(s)
    n = WT.shape[1]
    if i >= n - 1:
        return WT[0, n - 1], WT[1, n - 1], WT[2, n - 1]
    f = s - i
    return (WT[0, i] + f * (WT[0, i + 1] - WT[0, i]), WT[1, i] + f * (WT[1, i + 1] - WT[1, i]),
            WT[2, i] + f * (WT[2, i + 1] - WT[2, i]))


@njit(cache=True, nogil=True)
def turn_plan(cp, cs, t, WT):
    """TurnPlan.update (wip_coriolis.py; PitchPlan.update with TurnPlan._future): psi_c, its rate, u_c into cs."""
    if cs[CW_PON] == 0.0:
        cs[CW_QW] = 0.0
        future, x = 0.0, 0.0
    else:
        future, x, qw = interp3(WT, t + cp[CW_SM], cs[CW_PT0], cs[CW_PDT])
        cs[CW_QW] = qw
    al = cp[CW_AL]
    cs[CW_FUTF] += al * (future - cs[CW_FUTF])
    cs[CW_XF] += al * (x - cs[CW_XF])
    future, x = cs[CW_FUTF], cs[CW_XF]
    past = cp[CW_A] * (cs[CW_PAST] + cp[CW_C] * cs[CW_XPREV])
    cs[CW_PAST] = past
    cs[CW_XPREV] = x
    w = cp[CW_W]
    psi = past + future
    psi_dot = w * (future - past)
    cs[CW_PSI] = psi
    cs[CW_PSID] = psi_dot
    psi_dd = w * w * (psi - x)
    cs[CW_UFF] = cp[CW_M12] * psi_dd - cp[CW_D] * psi_dot - cs[CW_QW]


@njit(cache=True, nogil=True)
def yaw(cp, cs, mv, omega_ref, pr):
    """C_omega with the encoder-vs-gyro slip check; probe: omega_est into pr[0]."""
    omega = cp[Y_K] * (mv[M_WSR] - mv[M_WSL])
    if cp[Y_SLIP] != 0.0:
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
        omega_gyro = cs[Y_W0] * mv[M_GX] + cs[Y_W1] * mv[M_GY] + cs[Y_W2] * mv[M_GZ]
        t = mv[M_T]
        if abs(omega - omega_gyro) > cp[Y_THR]:
            cs[Y_SLIPPING] = 1.0
            cs[Y_TRUST] = t + cp[Y_HOLD]
        elif cs[Y_SLIPPING] != 0.0 and t >= cs[Y_TRUST]:
            cs[Y_SLIPPING] = 0.0
        if cs[Y_SLIPPING] != 0.0:
            cs[Y_OMEGA] = omega_gyro
            pr[0] = omega_gyro
            return -(cp[Y_KR] * (omega - omega_gyro) + cp[Y_KI] * cs[Y_INT])
    cs[Y_OMEGA] = omega
    pr[0] = omega
    e = omega - omega_ref
    lim = cp[Y_ILIM]
    i = cs[Y_INT] + e * cp[Y_DT]
    i = i if i < lim else lim
    i = i if i > -lim else -lim
    cs[Y_INT] = i
    return -(cp[Y_KR] * e + cp[Y_KI] * i)


@njit(cache=True, nogil=True)
def mixer(cp, tau_v, tau_w):
    """Q, eq. (1): (tau_L, tau_R)."""
    k = cp[Q_K]
    return 0.5 * tau_v - k * tau_w, 0.5 * tau_v + k * tau_w


@njit(cache=True, nogil=True)
def _all_finite(z, n):
    for i in range(n):
        if not math.isfinite(z[i]):
            return False
    return True


@njit(cache=True, nogil=True)
def lateral_accel(cp, cs, M, buf, mv, theta_ref, pr):
    """The paper's C_roll: one state-space step z -> M z (numpy's dgemv), the wheel-lift guard, saturation."""
    ay = mv[M_AY]
    gx = mv[M_GX]
    if not (math.isfinite(ay) and math.isfinite(gx) and math.isfinite(theta_ref)):
        cs[L_REJ] += 1.0
        return cs[L_TAU]
    n = int(cp[L_N])
    cur = int(cs[L_CUR])
    if cp[L_GUARD] != 0.0:
        t = mv[M_T]
        w = cs[L_HRATE]
        w += cp[L_GALPHA] * (gx - mv[M_RJS] - w)
        cs[L_HRATE] = w
        if abs(w) > cp[L_GRATE]:
            cs[L_GUNTIL] = t + cp[L_GHOLD]
        if t <= cs[L_GUNTIL]:
            buf[cur, 0] = gx
            cs[L_GSTEPS] += 1.0
            cs[L_TAU] = 0.0
            return 0.0
    z = buf[cur]
    z[n] = ay
    z[n + 1] = gx
    z[n + 2] = theta_ref
    z[n + 3] = cs[L_TAU]
    out = buf[1 - cur]
    k = M.shape[0]
    cblas_dgemv(CBLAS_ROW_MAJOR, CBLAS_NO_TRANS, k, k, 1.0, M.ctypes.data, k, z.ctypes.data, 1, 0.0,
                out.ctypes.data, 1)
    tau = out[n]
    if not math.isfinite(tau):
        cs[L_REJ] += 1.0
        if not _all_finite(z, n):
            for i in range(n):
                z[i] = 0.0
        return cs[L_TAU]
    lim = cp[L_LIM]
    tau = lim if tau > lim else (-lim if tau < -lim else tau)
    cs[L_CUR] = 1.0 - cur
    cs[L_TAU] = tau
    pr[0] = out[n + 1]
    pr[1] = out[n + 2]
    pr[2] = out[n + 3]
    return tau


@njit(cache=True, nogil=True)
def roll_angle(cp, cs, mv, theta_ref):
    """The roll-angle PID (the baseline)."""
    e = theta_ref - mv[M_ROLL]
    gx = mv[M_GX]
    if not (math.isfinite(e) and math.isfinite(gx)):
        return cs[A_LAST]
    il = cp[A_ILIM]
    i = cs[A_INT] + e * cp[A_DT]
    i = i if i < il else il
    i = i if i > -il else -il
    cs[A_INT] = i
    tau = cp[A_KP] * e + cp[A_KI] * i - cp[A_KD] * gx
    lim = cp[A_LIM]
    tau = tau if tau < lim else lim
    tau = tau if tau > -lim else -lim
    cs[A_LAST] = tau
    return tau


@njit(cache=True, nogil=True)
def preview_roll(cp, cs, M, buf, PF, PB, mv, theta_ref, pr):
    """PreviewRollController.update (roll_preview.py): the planned roll from the preview (PF, PB: its anticausal
    half and balance angles, planned by the block in Python), the guard with the yaw term, one dgemv step."""
    ay = mv[M_AY]
    gx = mv[M_GX]
    if not (math.isfinite(ay) and math.isfinite(gx) and math.isfinite(theta_ref)):
        cs[L_REJ] += 1.0
        return cs[L_TAU]
    t = mv[M_T]
    if cs[P_ON] != 0.0:
        future, theta_bal = interp2(PF, PB, t + cp[P_TF], cs[P_PT0], cs[P_PDT])
    else:
        future, theta_bal = theta_ref / (1.0 + cp[P_A]), theta_ref
    al = cp[P_AL]
    cs[P_FUTF] += al * (future - cs[P_FUTF])
    cs[P_BALF] += al * (theta_bal - cs[P_BALF])
    future, theta_bal = cs[P_FUTF], cs[P_BALF]
    past = cp[P_A] * (cs[P_PAST] + cp[P_C] * cs[P_THPREV])
    cs[P_PAST] = past
    cs[P_THPREV] = theta_bal
    theta_d = past + future
    tau_ff = cp[P_J] * cp[P_W0SQ] * (theta_d - theta_bal)
    n = int(cp[L_N])
    cur = int(cs[L_CUR])
    if cp[L_GUARD] != 0.0:
        ap, ar = mv[M_PITCH], mv[M_ROLL]
        sp, cq = math.sin(ap), math.cos(ap)
        den = 0.5 if 0.5 > cq else cq  # max(cq, 0.5)
        yaw_rate = (mv[M_GY] * math.sin(ar) + mv[M_GZ] * math.cos(ar)) / den
        w = cs[L_HRATE]
        w += cp[L_GALPHA] * (gx + yaw_rate * sp - mv[M_RJS] - w)
        cs[L_HRATE] = w
        if abs(w) > cp[L_GRATE]:
            cs[L_GUNTIL] = t + cp[L_GHOLD]
        if t <= cs[L_GUNTIL]:
            buf[cur, 0] = gx
            cs[L_GSTEPS] += 1.0
            cs[L_TAU] = 0.0
            return 0.0
    z = buf[cur]
    z[n] = ay
    z[n + 1] = gx
    z[n + 2] = theta_bal
    z[n + 3] = cs[L_TAU]
    z[n + 4] = theta_d
    z[n + 5] = tau_ff
    out = buf[1 - cur]
    k = M.shape[0]
    cblas_dgemv(CBLAS_ROW_MAJOR, CBLAS_NO_TRANS, k, k, 1.0, M.ctypes.data, k, z.ctypes.data, 1, 0.0,
                out.ctypes.data, 1)
    tau = out[n]
    if not math.isfinite(tau):
        cs[L_REJ] += 1.0
        if not _all_finite(z, n):
            for i in range(n):
                z[i] = 0.0
        return cs[L_TAU]
    lim = cp[L_LIM]
    tau = lim if tau > lim else (-lim if tau < -lim else tau)
    cs[L_CUR] = 1.0 - cur
    cs[L_TAU] = tau
    pr[0] = out[n + 1]
    pr[1] = out[n + 2]
    pr[2] = tau_ff
    pr[3] = theta_d
    return tau
