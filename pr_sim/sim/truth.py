"""Ground truth of a run, computed after it from the raw record (vectorised).

Nothing here reaches a controller. Definitions (SI units; world frame with
z up; "heading" = the axle housing's x axis projected on the floor):

* ``roll``, ``pitch``: the upper body's Z-Y-X Euler angles relative to the
  world vertical (roll about the heading; positive roll tips the top to -y).
* ``v``: the axle centre's velocity along the heading; ``omega``: the axle
  housing's yaw rate about world z.
* ``a_y_true``: noise-free specific force at the IMU along the upper body's
  y' axis. The IMU sits at the unloaded upper body's cg height (0.40 m), so
  without baggage this is the lateral specific force at the centre of gravity;
  with baggage the cg rises above the IMU and the two differ in a turn (the cg
  runs on a smaller radius when the body leans in): see ``a_y_cg_true``.
* ``a_y_cg_true``: noise-free specific force at the (loaded) upper body's
  centre of gravity along its y' axis, from MuJoCo's kinematics of that point
  (what the baggage feels; 0 exactly when the roll is the balance angle).
* ``cg_x``, ``cg_y``, ``cg_z``: the upper body's centre of gravity as built
  (``xipos`` recorded by the loop: with a payload loaded, the loaded body's).
  ``cg_height``: its distance from the roll axis (the axle line) [m].
* ``a_cg_x``, ``a_cg_y``: horizontal acceleration of that centre of gravity in
  the world, from MuJoCo's kinematics (``mj_objectAcceleration`` of the upper
  body at its cg, recorded each step; not the accelerometer model);
  ``a_cg_lat`` its component toward the left of the heading (the centripetal
  acceleration in a left turn).
* ``roll_balance``: -atan(a_cg_lat / g), the roll at which gravity and the
  centripetal acceleration of the centre of gravity balance.
* ``fz_left``, ``fz_right``: wheel normal forces from the touch sensors.
* ``zmp_x``, ``zmp_y``: the centre of pressure of the wheel contact forces,
  sum_i p_i fz_i / sum_i fz_i over the two wheels, with p_i each tyre's own
  centre of pressure (MuJoCo ``contact`` sensor, ``reduce="netforce"``), in the
  heading frame centred on the axle centre (x forward, y left) [m]; NaN when no
  wheel is loaded.
* ``support_margin``: distance from the ZMP to the nearer end of the support
  line (the segment between the two wheels' centres of pressure), divided by
  d/2: 1 with equal wheel loads, 0 with one wheel unloaded; NaN when neither
  wheel is loaded.
* ``housing_contact``: 1 while the axle housing touches the ground (checked
  every 10 ms by the loop), else 0.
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


def trace_columns(r: RunResult, h: Handles, cg_height: float, imu_height: float, g: float,
                  model: object | None = None) -> dict[str, np.ndarray]:
    """All trace columns of a run, one value per control step.

    ``model``: the compiled plant (for the centre-of-pressure sensors); without it zmp_* are NaN.
    ``cg_height`` is used only for a record without the loop's cg rows.
    """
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
    base_pos = r.qpos[:, qa:qa + 3]
    if len(r.cg) == r.n:
        # mj_objectAcceleration's linear part carries MuJoCo's gravity offset (+g on world z): it is the
        # specific force; the horizontal components are the acceleration itself
        cg, f_cg = r.cg[:, :3], r.cg[:, 3:]
    else:  # an old record: the nominal cg, specific force from the accelerometer
        cg = base_pos + Ru[:, :, 2] * cg_height
        f_cg = np.einsum("nij,nj->ni", Ru, f_imu)
    a_world = f_cg - np.array([0.0, 0.0, g])
    a_cg_lat = np.einsum("ij,ij->i", a_world[:, :2], left)
    rel = cg - base_pos
    ax = Ru[:, :, 0]
    h_cg = np.linalg.norm(rel - ax * np.einsum("ij,ij->i", rel, ax)[:, None], axis=1)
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
        "a_y_cg_true": np.einsum("ij,ij->i", Ru[:, :, 1], f_cg),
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
        "cg_height": h_cg,
    }
    col.update(zmp_columns(r, model, base_pos, heading, left, r.sensordata[:, sa["fz_left"]],
                           r.sensordata[:, sa["fz_right"]]))
    scr = np.repeat(r.scrape.astype(float), 10)[:r.n] if len(r.scrape) else np.zeros(r.n)
    col["housing_contact"] = np.concatenate([scr, np.zeros(r.n - len(scr))])
    for i, name in enumerate(r.probe_names):
        if name != "roll_ref" and not np.all(np.isnan(r.probe[:, i])):
            col[name] = r.probe[:, i]
    return col


def zmp_columns(r: RunResult, model: object | None, base_pos: np.ndarray, heading: np.ndarray, left: np.ndarray,
                fz_l: np.ndarray, fz_r: np.ndarray) -> dict[str, np.ndarray]:
    """zmp_x, zmp_y (heading frame, from the axle centre) and support_margin; see the module docstring."""
    import mujoco

    nan = np.full(r.n, np.nan)
    if model is None:
        return {"zmp_x": nan, "zmp_y": nan, "support_margin": nan}
    adr = []
    for name in ("cop_left", "cop_right"):
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if i < 0:
            return {"zmp_x": nan, "zmp_y": nan, "support_margin": nan}
        adr.append(int(model.sensor_adr[i]))
    # data = found (1), force (3), pos (3): the centre of pressure is the last three
    p_l = r.sensordata[:, adr[0] + 4:adr[0] + 7][:, :2]
    p_r = r.sensordata[:, adr[1] + 4:adr[1] + 7][:, :2]
    wl, wr = np.maximum(fz_l, 0.0), np.maximum(fz_r, 0.0)
    tot = wl + wr
    with np.errstate(invalid="ignore", divide="ignore"):
        zw = (p_l * wl[:, None] + p_r * wr[:, None]) / tot[:, None]
        rel = zw - base_pos[:, :2]
        zx = np.einsum("ij,ij->i", rel, heading)
        zy = np.einsum("ij,ij->i", rel, left)
        # the ZMP is on the segment p_r..p_l (weights >= 0): its distance to the nearer end is
        # min(wl, wr) / (wl + wr) * |p_l - p_r| (a wheel without load has no contact: margin 0)
        tread = float(np.linalg.norm(model.body_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "wheel_left")]
                                     - model.body_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "wheel_right")]))
        seg = np.where((wl > 0) & (wr > 0), np.linalg.norm(p_l - p_r, axis=1), 0.0)
        margin = np.minimum(wl, wr) / tot * seg / (tread / 2)
    off = tot <= 0
    zx[off] = zy[off] = margin[off] = np.nan
    return {"zmp_x": zx, "zmp_y": zy, "support_margin": margin}
