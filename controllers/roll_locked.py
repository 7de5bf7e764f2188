"""`locked`: no posture actuator. The simulator welds the roll joint; this block commands nothing."""
from __future__ import annotations

from pr_sim.interface import Measurements, RobotInfo


class LockedRoll:
    """A conventional robot without a roll actuator (the paper's 0.075 rad comparison)."""

    locks_roll_joint = True
    """Tells the simulator to hold the roll joint rigid (an equality constraint at 0)."""

    def reset(self, robot: RobotInfo) -> None:
        pass

    def update(self, meas: Measurements, theta_ref: float) -> float:
        return 0.0
