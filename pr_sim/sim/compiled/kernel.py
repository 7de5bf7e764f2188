"""The compiled closed loop: :func:`make_segment` builds the numba kernel that runs control steps k0..k1.

One call runs a *segment*: control steps between two instants at which
Python must act (an event, a world tick, a new block of sensor noise, a full
record buffer, the end of the requested steps; at most ``SEGMENT`` steps so
that a signal is seen within milliseconds). Inside, each step is the one of
:meth:`pr_sim.sim.loop.ClosedLoop.advance`, operation for operation: the
sensor models (the fast path of :class:`pr_sim.sim.sensors.SensorSuite`, with
or without the internal low-pass), Fig. 4's blocks (:mod:`pr_sim.sim.compiled.blocks`),
the wheel torque-speed envelope and the roll clamp, actuator faults, the
record row, ``mj_step2`` / ``mj_step`` / ``mj_step1`` / ``mj_forwardSkip`` and
the checks (MuJoCo warnings, tilt, an upper-body contact every 10 ms).

The kernel returns ``(k, code, aux)``: the steps completed and why it
stopped (:data:`DONE` or one of the ending codes; ``aux`` the geom that
touched the ground). Python turns codes into the same statuses and reasons.
"""
from __future__ import annotations

import math
import types
from typing import Any

import mujoco
import numpy as np
from numba import njit

from pr_sim.sim.compiled import blocks as B
from pr_sim.sim.compiled import blocks_follow as BF
from pr_sim.sim.compiled import blocks_adaptive as BA
from pr_sim.sim.compiled import blocks_robust as BR
from pr_sim.sim.compiled import blocks_yaw as BY
from pr_sim.sim.compiled.capi import mj_forwardSkip, mj_objectAcceleration, mj_step, mj_step1, mj_step2

DONE, NONFINITE_SENSOR, NONFINITE_COMMAND, WARNING, TILT, CONTACT, PAUSE, PAUSE_ROLL = 0, 1, 2, 3, 4, 5, 6, 7
"""PAUSE: stopped in step k after the follower's odometry, for its Python part; call again with ``resume`` 1.
PAUSE_ROLL: stopped in step k at C_roll (its wheel torques and theta_ref in cs[K_TL], cs[K_TR], cs[K_TH]) for the
block's own Python update; call again with its output in cs[K_TQ] and ``resume`` 2."""
STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
OBJ_BODY = int(mujoco.mjtObj.mjOBJ_BODY)
SEGMENT = 1000
"""Longest segment [control steps]: the driver sees a SIGINT/SIGTERM within one segment."""

# sensor integer parameters si
S_ACC, S_GYRO, S_QUAT, S_E0, S_E1, S_E2, S_ATT_UPD, S_FILT = 0, 1, 2, 3, 4, 5, 6, 7
# loop integer parameters li
L_WL, L_WR, L_ROLL, L_VWL, L_VWR, L_UPPER, L_BASE, L_NSUB, L_STRIDE, L_HOUSING = range(10)
L_W0, L_W1, L_W2, L_CSIZE, L_G1, L_G2 = 10, 11, 12, 13, 14, 15
# loop float parameters lf
F_DT, F_PEAK, F_KNEE_SPEED, F_NOLOAD, F_KNEE, F_ROLL_LIM, F_INV_GW, F_INV_GR, F_COS_FALL = range(9)


@njit(cache=True, nogil=True)
def _no_user_roll(us, mv, theta_ref):
    return 0.0


@njit(cache=True, nogil=True)
def _wheel_limit(tau, speed, peak, no_load, knee):
    """ActuatorLimits.wheel_torque."""
    if tau * speed > 0.0:
        s = abs(speed) / no_load
        if s > knee:
            x = (1.0 - s) / (1.0 - knee)
            peak = peak * (x if x > 0.0 else 0.0)
    return peak if tau > peak else (-peak if tau < -peak else tau)


@njit(cache=True, nogil=True)
def _sample(sd, k, nz, si, res, inv, alpha, enc_res, inv_dt, values, prev, lp, ss, x):
    """SensorSuite.sample's fast path: ``values`` (MEAS_FIELDS order) from sensordata and noise row ``nz``."""
    a, g, q = si[S_ACC], si[S_GYRO], si[S_QUAT]
    filt = si[S_FILT] != 0
    upd = si[S_ATT_UPD]
    if filt or k % upd == 0:
        w, qx, qy, qz = sd[q], sd[q + 1], sd[q + 2], sd[q + 3]
        r20 = 2.0 * (qx * qz - w * qy)
        roll = math.atan2(2.0 * (qy * qz + w * qx), 1.0 - 2.0 * (qx * qx + qy * qy))
        pitch = math.asin(-r20 if -1.0 < r20 < 1.0 else (-1.0 if r20 > 0 else 1.0))
    else:
        roll = pitch = 0.0
    x[0] = sd[a] + nz[0]
    x[1] = sd[a + 1] + nz[1]
    x[2] = sd[a + 2] + nz[2]
    x[3] = sd[g] + nz[3]
    x[4] = sd[g + 1] + nz[4]
    x[5] = sd[g + 2] + nz[5]
    x[6] = roll + nz[6]
    x[7] = pitch + nz[7]
    old6, old7 = values[6], values[7]
    if filt:
        if ss[0] == 0.0:
            for i in range(8):
                lp[i] = x[i]
            ss[0] = 1.0
        for i in range(8):
            lp[i] += alpha[i] * (x[i] - lp[i])
            values[i] = (np.rint(lp[i] * inv[i]) + 0.0) * res[i]  # + 0.0: round() gives int 0, never -0.0
    else:
        for i in range(8):
            values[i] = (np.rint(x[i] * inv[i]) + 0.0) * res[i]
    e0, e1, e2 = enc_res[0], enc_res[1], enc_res[2]
    c0 = math.floor(sd[si[S_E0]] / e0)
    c1 = math.floor(sd[si[S_E1]] / e1)
    c2 = math.floor(sd[si[S_E2]] / e2)
    if k % upd:
        values[6] = old6
        values[7] = old7
    values[8] = c0 * e0
    values[9] = c1 * e1
    values[10] = c2 * e2
    values[11] = (c0 - prev[0]) * e0 * inv_dt
    values[12] = (c1 - prev[1]) * e1 * inv_dt
    values[13] = (c2 - prev[2]) * e2 * inv_dt
    prev[0], prev[1], prev[2] = c0, c1, c2


@njit(cache=True, nogil=True)
def _touching(ncon, C, csize, g1o, g2o, mask, carried):
    """The first robot geom of ``mask`` in contact with anything but a ``carried`` geom, or -1."""
    for i in range(ncon):
        g1 = C[(i * csize + g1o) // 4]
        g2 = C[(i * csize + g2o) // 4]
        if carried[g1] or carried[g2]:
            continue
        if mask[g1]:
            return g1
        if mask[g2]:
            return g2
    return -1


@njit(cache=True, nogil=True)
def _limits(tl, tr, tq, qvel, li, lf, fidx, fkind, fval):
    """The wheel torque-speed envelope, the roll clamp and the actuator faults in force (loop.py, inlined there)."""
    sl, sr = qvel[li[L_VWL]], qvel[li[L_VWR]]
    peak, knee_speed = lf[F_PEAK], lf[F_KNEE_SPEED]
    if -knee_speed < sl < knee_speed:
        tl = peak if tl > peak else (-peak if tl < -peak else tl)
    else:
        tl = _wheel_limit(tl, sl, peak, lf[F_NOLOAD], lf[F_KNEE])
    if -knee_speed < sr < knee_speed:
        tr = peak if tr > peak else (-peak if tr < -peak else tr)
    else:
        tr = _wheel_limit(tr, sr, peak, lf[F_NOLOAD], lf[F_KNEE])
    roll_lim = lf[F_ROLL_LIM]
    tq = roll_lim if tq > roll_lim else (-roll_lim if tq < -roll_lim else tq)
    for f in range(fidx.shape[0]):
        i, v = fidx[f], fval[f]
        cur = tl if i == 0 else (tr if i == 1 else tq)
        if fkind[f] == 0:
            cur = cur if cur < v else v
            cur = cur if cur > -v else -v
        else:
            cur = v
        if i == 0:
            tl = cur
        elif i == 1:
            tr = cur
        else:
            tq = cur
    return tl, tr, tq


@njit(cache=True, nogil=True)
def _record(j, k, stride, qpos, qvel, sd, values, tl, tr, tq, pr, cg_pos, acc6, xpos, xquat,
            Q, V, S, UM, P, CG, XP, XQ):
    """Row j of the record: state, sensordata, measurements and applied torques, probe, cg; poses every stride."""
    Q[j, :] = qpos
    V[j, :] = qvel
    S[j, :] = sd
    for i in range(14):
        UM[j, i] = values[i]
    UM[j, 14] = tl
    UM[j, 15] = tr
    UM[j, 16] = tq
    for i in range(pr.shape[0]):
        P[j, i] = pr[i]
    CG[j, 0] = cg_pos[0]
    CG[j, 1] = cg_pos[1]
    CG[j, 2] = cg_pos[2]
    CG[j, 3] = acc6[3]
    CG[j, 4] = acc6[4]
    CG[j, 5] = acc6[5]
    if k % stride == 0:
        XP[j // stride, :, :] = xpos
        XQ[j // stride, :, :] = xquat


@njit(cache=True, nogil=True)
def _wheels(cp, cs, mv, v_ref, omega_ref, pr, WF, WX, WT, po, nw):
    """Fig. 4's R, C_WIP, C_omega (its PI or the heading hold), Q: (tau_L, tau_R, theta_ref); probe in the diagram's
    signal order from ``po``."""
    theta_ref = B.reference(cp, v_ref, omega_ref)
    pr[po] = theta_ref
    pw = po + 1
    tau_v = B.wip(cp, cs, mv, v_ref, pr[pw:pw + nw], WF, WX, WT)
    py = pw + nw
    if cp[B.YG_ON] != 0.0:  # C_omega through the gripping wheel, and its Q: eq. (1) per wheel
        yl, yr = BY.yaw_grip(cp, cs, mv, omega_ref, pr[py:py + 4])
        k = cp[B.Q_K]
        return 0.5 * tau_v - k * yl, 0.5 * tau_v + k * yr, theta_ref
    if cp[B.YH_ON] != 0.0:
        tau_w = BY.yaw_heading(cp, cs, mv, omega_ref, pr[py:py + 2])
    else:
        tau_w = B.yaw(cp, cs, mv, omega_ref, pr[py:py + 1])
    tl, tr = B.mixer(cp, tau_v, tau_w)
    return tl, tr, theta_ref


@njit(cache=True, nogil=True)
def _roll(kind, cp, cs, M, buf, PF, PB, SNAP, mv, theta_ref, pr, prl):
    """The built-in C_roll of ``kind``: (tau_roll, True if this step is for the block's own Python code)."""
    if kind == B.ROLL_LATERAL:
        return B.lateral_accel(cp, cs, M, buf, mv, theta_ref, pr[prl:prl + 3]), False
    if kind == B.ROLL_PREVIEW:
        return B.preview_roll(cp, cs, M, buf, PF, PB, mv, theta_ref, pr[prl:prl + 4]), False
    if kind == B.ROLL_ANGLE:
        return B.roll_angle(cp, cs, mv, theta_ref), False
    if kind == B.ROLL_ROBUST:
        return BR.robust_roll(cp, cs, mv, theta_ref, pr[prl:prl + 7]), False
    if kind == B.ROLL_ADAPTIVE:
        return BA.adaptive_roll(cp, cs, M, buf, SNAP, mv, theta_ref, pr[prl:prl + 9])
    return 0.0, False


@njit(cache=True, nogil=True)
def segment(mp, dp, k, k1, row0, kref, li, lf, qpos, qvel, sd, ctrl, xmat, xpos, xquat, xipos, wn,
            ncon, C, body_mask, housing_mask, carried, no_carried, refs, noise, b0,
            si, res, inv, alpha, enc_res, inv_dt, values, prev, lp, ss, mv, x,
            cp, cs, M, buf, us, pr, fidx, fkind, fval,
            Q, V, S, UM, P, XP, XQ, CG, SCR, acc6, PF, PB, WF, WX, WT, HIST, FQ, SNAP, resume, fscan):
    dt = lf[F_DT]
    stride, n_sub = li[L_STRIDE], li[L_NSUB]
    upper, base = li[L_UPPER], li[L_BASE]
    cos_fall = lf[F_COS_FALL]
    kind = int(cp[B.ROLL_KIND])
    npr = pr.shape[0]
    fol = cp[B.FO_ON] != 0.0
    po = int(cp[B.FO_NPR]) if fol else 0
    upd = int(cp[B.FO_UPD]) if fol else 1
    nw = int(cp[B.W_NPR])
    prl = po + 1 + nw + int(cp[B.Y_NPR])  # C_roll's probe (twins.roll_probe_start)
    first = True
    while k < k1:
        t = k * dt
        phase = resume if first else 0
        if phase == 0:
            _sample(sd, k, noise[k - b0], si, res, inv, alpha, enc_res, inv_dt, values, prev, lp, ss, x)
            mv[0] = t
            for i in range(14):
                mv[i + 1] = values[i]
            if not math.isfinite(mv[B.M_AY] + mv[B.M_GX] + mv[B.M_PITCH]):
                return k, NONFINITE_SENSOR, 0
            if fol:
                fk = BF.follow_pre(cp, cs, mv, HIST, FQ)
                if (fk - 1) % upd == 0 or (fscan and first):
                    return k, PAUSE, 0
        first = False
        if phase == 2:  # C_roll ran in Python for this step
            tl, tr, tq = cs[B.K_TL], cs[B.K_TR], cs[B.K_TQ]
        else:
            if fol:
                BF.follow_post(cp, cs, mv, pr[0:po])
                v_ref, omega_ref = cs[B.FO_RV], cs[B.FO_RW]
            else:
                v_ref, omega_ref = refs[k - kref, 0], refs[k - kref, 1]
            tl, tr, theta_ref = _wheels(cp, cs, mv, v_ref, omega_ref, pr, WF, WX, WT, po, nw)
            if kind == B.ROLL_USER:
                tq = user_roll(us, mv, theta_ref)
                for i in range(prl, npr):
                    pr[i] = us[i - prl]
            else:
                tq, in_python = _roll(kind, cp, cs, M, buf, PF, PB, SNAP, mv, theta_ref, pr, prl)
                if in_python:
                    cs[B.K_TL], cs[B.K_TR], cs[B.K_TH] = tl, tr, theta_ref
                    return k, PAUSE_ROLL, 0
        if not math.isfinite(tl + tr + tq):
            return k, NONFINITE_COMMAND, 0
        tl, tr, tq = _limits(tl, tr, tq, qvel, li, lf, fidx, fkind, fval)
        ctrl[li[L_WL]] = tl * lf[F_INV_GW]
        ctrl[li[L_WR]] = tr * lf[F_INV_GW]
        ctrl[li[L_ROLL]] = tq * lf[F_INV_GR]
        j = k - row0
        mj_objectAcceleration(mp, dp, OBJ_BODY, upper, acc6.ctypes.data, 0)
        _record(j, k, stride, qpos, qvel, sd, values, tl, tr, tq, pr, xipos[upper], acc6, xpos, xquat,
                Q, V, S, UM, P, CG, XP, XQ)
        # hold u_k over the period and integrate
        mj_step2(mp, dp)
        for _ in range(n_sub - 1):
            mj_step(mp, dp)
        mj_step1(mp, dp)
        mj_forwardSkip(mp, dp, STAGE_VEL, 0)
        k += 1
        if wn[li[L_W0]] or wn[li[L_W1]] or wn[li[L_W2]]:
            return k, WARNING, 0
        if xmat[upper, 8] < cos_fall or xmat[base, 8] < cos_fall:
            return k, TILT, 0
        nc = ncon[0]
        if k % 10 == 0 and nc:
            cg = _touching(nc, C, li[L_CSIZE], li[L_G1], li[L_G2], body_mask, carried)
            if li[L_HOUSING]:
                SCR[(k - 1 - row0) // 10] = _touching(nc, C, li[L_CSIZE], li[L_G1], li[L_G2], housing_mask,
                                                      no_carried) >= 0
            if cg >= 0:
                return k, CONTACT, cg
    return k, DONE, 0


user_roll = _no_user_roll
"""The C_roll a user's twin supplies (a global of :func:`segment`; see :func:`make_segment`)."""


def make_segment(roll: Any) -> Any:
    """:func:`segment` calling ``roll(state, mv, theta_ref) -> tau`` as ``user_roll`` (compiled in this process).

    The same code as the cached kernel, with its globals but ``user_roll`` bound to ``roll``.
    """
    py = segment.py_func
    glb = dict(py.__globals__, user_roll=roll)
    fn = types.FunctionType(py.__code__, glb, py.__name__, py.__defaults__, py.__closure__)
    return njit(nogil=True)(fn)
