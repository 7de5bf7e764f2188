"""The oracle bound of pr_sim/experiment/course_landing.py (issue 14's 1.5 m/s kerbs): the smallest max |roll| a
torque within the actuator's limit could give against a known moment from outside it."""
from __future__ import annotations

import numpy as np
import pytest

from pr_sim.experiment.course_landing import oracle_bound

J, LIM, DT = 3.21, 35.0, 0.001


def _trace(d: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll from J roll'' = tau + d, from rest at 0 (explicit double integration, as the bound's own model)."""
    x = np.zeros(len(d) + 2)
    for k in range(1, len(d) + 1):
        x[k + 1] = 2 * x[k] - x[k - 1] + DT * DT / J * (tau[k - 1] + d[k - 1])
    return np.arange(len(x)) * DT, x


def test_a_moment_within_the_actuator_can_be_cancelled() -> None:
    """30 N m from outside for 0.2 s, no torque in the run (the body swings away): the oracle cancels it."""
    n = 400
    d = np.where(np.arange(n) < 200, 30.0, 0.0)
    t, x = _trace(d, np.zeros(n))
    bound, dmax = oracle_bound(t, x, np.zeros(len(x)), t[1], t[n], J, LIM)
    assert np.max(np.abs(x)) > 0.1
    assert dmax == pytest.approx(30.0, rel=1e-6)
    assert bound < 1e-6


def test_a_moment_beyond_the_actuator_is_not() -> None:
    """100 N m for 0.1 s from the window's start against 35 N m: the best is the full opposing torque until the
    body stops, x = a T^2 / 2 + J (a T)^2 / (2 x 35) with a = (100 - 35) / J: 0.288 rad (the LP within 3 %)."""
    n = 300
    d = np.where(np.arange(n) < 100, 100.0, 0.0)
    t, x = _trace(d, np.zeros(n))
    bound, _ = oracle_bound(t, x, np.zeros(len(x)), t[1], t[n], J, LIM)
    a, T = (100.0 - LIM) / J, 0.1
    assert bound == pytest.approx(a * T * T / 2 + J * (a * T) ** 2 / (2 * LIM), rel=0.03)
