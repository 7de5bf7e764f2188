"""The twin of C_omega's heading hold (``yaw_controller = "heading"``): how its numbers go to and from the kernel.

See :mod:`pr_sim.sim.compiled.blocks_yaw`; C_omega's own numbers are packed by
:func:`pr_sim.sim.compiled.twins._pack_yaw` (the heading hold has no ``_int``: its ``heading_error`` is at
``cs[YH_PSI]``).
"""
from __future__ import annotations

import math

import numpy as np

from pr_sim.controllers.yaw_heading import HeadingHoldController
from pr_sim.sim.compiled import blocks as B
from pr_sim.sim.compiled import blocks_yaw as BY


_SLIP_DAMPING = {"wheels": 0.0, "gyro": 1.0, "saturated": 2.0}


def pack(b: HeadingHoldController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    p = b.p
    slip = p.slip_threshold is not None
    cp[[B.Y_K, B.Y_SLIP, B.Y_THR, B.Y_HOLD, B.Y_KR, B.Y_KI, B.Y_DT, B.Y_ILIM, B.Y_NPR, B.YH_ON, B.YH_WS]] = (
        b._k, float(slip), p.slip_threshold if slip else 0.0, p.slip_hold, p.k_rate, p.k_int, p.dt, p.int_limit,
        len(HeadingHoldController.signals), 1.0, float(b.while_slipping))
    cp[B.YH_SD] = _SLIP_DAMPING[b.slip_damping]  # a study option
    ok = not (math.isnan(b._att[0]) or math.isnan(b._att[1]))
    cs[[B.Y_OMEGA, B.YH_PSI, B.Y_SLIPPING, B.Y_TRUST, B.Y_ATT_OK, B.Y_ATT_R, B.Y_ATT_P, B.Y_W0, B.Y_W1, B.Y_W2]] = (
        b.omega, b.heading_error, float(b.slipping), b._trust_at, float(ok), b._att[0], b._att[1], *b._w)


def unpack(b: HeadingHoldController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    b.omega, b.heading_error = float(cs[B.Y_OMEGA]), float(cs[B.YH_PSI])
    b.slipping, b._trust_at = bool(cs[B.Y_SLIPPING]), float(cs[B.Y_TRUST])
    if cs[B.Y_ATT_OK]:
        b._att = (float(cs[B.Y_ATT_R]), float(cs[B.Y_ATT_P]))
        b._w = (float(cs[B.Y_W0]), float(cs[B.Y_W1]), float(cs[B.Y_W2]))
    b.probe[0], b.probe[1] = b.omega, b.heading_error


def step(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: float,
         pr: np.ndarray) -> float:
    return BY.yaw_heading(cp, cs, mv, u, pr)
