"""Ground truth of a run, computed after it from the raw record (vectorised).

Nothing here reaches a controller. Definitions (SI units; world frame with
z up; "heading" = the axle housing's x axis projected on the floor):

* ``roll``, ``pitch``: the upper body's Z-Y-X Euler angles relative to the
  world vertical (roll about the heading; positive roll tips the top to -y).
* ``v``: the axle centre's velocity along the heading; ``omega``: the axle
  housing's yaw rate about world z.
* ``a_y_true``: noise-free specific force at the IMU along the upper body's
  y' axis; the IMU sits at the centre of gravity's height, so this is the
  lateral specific force at the centre of gravity.
* ``a_cg_x``, ``a_cg_y``: horizontal acceleration of the upper body's centre
  of gravity in the world; ``a_cg_lat`` its component toward the left of
  the heading (the centripetal acceleration in a left turn).
* ``roll_balance``: -atan(a_cg_lat / g), the roll at which gravity and the
  centripetal acceleration of the centre of gravity balance.
* ``fz_left``, ``fz_right``: wheel normal forces from the touch sensors.
"""
from __future__ import annotations

import numpy as np

from pr_sim.sim.loop import RunResult
from pr_sim.sim.model import Handles
from pr_sim.sim.sensors import MEAS_FIELDS


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(n, 4) w, x, y, z unit quaternions -> (n, 3, 3) rotation matrices."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def trace_columns(r: RunResult, h: Handles, cg_height: float, imu_height: float, g: float) -> dict[str, np.ndarray]:
    """All trace columns of a run, one value per control step."""
    qa, va = h.qadr_root, h.vadr_root
    Rb = quat_to_mat(r.qpos[:, qa + 3:qa + 7])
    phi = r.qpos[:, h.qadr_roll]
    c, s = np.cos(phi), np.sin(phi)
    Rx = np.zeros((r.n, 3, 3))
    Rx[:, 0, 0] = 1
    Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = c, -s, s, c
    Ru = Rb @ Rx
    roll = np.arctan2(Ru[:, 2, 1], Ru[:, 2, 2])
    pitch = np.arcsin(np.clip(-Ru[:, 2, 0], -1, 1))
    heading = Rb[:, :2, 0]
    heading = heading / np.linalg.norm(heading, axis=1, keepdims=True)
    left = np.stack([-heading[:, 1], heading[:, 0]], axis=1)
    vel = r.qvel[:, va:va + 3]
    v = np.einsum("ij,ij->i", vel[:, :2], heading)
    omega = np.einsum("ij,ij->i", Rb[:, 2, :], r.qvel[:, va + 3:va + 6])
    sa = h.sadr
    f_imu = r.sensordata[:, sa["imu_acc"]:sa["imu_acc"] + 3]
    a_world = np.einsum("nij,nj->ni", Ru, f_imu) - np.array([0.0, 0.0, g])
    a_cg_lat = np.einsum("ij,ij->i", a_world[:, :2], left)
    base_pos = r.qpos[:, qa:qa + 3]
    cg = base_pos + Ru[:, :, 2] * cg_height
    imu = base_pos + Ru[:, :, 2] * imu_height
    col = {
        "t": r.t,
        "roll": roll,
        "pitch": pitch,
        "roll_ref": r.probe[:, r.probe_names.index("roll_ref")] if "roll_ref" in r.probe_names else np.zeros(r.n),
        "roll_balance": -np.arctan2(a_cg_lat, g),
        "v": v,
        "omega": omega,
        "v_ref": r.refs[:, 0],
        "omega_ref": r.refs[:, 1],
        "a_y": r.meas[:, MEAS_FIELDS.index("acc_y")],
        "a_y_true": f_imu[:, 1],
        "a_cg_x": a_world[:, 0],
        "a_cg_y": a_world[:, 1],
        "a_cg_lat": a_cg_lat,
        "tau_left": r.tau[:, 0],
        "tau_right": r.tau[:, 1],
        "tau_roll": r.tau[:, 2],
        "wheel_speed_left": r.qvel[:, h.vadr_wheel_left],
        "wheel_speed_right": r.qvel[:, h.vadr_wheel_right],
        "fz_left": r.sensordata[:, sa["fz_left"]],
        "fz_right": r.sensordata[:, sa["fz_right"]],
        "roll_joint": phi,
        "cg_x": cg[:, 0], "cg_y": cg[:, 1], "cg_z": cg[:, 2],
        "imu_x": imu[:, 0], "imu_y": imu[:, 1], "imu_z": imu[:, 2],
        "imu_yx": Ru[:, 0, 1], "imu_yy": Ru[:, 1, 1], "imu_yz": Ru[:, 2, 1],
        "base_x": base_pos[:, 0], "base_y": base_pos[:, 1],
    }
    for i, name in enumerate(r.probe_names):
        if name != "roll_ref" and not np.all(np.isnan(r.probe[:, i])):
            col[name] = r.probe[:, i]
    return col
