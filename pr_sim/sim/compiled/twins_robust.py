"""The twin of ``lateral-accel-robust`` (core ``"balance"``): how its numbers go to and from the kernel.

See :mod:`pr_sim.sim.compiled.blocks_robust`. The ``"paper"`` core (the first design, kept for comparison) has no
twin: :func:`pr_sim.sim.compiled.structure.unsupported_config` sends it to the Python path.
"""
from __future__ import annotations

import math

import numpy as np

from pr_sim.controllers.roll_robust import RobustLateralAccelController
from pr_sim.sim.compiled import blocks as B
from pr_sim.sim.compiled import blocks_robust as BR

_STATE = (B.RB_W, B.RB_MODE, B.RB_HUNTIL, B.RB_TAU, B.RB_HSTEPS, B.RB_RSTEPS, B.RB_SENT,
          B.LD_GXP, B.LD_TR, B.LD_TOT, B.LD_LEFT, B.LD_RIGHT, B.LD_FY, B.BO_OFF, B.BO_AD, B.BO_GXP,
          B.PO_X1, B.PO_X2, B.PO_Y1, B.PO_Y2, B.PO_GXP, B.PO_D, B.A_INT, B.A_LAST)


_GATES = {"none": 0.0, "hold": 1.0, "zero": 2.0}


def pack(b: RobustLateralAccelController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    p, rec, ld, bo, po = b.params, b.recovery, b.load, b.balance, b.push
    cp[[B.ROLL_KIND, B.A_KP, B.A_KI, B.A_KD, B.A_LIM, B.A_DT, B.A_ILIM]] = (
        B.ROLL_ROBUST, rec.kp, rec.ki, rec.kd, rec.limit, rec.dt, rec.p.int_limit)
    cp[[B.RB_ALPHA, B.RB_R, B.RB_GPD, B.RB_FLOOR, B.RB_HOLDT, B.RB_ON, B.RB_OFF, B.RB_HZERO, B.RB_BRAKE, B.RB_MGHJ,
        B.RB_LIM, B.RB_PUSH]] = (b._alpha, b._r, b._grade_per_d, p.rate_floor, p.hold_time, b._on_stop, b._off_stop,
                                 float(p.balance_hold_zero), b._brake, b._mgh_J, b._lim, float(po is not None))
    cp[[B.LD_M, B.LD_H, B.LD_K, B.LD_DT, B.LD_WB, B.LD_MB, B.LD_AL, B.LD_ST, B.LD_SF, B.LD_R, B.LD_D]] = (
        ld._M, ld._h, ld._k, ld._dt, ld._wb, ld._mb, ld._alpha, ld.p.sign_tau, ld.p.sign_force, ld._r, ld._d)
    cp[[B.BO_K, B.BO_G, B.BO_DT, B.BO_AL, B.BO_SHARE]] = (bo._k, bo._g, bo._dt, bo._alpha, bo._share)
    if po is not None:
        cp[[B.PO_J, B.PO_MH, B.PO_DT, B.PO_B, B.PO_A1, B.PO_A2]] = (po._J, po._mh, po._dt, po._b, po._a1, po._a2)
    pv = (po._x1, po._x2, po._y1, po._y2, po._gx_prev, po.d_hat) if po is not None else (0.0,) * 6
    cs[list(_STATE)] = (b.housing_rate, float(b.mode), b._hold_until, b._tau, b.hold_steps, b.recover_steps,
                        b.stop_entries, ld._gx_prev, ld.transfer, ld.total, ld.left, ld.right, ld.f_cg_y,
                        bo.offset, bo.a_d, bo._gx_prev, *pv, rec._int, rec._last)
    mh = b._ff_mh  # the turn feed-forward (a study option; off: 0)
    cp[B.RB_FFMH] = mh
    if mh > 0.0:
        cp[[B.RB_G, B.RB_RD, B.RB_SLIP, B.RB_FFGATE, B.RB_FFVMIN]] = (
            b._g, b._r_d, b._slip, _GATES[p.turn_ff_gate], float(p.turn_ff_v == "min"))
        ok = not (math.isnan(b._att[0]) or math.isnan(b._att[1]))
        cs[[B.RB_FFATTOK, B.RB_FFATTR, B.RB_FFATTP, B.RB_WZ0, B.RB_WZ1, B.RB_WZ2, B.RB_FFHOLD]] = (
            float(ok), b._att[0], b._att[1], *b._wz, b._ff_hold)


def unpack(b: RobustLateralAccelController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    (w, mode, hu, tau, hs, rs, se, gxl, tr, tot, left, right, fy, off, ad, gxb, x1, x2, y1, y2, gxp, d, i,
     last) = cs[list(_STATE)].tolist()
    b.housing_rate, b.mode, b._hold_until, b._tau = w, int(mode), hu, tau
    b.hold_steps, b.recover_steps, b.stop_entries = int(hs), int(rs), int(se)
    ld, bo, po, rec = b.load, b.balance, b.push, b.recovery
    ld._gx_prev, ld.transfer, ld.total, ld.left, ld.right, ld.f_cg_y = gxl, tr, tot, left, right, fy
    bo.offset, bo.a_d, bo._gx_prev = off, ad, gxb
    if po is not None:
        po._x1, po._x2, po._y1, po._y2, po._gx_prev, po.d_hat = x1, x2, y1, y2, gxp, d
    rec._int, rec._last = i, last
    if b._ff_mh > 0.0:
        if cs[B.RB_FFATTOK]:
            b._att = (float(cs[B.RB_FFATTR]), float(cs[B.RB_FFATTP]))
            b._wz = (float(cs[B.RB_WZ0]), float(cs[B.RB_WZ1]), float(cs[B.RB_WZ2]))
        b._ff_hold = float(cs[B.RB_FFHOLD])


def step(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: float,
         pr: np.ndarray) -> float:
    return BR.robust_roll(cp, cs, mv, u, pr)
