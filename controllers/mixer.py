"""The constant matrix Q of Fig. 4 (equation 1): (tau_v, tau_omega) -> (tau_L, tau_R)."""
from __future__ import annotations


def mix(tau_v: float, tau_omega: float, wheel_radius: float, tread: float) -> tuple[float, float]:
    """Return (tau_L, tau_R) [N m] = Q (tau_v, tau_omega), Q = [[1/2, -r/d], [1/2, r/d]] (equation 1).

    tau_v is the total wheel torque [N m] (forward force tau_v / r); tau_omega is
    the yaw torque about z [N m] (left turn positive: the right wheel pushes more).
    """
    k = wheel_radius / tread
    return 0.5 * tau_v - k * tau_omega, 0.5 * tau_v + k * tau_omega
