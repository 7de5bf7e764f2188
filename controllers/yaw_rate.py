"""C_omega of Fig. 4: yaw-rate tracking from the wheel encoders (PI, gains from LQR)."""
from __future__ import annotations

from dataclasses import dataclass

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

    def update(self, s: Measurements, omega_ref: float) -> float:
        p = self.p
        self.omega = self._k * (s.wheel_speed_right - s.wheel_speed_left)
        self.probe[0] = self.omega
        e = self.omega - omega_ref
        self._int = max(-p.int_limit, min(p.int_limit, self._int + e * p.dt))
        return -(p.k_rate * e + p.k_int * self._int)
