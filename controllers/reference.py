"""The reference generator R of Fig. 4 (equation 2)."""
from __future__ import annotations

import math


def roll_reference(v_ref: float, omega_ref: float, g: float = 9.81) -> float:
    """theta_roll^ref = -atan(v_ref * omega_ref / g) [rad] (equation 2).

    Leans into the turn: a left turn (omega_ref > 0) gives a negative roll.
    """
    return -math.atan(v_ref * omega_ref / g)
