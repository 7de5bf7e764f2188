"""The twins of C_omega's heading hold (``yaw_controller = "heading"``) and of C_omega through the gripping wheel
(``"grip"``, with its Q): how their numbers go to and from the kernel.

See :mod:`pr_sim.sim.compiled.blocks_yaw`; C_omega's own numbers are packed by
:func:`pr_sim.sim.compiled.twins._pack_yaw` (the heading hold has no ``_int``: its ``heading_error`` is at
``cs[YH_PSI]``).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from pr_sim.controllers.yaw_grip import GripMixer, GripYawController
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


def pack_grip(b: GripYawController, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    pack(b, cp, cs, arr)
    p = b.p
    cp[[B.Y_NPR, B.YH_ON, B.YG_ON, B.YG_GG, B.YG_H, B.YG_G, B.YG_R, B.YG_D]] = (
        len(GripYawController.signals), 0.0, 1.0, b.grip_gain, b._h_imu, b._g, p.wheel_radius, p.tread)
    cs[[B.YG_VHAT, B.YG_VIMU, B.YG_SIDE]] = (b.v_hat, b._v_imu, float(b.grip_side))


def unpack_grip(b: GripYawController, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    unpack(b, cs, arr)
    b.v_hat, b._v_imu, b.grip_side = float(cs[B.YG_VHAT]), float(cs[B.YG_VIMU]), int(cs[B.YG_SIDE])
    b.probe[2], b.probe[3] = float(b.grip_side), b.v_hat


def step_grip(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: float,
              pr: np.ndarray) -> tuple[float, float]:
    return BY.yaw_grip(cp, cs, mv, u, pr)


def pack_grip_mixer(b: GripMixer, cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray]) -> None:
    cp[B.Q_K] = b._k


def step_grip_mixer(cp: np.ndarray, cs: np.ndarray, arr: dict[str, np.ndarray], mv: np.ndarray, u: Any,
                    pr: np.ndarray) -> tuple[float, float]:
    """u: (tau_v, (tau_yaw_L, tau_yaw_R)), as the kernel's _wheels applies it."""
    tau_v, (yl, yr) = u
    k = cp[B.Q_K]
    return 0.5 * tau_v - k * yl, 0.5 * tau_v + k * yr
