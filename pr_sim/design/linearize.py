"""Linear models of the simulated robot from ``mujoco.mjd_transitionFD``.

:func:`open_loop` linearises the bare plant (no controller) at a state.
:func:`closed_loop_roll_plant` gives the roll loop's plant as the roll controller sees
it: input tau_roll [N m], outputs the noise-free IMU readings
[a_y (m/s^2), gyro_x (rad/s)], with

* the MuJoCo model linearised (centred finite differences) at a steady
  operating point reached by simulating the scenario (straight drive or
  steady turn), the roll joint's Coulomb friction removed while
  differentiating (a frictionloss constraint makes the finite differences
  meaningless, see the stack notes);
* the wheel controllers C_WIP and C_omega closed around it, linearised by
  finite differences of the very controller code that runs in the loop;
* the loop's sensor timing: the IMU at step k sees state x_k under the
  command u_{k-1}, y_k = C x_k + D u_{k-1}, so the plant is strictly proper
  in discrete time and tau_roll's feed-through into a_y appears one step
  later.

States that no longer influence anything (position on the floor, heading,
absolute wheel angles) are removed exactly, so the Nyquist analysis sees
no spurious poles on the unit circle.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, fields
from typing import Any

import control as ct
import mujoco
import numpy as np

from pr_sim.interface import Measurements, References, RobotInfo
from pr_sim.sim.sensors import quat_roll_pitch

OPERATING_POINTS: dict[str, dict[str, Any]] = {
    "straight": {"v_ref": 1.67, "omega_ref": 0.0},
    "turn": {"v_ref": 1.67, "omega_ref": 1.6},
    "standstill": {"v_ref": 0.0, "omega_ref": 0.0},
}


def transition_fd(m: mujoco.MjModel, d: mujoco.MjData, eps: float = 1e-6) -> tuple[np.ndarray, ...]:
    """Discrete A, B, C, D at the state in ``d`` (ctrl as in d.ctrl), frictionloss removed meanwhile."""
    nx = 2 * m.nv + m.na
    A, B = np.zeros((nx, nx)), np.zeros((nx, m.nu))
    C, D = np.zeros((m.nsensordata, nx)), np.zeros((m.nsensordata, m.nu))
    saved = m.dof_frictionloss.copy()
    m.dof_frictionloss[:] = 0.0
    try:
        mujoco.mjd_transitionFD(m, d, eps, True, A, B, C, D)
    finally:
        m.dof_frictionloss[:] = saved
    return A, B, C, D


def open_loop(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """Continuous-time eigenvalues ln(z)/dt of the bare plant at the state in ``d``."""
    A, *_ = transition_fd(m, d)
    z = np.linalg.eigvals(A).astype(complex)
    return np.log(z) / m.opt.timestep


@dataclass
class RollPlant:
    """The roll loop's plant and where it was linearised."""

    sys: ct.StateSpace
    """Discrete (dt = 1 ms): tau_roll -> [a_y, gyro_x]."""
    operating_point: str
    v: float
    """Forward speed at the operating point [m/s]."""
    omega: float
    """Yaw rate at the operating point [rad/s]."""
    roll: float
    """Upper-body roll at the operating point [rad]."""
    imu_height: float
    """Accelerometer distance from the roll axis (the derived k) [m]."""


_MEAS = tuple(f.name for f in fields(Measurements) if f.name not in ("t", "scan", "ground"))


def _set_meas(s: Measurements, v: np.ndarray) -> None:
    for n, x in zip(_MEAS, v):
        setattr(s, n, float(x))


def _wheel_controller_fd(ctrl: Any, robot: RobotInfo, meas0: np.ndarray, ref: References, eps: float = 1e-6):
    """Jacobians of the Fig. 4 wheel blocks (C_WIP, C_omega, Q) around their current state.

    Controller state c = (pitch filter, speed integral, yaw-rate integral);
    outputs (tau_L, tau_R) [N m]. Returns Ac, Bc, Cc, Dc with
    c' = Ac c + Bc meas, tau = Cc c + Dc meas (deviations).
    """
    from pr_sim.controllers.mixer import mix

    wip, yaw = ctrl.wip, ctrl.yaw
    r, dtr = robot.wheel_radius, robot.tread

    def f(c: np.ndarray, mv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w, y = copy.copy(wip), copy.copy(yaw)
        w.pitch, w._int, w._init = c[0], c[1], True
        y._int = c[2]
        s = Measurements()
        _set_meas(s, mv)
        tv = w.update(s, ref.v_ref)
        tw = y.update(s, ref.omega_ref)
        return np.array([w.pitch, w._int, y._int]), np.array(mix(tv, tw, r, dtr))

    c0 = np.array([wip.pitch, wip._int, yaw._int])
    nm = len(meas0)
    Ac, Cc = np.zeros((3, 3)), np.zeros((2, 3))
    Bc, Dc = np.zeros((3, nm)), np.zeros((2, nm))
    for j in range(3):
        e = np.zeros(3)
        e[j] = eps
        (cp, tp), (cm, tm) = f(c0 + e, meas0), f(c0 - e, meas0)
        Ac[:, j], Cc[:, j] = (cp - cm) / (2 * eps), (tp - tm) / (2 * eps)
    for j in range(nm):
        e = np.zeros(nm)
        e[j] = eps
        (cp, tp), (cm, tm) = f(c0, meas0 + e), f(c0, meas0 - e)
        Bc[:, j], Dc[:, j] = (cp - cm) / (2 * eps), (tp - tm) / (2 * eps)
    return Ac, Bc, Cc, Dc


def _measurement_map(m: mujoco.MjModel, d: mujoco.MjData, sim: Any) -> tuple[np.ndarray, np.ndarray]:
    """meas = Ms @ sensordata + Mx @ x for the noise-free sensors (x = tangent state dq, dv)."""
    h = sim.handles
    sa = h.sadr
    nx = 2 * m.nv
    Ms = np.zeros((len(_MEAS), m.nsensordata))
    Mx = np.zeros((len(_MEAS), nx))
    idx = {n: i for i, n in enumerate(_MEAS)}
    for i, ax in enumerate("xyz"):
        Ms[idx[f"acc_{ax}"], sa["imu_acc"] + i] = 1.0
        Ms[idx[f"gyro_{ax}"], sa["imu_gyro"] + i] = 1.0
    q0 = d.sensordata[sa["imu_quat"]:sa["imu_quat"] + 4].copy()
    for j in range(4):  # Jacobian of the AHRS's roll/pitch w.r.t. the site quaternion
        e = np.zeros(4)
        e[j] = 1e-7
        rp, rm = np.array(quat_roll_pitch(*(q0 + e))), np.array(quat_roll_pitch(*(q0 - e)))
        g = (rp - rm) / 2e-7
        Ms[idx["att_roll"], sa["imu_quat"] + j] = g[0]
        Ms[idx["att_pitch"], sa["imu_quat"] + j] = g[1]
    Ms[idx["wheel_angle_left"], sa["enc_wheel_left"]] = 1.0
    Ms[idx["wheel_angle_right"], sa["enc_wheel_right"]] = 1.0
    Ms[idx["roll_joint_angle"], sa["enc_roll"]] = 1.0
    # Encoder speed = count difference / dt = the joint velocity after the step (semi-implicit Euler).
    Mx[idx["wheel_speed_left"], m.nv + h.vadr_wheel_left] = 1.0
    Mx[idx["wheel_speed_right"], m.nv + h.vadr_wheel_right] = 1.0
    Mx[idx["roll_joint_speed"], m.nv + h.vadr_roll] = 1.0
    return Ms, Mx


def _yaw_basis(m: mujoco.MjModel, d: mujoco.MjData, vadr_root: int) -> np.ndarray:
    """Tangent-space change of basis whose first rotation coordinate is a rotation about WORLD z."""
    nx = 2 * m.nv
    P = np.eye(nx)
    R = d.xmat[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base")].reshape(3, 3)
    w = R.T @ np.array([0.0, 0.0, 1.0])  # world z in the base frame (local angular coordinates)
    Q, _ = np.linalg.qr(np.column_stack([w, np.eye(3)]))
    Q[:, 0] *= np.sign(Q[:, 0] @ w)
    i = vadr_root + 3
    P[i:i + 3, i:i + 3] = Q[:, :3]
    return P


def _remove_inert(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, tol: float = 1e-8):
    """Drop states that only integrate themselves and reach no output (exact reduction)."""
    keep = list(range(A.shape[0]))
    changed = True
    while changed:
        changed = False
        for j in list(keep):
            col = A[np.ix_(keep, [j])].ravel()
            e = np.zeros(len(keep))
            e[keep.index(j)] = 1.0
            if np.max(np.abs(col - e)) < tol and np.max(np.abs(C[:, j])) < tol:
                keep.remove(j)
                changed = True
    return A[np.ix_(keep, keep)], B[keep], C[:, keep], D


def closed_loop_roll_plant(sim: Any, res: Any, operating_point: str) -> RollPlant:
    """The roll plant tau_roll -> [a_y, gyro_x] around the state a finished run left in ``sim.data``.

    ``sim`` is a built simulation (:class:`pr_sim.experiment.assembly.Simulation`) that has just
    run to its operating point and ``res`` that run's :class:`~pr_sim.sim.loop.RunResult`; the
    wheel controllers of Fig. 4 are closed around the plant, the roll loop is left open.
    """
    m, d, h = sim.model, sim.data, sim.handles
    # d now holds x_n with u_{n-1} in d.ctrl: linearise there.
    A, B, C, D = transition_fd(m, d)
    nx = 2 * m.nv
    Ms, Mx = _measurement_map(m, d, sim)
    meas0 = Ms @ d.sensordata
    meas0 += Mx @ np.concatenate([np.zeros(m.nv), d.qvel])
    ref = References(float(sim.refs[-1, 0]), float(sim.refs[-1, 1]))
    Ac, Bc, Cc, Dc = _wheel_controller_fd(sim.controller, sim.robot, meas0, ref)
    gw, gr = sim.limits.wheel_gear, sim.limits.roll_gear
    Gw = np.zeros((m.nu, 2))
    Gw[h.act_wheel_left, 0] = 1.0 / gw
    Gw[h.act_wheel_right, 1] = 1.0 / gw
    gvec = np.zeros((m.nu, 1))
    gvec[h.act_roll, 0] = 1.0 / gr
    Mxx = Ms @ C + Mx
    Mxu = Ms @ D
    nc = 3
    # z = [x, u_prev, c]
    U_x = Gw @ Dc @ Mxx
    U_u = Gw @ Dc @ Mxu
    U_c = Gw @ Cc
    Acl = np.block([
        [A + B @ U_x, B @ U_u, B @ U_c],
        [U_x, U_u, U_c],
        [Bc @ Mxx, Bc @ Mxu, Ac],
    ])
    Bcl = np.vstack([B @ gvec, gvec, np.zeros((nc, 1))])
    rows = [h.sadr["imu_acc"] + 1, h.sadr["imu_gyro"]]
    Ccl = np.hstack([C[rows], D[rows], np.zeros((2, nc))])
    Dcl = np.zeros((2, 1))
    P = _yaw_basis(m, d, h.vadr_root)
    Pz = np.eye(Acl.shape[0])
    Pz[:nx, :nx] = P
    Pinv = np.linalg.inv(Pz)
    Acl, Bcl, Ccl = Pinv @ Acl @ Pz, Pinv @ Bcl, Ccl @ Pz
    Acl, Bcl, Ccl, Dcl = _remove_inert(Acl, Bcl, Ccl, Dcl)
    sys = ct.ss(Acl, Bcl, Ccl, Dcl, m.opt.timestep * round(1e-3 / m.opt.timestep),
                inputs=["tau_roll"], outputs=["a_y", "gyro_x"])
    col = res.n - 1
    from pr_sim.sim.truth import trace_columns

    tr = trace_columns(res, h, sim.facts.cg_height, sim.facts.imu_height, sim.robot.g)
    return RollPlant(sys, operating_point, float(np.mean(tr["v"][-500:])), float(np.mean(tr["omega"][-500:])),
                     float(tr["roll"][col]), sim.facts.imu_height)
