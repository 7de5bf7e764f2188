"""The robot balances, drives and turns under the Fig. 4 controllers (roll-angle baseline)."""
from __future__ import annotations

import numpy as np


def test_stands_ten_seconds(run_scenario) -> None:
    run = run_scenario("stand-still", roll_controller="roll-angle")
    assert run.metrics["status"] == "ok"
    assert run.metrics["t_end"] >= 9.99
    assert run.metrics["max_drift"] < 0.05
    assert np.max(np.abs(run.trace["pitch"][1000:])) < 0.02


def test_drives_straight_at_one_metre_per_second(run_scenario) -> None:
    run = run_scenario("straight", roll_controller="roll-angle")
    assert run.metrics["status"] == "ok"
    assert abs(run.metrics["steady_v_error"]) < 0.02
    assert abs(run.metrics["steady_v"] - 1.0) < 0.02


def test_flat_turn_with_roll_angle_controller(run_scenario) -> None:
    run = run_scenario("flat-turn", roll_controller="roll-angle")
    m = run.metrics
    assert m["status"] == "ok" and not m["fell"]
    assert abs(m["steady_omega"] - 1.6) < 0.05 * 1.6
    assert m["min_fz"] > 0.0  # both wheels loaded throughout
    # the conventional loop follows equation (2)
    assert abs(m["steady_roll"] - m["steady_roll_ref"]) < 0.005
