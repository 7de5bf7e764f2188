"""Issue 14: C_omega with a heading hold (controllers/yaw_heading.py), the measure of roll on turning courses
(about the turn's balance angle) and the course runner's worker processes."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from pr_sim.experiment.courses import expand, max_roll_about_balance

COURSES = {c.name: c for c in expand()}


def _heading_error(trace) -> np.ndarray:
    """The integral of (true yaw rate - omega_ref) [rad]: the heading error from the reference path."""
    t, om, omr = (np.asarray(trace[k]) for k in ("t", "omega", "omega_ref"))
    e = om - omr
    return np.concatenate([[0.0], np.cumsum(0.5 * (e[1:] + e[:-1]) * np.diff(t))])


@functools.lru_cache(maxsize=None)
def _run(scenario: str, yaw: str, roll: str = "lateral-accel-robust"):
    import pr_sim

    sc = COURSES[scenario].scenario if scenario in COURSES else scenario
    return pr_sim.run(sc, roll_controller=roll, yaw_controller=yaw)


def test_heading_hold_turns_back_after_a_kerbs_yaw_kick() -> None:
    """A 3 cm kerb at 1.11 m/s kicks the yaw (3.5 rad/s peak). C_omega holds a rate: the robot leaves 0.59 rad
    off its heading and drifts 0.43 m sideways, so its other wheel meets the raised level's inner edge (0.335 m);
    the heading hold turns it back (within 0.02 rad at the end) and it drifts under 0.1 m.""" 
    rate, hold = _run("kerb-3cm-1.11-left", "rate"), _run("kerb-3cm-1.11-left", "heading")
    assert abs(_heading_error(rate.trace)[-1]) > 0.3
    assert np.max(np.abs(np.asarray(rate.trace["base_y"]))) > 0.335
    assert abs(_heading_error(hold.trace)[-1]) < 0.02
    assert np.max(np.abs(np.asarray(hold.trace["base_y"]))) < 0.1
    # the other wheel on the edge: C_omega's run ends leaning (steady 0.015 rad), the heading hold's does not
    assert abs(rate.metrics["steady_roll"]) > 0.005 >= abs(hold.metrics["steady_roll"])
    assert hold.metrics["max_abs_roll"] < rate.metrics["max_abs_roll"]


def test_heading_hold_is_c_omega_driving_straight() -> None:
    """On flat ground driving straight the gyro's heading error and C_omega's integral are the same state: the
    two loops give the same run within the sensors' noise (roll within 1e-3 rad, heading within 0.01 rad)."""
    rate, hold = _run("straight", "rate"), _run("straight", "heading")
    assert rate.passed and hold.passed
    assert np.max(np.abs(np.asarray(rate.trace["roll"]) - np.asarray(hold.trace["roll"]))) < 1e-3
    assert np.max(np.abs(_heading_error(rate.trace) - _heading_error(hold.trace))) < 0.01


def test_heading_hold_keeps_turn_1() -> None:
    """Turn 1 with the heading hold holds the scenario's bounds and ends on the reference heading (within
    0.02 rad; C_omega, whose integral is clamped at 0.2 rad, ends more than 0.1 rad behind)."""
    rate, hold = _run("flat-turn", "rate"), _run("flat-turn", "heading")
    assert hold.passed, hold.failed_checks
    assert abs(_heading_error(hold.trace)[-1]) < 0.02 < 0.1 < abs(_heading_error(rate.trace)[-1])


def test_the_3cm_kerb_at_0_6_is_climbed_and_the_rate_loop_turns_round() -> None:
    """kerb-3cm-0.6-left is no drive stall: lifting one wheel's half of the 36 kg robot over a 3 cm edge takes
    m g / 2 x r sin(acos((r - h) / r)) = 12.6 N m, within the 20 N m limit, and the axle crosses the kerb line
    with either yaw loop; with C_omega the kick (5.9 rad/s) then turns the robot round and it drives back past
    its start, with the heading hold it goes on along the course."""
    import math

    r, h, m, g = 0.10, 0.03, 36.0, 9.81
    assert m * g / 2 * r * math.sin(math.acos((r - h) / r)) < 20.0
    kerb = COURSES["kerb-3cm-0.6-left"].scenario.terrain[0]["start"]
    for yaw, ends_beyond in (("rate", False), ("heading", True)):
        tr = _run("kerb-3cm-0.6-left", yaw).trace
        bx = np.asarray(tr["base_x"])
        assert np.max(bx) > kerb
        assert bool(bx[-1] > kerb) == ends_beyond, (yaw, bx[-1])


def test_roll_about_the_balance_angle() -> None:
    """max |roll - theta_bal|, theta_bal = -atan(v omega / g): 0 for a body at the balance angle of the turn it
    drives, max |roll| on a straight course."""
    t = np.linspace(0.0, 5.0, 501)
    v, om = np.full_like(t, 1.11), np.full_like(t, 0.5)
    g = 9.80665
    lean = -np.arctan(v * om / g)
    assert max_roll_about_balance({"roll": lean, "v": v, "omega": om}, g) < 1e-12
    assert max_roll_about_balance({"roll": lean + 0.01, "v": v, "omega": om}, g) == pytest.approx(0.01)
    assert max_roll_about_balance({"roll": lean, "v": v, "omega": 0 * om}, g) == pytest.approx(float(np.max(np.abs(lean))))


def test_locked_robot_is_judged_about_the_balance_angle_too() -> None:
    """On the 5 deg cross-slope in a 1.11 m/s turn the new loop leans into the turn (max |roll| >= 0.05 rad, the
    turn's balance angle 0.056) but stays within 0.01 rad of the balance angle; the locked robot does not lean in
    and is farther from it (more than its max |roll|)."""
    from pr_sim.experiment.courses import CONTROLLERS, summarize

    c = COURSES["cross-slope-turn-1.11-left"]
    import pr_sim

    new = summarize(c, pr_sim.run(c.scenario, **CONTROLLERS["robust"]))
    locked = summarize(c, pr_sim.run(c.scenario, **CONTROLLERS["locked"]))
    assert new["max_abs_roll"] >= 0.05 and new["max_abs_roll_dev"] < 0.01
    assert locked["max_abs_roll_dev"] > locked["max_abs_roll"]
    assert new["max_abs_roll_dev"] <= 0.5 * locked["max_abs_roll_dev"]


def test_course_runner_worker_processes_give_the_same_results() -> None:
    """run_suite with 2 worker processes returns what one process does, in the same order (deterministic runs)."""
    from pr_sim.experiment.course_run import run_suite

    cs = [COURSES["push-stand-50N-left"], COURSES["bump-edge-1cm-0.6-left"]]
    one = run_suite(cs, ("robust",), jobs=1)
    two = run_suite(cs, ("robust",), jobs=2)
    assert [r["course"] for r in two] == [c.name for c in cs]
    assert one == two
