"""The reference generator R of Fig. 4 (equation 2)."""
from __future__ import annotations

import math

from pr_sim.interface import Measurements, References, RobotInfo


def roll_reference(v_ref: float, omega_ref: float, g: float) -> float:
    """theta_roll^ref = -atan(v_ref * omega_ref / g) [rad] (equation 2).

    Leans into the turn: a left turn (omega_ref > 0) gives a negative roll.
    """
    return -math.atan(v_ref * omega_ref / g)


class ReferenceGenerator:
    """Block R: (v_ref, omega_ref) -> theta_roll^ref, equation (2), with g from the robot's data sheet."""

    signals = ("roll_ref",)

    def __init__(self) -> None:
        self.probe = [0.0]
        self._g = math.nan

    def reset(self, robot: RobotInfo) -> None:
        self._g = robot.g
        self.probe[0] = 0.0

    def update(self, meas: Measurements, ref: References) -> float:
        theta = -math.atan(ref.v_ref * ref.omega_ref / self._g)
        self.probe[0] = theta
        return theta
