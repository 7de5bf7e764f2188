"""What the simulation must show about the paper's roll loop (issue: the proposed loop)."""
from __future__ import annotations

import math

import pytest

TURNS = ("flat-turn", "flat-turn-2")


@pytest.mark.parametrize("scenario", TURNS)
def test_lateral_accel_zeroes_lateral_force_at_the_cg(run_scenario, scenario: str) -> None:
    m = run_scenario(scenario, roll_controller="lateral-accel").metrics
    assert m["status"] == "ok" and not m["fell"]
    assert abs(m["steady_a_y_true"]) < 0.05
    # the balance angle of the centre of gravity's true centripetal acceleration
    balance = -math.atan(m["steady_a_cg"] / 9.81)
    assert abs(m["steady_roll"] - balance) < 0.005
    assert m["min_fz"] > 0.0


@pytest.mark.parametrize("scenario", TURNS)
def test_roll_angle_follows_eq2_and_leaves_steady_error(run_scenario, scenario: str) -> None:
    la = run_scenario(scenario, roll_controller="lateral-accel").metrics
    ra = run_scenario(scenario, roll_controller="roll-angle").metrics
    assert ra["status"] == "ok"
    assert abs(ra["steady_roll"] - ra["steady_roll_ref"]) < 0.005  # follows equation (2)
    # it leans further than the balance and leaves a visible lateral force
    assert ra["steady_roll"] < ra["steady_roll_balance"] - 0.005
    assert ra["steady_a_y_true"] < -0.05
    # the difference between the controllers
    assert abs(ra["steady_a_y_true"]) > 5 * abs(la["steady_a_y_true"])
    assert abs(la["steady_roll"] - la["steady_roll_balance"]) < abs(ra["steady_roll"] - ra["steady_roll_balance"]) / 5


def test_turn1_balance_differs_from_equation_3(run_scenario) -> None:
    """The cg moves inward when leaning: a_cg ~ 2.4 m/s^2, not v omega = 2.67 (roll-physics notes)."""
    m = run_scenario("flat-turn", roll_controller="lateral-accel").metrics
    assert 2.3 < m["steady_a_cg"] < 2.5
    assert -0.25 < m["steady_roll"] < -0.235


def test_mismatch_lateral_accel_corrects_roll_angle_does_not(run_scenario) -> None:
    worn = dict(wheel_radius_left_scale=0.95, wheel_radius_right_scale=0.95)
    la = run_scenario("flat-turn", roll_controller="lateral-accel", **worn).metrics
    ra = run_scenario("flat-turn", roll_controller="roll-angle", **worn).metrics
    assert la["status"] == ra["status"] == "ok"
    assert abs(la["steady_a_y_true"]) < 0.05
    assert ra["steady_a_y_true"] < -0.3


def test_one_wheel_smaller_mismatch(run_scenario) -> None:
    la = run_scenario("flat-turn", roll_controller="lateral-accel", wheel_radius_left_scale=0.95).metrics
    ra = run_scenario("flat-turn", roll_controller="roll-angle", wheel_radius_left_scale=0.95).metrics
    assert abs(la["steady_a_y_true"]) < 0.05
    assert ra["steady_a_y_true"] < -0.08


def test_uncompensated_k0_is_unstable_in_simulation(run_scenario) -> None:
    m = run_scenario("flat-turn", roll_controller="lateral-accel-uncompensated").metrics
    assert m["unstable"]
    assert m["max_abs_roll"] > 0.4  # far beyond the 0.24 rad balance: the roll diverged to the stop


def test_compensated_k_is_stable_in_simulation(run_scenario) -> None:
    m = run_scenario("flat-turn", roll_controller="lateral-accel").metrics
    assert not m["unstable"]
    assert m["max_abs_roll"] < 0.26
