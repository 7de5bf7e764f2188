"""C_omega of Fig. 4: yaw-rate tracking from the wheel encoders (PI, gains from LQR).

The encoders give the yaw rate r (theta_dot_R - theta_dot_L) / d only while
both tyres roll on the ground. A wheel that is unloaded (off a kerb, on one
wheel after a bump) or sliding spins at whatever speed its torque gives it,
and a loop fed that "yaw rate" spins the robot when the wheel lands (the
locked robot at 1.5 m/s over 2 cm: 5.5 rad/s). So the yaw rate is
cross-checked with the IMU: the upper body's gyro, rotated to the world
vertical with the attitude output, is the robot's yaw rate whatever the
wheels do. When the two disagree by more than ``slip_threshold`` (a wheel is
not rolling: it is unloaded or sliding) the loop holds its integral and
drives the encoders' yaw rate to the gyro's, i.e. spins the unloaded wheel
back to the speed of the ground under it so it lands without a kick, until
they agree again for ``slip_hold``. Sensors only: no ground truth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pr_sim.controllers.attitude import vertical_in_body
from pr_sim.interface import Measurements, RobotInfo


@dataclass(frozen=True)
class YawParams:
    """Gains from :func:`pr_sim.design.lqr.design_yaw` and the nominal geometry."""

    k_rate: float
    """[N m s / rad]"""
    k_int: float
    """[N m / rad]"""
    wheel_radius: float
    """Nominal r [m] (a real robot's controller does not know a worn tyre)."""
    tread: float
    """Nominal d [m]."""
    dt: float
    int_limit: float = 0.2
    """Anti-windup clamp on the yaw-rate error integral [rad]."""
    slip_threshold: float | None = 0.3
    """Encoder-vs-gyro yaw-rate disagreement taken as a wheel not rolling [rad/s]; None = never (the
    encoders alone, as before). 0.3 rad/s is 0.6 rad/s of wheel-speed difference (6 cm/s at the tyre):
    far above the encoders' quantisation (0.05 rad/s per wheel) and the gyro's noise (0.0017 rad/s)."""
    slip_hold: float = 0.05
    """Time the two must agree again before the encoders are trusted [s]."""


class YawRateController:
    """Block C_omega: omega_ref [rad/s] -> tau_omega [N m]; omega from encoders: r (theta_dot_R - theta_dot_L) / d.

    Signal: ``omega_est`` (the encoders' yaw rate [rad/s]).
    """

    signals = ("omega_est",)

    def __init__(self, p: YawParams) -> None:
        self.p = p
        self._k = p.wheel_radius / p.tread
        self.probe = [0.0]
        self._clear()

    def reset(self, robot: RobotInfo) -> None:
        """Clear the state (gains and nominal geometry come from the design, see :class:`YawParams`)."""
        self._clear()

    def _clear(self) -> None:
        self.probe[0] = 0.0
        self.omega = 0.0
        """Yaw-rate estimate [rad/s]."""
        self._int = 0.0
        self.slipping = False
        """True while the encoders' yaw rate is not trusted (a wheel unloaded or sliding)."""
        self._trust_at = 0.0
        self._att = (math.nan, math.nan)
        self._w = (0.0, 0.0, 1.0)

    def update(self, s: Measurements, omega_ref: float) -> float:
        p = self.p
        omega = self._k * (s.wheel_speed_right - s.wheel_speed_left)
        if p.slip_threshold is not None:
            if (s.att_roll, s.att_pitch) != self._att:  # 100 Hz attitude: recompute only then
                self._att = (s.att_roll, s.att_pitch)
                self._w = vertical_in_body(s.att_roll, s.att_pitch)  # world z in the body frame
            wx, wy, wz = self._w
            omega_gyro = wx * s.gyro_x + wy * s.gyro_y + wz * s.gyro_z
            if abs(omega - omega_gyro) > p.slip_threshold:
                self.slipping = True
                self._trust_at = s.t + p.slip_hold
            elif self.slipping and s.t >= self._trust_at:
                self.slipping = False
            if self.slipping:
                # A wheel is not rolling: re-synchronise the wheels with the robot's real yaw motion (so the
                # unloaded wheel lands at the ground's speed) instead of chasing the reference with them.
                self.omega = omega_gyro
                self.probe[0] = omega_gyro
                return -(p.k_rate * (omega - omega_gyro) + p.k_int * self._int)
        self.omega = omega
        self.probe[0] = omega
        e = omega - omega_ref
        self._int = max(-p.int_limit, min(p.int_limit, self._int + e * p.dt))
        return -(p.k_rate * e + p.k_int * self._int)
