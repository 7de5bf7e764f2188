"""Actuator limits applied by the simulator after the controller (as hardware does).

Wheel motors follow a DC motor's torque-speed envelope: the peak torque is
available up to ``knee`` x no-load speed; driving harder in the direction
of motion falls linearly to zero at the no-load speed; braking torque is
always available. The roll actuator is clamped to its peak torque.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco

from pr_sim.sim.model import Handles


@dataclass(frozen=True)
class ActuatorLimits:
    """Limits at the joint (after the gear), SI units."""

    wheel_peak: float
    """Peak wheel torque [N m] (motor 1.0 N m x gear 20)."""
    wheel_no_load_speed: float
    """Wheel speed at which the motor's torque reaches zero [rad/s] (6000 rpm / 20 = 31.4 rad/s)."""
    roll_torque: float
    """Roll-actuator peak torque [N m]."""
    wheel_gear: float
    roll_gear: float
    knee: float = 0.5
    """Fraction of the no-load speed up to which the peak torque is available."""

    @classmethod
    def from_model(cls, m: mujoco.MjModel, h: Handles, wheel_no_load_speed: float = 31.4) -> ActuatorLimits:
        gw, gr = float(m.actuator_gear[h.act_wheel_left, 0]), float(m.actuator_gear[h.act_roll, 0])
        return cls(wheel_peak=float(m.actuator_ctrlrange[h.act_wheel_left, 1]) * gw,
                   wheel_no_load_speed=wheel_no_load_speed,
                   roll_torque=float(m.actuator_ctrlrange[h.act_roll, 1]) * gr,
                   wheel_gear=gw, roll_gear=gr)

    def wheel_torque(self, tau: float, speed: float) -> float:
        """Clamp a wheel torque command [N m] at wheel speed ``speed`` [rad/s]."""
        peak = self.wheel_peak
        if tau * speed > 0.0:  # motoring
            s = abs(speed) / self.wheel_no_load_speed
            if s > self.knee:
                peak = peak * max(0.0, (1.0 - s) / (1.0 - self.knee))
        return peak if tau > peak else (-peak if tau < -peak else tau)
