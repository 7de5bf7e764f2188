"""Issue 14, the 3 cm kerb at 1.5 m/s (docs/courses.md "The 3 cm kerb at 1.5 m/s"): what the landing does,
and the study options (off by default) that take the two misses under the bar."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from pr_sim.controllers.roll_robust import RobustLateralAccelController, RobustParams
from pr_sim.controllers.yaw_heading import HeadingHoldController
from pr_sim.controllers.yaw_rate import YawParams
from pr_sim.experiment.course_kerb import VARIANTS, variant_row
from pr_sim.experiment.courses import CONTROLLERS, expand, summarize

COURSES = {c.name: c for c in expand()}
KERB = "kerb-3cm-1.5-right"


@functools.lru_cache(maxsize=None)
def _locked(name: str) -> dict:
    from pr_sim.experiment.runner import execute

    c = COURSES[name]
    return summarize(c, execute(c.scenario, {**CONTROLLERS["locked"], "seed": 0}, from_text=False))


@functools.lru_cache(maxsize=None)
def _robust_run(name: str):
    import pr_sim

    return pr_sim.run(COURSES[name].scenario, **CONTROLLERS["robust-heading"])  # the heading hold alone


def test_the_kerbs_second_lean_is_the_heading_holds_undamped_turn_back() -> None:
    """With C_omega's rule while a wheel slips (re-synchronise the wheels with the gyro) and the heading term
    kept, nothing damps the robot's real yaw: after the kerb's kick (about -3 rad/s) the heading term spins the
    robot back to more than 3 rad/s at 1.5 m/s, a lateral acceleration above 4 m/s^2 (0.4 g) that eq. (2)'s
    theta_ref = 0 does not lean into; the body ends more than 0.15 rad the other way (measured +0.229)."""
    tr = _robust_run(KERB).trace
    t, om, roll = (np.asarray(tr[k]) for k in ("t", "omega", "roll"))
    after = (t > 1.2) & (t < 1.6)
    assert np.max(om[after]) > 3.0  # the turn back, far above the heading term's own 0.49 rad/s at its limit
    assert np.max(np.abs(np.asarray(tr["v"])[after] * om[after])) > 4.0
    assert np.max(roll[after]) > 0.15


def test_gyro_slip_damping_with_the_turn_feedforward_meets_the_kerb_bar() -> None:
    """Damping the gyro's yaw rate while a wheel slips and cancelling the moment of the unrequested turn, M h
    (v omega_z - v_ref omega_ref), takes both 1.5 m/s 3 cm kerbs under the bar of 0.05 rad (measured 0.015 /
    0.012); each alone does not take the right one under it (0.053 with the gyro damping; the feed-forward
    alone falls)."""
    for name in ("kerb-3cm-1.5-left", KERB):
        row = variant_row(COURSES[name], "yaw-gyro+turn-ff", _locked(name))
        assert row["fails"] == [] and row["max_abs_roll"] < 0.05, (name, row)
    assert variant_row(COURSES[KERB], "yaw-gyro", _locked(KERB))["max_abs_roll"] > 0.05


@pytest.mark.courses
def test_gyro_slip_damping_loses_the_150n_mid_turn_push() -> None:
    """Why it is not the default: under a 150 N push mid-turn one wheel is lifted; damping the gyro's yaw rate
    spins the lifted wheel backwards and the robot falls, which C_omega's rule (the heading hold's default)
    survives (and the yaw damped through the wheel that grips, tests/test_courses_grip.py)."""
    name = "push-turn-150N-1.11-inward"
    assert variant_row(COURSES[name], "default", _locked(name))["fails"] == []
    row = variant_row(COURSES[name], "yaw-gyro+turn-ff", _locked(name))
    assert row["status"] == "fell"


def test_study_options_are_checked_and_off_by_default() -> None:
    p = YawParams(78.0, 190.0, 0.1, 0.4, 0.001)
    assert HeadingHoldController(p).slip_damping == "wheels"
    with pytest.raises(ValueError):
        HeadingHoldController(p, slip_damping="both")
    assert RobustParams().turn_ff is False
    with pytest.raises(ValueError):
        RobustLateralAccelController(RobustParams(turn_ff_gate="always"))
    assert VARIANTS["default"] == {}
