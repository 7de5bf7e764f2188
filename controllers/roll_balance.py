"""The balance-angle observer of ``lateral-accel-robust`` (issue 14): the paper's principle, a_d = 0 at the
balance angle, used to find the angle a roll-angle loop holds.

a_d = a_y + k theta'' (eq. 12) is the specific force along the upper body's y' axis at the roll axis (a
virtual accelerometer at the pivot when k is the accelerometer's height above it). In any steady motion it is
g sin(theta - theta_bal): zero at the balance angle theta_bal whatever v and omega really are, which is what
the paper's loop regulates. Hence, at every instant,

    theta_bal_hat = theta - asin(a_d / g)

is an estimate of the balance angle that does not move when the body does (a push raises theta and a_d
together). Low-passed (``tau``; the k theta'' term integrates to k times a rate, so the filter removes it) it
gives the offset of the true balance angle from eq. (2)'s theta_ref (the nominal model's); the roll-angle loop
then holds theta_ref + offset with angle stiffness, which the paper's loop does not have (it regulates a_d,
and feels a push only through its observer).

k enters only this slowly filtered estimate, not the stabilising loop: an error in k leaves a (l - k) theta''/g
term in theta_bal_hat that the filter averages away, so the loop's stability does not depend on k.
"""
from __future__ import annotations

import math


class BalanceObserver:
    """Low-passed theta_bal_hat - theta_ref [rad] from a_y, gyro_x and the AHRS roll; frozen on request."""

    def __init__(self, k: float, g: float, dt: float, tau: float, share: float = 0.5) -> None:
        self._k, self._g, self._dt = k, g, dt
        self._alpha = dt / (tau + dt)
        self._share = share
        """|offset| <= share x |theta_ref|: the offset corrects eq. (2)'s nominal model, so it is at most a share
        of the lean eq. (2) asks for (turn 1: 0.025 of 0.266 rad; the paper's v = v_ref / 2 case: half)."""
        self.offset = 0.0
        """Low-passed theta_bal_hat - theta_ref [rad]."""
        self.a_d = 0.0
        """Last a_d = a_y + k theta'' [m/s^2]."""
        self._gx_prev = math.nan

    def update(self, acc_y: float, gyro_x: float, roll: float, theta_ref: float, frozen: bool) -> float:
        gp = self._gx_prev
        self._gx_prev = gyro_x
        thdd = 0.0 if gp != gp else (gyro_x - gp) / self._dt
        a_d = acc_y + self._k * thdd
        self.a_d = a_d
        if frozen or not (math.isfinite(a_d) and math.isfinite(roll) and math.isfinite(theta_ref)):
            return self.offset
        s = a_d / self._g
        s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
        est = roll - math.asin(s) - theta_ref
        off = self.offset + self._alpha * (est - self.offset)
        lim = self._share * abs(theta_ref)
        self.offset = lim if off > lim else (-lim if off < -lim else off)
        return self.offset


class TorqueObserver:
    """External roll torque on the upper body [N m]: Q(s) (J theta'' - tau_prev - M h a_d), Q second order.

    The body's moment balance about the roll axis is J theta'' = tau + M h f_y(pivot) + d_ext, where
    f_y(pivot) = a_d (eq. 12) is gravity plus the pivot's inertial force along y' (the balance term the paper's
    loop regulates). What is left, d_ext, is a torque from outside: a push. In a steady state (theta'' = 0)
    tau + M h a_d = 0 whatever the lean, so the estimate is 0 without a push for any J_nominal.
    """

    def __init__(self, J: float, mh: float, dt: float, omega: float, zeta: float) -> None:
        self._J, self._mh, self._dt = J, mh, dt
        K = 2.0 / dt
        a0 = K * K + 2 * zeta * omega * K + omega * omega
        self._b = omega * omega / a0
        self._a1 = (2 * omega * omega - 2 * K * K) / a0
        self._a2 = (K * K - 2 * zeta * omega * K + omega * omega) / a0
        self._x1 = self._x2 = self._y1 = self._y2 = 0.0
        self._gx_prev = math.nan
        self.d_hat = 0.0

    def update(self, gyro_x: float, a_d: float, tau_prev: float, frozen: bool) -> float:
        gp = self._gx_prev
        self._gx_prev = gyro_x
        if frozen or gp != gp:
            return self.d_hat
        x = self._J * (gyro_x - gp) / self._dt - tau_prev - self._mh * a_d
        if not math.isfinite(x):
            return self.d_hat
        y = self._b * (x + 2 * self._x1 + self._x2) - self._a1 * self._y1 - self._a2 * self._y2
        self._x2, self._x1, self._y2, self._y1 = self._x1, x, self._y1, y
        self.d_hat = y
        return y
