"""The world vertical seen from the upper body, from the AHRS attitude output (roll, pitch)."""
from __future__ import annotations

import math


def vertical_in_body(roll: float, pitch: float) -> tuple[float, float, float]:
    """World z in the upper body's frame for Z-Y-X Euler angles roll phi and pitch theta [rad]:
    (-sin theta, sin phi cos theta, cos phi cos theta). Its dot product with the body gyro's rates is the rate
    about the world vertical (the robot's yaw rate whatever its wheels do), with the body accelerometer the
    share of gravity along it. C_omega's slip check, the heading hold, the grip C_omega and the robust C_roll's
    turn feed-forward use it, each recomputing it only when the 100 Hz attitude output changes."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    return (-sp, sr * cp, cr * cp)
