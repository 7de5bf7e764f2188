"""C_roll for baggage: the paper's loop, gain-scheduled on an online estimate of the upper body's J.

Baggage changes the upper body's roll inertia J and its M h. With k = l the
roll plant is g / (J s^2 - M g h): its high-frequency gain falls as 1/J, and
the paper's loop, designed for the unloaded J, loses its downward gain margin
(15 kg at 0.55 m: J 2.4x, past the ~7 dB margin; a +-35 N m limit cycle).

Estimator (sensors only). The roll dynamics about the pivot are

    J theta'' = tau + M h a_d + friction,       a_d = a_y + l theta''

(a_d: the specific force at the pivot, eq. 12 with k = l). The block band-passes
the applied torque tau_{k-1}, the differenced gyro theta'' and a_d with one
filter (:data:`BAND`; the same linear filter on both sides keeps the relation
and removes the friction's and an offset load's static torque), and runs
recursive least squares on tau = J theta'' - (M h) a_d with exponential
forgetting (:attr:`AdaptiveParams.forget_time`) and a bounded covariance.
Under the lateral-accel loop a_y is held near 0, so a_d ~ l theta'' and the
two regressors are nearly collinear: J is identified well, M h poorly (it is
logged but not used).

Schedule. s = clip(J_hat / J_robot, s_min, s_max); the paper's Kp and its
nominal J (observer, eq. 16, and feed-forward, eq. 18) are multiplied by s, Kd is
kept (:attr:`AdaptiveParams.kd_exponent`: scaling it too destabilises the tyre mode),
everything else is the paper's (whatever :class:`LateralAccelParams`' defaults
are: the scheduling is relative, so it follows a redesign of them). s moves
toward its target by at most :attr:`AdaptiveParams.max_step` per retune, one
retune every :attr:`AdaptiveParams.retune_period`; the controller's state is
kept across a retune (the same realisation, only gains change).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from pr_sim.controllers.roll_lateral_accel import (SIGNALS as PAPER_SIGNALS, LateralAccelParams,
                                                   LateralAccelRollController, discrete_matrices)
from pr_sim.interface import Measurements, RobotInfo

SIGNALS = PAPER_SIGNALS + ("J_hat", "Mh_hat", "gain_scale")
"""The paper loop's signals, then the estimate of J [kg m^2], of M h [kg m] and the gain scale s."""

BAND = (2.0 * math.pi * 1.0, 2.0 * math.pi * 8.0)
"""Corners of the estimator's band-pass [rad/s]: a 2nd-order high-pass and a 2nd-order low-pass (zeta 0.707)."""


@dataclass(frozen=True, slots=True)
class AdaptiveParams:
    """Estimator and schedule settings (SI units)."""

    forget_time: float = 3.0
    """Time constant of the RLS forgetting [s] (lambda = 1 - dt / forget_time)."""
    p0_J: float = 100.0
    """Initial (and largest) variance of the J estimate [(kg m^2)^2]."""
    p0_Mh: float = 400.0
    """Initial (and largest) variance of the M h estimate [(kg m)^2]."""
    s0: float = 1.0
    """Gain scale with the nominal J (J_hat = J_robot) [-]: the robust redesign's base point."""
    gamma: float = 1.0
    """Exponent of the schedule: s = s0 (J_hat / J_robot) ** gamma."""
    s_min: float = 0.8
    """Smallest gain scale (whatever the estimate says)."""
    s_max: float = 3.5
    """Largest gain scale (whatever the estimate says: a wrong estimate cannot push the gains out of the
    range measured to hold)."""
    retune_period: float = 0.01
    """Time between two retunes of the gains [s]."""
    max_step: float = 0.08
    """Largest relative change of the gain scale per retune."""
    deadband: float = 0.02
    """Relative change of the target scale below which no retune is made."""
    kp_exponent: float = 1.0
    """Kp is multiplied by s ** kp_exponent."""
    kd_exponent: float = 0.5
    """Kd is multiplied by s ** kd_exponent. 0: Kd is the paper's whatever the load. Scaling Kd with J (exponent 1)
    raises the loop's gain at the tyre-compliance mode (24-25 rad/s, upward margin only 0.6-2.3 dB unloaded)
    by s: 15 kg at 0.55 m then limit-cycles at +-35 N m; with Kd unscaled it holds (measured, see docs/baggage.md)."""
    j_exponent: float = 1.0
    """The nominal J of the observer and the feed-forward is multiplied by s ** j_exponent."""
    dither_torque: float = 0.0
    """Amplitude of a sinusoidal excitation added to the command [N m] (0: none)."""
    dither_freq: float = 3.0
    """Frequency of the excitation [Hz] (inside the estimator's band)."""
    warmup: float = 0.3
    """No estimate is used before this time after reset [s] (the filters settle)."""


def _biquad(kind: str, w: float, dt: float, zeta: float = 1.0 / math.sqrt(2.0)) -> tuple[float, ...]:
    """Tustin coefficients (b0, b1, b2, a1, a2) of a 2nd-order low- or high-pass with prewarping."""
    c = w / math.tan(w * dt / 2.0)
    a0 = c * c + 2.0 * zeta * w * c + w * w
    a1 = (2.0 * w * w - 2.0 * c * c) / a0
    a2 = (c * c - 2.0 * zeta * w * c + w * w) / a0
    if kind == "low":
        b = (w * w / a0, 2.0 * w * w / a0, w * w / a0)
    else:
        b = (c * c / a0, -2.0 * c * c / a0, c * c / a0)
    return (*b, a1, a2)


class _BandPass:
    """High-pass then low-pass biquads (direct form I), scalar Python floats: no allocation per step."""

    def __init__(self, dt: float) -> None:
        self.hp = _biquad("high", BAND[0], dt)
        self.lp = _biquad("low", BAND[1], dt)
        self.z = [0.0] * 8  # x1, x2, y1, y2 of each stage

    def __call__(self, x: float) -> float:
        z = self.z
        b0, b1, b2, a1, a2 = self.hp
        y = b0 * x + b1 * z[0] + b2 * z[1] - a1 * z[2] - a2 * z[3]
        z[1], z[0], z[3], z[2] = z[0], x, z[2], y
        b0, b1, b2, a1, a2 = self.lp
        y2 = b0 * y + b1 * z[4] + b2 * z[5] - a1 * z[6] - a2 * z[7]
        z[5], z[4], z[7], z[6] = z[4], y, z[6], y2
        return y2


class AdaptiveLateralAccelController(LateralAccelRollController):
    """The paper's C_roll with Kp, Kd and J_nominal scaled by J_hat / J_robot (see the module docstring)."""

    signals = SIGNALS

    def __init__(self, params: LateralAccelParams | None = None, adaptive: AdaptiveParams | None = None) -> None:
        super().__init__(params)
        self.adaptive = AdaptiveParams() if adaptive is None else adaptive
        self.probe = [0.0] * len(SIGNALS)

    def reset(self, robot: RobotInfo) -> None:
        super().reset(robot)
        self.probe = [0.0] * len(SIGNALS)
        a = self.adaptive
        self._base = self._p
        self._J0 = robot.roll_inertia
        self._theta = [robot.roll_inertia, robot.upper_mass * robot.cg_height]
        self._P = [a.p0_J, 0.0, 0.0, a.p0_Mh]
        self._lam = 1.0 - robot.dt / a.forget_time
        self._f_tau, self._f_thdd, self._f_ad = _BandPass(robot.dt), _BandPass(robot.dt), _BandPass(robot.dt)
        self._gx_prev = math.nan
        self._t0 = math.nan
        self._next_retune = -math.inf
        self.scale = 1.0
        """Gain scale s in use."""
        self.retunes = 0
        """Number of retunes made."""
        self._retune(a.s0)

    def _rls(self, y: float, x0: float, x1: float) -> None:
        """One RLS step on y = theta . [x0, x1] with forgetting and a bounded covariance."""
        P, th, lam = self._P, self._theta, self._lam
        p00, p01, p10, p11 = P
        k0 = p00 * x0 + p01 * x1
        k1 = p10 * x0 + p11 * x1
        den = lam + x0 * k0 + x1 * k1
        e = y - th[0] * x0 - th[1] * x1
        g0, g1 = k0 / den, k1 / den
        th[0] += g0 * e
        th[1] += g1 * e
        P[0] = (p00 - g0 * k0) / lam
        P[1] = (p01 - g0 * k1) / lam
        P[2] = (p10 - g1 * k0) / lam
        P[3] = (p11 - g1 * k1) / lam
        a = self.adaptive
        if P[0] > a.p0_J or P[3] > a.p0_Mh:  # no wind-up without excitation
            c = min(a.p0_J / P[0] if P[0] > 0 else 1.0, a.p0_Mh / P[3] if P[3] > 0 else 1.0)
            for i in range(4):
                P[i] *= c

    def _retune(self, s: float) -> None:
        """Rebuild the discrete matrices with Kp, Kd, J scaled by s; the state is kept."""
        b = self._base
        a = self.adaptive
        p = replace(b, Kp=b.Kp * s ** a.kp_exponent, Kd=b.Kd * s ** a.kd_exponent, J=b.J * s ** a.j_exponent)
        a, bm, c, d = discrete_matrices(p, self._robot.dt, self._robot.g, signals=True)
        self._M[:, :] = np.block([[a, bm], [c, d]])
        self._p = p
        self.scale = s
        self.retunes += 1

    def update(self, meas: Measurements, theta_ref: float) -> float:
        """Estimate, retune when due, then the paper's step; returns tau_roll [N m]."""
        gx, ay, t = meas.gyro_x, meas.acc_y, meas.t
        if math.isnan(self._t0):
            self._t0 = t
        if math.isfinite(gx) and math.isfinite(ay):
            if math.isfinite(self._gx_prev):
                thdd = (gx - self._gx_prev) / self._robot.dt
                ad = ay + self._base.k * thdd
                y, x0, x1 = self._f_tau(self._tau), self._f_thdd(thdd), -self._f_ad(ad)
                if t - self._t0 > self.adaptive.warmup and self.guard_steps == self._guard_seen:
                    self._rls(y, x0, x1)
            self._gx_prev = gx
        self._guard_seen = self.guard_steps
        if t >= self._next_retune and t - self._t0 > self.adaptive.warmup:
            self._next_retune = t + self.adaptive.retune_period
            a = self.adaptive
            target = min(max(a.s0 * max(self._theta[0] / self._J0, 1e-3) ** a.gamma, a.s_min), a.s_max)
            s = self.scale
            if abs(target / s - 1.0) > a.deadband:
                step = min(max(target / s, 1.0 - a.max_step), 1.0 + a.max_step)
                self._retune(s * step)
        tau = super().update(meas, theta_ref)
        if self.adaptive.dither_torque:
            lim = self._lim
            tau += self.adaptive.dither_torque * math.sin(2.0 * math.pi * self.adaptive.dither_freq * (t - self._t0))
            tau = lim if tau > lim else (-lim if tau < -lim else tau)
            self._tau = tau
        pr = self.probe
        pr[3] = self._theta[0]
        pr[4] = self._theta[1]
        pr[5] = self.scale
        return tau

    _guard_seen = 0

