"""The follower's speed plan (controllers/speed_plan.py): a reference model with bounded acceleration and jerk whose
preview is what it will do (issue 15, C_WIP's lag). Opt-in (FollowerParams.speed_plan); measured in docs/follow.md."""
from __future__ import annotations

import numpy as np

from pr_sim.controllers.speed_plan import SpeedPlan, SpeedPlanParams

DT = 1e-3


def _run(plan: SpeedPlan, demands: list[tuple[float, int]]) -> np.ndarray:
    v = []
    for d, n in demands:
        plan.set_demand(d)
        v += [plan.step() for _ in range(n)]
    return np.asarray(v)


def test_plan_reaches_the_demand_within_its_acceleration_and_jerk() -> None:
    p = SpeedPlanParams(accel=1.5, jerk=8.0)
    v = _run(SpeedPlan(p, DT), [(1.3, 3000), (0.0, 3000)])
    a = np.diff(v) / DT
    j = np.diff(a) / DT
    assert abs(v[2999] - 1.3) < 0.01 and abs(v[-1]) < 0.01  # gets there, both ways
    assert np.max(np.abs(a)) <= p.accel + 1e-9
    moving = (v[1:-1] > 0.0) & (v[2:] > 0.0)  # the stop clamps v at 0 and a with it: a step of under 0.1 m/s^2
    assert np.max(np.abs(j[moving])) <= p.jerk + 1e-6
    assert np.max(np.abs(np.diff(a))) < 0.1
    assert np.min(v) >= 0.0 and np.max(v) <= 1.3 * 1.05  # never reverses, overshoot under 5 %


def test_plan_preview_is_what_the_plan_then_does() -> None:
    """The preview (demand held) matches the speeds the plan then gives C_WIP to within 1 cm/s over 1.5 s."""
    plan = SpeedPlan(SpeedPlanParams(), DT)
    _run(plan, [(1.3, 150)])  # mid-acceleration: the hardest case for a prediction
    out = np.zeros(76)
    plan.predict(out, 0.02)
    later = _run(plan, [(1.3, 1500)])[19::20]
    assert np.max(np.abs(out[1:] - later[:75])) < 0.01
    assert out[-1] > out[0] + 0.5  # it does predict the acceleration to come


def test_follower_without_speed_plan_is_the_first_design() -> None:
    """The plan is opt-in: the leg tracker's default is the rate-limited demand and the raw along-path gap."""
    from pr_sim.controllers.follower import FollowerParams

    p = FollowerParams()
    assert p.speed_plan is False and p.gap_tau == 0.0
