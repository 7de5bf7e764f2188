"""C_omega with a heading hold (``yaw_controller = "heading"``; issue 14): the yaw loop of Fig. 4 whose
integral state is the robot's heading error measured by the gyro instead of the wheel encoders' yaw-rate
error integral.

C_omega (:mod:`pr_sim.controllers.yaw_rate`, unchanged and the default) is a PI on the encoders' yaw rate,
r (theta_dot_R - theta_dot_L) / d: its integral state, the integral of the yaw-rate error, is the heading
error *as the encoders see it*. While a wheel is unloaded or sliding (a kerb's edge throws the robot up and
kicks its yaw by 1.7-4 rad/s) it holds that integral and re-synchronises the wheels with the gyro, so the
yaw the robot really turned through in the kick is never corrected: it leaves on a new heading and drifts
sideways (docs/courses.md: at 1.11 m/s over a 3 cm kerb, 0.335 m in 1.2 s, until its other wheel meets the
raised level's inner edge).

Here the same LQR gains (``k_rate``, ``k_int`` of :func:`pr_sim.design.lqr.design_yaw`) act on

* the rate error, from the encoders while both wheels roll (as C_omega), and C_omega's own slip check and
  re-synchronisation while a wheel does not (``slip_threshold``, ``slip_hold``; ``slip_damping`` selects a
  study variant that damps the gyro's yaw rate instead, docs/courses.md "The 3 cm kerb at 1.5 m/s");
* the heading error psi_hat - psi_ref: psi_hat integrates the gyro's yaw rate about the world vertical (the
  body gyro rotated with the attitude output, as C_omega's slip check does), which is the robot's yaw
  whatever its wheels do; psi_ref integrates omega_ref. It keeps acting while a wheel slips, so the robot
  turns back to the heading the references imply once the wheels grip.

Driving straight on flat ground psi_hat - psi_ref and C_omega's integral are the same quantity (the
integral of the yaw-rate error), so the two blocks give the same loop there (roll within 7e-5 rad, heading
within 0.0012 rad on ``straight``). They part where C_omega's integral is clamped or frozen or its encoders
disagree with the gyro: in turn 1 (``flat-turn``) C_omega ends 0.148 rad behind the reference heading, the
heading hold 0.005 rad (roll within 0.0017 rad). The heading term is limited as C_omega's integral is
(``int_limit``: at most k_int x 0.2 rad = 38 N m of yaw torque); psi_hat is a measurement, not an integrator
of the controller, so it cannot wind up. The gyro's turn-on bias (2e-4 rad/s, 1 sigma) drifts the heading by
0.003 rad over a 16 s course. Sensors only: no ground truth.
"""
from __future__ import annotations

import math

from pr_sim.controllers.attitude import vertical_in_body
from pr_sim.controllers.yaw_rate import YawParams
from pr_sim.interface import Measurements, RobotInfo

SLIP_DAMPING = ("wheels", "gyro", "saturated")


class HeadingHoldController:
    """Block C_omega with a heading hold: omega_ref [rad/s] -> tau_omega [N m] (see the module docstring).

    Signals: ``omega_est`` (the yaw rate the rate term uses [rad/s]), ``heading_error`` (psi_hat - psi_ref [rad]).
    """

    signals = ("omega_est", "heading_error")

    def __init__(self, p: YawParams, while_slipping: bool = True, slip_damping: str = "wheels") -> None:
        self.p = p
        self.while_slipping = while_slipping
        """Keep the heading term while a wheel slips (True) or hold it off until the wheels grip again."""
        if slip_damping not in SLIP_DAMPING:
            raise ValueError(f"slip_damping must be one of {SLIP_DAMPING}, not {slip_damping!r}")
        self.slip_damping = slip_damping
        """What the rate term acts on while a wheel slips: ``"wheels"`` (default, C_omega's rule) re-synchronises
        the wheels with the gyro; ``"gyro"`` damps the robot's true yaw rate (the gyro's, omega_gyro -
        omega_ref) instead; ``"saturated"`` does so only while the heading term is at its limit (the robot's
        yaw has run away from the reference by more than int_limit). Study of the 3 cm kerb at 1.5 m/s
        (docs/courses.md): with ``"wheels"`` and the heading term kept the real yaw has no damping and the
        robot spun to 4 rad/s; ``"gyro"`` fixes that but spins a lifted wheel backwards under a 150 N
        mid-turn push, and the robot falls."""
        self._k = p.wheel_radius / p.tread
        self.probe = [0.0, 0.0]
        self._clear()

    def reset(self, robot: RobotInfo) -> None:
        """Clear the state (gains and nominal geometry come from the design, see :class:`YawParams`)."""
        self._clear()

    def _clear(self) -> None:
        self.probe[0] = self.probe[1] = 0.0
        self.omega = 0.0
        """Yaw-rate estimate [rad/s]."""
        self.heading_error = 0.0
        """psi_hat - psi_ref [rad]: the integral of (gyro yaw rate - omega_ref)."""
        self.slipping = False
        """True while the encoders' yaw rate is not trusted (a wheel unloaded or sliding)."""
        self._trust_at = 0.0
        self._att = (math.nan, math.nan)
        self._w = (0.0, 0.0, 1.0)
        self._held = 0.0

    def _observe(self, s: Measurements, omega: float, omega_ref: float) -> float:
        """The gyro's yaw rate about the world vertical [rad/s]; integrates the heading error psi_hat - psi_ref
        (``heading_error``, and ``_held``: limited to ``int_limit``) and runs C_omega's slip check of the encoders'
        yaw rate ``omega`` against it (``slipping``). Shared with the grip C_omega, which measures ``omega``
        from ground-relative wheel rates."""
        p = self.p
        if (s.att_roll, s.att_pitch) != self._att:  # 100 Hz attitude: recompute only then
            self._att = (s.att_roll, s.att_pitch)
            self._w = vertical_in_body(s.att_roll, s.att_pitch)  # world z in the body frame
        wx, wy, wz = self._w
        omega_gyro = wx * s.gyro_x + wy * s.gyro_y + wz * s.gyro_z
        psi = self.heading_error + (omega_gyro - omega_ref) * p.dt
        self.heading_error = psi
        lim = p.int_limit
        self._held = lim if psi > lim else (-lim if psi < -lim else psi)
        if p.slip_threshold is not None:
            if abs(omega - omega_gyro) > p.slip_threshold:
                self.slipping = True
                self._trust_at = s.t + p.slip_hold
            elif self.slipping and s.t >= self._trust_at:
                self.slipping = False
        return omega_gyro

    def update(self, s: Measurements, omega_ref: float) -> float:
        p = self.p
        omega = self._k * (s.wheel_speed_right - s.wheel_speed_left)
        omega_gyro = self._observe(s, omega, omega_ref)
        psi, held = self.heading_error, self._held
        self.probe[1] = psi
        if self.slipping:
            # a wheel is not rolling: re-synchronise the wheels with the robot's real yaw motion (C_omega's
            # rule) while the heading term keeps turning the robot back; slip_damping "gyro" / "saturated"
            # damp the real yaw rate instead (a study option, see __init__)
            self.omega = omega_gyro
            self.probe[0] = omega_gyro
            h = p.k_int * held if self.while_slipping else 0.0
            if self.slip_damping == "gyro" or (self.slip_damping == "saturated" and held != psi):
                return -(p.k_rate * (omega_gyro - omega_ref) + h)
            return -(p.k_rate * (omega - omega_gyro) + h)
        self.omega = omega
        self.probe[0] = omega
        return -(p.k_rate * (omega - omega_ref) + p.k_int * held)
