"""Wheel loads from the IMU: the lateral load transfer that Newton's law implies (shared helper).

With the axle housing and wheels treated as one light rigid body, the moment
balance of the housing about the mid-point between the two tyre contacts is

    (F_left - F_right) d / 2 = s_tau tau_roll + s_f r (M f_lat + m_base a_axle)

where tau_roll is the roll actuator's torque (its reaction acts on the
housing), f_lat the upper body's lateral specific force at its centre of
gravity in the ground frame (the force the upper body pushes on the housing
at the roll axis is -M f_lat, at height r above the contacts), a_axle the
axle's own lateral acceleration (the housing's inertia force), d the tread
and r the wheel radius. The sum of the loads is M f_vert + m_base g. Every
term is measured: a_y, a_z and the differenced gyro give the specific force at
the cg (a_y + (k - h) theta''), the AHRS roll turns it into the ground frame,
and tau_roll is the command applied during the last period. A wheel whose
load so estimated is at or below zero has no contact: that is a statement of
the dynamics, not a threshold fitted to a course.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pr_sim.interface import RobotInfo


@dataclass(frozen=True, slots=True)
class WheelLoadParams:
    """Data-sheet values the estimate needs beyond :class:`RobotInfo` (SI units)."""

    base_mass: float = 18.0
    """Mass of the axle housing and both wheels [kg] (data sheet: 14 kg housing, 2 x 2 kg wheels)."""
    filter_tau: float = 0.005
    """Time constant of the first-order low-pass on the estimated load transfer [s]: the differenced
    gyro's noise (theta'' from 1 ms differences) would otherwise dominate."""
    sign_tau: float = 1.0
    """Sign of the roll torque's reaction in the left-minus-right balance (+1: this model's joint axis)."""
    sign_force: float = 1.0
    """Sign of the lateral force term (+1: this model's y' axis toward the left wheel)."""


class WheelLoadEstimator:
    """Per-step estimate of both wheels' normal loads [N] from a_y, a_z, gyro_x, att_roll and tau_roll."""

    def __init__(self, p: WheelLoadParams, robot: RobotInfo, k: float) -> None:
        self.p = p
        self._M = robot.upper_mass
        self._h = robot.cg_height
        self._r = robot.wheel_radius
        self._d = robot.tread
        self._k = k
        self._dt = robot.dt
        self._wb = p.base_mass * robot.g
        self._mb = p.base_mass
        self._alpha = robot.dt / (p.filter_tau + robot.dt)
        self.static_share = 0.5 * (robot.upper_mass * robot.g + self._wb)
        """Each wheel's load standing upright on the level [N]."""
        self.reset()

    def reset(self) -> None:
        self._gx_prev = math.nan
        self.transfer = 0.0
        """Filtered (F_left - F_right) / 2 [N]."""
        self.total = 2.0 * self.static_share
        """Filtered F_left + F_right [N]."""
        self.left = self.right = self.static_share
        self.f_cg_y = 0.0
        """Last specific force at the upper body's cg along y' [m/s^2] (0 at the balance angle)."""

    def update(self, acc_y: float, acc_z: float, gyro_x: float, roll: float, tau_prev: float) -> float:
        """Advance one period; return the smaller of the two estimated loads [N]."""
        gp = self._gx_prev
        thdd = 0.0 if gp != gp else (gyro_x - gp) / self._dt
        self._gx_prev = gyro_x
        a_d = acc_y + self._k * thdd  # specific force at the roll axis along y' (eq. 12)
        fy = a_d - self._h * thdd  # ... at the cg
        self.f_cg_y = fy
        c, s = math.cos(roll), math.sin(roll)
        f_lat = fy * c - acc_z * s
        f_axle = a_d * c - acc_z * s
        f_vert = acc_z * c + fy * s
        p = self.p
        dF = (p.sign_tau * tau_prev + p.sign_force * self._r * (self._M * f_lat + self._mb * f_axle)) / self._d
        tot = self._M * f_vert + self._wb
        a = self._alpha
        self.transfer += a * (dF - self.transfer)
        self.total += a * (tot - self.total)
        self.left = 0.5 * self.total + self.transfer
        self.right = 0.5 * self.total - self.transfer
        return self.left if self.left < self.right else self.right
