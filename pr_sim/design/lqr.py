"""Design of C_WIP and C_omega (Fig. 4) by LQR on the MuJoCo model.

Method (reproducible, no hand-tuned numbers):

1. Take the compiled model at its upright ``home`` pose and read its
   joint-space mass matrix ``M`` (``mujoco.mj_fullM``, rotor armature
   included), viscous damping ``D`` and the gravity stiffness ``K``
   (central finite difference of ``qfrc_bias`` at zero velocity).
2. Reduce them to the rigid-rolling coordinates of a wheeled inverted
   pendulum with a map ``q = T q_r`` (rolling without slip, constant axle
   height): sagittal ``q_r = (phi, psi)`` = (mean wheel angle in the world,
   pitch) and yaw ``q_r = Psi``. Then ``M_r = T' M T`` etc. (Lagrange
   reduction: the contact forces do no work along T.)
3. Add integral action on the tracked error (forward speed, yaw rate),
   discretise with a zero-order hold at the control period and solve the
   discrete LQR with weights from Bryson's rule (1 / max^2 of each
   state's acceptable excursion and of the torque), given below as
   :class:`WipWeights` and :class:`YawWeights`.

The full closed loop is checked on ``mujoco.mjd_transitionFD`` in the tests.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from pr_sim.sim.model import Handles, model_facts


@dataclass(frozen=True)
class WipWeights:
    """Bryson's-rule bounds for C_WIP: the excursion that costs as much as ``tau_max``."""

    pitch_max: float = 0.05
    """Pitch [rad]."""
    wheel_rate_max: float = 1.0
    """World wheel rate error [rad/s] (0.1 m/s at r = 0.1 m)."""
    pitch_rate_max: float = 0.5
    """Pitch rate [rad/s]."""
    int_max: float = 0.05
    """Integral of the speed error [m]."""
    tau_max: float = 8.0
    """Total wheel torque tau_v [N m]."""


@dataclass(frozen=True)
class YawWeights:
    """Bryson's-rule bounds for C_omega."""

    rate_max: float = 0.05
    """Yaw-rate error [rad/s]."""
    int_max: float = 0.02
    """Integral of the yaw-rate error [rad]."""
    tau_max: float = 4.0
    """Yaw torque tau_omega [N m]."""


@dataclass(frozen=True)
class WheelGains:
    """State-feedback gains from the LQR designs.

    C_WIP: tau_v = -(k_pitch (psi - 0) + k_wheel_rate (phi_dot - v_ref / r) + k_pitch_rate psi_dot
    + k_int * integral(r phi_dot - v_ref) dt).
    C_omega: tau_omega = -(k_yaw_rate (omega - omega_ref) + k_yaw_int * integral(omega - omega_ref) dt).
    """

    k_pitch: float
    k_wheel_rate: float
    k_pitch_rate: float
    k_int: float
    k_yaw_rate: float
    k_yaw_int: float
    feedforward: tuple[float, ...] = ()
    """C_WIP's reference feed-forward model numbers, :func:`wip_feedforward` (empty: none)."""


@dataclass(frozen=True)
class ReducedModel:
    """Linear rigid-rolling model M q'' + D q' - K q = B u in reduced coordinates."""

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    B: np.ndarray


def _full_matrices(m: mujoco.MjModel) -> tuple[mujoco.MjData, np.ndarray, np.ndarray, np.ndarray]:
    """Mass matrix, damping and gravity stiffness (d(-qfrc_bias)/dq) at ``home``."""
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0) if m.nkey else mujoco.mj_resetData(m, d)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    D = np.diag(m.dof_damping.copy())
    q0 = d.qpos.copy()
    K = np.zeros((m.nv, m.nv))
    eps = 1e-6
    for j in range(m.nv):
        f = []
        for s in (+1.0, -1.0):
            dq = np.zeros(m.nv)
            dq[j] = s * eps
            d.qpos[:] = q0
            mujoco.mj_integratePos(m, d.qpos, dq, 1.0)
            d.qvel[:] = 0
            mujoco.mj_forward(m, d)
            f.append(-d.qfrc_bias.copy())
        K[:, j] = (f[0] - f[1]) / (2 * eps)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    return d, M, D, K


def reduced_models(m: mujoco.MjModel) -> tuple[ReducedModel, ReducedModel]:
    """Sagittal (phi, psi; input tau_v) and yaw (Psi; input tau_omega) reductions."""
    h = Handles.resolve(m)
    f = model_facts(m, h)
    r, dtr = f.wheel_radius, f.tread
    _, M, D, K = _full_matrices(m)
    v0 = h.vadr_root
    wl, wr = h.vadr_wheel_left, h.vadr_wheel_right
    nv = m.nv
    T = np.zeros((nv, 2))
    T[v0 + 0, 0] = r  # x = r * phi
    T[wl, 0] = T[wr, 0] = 1.0  # wheel angle relative to the housing = phi - psi
    T[v0 + 4, 1] = 1.0  # pitch about y
    T[wl, 1] = T[wr, 1] = -1.0
    Bfull = np.zeros((nv, 1))
    Bfull[wl, 0] = Bfull[wr, 0] = 0.5  # tau_v split equally (Q, eq. 1)
    sag = ReducedModel(T.T @ M @ T, T.T @ D @ T, T.T @ K @ T, T.T @ Bfull)
    Ty = np.zeros((nv, 1))
    Ty[v0 + 5, 0] = 1.0
    Ty[wl, 0] = -dtr / (2 * r)
    Ty[wr, 0] = dtr / (2 * r)
    By = np.zeros((nv, 1))
    By[wl, 0], By[wr, 0] = -r / dtr, r / dtr  # tau_omega through Q (eq. 1)
    yaw = ReducedModel(Ty.T @ M @ Ty, Ty.T @ D @ Ty, Ty.T @ K @ Ty, Ty.T @ By)
    return sag, yaw


def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of the Taylor series (for the small matrices here).

    Plain numpy, so a run does not import SciPy (about 0.3 s of start-up);
    ``tests/test_model.py`` checks it against ``scipy.linalg.expm``.
    """
    norm = float(np.linalg.norm(M, 1))
    s = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    A = M / 2.0**s
    E = np.eye(len(M))
    term = np.eye(len(M))
    for k in range(1, 30):
        term = term @ A / k
        E = E + term
        if np.linalg.norm(term, 1) <= 1e-17 * np.linalg.norm(E, 1):
            break
    for _ in range(s):
        E = E @ E
    return E


def solve_dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, tol: float = 1e-13,
               max_iter: int = 200) -> np.ndarray:
    """The stabilising solution P of the discrete algebraic Riccati equation (structure-preserving doubling).

    P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q; quadratic convergence (Chu, Fan, Lin 2005).
    Plain numpy for the same reason as :func:`expm`; checked against
    ``scipy.linalg.solve_discrete_are`` in the tests.
    """
    n = len(A)
    Ak, Gk, Hk = A.copy(), B @ np.linalg.solve(R, B.T), Q.copy()
    eye = np.eye(n)
    for _ in range(max_iter):
        W = eye + Gk @ Hk
        WA = np.linalg.solve(W, Ak)
        WG = np.linalg.solve(W, Gk)
        H_next = Hk + Ak.T @ Hk @ WA
        Gk = Gk + Ak @ WG @ Ak.T
        Ak = Ak @ WA
        done = np.linalg.norm(H_next - Hk, 1) <= tol * max(1.0, np.linalg.norm(H_next, 1))
        Hk = H_next
        if done:
            return 0.5 * (Hk + Hk.T)
    raise RuntimeError("the discrete Riccati equation did not converge (is the system stabilisable?)")


def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def _dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    P = solve_dare(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def sagittal_system(sag: ReducedModel, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) for x = (psi, phi_dot, psi_dot, integral(r phi_dot - v_ref))."""
    Minv = np.linalg.inv(sag.M)
    A = np.zeros((4, 4))
    B = np.zeros((4, 1))
    # q = (phi, psi); q'' = Minv (K q - D q' + B u); K has no phi column (gravity ignores phi).
    acc_q = Minv @ sag.K
    acc_v = -Minv @ sag.D
    acc_u = Minv @ sag.B
    A[0, 2] = 1.0
    A[1, 0], A[1, 1], A[1, 2] = acc_q[0, 1], acc_v[0, 0], acc_v[0, 1]
    A[2, 0], A[2, 1], A[2, 2] = acc_q[1, 1], acc_v[1, 0], acc_v[1, 1]
    A[3, 1] = r
    B[1, 0], B[2, 0] = acc_u[0, 0], acc_u[1, 0]
    return A, B


def design_wip(m: mujoco.MjModel, dt: float, w: WipWeights = WipWeights()) -> tuple[float, float, float, float]:
    """LQR gains (k_pitch, k_wheel_rate, k_pitch_rate, k_int) for C_WIP."""
    sag, _ = reduced_models(m)
    A, B = sagittal_system(sag, model_facts(m).wheel_radius)
    Ad, Bd = _zoh(A, B, dt)
    Q = np.diag([1 / w.pitch_max**2, 1 / w.wheel_rate_max**2, 1 / w.pitch_rate_max**2, 1 / w.int_max**2])
    R = np.array([[1 / w.tau_max**2]])
    K = _dlqr(Ad, Bd, Q, R)[0]
    return float(K[0]), float(K[1]), float(K[2]), float(K[3])


def design_yaw(m: mujoco.MjModel, dt: float, w: YawWeights = YawWeights()) -> tuple[float, float]:
    """LQR gains (k_yaw_rate, k_yaw_int) for C_omega on I_yaw omega' = tau_omega - b omega."""
    _, yaw = reduced_models(m)
    I, b, g = yaw.M[0, 0], yaw.D[0, 0], yaw.B[0, 0]
    A = np.array([[-b / I, 0.0], [1.0, 0.0]])
    B = np.array([[g / I], [0.0]])
    Ad, Bd = _zoh(A, B, dt)
    Q = np.diag([1 / w.rate_max**2, 1 / w.int_max**2])
    R = np.array([[1 / w.tau_max**2]])
    K = _dlqr(Ad, Bd, Q, R)[0]
    return float(K[0]), float(K[1])


def design_wheel_gains(m: mujoco.MjModel, dt: float, wip: WipWeights = WipWeights(),
                       yaw: YawWeights = YawWeights()) -> WheelGains:
    """Both designs, as used by the default controller; read from the gain cache when an earlier run
    designed them for the same model, ``dt`` and weights (:mod:`pr_sim.design.gain_cache`: bit-identical)."""
    from pr_sim.design import gain_cache

    def compute() -> tuple[float | tuple[float, ...], ...]:
        kp, kw, kd, ki = design_wip(m, dt, wip)
        ky, kyi = design_yaw(m, dt, yaw)
        return kp, kw, kd, ki, ky, kyi, wip_feedforward(m)

    values = gain_cache.cached("wheel-gains", gain_cache.key(m, "design_wheel_gains", float(dt), wip, yaw), compute)
    return WheelGains(*values)


def wip_feedforward(m: mujoco.MjModel) -> tuple[float, float, float, float, float]:
    """(m11, m12, d, lean_per_alpha, w) of C_WIP's reference feed-forward (:mod:`pr_sim.controllers.wip_feedforward`).

    From the sagittal reduction: the sum of its two rows carries no torque,
    (m11 + m12) phi'' + (m12 + m22) psi'' - k22 psi = 0, so the quasi-static
    lean per wheel angular acceleration is (m11 + m12) / k22 and the
    non-minimum-phase zero is w = sqrt(k22 / (m12 + m22)).
    """
    sag, _ = reduced_models(m)
    M, D, K = sag.M, sag.D, sag.K
    k22 = float(K[1, 1])
    return (float(M[0, 0]), float(M[0, 1]), float(D[0, 0]), float((M[0, 0] + M[0, 1]) / k22),
            float(np.sqrt(k22 / (M[0, 1] + M[1, 1]))))
