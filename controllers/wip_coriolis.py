"""C_WIP's turn compensation (opt-in, ``wip_coriolis = true``): the yaw's pseudo-forces on the rolling upper body.

The cause (measured, docs/follow.md "C_WIP in tight turns"): when the upper
body rolls in or out while the robot yaws, its centre of gravity moves
sideways in the turning robot frame, and the Coriolis and Euler forces on it
point along the robot's forward axis. C_WIP's model (the sagittal reduction
of :func:`pr_sim.design.lqr.reduced_models`, taken at zero yaw) has no such
term, so C_WIP meets it as an unknown push: the body pitches, the LQR drives
the wheels under it and the speed runs 0.2-0.45 m/s over (rolling in) or
under (rolling out) its reference; the extra speed raises the lateral
acceleration, C_roll rolls the body further, and the loop rings.

Symbols (SI units): M upper-body mass [kg], h the height of its centre of
gravity above the roll axis [m], J = I_xx + M h^2 its roll inertia about
that axis [kg m^2], r the wheel radius [m], g gravity [m/s^2]; phi the upper
body's roll from the vertical [rad] (positive tips the top toward -y) and
phi' its rate [rad/s]; Omega the yaw rate [rad/s] and Omega' its rate of
change [rad/s^2]; S = M h sin(phi) [kg m] (the centre of gravity is at
y = -h sin(phi)). The forward pseudo-force on the upper body (Euler
M Omega' y, Coriolis 2 M Omega y') is

    F = -(S Omega' + 2 Omega S'),     S' = M h cos(phi) phi'                     [N]

and with the gyroscopic torque of the rolling body, J Omega phi', and the
rate of change of the yaw-pitch product of inertia I_yz = M h^2 sin(phi)
cos(phi), the generalised forces on C_WIP's coordinates (world wheel angle,
pitch) are

    Q_wheel = r F                                                               [N m]
    Q_pitch = -(I_yz Omega' + M h^2 cos(2 phi) phi' Omega) - J Omega phi'        [N m]

(:func:`pseudo_forces`; they match MuJoCo's bias forces and mass-matrix
coupling along the sagittal coordinates, T' qfrc_bias and T' M qdd, within
the upper body's I_yy - I_zz = 0.1 kg m^2 left out against M h^2 = 2.88;
tests/test_wip_coriolis.py). At 2.5 rad/s of yaw and a roll rate of
0.4 rad/s, F = 18 N and Q_pitch = 7.7 N m: a quasi-static lean of 0.13 rad.

The sagittal model with them, M q'' + D q' - K q = B u + Q, keeps the
planned wheel acceleration if the body leans by psi_c with

    psi_c - psi_c'' / w^2 = x_c = -(Q_wheel + Q_pitch) / k22,    w^2 = k22 / (m12 + m22)

(the sum of the two rows carries no wheel torque) and the wheel row takes
u_c = m12 psi_c'' - d psi_c' - Q_wheel [N m]. This is the same equation as
the lean of a speed change (:mod:`.wip_feedforward`), with the same
non-minimum-phase zero w: the lean must start before the push, so psi_c is
the same two-sided smoothing of x_c, from the references to come
(:class:`~pr_sim.interface.Preview`: v_ref and omega_ref). The roll they
imply is the balance C_roll holds, zero lateral acceleration at the
accelerometer (taken at height h):

    tan(-phi) = (v Omega + Omega^2 h sin(phi)) / g.

A compensation from the measured Omega and phi' alone (the push as it
happens) was tried and is worse: with the full quasi-static lean the robot
fell in the open-loop turn, with a third of it the speed fell 0.73 m/s under
its plan leaving the U-turn (docs/follow.md). Without a preview of both
references the plan is zero. psi_c and u_c are added to C_WIP's pitch
reference and torque feed-forward (with or without ``wip_feedforward``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pr_sim.controllers.wip import WipController, WipParams
from pr_sim.controllers.wip_feedforward import PitchPlan, WipFeedforward, anticausal
from pr_sim.interface import Preview


@dataclass(frozen=True)
class CoriolisParams:
    """Nominal numbers of the compensation (robot data sheet and C_WIP's reduced model)."""

    upper_mass: float
    """M [kg]."""
    cg_height: float
    """h [m] (also taken as the accelerometer's height, where C_roll zeroes the lateral acceleration)."""
    roll_inertia: float
    """J = I_xx + M h^2 about the roll axis [kg m^2]."""
    k22: float
    """Gravity stiffness of the pitch in the sagittal reduction [N m / rad]."""
    g: float
    """Gravitational acceleration [m/s^2]."""


def pseudo_forces(p: CoriolisParams, r: float, roll: np.ndarray, roll_rate: np.ndarray, omega: np.ndarray,
                  omega_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Q_wheel, Q_pitch) [N m] of the Coriolis and Euler forces on the upper body (the module's formulas)."""
    mh = p.upper_mass * p.cg_height
    mh2 = mh * p.cg_height
    sr, cr = np.sin(roll), np.cos(roll)
    force = -(mh * sr * omega_dot + 2.0 * omega * mh * cr * roll_rate)
    q_pitch = (-(mh2 * sr * cr * omega_dot + mh2 * (cr * cr - sr * sr) * roll_rate * omega)
               - p.roll_inertia * omega * roll_rate)
    return r * force, q_pitch


def balance_roll(p: CoriolisParams, v: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The roll [rad] that zeroes the lateral acceleration at height h in a turn at v [m/s], omega [rad/s]."""
    a = v * omega
    roll = -np.arctan(a / p.g)
    for _ in range(3):  # the accelerometer moves in by -h sin(roll): its centripetal acceleration is smaller
        roll = -np.arctan((a + omega * omega * p.cg_height * np.sin(roll)) / p.g)
    return roll


def turn_load(p: CoriolisParams, r: float, v: np.ndarray, omega: np.ndarray, dt: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """(x_c [rad], Q_wheel [N m]) along a reference timeline v [m/s], omega [rad/s] sampled every dt [s]."""
    roll = balance_roll(p, v, omega)
    if len(v) >= 2:
        roll_rate, omega_dot = np.gradient(roll, dt), np.gradient(omega, dt)
    else:
        roll_rate = omega_dot = np.zeros(len(v))
    q_wheel, q_pitch = pseudo_forces(p, r, roll, roll_rate, omega, omega_dot)
    return -(q_wheel + q_pitch) / p.k22, q_wheel


class TurnPlan(PitchPlan):
    """psi_c: x_c through the two-sided smoothing of :class:`~pr_sim.controllers.wip_feedforward.PitchPlan` (the
    same zero w, horizon and past filter), and its torque u_c = m12 psi_c'' - d psi_c' - Q_wheel; zero without a
    preview of both references."""

    def __init__(self, ff: WipFeedforward, c: CoriolisParams, wheel_radius: float, dt: float) -> None:
        self.c = c
        super().__init__(ff, wheel_radius, dt)

    def reset(self) -> None:
        super().reset()
        self._W: list[float] = []
        self._qw = 0.0

    def _plan(self, pv: Preview) -> None:
        n = pv.n
        dt_p = pv.dt
        x_arr, qw = turn_load(self.c, self.r, np.asarray(pv.v_ref[:n], dtype=float),
                              np.asarray(pv.omega_ref[:n], dtype=float), dt_p)
        # the anticausal sums of PitchPlan._plan, over psi_c instead of the lean of the acceleration
        self._F, self._X = anticausal(x_arr, self.ff.w, dt_p, self._a, self.ff.horizon)
        self._W = qw.tolist()
        self._pt0, self._pdt = pv.t0, dt_p
        self._version, self._pv = pv.version, pv

    def _future(self, t: float, v_ref: float, pv: Preview | None) -> tuple[float, float]:
        if pv is None or pv.version == 0 or pv.n < 2 or pv.v_ref is None or pv.omega_ref is None:
            self._qw = 0.0
            return 0.0, 0.0
        if pv.version != self._version or pv is not self._pv:
            self._plan(pv)
        F, X, W = self._F, self._X, self._W
        s = (t - self._pt0) / self._pdt
        if s <= 0.0:
            self._qw = W[0]
            return F[0], X[0]
        i = int(s)
        if i >= len(F) - 1:
            self._qw = W[-1]
            return F[-1], X[-1]
        f = s - i
        self._qw = W[i] + f * (W[i + 1] - W[i])
        return F[i] + f * (F[i + 1] - F[i]), X[i] + f * (X[i + 1] - X[i])

    def update(self, t: float, v_ref: float, pv: Preview | None) -> None:
        """Advance to time t [s]: ``psi_ref`` = psi_c [rad], ``psi_dot_ref`` [rad/s], ``u_ff`` = u_c [N m]."""
        super().update(t, v_ref, pv)
        ff = self.ff
        psi_dd = ff.w * ff.w * (self.psi_ref - self._x_f)
        self.u_ff = ff.m12 * psi_dd - ff.d * self.psi_dot_ref - self._qw


class _CompensatedPlan:
    """C_WIP's pitch plan (or none) plus the turn plan, with the interface of :class:`PitchPlan` that C_WIP uses."""

    def __init__(self, plan: PitchPlan | None, turn: TurnPlan) -> None:
        self.plan, self.turn = plan, turn
        self.psi_ref = self.psi_dot_ref = self.u_ff = 0.0

    def reset(self) -> None:
        if self.plan is not None:
            self.plan.reset()
        self.turn.reset()
        self.psi_ref = self.psi_dot_ref = self.u_ff = 0.0

    def update(self, t: float, v_ref: float, pv: Preview | None) -> None:
        tp = self.turn
        tp.update(t, v_ref, pv)
        psi, psi_dot, u = tp.psi_ref, tp.psi_dot_ref, tp.u_ff
        if self.plan is not None:
            pp = self.plan
            pp.update(t, v_ref, pv)
            psi, psi_dot, u = pp.psi_ref + psi, pp.psi_dot_ref + psi_dot, pp.u_ff + u
        self.psi_ref, self.psi_dot_ref, self.u_ff = psi, psi_dot, u


class CoriolisWipController(WipController):
    """C_WIP (:class:`~pr_sim.controllers.wip.WipController`, unchanged) with the turn plan in its feed-forward
    path; its compiled twin: pr_sim/sim/compiled/twins_coriolis.py."""

    def __init__(self, p: WipParams, ff: WipFeedforward, c: CoriolisParams) -> None:
        super().__init__(p)
        self._plan = _CompensatedPlan(self._plan, TurnPlan(ff, c, p.wheel_radius, p.dt))  # type: ignore[assignment]
        self._clear()
