"""The constant matrix Q of Fig. 4 (equation 1): (tau_v, tau_omega) -> (tau_L, tau_R)."""
from __future__ import annotations

from pr_sim.interface import Measurements, RobotInfo


def mix(tau_v: float, tau_omega: float, wheel_radius: float, tread: float) -> tuple[float, float]:
    """Return (tau_L, tau_R) [N m] = Q (tau_v, tau_omega), Q = [[1/2, -r/d], [1/2, r/d]] (equation 1).

    tau_v is the total wheel torque [N m] (forward force tau_v / r); tau_omega is
    the yaw torque about z [N m] (left turn positive: the right wheel pushes more).
    """
    k = wheel_radius / tread
    return 0.5 * tau_v - k * tau_omega, 0.5 * tau_v + k * tau_omega


class Mixer:
    """Block Q: (tau_v, tau_omega) -> (tau_L, tau_R) with the nominal r and d of the data sheet."""

    signals: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.probe: list[float] = []
        self._k = 0.25

    def reset(self, robot: RobotInfo) -> None:
        self._k = robot.wheel_radius / robot.tread

    def update(self, meas: Measurements, u: tuple[float, float]) -> tuple[float, float]:
        tau_v, tau_omega = u
        k = self._k
        return 0.5 * tau_v - k * tau_omega, 0.5 * tau_v + k * tau_omega
