"""C_roll with ZMP preview control in its feed-forward (the paper's future work 1).

The paper's C_roll (Fig. 6, :mod:`pr_sim.controllers.roll_lateral_accel`)
shapes the roll reference with C_b(s), a causal filter: the body starts to
lean only after the turn has begun and lags the balance angle by about
0.3-0.5 s, so the lateral specific force a_y swings by about 0.5 m/s^2 at
turn entry (Fig. 8(c)).

This block plans the roll trajectory from the references to come instead.
With the upper body as an inverted pendulum of height h over the roll
axis, the lateral specific force at its centre of gravity is (linearised)

    a_y = g theta + a_c - h theta''        (a_c: centripetal acceleration)

which is Kajita's cart-table model with the ZMP in the role of a_y / g:
a_y = 0 means the lateral ZMP stays centred. Asking a_y = 0 at every
instant, with theta_bal = -a_c / g the balance angle of eq. (2), gives

    theta_d - theta_d'' / w0^2 = theta_bal,      w0 = sqrt(g / h),

whose bounded solution is the two-sided exponential smoothing

    theta_d(t) = integral (w0 / 2) exp(-w0 |s|) theta_bal(t + s) ds.

Its causal half is a first-order filter of the past references; its
anticausal half needs theta_bal up to a few 1 / w0 (0.2 s) ahead, which the
preview gives (:class:`pr_sim.interface.Preview`; truncated at ``horizon``,
holding the last previewed value beyond it). This is the infinite-horizon
limit of Kajita's preview controller for a ZMP reference equal to the
balance; the roll loop of the paper is its actuator. The trajectory's
acceleration follows without differencing: theta_d'' = w0^2 (theta_d -
theta_bal).

The loop around it is the paper's: C_fb on a_ref - a_d with the disturbance
observer, but with C_b theta_ref replaced by the planned theta_d:

* a_ref = g theta_d - g theta_ref (eq. 19 with C_b theta_ref -> theta_d),
* tau_ff = J theta_d'' (eq. 18 with s^2 C_b theta_ref -> theta_d'').

In a steady turn theta_d = theta_ref and both are zero, as in the paper's
loop, so steady values do not change. Without a preview (none given, or
``preview`` false in the factory) the anticausal half holds the present
reference.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pr_sim.controllers.roll_lateral_accel import (LateralAccelParams, LateralAccelRollController, _tustin,
                                                   feedback_ct, observer_ct, resolve)
from pr_sim.interface import Measurements, Preview, RobotInfo

SIGNALS = ("a_d", "tau_dis_hat", "tau_ff", "roll_plan")
"""a_d [m/s^2], tau_dis_hat [N m], tau_ff [N m] as in the paper's block, and the planned roll theta_d [rad]."""


@dataclass(frozen=True, slots=True)
class PreviewParams:
    """Settings of the preview feed-forward (SI units)."""

    horizon: float = 1.0
    """How far ahead the preview is used [s] (beyond it the last value is held; 5 / w0 is 1 s)."""
    height: float | None = None
    """Pendulum height h of the cart-table model [m]; None -> robot.cg_height."""
    smoothing: float = 0.04
    """Time constant of a first-order low-pass on the previewed part, read that much further ahead [s]:
    an online preview (the follower's) changes in steps when it is replanned, and C_fb, biproper,
    would pass a step of a_ref straight to the torque."""


def discrete_matrices(p: LateralAccelParams, dt: float, g: float) -> tuple[np.ndarray, ...]:
    """(A, B, C, D): inputs [a_y, gyro_x, theta_ref, tau_prev, theta_d, tau_ff]; outputs [tau, a_d, tau_dis_hat].

    The paper's C_fb and disturbance observer (Tustin at dt), with the
    feed-forward C_b / C_ff1 block removed: theta_d and tau_ff come in.
    State order: [gyro_prev, C_fb block, Q block].
    """
    ca, cb, cc, cd = _tustin(feedback_ct(p), dt)
    qa, qb, qc, qd = _tustin(observer_ct(p), dt)
    nc, nq = ca.shape[0], qa.shape[0]
    n, m = 1 + nc + nq, 6
    jc, jq = 1, 1 + nc
    u = {name: n + i for i, name in enumerate(("a_y", "gyro_x", "theta_ref", "tau_prev", "theta_d", "tau_ff"))}

    def row() -> np.ndarray:
        return np.zeros(n + m)

    thdd = row(); thdd[u["gyro_x"]] = 1.0 / dt; thdd[0] = -1.0 / dt
    a_d = row(); a_d[u["a_y"]] = 1.0; a_d += p.k * thdd
    e = -a_d; e[u["theta_d"]] += g; e[u["theta_ref"]] -= g
    tau_fb = cd[0, 0] * e; tau_fb[jc:jc + nc] += cc[0]
    w = p.J * thdd; w[u["tau_prev"]] -= 1.0
    tau_dis = qd[0, 0] * w; tau_dis[jq:jq + nq] += qc[0]
    tau = tau_fb - tau_dis; tau[u["tau_ff"]] += 1.0
    nxt = np.zeros((n, n + m))
    nxt[0, u["gyro_x"]] = 1.0
    nxt[jc:jc + nc] = np.outer(cb[:, 0], e); nxt[jc:jc + nc, jc:jc + nc] += ca
    nxt[jq:jq + nq] = np.outer(qb[:, 0], w); nxt[jq:jq + nq, jq:jq + nq] += qa
    out = np.vstack([tau, a_d, tau_dis])
    return nxt[:, :n], nxt[:, n:], out[:, :n], out[:, n:]


def balance_angle(v: np.ndarray, omega: np.ndarray, g: float, h: float) -> np.ndarray:
    """The roll that balances a steady turn at (v, omega) [rad], the centre of gravity's inward shift included.

    Leaning by theta moves the centre of gravity (height h over the roll
    axis) toward the turn centre by h sin|theta|, so its centripetal
    acceleration is v omega + omega^2 h sin(theta) (theta < 0 in a left
    turn), not v omega: tan(theta) = -(v omega + omega^2 h sin(theta)) / g,
    solved by fixed-point iteration (a contraction: omega^2 h / g < 1).
    Eq. (2) is the h = 0 case.
    """
    a = v * omega
    w2h = omega * omega * h
    theta = -np.arctan(a / g)
    for _ in range(6):
        theta = -np.arctan((a + w2h * np.sin(theta)) / g)
    return theta


def anticausal_half(theta: np.ndarray, a: float, c: float, horizon_samples: int) -> np.ndarray:
    """F[j] = sum_{i=0}^{N-1} c a^i theta[j+i] + c a^N / (1 - a) theta[j+N], theta held past its end.

    The anticausal half of the two-sided smoothing, truncated at N samples
    (N = ``horizon_samples``) with the value at the horizon held beyond it.
    One backward pass, then the truncation from the infinite sums.
    """
    n = len(theta)
    th = theta.tolist()
    G = [0.0] * n
    acc = c * th[-1] / (1.0 - a)
    G[-1] = acc
    for j in range(n - 2, -1, -1):
        acc = c * th[j] + a * acc
        G[j] = acc
    Ga = np.asarray(G)
    N = max(1, horizon_samples)
    if N >= n:
        return Ga
    aN = a ** N
    out = Ga.copy()
    out[:n - N] = Ga[:n - N] - aN * Ga[N:] + aN * c / (1.0 - a) * theta[N:]
    return out


class PreviewRollController(LateralAccelRollController):
    """The paper's C_roll with a cart-table preview feed-forward (see the module docstring).

    Set ``preview`` (a :class:`~pr_sim.interface.Preview`) before
    ``update``; Fig. 4 does it from the references. The plan is recomputed
    only when the preview's ``version`` changes (once for an open-loop
    timeline); each step then costs a few scalar operations more than the
    paper's block.
    """

    signals = SIGNALS

    def __init__(self, params: LateralAccelParams | None = None, preview: PreviewParams | None = None,
                 use_preview: bool = True) -> None:
        super().__init__(params)
        self.preview_params = preview or PreviewParams()
        self.use_preview = use_preview
        self.preview: Preview | None = None
        """The references to come (set by the diagram)."""

    def reset(self, robot: RobotInfo) -> None:
        self._robot = robot
        self._p = resolve(self.params, robot)
        a, b, c, d = discrete_matrices(self._p, robot.dt, robot.g)
        n = a.shape[0]
        self._n = n
        M = np.zeros((n + 6, n + 6))  # rows: x', tau, a_d, tau_dis_hat, (padding: the buffers are reused as inputs)
        M[:n + 3] = np.block([[a, b], [c, d]])
        self._M = M
        self._clear(robot, n + 6)
        h = self.preview_params.height or robot.cg_height
        self._h = h
        self._bal: list[float] = []
        self._g = robot.g
        self._w0sq = robot.g / h
        w0 = math.sqrt(self._w0sq)
        self._w0 = w0
        self._a = math.exp(-w0 * robot.dt)
        self._c = (1.0 - self._a) / (1.0 + self._a)
        self._past = 0.0
        self._th_prev = 0.0
        self._tf = self.preview_params.smoothing
        self._alpha = robot.dt / (self._tf + robot.dt) if self._tf > 0 else 1.0
        self._fut_f = 0.0
        self._bal_f = 0.0
        self._version = -1
        self._pv_obj: Preview | None = None
        self._F: list[float] = []
        self._pt0, self._pdt = 0.0, 1.0

    def _plan(self, pv: Preview) -> None:
        """Recompute the anticausal half at the preview's samples."""
        n = pv.n
        v = np.asarray(pv.v_ref[:n], dtype=float)
        w = np.asarray(pv.omega_ref[:n], dtype=float)
        theta = balance_angle(v, w, self._g, self._h)
        self._bal = theta.tolist()
        dt_p = pv.dt
        a_p = math.exp(-self._w0 * dt_p)
        c_p = (1.0 - a_p) / (1.0 + self._a)  # weights sum to 1 / (1 + a): the halves add up to 1
        N = max(1, round(self.preview_params.horizon / dt_p))
        self._F = anticausal_half(theta, a_p, c_p, N).tolist()
        self._pt0, self._pdt = pv.t0, dt_p
        self._version, self._pv_obj = pv.version, pv

    def _future(self, t: float, theta_ref: float) -> tuple[float, float]:
        """(anticausal half of the plan, balance angle now) at time t [s]."""
        pv = self.preview
        if not self.use_preview or pv is None or pv.version == 0 or pv.n == 0:
            return theta_ref / (1.0 + self._a), theta_ref
        if pv.version != self._version or pv is not self._pv_obj:
            self._plan(pv)
        F, B = self._F, self._bal
        x = (t - self._pt0) / self._pdt
        if x <= 0.0:
            return F[0], B[0]
        i = int(x)
        if i >= len(F) - 1:
            return F[-1], B[-1]
        f = x - i
        return F[i] + f * (F[i + 1] - F[i]), B[i] + f * (B[i + 1] - B[i])

    def update(self, meas: Measurements, theta_ref: float) -> float:
        """Return the saturated tau_roll [N m] for the next period."""
        ay = meas.acc_y
        gx = meas.gyro_x
        if not (math.isfinite(ay) and math.isfinite(gx) and math.isfinite(theta_ref)):
            self.rejected += 1
            return self._tau
        t = meas.t
        # the planned roll: causal half (past balance angles) + anticausal half (the preview)
        future, theta_bal = self._future(t + self._tf, theta_ref)
        al = self._alpha
        self._fut_f += al * (future - self._fut_f)
        self._bal_f += al * (theta_bal - self._bal_f)
        future, theta_bal = self._fut_f, self._bal_f
        past = self._a * (self._past + self._c * self._th_prev)
        self._past, self._th_prev = past, theta_bal
        theta_d = past + future
        tau_ff = self._p.J * self._w0sq * (theta_d - theta_bal)
        n = self._n
        if self._guard_rate is not None:
            # the housing's roll rate; gyro_x = roll rate - yaw rate * sin(pitch) (Z-Y-X), so in a fast turn
            # with the body pitched the paper's block's guard (gyro_x - roll-joint speed) reads the yaw as a
            # wheel lifting (3 rad/s at 0.08 rad of pitch is 0.24 rad/s): add the yaw term back
            sp, cp = math.sin(meas.att_pitch), math.cos(meas.att_pitch)
            yaw_rate = (meas.gyro_y * math.sin(meas.att_roll) + meas.gyro_z * math.cos(meas.att_roll)) / max(cp, 0.5)
            if self._guard(t, gx + yaw_rate * sp - meas.roll_joint_speed):
                return self._hold(gx)
        z = self._buf[self._cur]
        z[n] = ay
        z[n + 1] = gx
        z[n + 2] = theta_bal
        z[n + 3] = self._tau
        z[n + 4] = theta_d
        z[n + 5] = tau_ff
        tau = self._step()
        if tau is None:
            return self._tau
        out = self._buf[self._cur]
        pr = self.probe
        pr[0] = out.item(n + 1)
        pr[1] = out.item(n + 2)
        pr[2] = tau_ff
        pr[3] = theta_d
        return tau

    def state_space(self, tau_input: bool = False):  # type: ignore[override]
        raise NotImplementedError("the preview block's feed-forward is not LTI in theta_ref; "
                                  "analyse its loop with the paper's block (same C_fb and observer)")
