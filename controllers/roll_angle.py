"""The conventional roll controller: PID on the IMU's roll attitude output (paper, III-A).

theta_ref comes from equation (2). Gains by pole placement on the nominal
roll model J theta'' = tau + M g h theta (equation 7 without the turn term):
with tau = Kp e + Ki integral(e) - Kd theta_dot the characteristic polynomial
J s^3 + Kd s^2 + (Kp - M g h) s + Ki is set to J (s + omega_c)^3, i.e.
Kd = 3 J omega_c, Kp = 3 J omega_c^2 + M g h, Ki = J omega_c^3.
A feed-forward of the gravity torque at the reference, -M g h sin(theta_ref)
- M h a cos(theta_ref) = 0 at the balance angle, is therefore not needed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pr_sim.interface import Measurements, RobotInfo


@dataclass(frozen=True)
class RollAngleParams:
    """Closed-loop pole location and limits; None = derive from the robot's data sheet."""

    omega_c: float = 2 * math.pi * 1.5
    """Triple closed-loop pole [rad/s] (1.5 Hz, above the 4.7 rad/s unstable roll pole)."""
    J: float | None = None
    """Nominal roll inertia [kg m^2]; None = RobotInfo.roll_inertia."""
    torque_limit: float | None = None
    """[N m]; None = RobotInfo.roll_torque_limit."""
    int_limit: float = 0.05
    """Anti-windup clamp on the roll-error integral [rad s]."""


class RollAngleController:
    """Block C_roll on the attitude roll (error) and the gyro rate about x (damping)."""

    signals: tuple[str, ...] = ()

    def __init__(self, p: RollAngleParams = RollAngleParams()) -> None:
        self.p = p
        self.probe: list[float] = []

    def reset(self, robot: RobotInfo) -> None:
        p = self.p
        J = p.J if p.J is not None else robot.roll_inertia
        w = p.omega_c
        mgh = robot.upper_mass * robot.g * robot.cg_height
        self.kd, self.kp, self.ki = 3 * J * w, 3 * J * w * w + mgh, J * w ** 3
        self.limit = p.torque_limit if p.torque_limit is not None else robot.roll_torque_limit
        self.dt = robot.dt
        self._int = 0.0
        self._last = 0.0

    def update(self, meas: Measurements, theta_ref: float) -> float:
        e = theta_ref - meas.att_roll
        if not (math.isfinite(e) and math.isfinite(meas.gyro_x)):
            return self._last
        il = self.p.int_limit
        self._int = max(-il, min(il, self._int + e * self.dt))
        tau = self.kp * e + self.ki * self._int - self.kd * meas.gyro_x
        self._last = max(-self.limit, min(self.limit, tau))
        return self._last
