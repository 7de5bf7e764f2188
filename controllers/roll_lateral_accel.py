"""C_roll of the paper (Fig. 6): roll posture by lateral-acceleration feedback.

Signals, with the sensor timing of :class:`pr_sim.interface.Measurements`
(every IMU channel sampled at t_k under the command held over
[t_{k-1}, t_k)):

* theta_ddot_k = (gyro_x_k - gyro_x_{k-1}) / dt, the differenced gyro
  (section III-B-3); it is the mean roll acceleration over the last period.
* a_d = a_y + k * theta_ddot (eq. 12), the virtual accelerometer at the roll
  axis when k equals the accelerometer's height above it.
* a_ref = C_ff2 theta_ref with C_ff2 = g C_b - g (eq. 19); tau_ff = C_ff1
  theta_ref with C_ff1 = J s^2 C_b (eq. 18); C_b = (w_b^2/(s^2 + 2 z_b w_b s
  + w_b^2))^2 (eq. 20).
* tau_fb = C_fb (a_ref - a_d), C_fb = (Kp + Kd s) C_a C_r with C_a =
  w_a / (s + w_a) (eq. 17) and C_r an optional second-order roll-off (not in
  the paper; see :class:`LateralAccelParams`).
* tau_dis_hat = Q (J theta_ddot - tau_{k-1}) (eqs. 15-16), where tau_{k-1} is
  the command applied (after saturation) during the same period the gyro
  difference spans; Q = w_ob^2 / (s^2 + 2 z_ob w_ob s + w_ob^2).
* tau_k = sat(tau_fb + tau_ff - tau_dis_hat), held for [t_k, t_{k+1}).

Every continuous block is Tustin-discretised at robot.dt (the paper's
bilinear transform) and the whole controller is one discrete state space,
stepped as a single preallocated matrix-vector product per call.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from pr_sim.interface import Measurements, RobotInfo

if TYPE_CHECKING:  # python-control only for the analysis, imported lazily
    import control as ct

TWO_PI = 2.0 * math.pi

INPUTS = ("a_y", "gyro_x", "theta_ref", "tau_prev")
"""Inputs of the open form of the controller (``state_space(tau_input=True)``)."""

SIGNALS = ("a_d", "tau_dis_hat", "tau_ff")
"""Internal signals the block exposes: a_d (eq. 12) [m/s^2], the observer's disturbance
estimate tau_dis_hat (eq. 16) [N m] and the feed-forward torque tau_ff (eq. 18) [N m]."""


@dataclass(frozen=True, slots=True)
class LateralAccelParams:
    """Parameters of C_roll (SI units); defaults are the paper's (section III-B-4) except the
    designed ones (Kp, Kd, omega_r, zeta_r, omega_ob; see below and docs/roll-loop.md).

    ``None`` means "take the nominal value from :class:`RobotInfo`".
    """

    k: float | None = None
    """Unstable-zero compensation gain of eq. (12) [m]; None -> robot.imu_height."""
    J: float | None = None
    """Nominal roll inertia of eqs. (15)-(18) [kg m^2]; None -> robot.roll_inertia."""
    omega_ob: float = TWO_PI * 6.0
    """Disturbance-observer bandwidth of Q(s), eq. (16) [rad/s]. Designed (not the paper's 2 Hz): with
    the compliant tyres (175 kN/m) the paper's 2 Hz observer leaves no feasible (Kp, Kd, roll-off) on
    the linearised MuJoCo loop; the 6 Hz observer, a quarter of the housing's roll-bounce mode on its
    tyres (160 rad/s, 25 Hz), is the grid's best (pr_sim.design.roll_design, docs/roll-loop.md)."""
    zeta_ob: float = 0.95
    """Damping of Q(s), eq. (16)."""
    omega_a: float = TWO_PI * 10.0
    """Corner of the low-pass C_a(s) in C_fb, eq. (17) [rad/s]."""
    omega_b: float = TWO_PI * 2.0
    """Natural frequency of each factor of C_b(s), eq. (20) [rad/s]."""
    zeta_b: float = 0.95
    """Damping of C_b(s), eq. (20)."""
    # Kp, Kd, omega_r, zeta_r and omega_ob: produced by pr_sim.design.roll_design.design_gains()
    # (objective "margin", `pr-sim design-roll`) on the linearised MuJoCo roll loop with the compliant
    # tyres (175 kN/m, 1000 N s/m), straight drive and turn 1; see docs/roll-loop.md. The paper gives
    # no numbers. (Rigid-tyre design, issue 11: Kp 4.75, Kd 3.0, 8 Hz, zeta 0.5, paper's 2 Hz observer.)
    Kp: float = 2.378
    """Proportional gain of C_fb, eq. (17) [N m / (m/s^2)]."""
    Kd: float = 1.369
    """Derivative gain of C_fb, eq. (17) [N m s / (m/s^2)]."""
    omega_r: float | None = TWO_PI * 6.0
    """Corner of the extra second-order roll-off C_r(s) in C_fb [rad/s] (not in the paper:
    without it the differenced gyro's noise gives over 100 N m rms of torque); None = none."""
    zeta_r: float = 0.5
    """Damping of the roll-off C_r(s)."""
    torque_limit: float | None = None
    """Saturation of the applied command [N m]; None -> robot.roll_torque_limit."""
    lift_guard_rate: float | None = 0.25
    """Wheel-lift guard (not in the paper): when the axle housing's roll rate, gyro_x minus the
    roll-joint encoder's rate, exceeds this [rad/s], a wheel is leaving or hitting the ground;
    the command is zero and the state frozen until ``lift_guard_hold`` after the rate falls
    back. None = off (the paper's loop as printed). See docs/roll-loop.md, "The bump"."""
    lift_guard_hold: float = 0.03
    """How long the guard stays on after the housing's roll rate falls below the threshold [s]."""
    lift_guard_tau: float = 0.005
    """Time constant of the first-order filter on the housing's roll rate [s] (the roll encoder's
    speed is quantised to 0.15 rad/s per count per period)."""


def resolve(params: LateralAccelParams, robot: RobotInfo) -> LateralAccelParams:
    """Fill every ``None`` of ``params`` from the robot's nominal data."""
    return replace(
        params,
        k=robot.imu_height if params.k is None else params.k,
        J=robot.roll_inertia if params.J is None else params.J,
        torque_limit=(robot.roll_torque_limit if params.torque_limit is None
                      else params.torque_limit),
    )


SS = tuple  # (A, B, C, D) of a continuous-time block, numpy arrays


def _second_order(omega: float, zeta: float) -> SS:
    """Well-scaled realisation of omega^2 / (s^2 + 2 zeta omega s + omega^2).

    States (y, y'/omega) keep the entries of order omega, so cascades and
    their Tustin images stay well conditioned.
    """
    a = np.array([[0.0, omega], [-omega, -2.0 * zeta * omega]])
    return a, np.array([[0.0], [omega]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))


def _series(first: SS, second: SS) -> SS:
    """``second`` after ``first`` (single input, single output): u -> first -> second -> y."""
    a1, b1, c1, d1 = first
    a2, b2, c2, d2 = second
    n1, n2 = a1.shape[0], a2.shape[0]
    a = np.zeros((n1 + n2, n1 + n2))
    a[:n1, :n1] = a1
    a[n1:, :n1] = b2 @ c1
    a[n1:, n1:] = a2
    b = np.vstack([b1, b2 @ d1])
    c = np.hstack([d2 @ c1, c2])
    return a, b, c, d2 @ d1


def feedforward_ct(p: LateralAccelParams, g: float) -> SS:
    """theta_ref -> [C_b theta_ref, C_ff1 theta_ref], eqs. (18) and (20).

    C_b has relative degree 4, so s^2 C_b = C A^2 x exactly (C B = C A B = 0).
    """
    a, b, c, _ = _series(_second_order(p.omega_b, p.zeta_b), _second_order(p.omega_b, p.zeta_b))
    out = np.vstack([c, p.J * c @ a @ a])
    return a, b, out, np.zeros((2, 1))


def feedback_ct(p: LateralAccelParams) -> SS:
    """C_fb = (Kp + Kd s) omega_a/(s + omega_a) [C_r(s)], eq. (17) plus optional roll-off.

    (Kd omega_a s + Kp omega_a) / (s + omega_a) = Kd omega_a + omega_a (Kp - Kd omega_a) / (s + omega_a).
    """
    wa = p.omega_a
    c = (np.array([[-wa]]), np.array([[1.0]]), np.array([[wa * (p.Kp - p.Kd * wa)]]), np.array([[p.Kd * wa]]))
    if p.omega_r is not None:
        c = _series(c, _second_order(p.omega_r, p.zeta_r))
    return c


def observer_ct(p: LateralAccelParams) -> SS:
    """Q(s) of the disturbance observer, eq. (16)."""
    return _second_order(p.omega_ob, p.zeta_ob)


def _tustin(sys: SS, dt: float) -> tuple[np.ndarray, ...]:
    """Bilinear (Tustin) discretisation, as the paper implements every block.

    The same formulas as ``scipy.signal.cont2discrete(..., method="bilinear")``
    (which python-control's ``c2d(..., "tustin")`` calls), without importing either.
    """
    a, b, c, d = sys
    n = a.shape[0]
    ima = np.eye(n) - 0.5 * dt * a
    ad = np.linalg.solve(ima, np.eye(n) + 0.5 * dt * a)
    bd = np.linalg.solve(ima, dt * b)
    cd = np.linalg.solve(ima.T, c.T).T
    dd = d + 0.5 * c @ bd
    return ad, bd, cd, dd


def discrete_matrices(p: LateralAccelParams, dt: float, g: float,
                      signals: bool = False) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the open form: inputs [a_y, gyro_x, theta_ref, tau_prev], output tau.

    ``p`` must be resolved (no ``None``). State order: [gyro_prev, C_b/C_ff1
    block (4), C_fb block, Q block (2)]. tau_prev is the command applied
    during the last period; the output is the unsaturated command. With
    ``signals``, C and D get one more row per :data:`SIGNALS` entry after tau.
    """
    fa, fb, fc, fd = _tustin(feedforward_ct(p, g), dt)
    ca, cb, cc, cd = _tustin(feedback_ct(p), dt)
    qa, qb, qc, qd = _tustin(observer_ct(p), dt)
    nf, nc, nq = fa.shape[0], ca.shape[0], qa.shape[0]
    n, m = 1 + nf + nc + nq, 4
    ig, jf, jc, jq = 0, 1, 1 + nf, 1 + nf + nc  # state offsets

    def row() -> np.ndarray:
        return np.zeros(n + m)

    u = {name: n + i for i, name in enumerate(INPUTS)}
    # theta_ddot = (gyro - gyro_prev)/dt ; a_d = a_y + k theta_ddot (eq. 12)
    thdd = row(); thdd[u["gyro_x"]] = 1.0 / dt; thdd[ig] = -1.0 / dt
    a_d = row(); a_d[u["a_y"]] = 1.0; a_d += p.k * thdd
    # C_b theta_ref and tau_ff = C_ff1 theta_ref (eqs. 18, 20)
    cb_out = row(); cb_out[jf:jf + nf] = fc[0]; cb_out[u["theta_ref"]] = fd[0, 0]
    tau_ff = row(); tau_ff[jf:jf + nf] = fc[1]; tau_ff[u["theta_ref"]] = fd[1, 0]
    # a_ref = g C_b theta_ref - g theta_ref (eq. 19); e = a_ref - a_d
    e = g * cb_out - a_d; e[u["theta_ref"]] -= g
    # tau_fb = C_fb e (eq. 17)
    tau_fb = cd[0, 0] * e; tau_fb[jc:jc + nc] += cc[0]
    # tau_dis_hat = Q (J theta_ddot - tau_prev) (eq. 16)
    w = p.J * thdd; w[u["tau_prev"]] -= 1.0
    tau_dis = qd[0, 0] * w; tau_dis[jq:jq + nq] += qc[0]
    tau = tau_fb + tau_ff - tau_dis

    nxt = np.zeros((n, n + m))
    nxt[ig, u["gyro_x"]] = 1.0
    nxt[jf:jf + nf, jf:jf + nf] = fa
    nxt[jf:jf + nf, u["theta_ref"]] = fb[:, 0]
    nxt[jc:jc + nc] = np.outer(cb[:, 0], e); nxt[jc:jc + nc, jc:jc + nc] += ca
    nxt[jq:jq + nq] = np.outer(qb[:, 0], w); nxt[jq:jq + nq, jq:jq + nq] += qa
    out = np.vstack([tau, a_d, tau_dis, tau_ff] if signals else [tau])
    return nxt[:, :n], nxt[:, n:], out[:, :n], out[:, n:]


def controller_state_space(p: LateralAccelParams, robot: RobotInfo,
                           tau_input: bool = False) -> "ct.StateSpace":
    """Discrete LTI of the unsaturated C_roll at robot.dt.

    tau_input=False: inputs [a_y, gyro_x, theta_ref], output tau; the applied
    command is fed back internally through a one-step delay (no saturation).
    tau_input=True: the open form with a 4th input tau_prev (the command
    applied during the last period), as the saturating update() runs it.
    """
    import control as ct  # only the analysis needs python-control

    p = resolve(p, robot)
    a, b, c, d = discrete_matrices(p, robot.dt, robot.g)
    if tau_input:
        return ct.ss(a, b, c, d, robot.dt, inputs=list(INPUTS), outputs=["tau"])
    n = a.shape[0]
    # extra state x_tau = tau_{k-1}; x_tau' = tau_k = C x + D u
    a2 = np.zeros((n + 1, n + 1))
    a2[:n, :n] = a; a2[:n, n] = b[:, 3]
    a2[n, :n] = c[0]; a2[n, n] = d[0, 3]
    b2 = np.vstack([b[:, :3], d[:, :3]])
    c2 = np.hstack([c, d[:, 3:4]])
    return ct.ss(a2, b2, c2, d[:, :3], robot.dt, inputs=list(INPUTS[:3]), outputs=["tau"])


class LateralAccelRollController:
    """The paper's C_roll (Fig. 6) as a :class:`pr_sim.interface.RollController` block.

    One discrete state-space step per call: z = [x; a_y, gyro_x, theta_ref,
    tau_prev], [x_next; tau] = M z, computed with numpy into one of two
    preallocated buffers (no allocation per step). Non-finite inputs or a
    non-finite result hold the last output and freeze the state (a state
    that overflowed restarts from zero); finite inputs so large that the
    state itself overflows are therefore survivable too.
    """

    signals = SIGNALS

    def __init__(self, params: LateralAccelParams | None = None) -> None:
        self.params = LateralAccelParams() if params is None else params
        self._robot: RobotInfo | None = None
        self.probe = [0.0] * len(self.signals)

    def reset(self, robot: RobotInfo) -> None:
        """Build the discrete matrices for ``robot`` and clear the state."""
        self._robot = robot
        self._p = resolve(self.params, robot)
        a, b, c, d = discrete_matrices(self._p, robot.dt, robot.g, signals=True)
        n = a.shape[0]
        self._n = n
        self._M = np.ascontiguousarray(np.block([[a, b], [c, d]]))  # (n + 4) x (n + 4): x', tau, signals
        self._clear(robot, n + 4)

    def _clear(self, robot: RobotInfo, width: int) -> None:
        """The loop's state at rest: the state-space buffers (``width`` long), the command, probe and guard."""
        self._buf = [np.zeros(width), np.zeros(width)]
        self._cur = 0
        self._tau = 0.0
        self._lim = float(self._p.torque_limit)
        self.probe = [0.0] * len(self.signals)
        """Values of :attr:`signals` after the last call."""
        self.rejected = 0
        """Number of calls whose inputs or result were not finite."""
        self._guard_rate = self._p.lift_guard_rate
        self._guard_until = -math.inf
        self._guard_alpha = robot.dt / (self._p.lift_guard_tau + robot.dt)
        self.housing_rate = 0.0
        """Filtered roll rate of the axle housing, gyro_x - roll-joint speed [rad/s]."""
        self.guard_steps = 0
        """Number of calls the wheel-lift guard held the command at zero."""

    def update(self, meas: Measurements, theta_ref: float) -> float:
        """Return the saturated tau_roll [N m] for the next period."""
        ay = meas.acc_y
        gx = meas.gyro_x
        if not (math.isfinite(ay) and math.isfinite(gx) and math.isfinite(theta_ref)):
            self.rejected += 1
            return self._tau
        n = self._n
        if self._guard_rate is not None and self._guard(meas.t, gx - meas.roll_joint_speed):
            return self._hold(gx)
        z = self._buf[self._cur]
        z[n] = ay
        z[n + 1] = gx
        z[n + 2] = theta_ref
        z[n + 3] = self._tau
        tau = self._step()
        if tau is None:
            return self._tau
        out = self._buf[self._cur]
        pr = self.probe
        pr[0] = out.item(n + 1)
        pr[1] = out.item(n + 2)
        pr[2] = out.item(n + 3)
        return tau

    def _guard(self, t: float, housing_rate: float) -> bool:
        """The wheel-lift guard: filter the axle housing's roll rate [rad/s]; True while the command is held."""
        w = self.housing_rate
        w += self._guard_alpha * (housing_rate - w)
        self.housing_rate = w
        if abs(w) > self._guard_rate:
            self._guard_until = t + self._p.lift_guard_hold
        return t <= self._guard_until

    def _hold(self, gx: float) -> float:
        """The wheel-lift guard holds: a wheel is off the ground (or landing), a_d reads the falling axle's
        acceleration and a torque would only spin the unsupported housing. Command nothing, freeze the
        state, keep the gyro sample so theta'' does not jump on resumption."""
        self._buf[self._cur][0] = gx
        self.guard_steps += 1
        self._tau = 0.0
        return 0.0

    def _step(self) -> float | None:
        """One step of the discrete state space on the inputs written into the current buffer.

        Returns the saturated command (the buffers swap: the current one then holds the outputs), or
        None if the result is not finite: the old state is kept, or restarted from zero if it is itself
        corrupt (an overflow).
        """
        n, cur = self._n, self._cur
        z = self._buf[cur]
        out = self._buf[1 - cur]
        np.dot(self._M, z, out=out)
        tau = out.item(n)
        if not math.isfinite(tau):
            self.rejected += 1
            if not np.isfinite(z[:n]).all():
                z[:n] = 0.0
            return None
        lim = self._lim
        tau = lim if tau > lim else (-lim if tau < -lim else tau)
        self._cur = 1 - cur
        self._tau = tau
        return tau

    @property
    def resolved_params(self) -> LateralAccelParams:
        """The parameters with every None filled from the robot (after reset)."""
        return self._p

    def state_space(self, tau_input: bool = False) -> "ct.StateSpace":
        """Discrete LTI of this controller, unsaturated; see :func:`controller_state_space`."""
        if self._robot is None:
            raise RuntimeError("call reset(robot) first")
        return controller_state_space(self.params, self._robot, tau_input)


def uncompensated(params: LateralAccelParams | None = None) -> LateralAccelRollController:
    """The paper's uncompensated variant: k = 0, a_d = a_y (Fig. 7, red)."""
    base = LateralAccelParams() if params is None else params
    return LateralAccelRollController(replace(base, k=0.0))
