"""A free bag on the carrier's tray, held only by friction (scenario parameter ``bag = true``).

The bag is its own body with a free joint, a box of :data:`BAG_SIZE` and mass ``bag_mass``, resting on
the top of the basket (the tray, :data:`TRAY_TOP` above the roll axis, half width :data:`TRAY_HALF`).
Its geom has a higher contact priority than the basket, so the bag-tray friction is ``bag_friction``.
It can slide and fall off: on the floor it is *lost* (not a fall of the robot).

Trace columns ``bag_fwd``, ``bag_lat``, ``bag_up``: the bag's centre relative to the axle centre, in
the upper body's frame [m]; metrics ``bag_slip`` and ``bag_lost`` (see :mod:`pr_sim.experiment.payload_metrics`).
"""
from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

BAG_SIZE = (0.20, 0.20, 0.15)
"""Edges of the bag box, x, y, z [m]."""
TRAY_TOP = 0.70
"""Height of the tray (the basket's top) above the roll axis [m]."""
TRAY_HALF = (0.14, 0.16)
"""Half length and half width of the tray [m]."""


def add_bag(spec: mujoco.MjSpec, p: dict[str, Any]) -> None:
    """Add the free bag body to the scene (placed on the tray by :func:`place_bag`)."""
    b = spec.worldbody.add_body(name="bag", pos=[0.0, 0.0, TRAY_TOP + BAG_SIZE[2] / 2])
    b.add_freejoint(name="bag")
    mu = float(p["bag_friction"])
    b.add_geom(name="bag", type=mujoco.mjtGeom.mjGEOM_BOX, size=[s / 2 for s in BAG_SIZE],
               mass=float(p["bag_mass"]), friction=[mu, 0.005, 0.0001], priority=2, contype=1, conaffinity=1,
               condim=3, rgba=[0.55, 0.35, 0.15, 1.0], solref=[0.004, 1.0], solimp=[0.99, 0.999, 0.001, 0.5, 2.0])


def place_bag(m: mujoco.MjModel, d: mujoco.MjData, upper: int) -> None:
    """Put the bag on the tray of the robot as placed, at rest relative to it (call after the robot's pose)."""
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "bag")
    qa, va = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
    mujoco.mj_kinematics(m, d)
    R = d.xmat[upper].reshape(3, 3)
    d.qpos[qa:qa + 3] = d.xpos[upper] + R @ np.array([0.0, 0.0, TRAY_TOP + BAG_SIZE[2] / 2 + 1e-4])
    d.qpos[qa + 3:qa + 7] = d.xquat[upper]
    d.qvel[va:va + 6] = 0.0
    root = int(m.jnt_dofadr[0])
    d.qvel[va:va + 3] = d.qvel[root:root + 3]


def bag_columns(m: mujoco.MjModel, qpos: np.ndarray, col: dict[str, np.ndarray], imu_height: float,
                dt: float = 1e-3) -> dict[str, np.ndarray]:
    """bag_fwd, bag_lat, bag_up per step, from the recorded qpos and the trace's upper-body axes; bag_f_lat and
    bag_f_up: the bag's specific force (its acceleration, twice-differenced, minus gravity) along the tray's
    lateral and normal axes [m/s^2] (what the tray's friction and support must provide, per kg)."""
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "bag")
    if j < 0:
        return {}
    qa = int(m.jnt_qposadr[j])
    base = np.stack([col["base_x"], col["base_y"], qpos[:, int(m.jnt_qposadr[0]) + 2]], axis=1)
    rel = qpos[:, qa:qa + 3] - base
    yax = np.stack([col["imu_yx"], col["imu_yy"], col["imu_yz"]], axis=1)
    zax = (np.stack([col["imu_x"], col["imu_y"], col["imu_z"]], axis=1) - base) / imu_height
    xax = np.cross(yax, zax)
    acc = np.gradient(np.gradient(qpos[:, qa:qa + 3], dt, axis=0), dt, axis=0)
    f = acc - m.opt.gravity[None, :]
    return {"bag_fwd": np.einsum("ij,ij->i", rel, xax), "bag_lat": np.einsum("ij,ij->i", rel, yax),
            "bag_up": np.einsum("ij,ij->i", rel, zax),
            "bag_f_lat": np.einsum("ij,ij->i", f, yax), "bag_f_up": np.einsum("ij,ij->i", f, zax)}
