"""`none`: a C_roll that commands no torque.

With the scenario's plant parameter ``roll_lock = true`` (the roll joint held
rigid, the actuator's limit zero) it is the conventional robot without a
posture actuator, the paper's 0.075 rad comparison on the bump.
"""
from __future__ import annotations

from pr_sim.interface import Measurements, RobotInfo


class NoRollTorque:
    """tau_roll = 0 always."""

    signals: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.probe: list[float] = []

    def reset(self, robot: RobotInfo) -> None:
        pass

    def update(self, meas: Measurements, theta_ref: float) -> float:
        return 0.0
