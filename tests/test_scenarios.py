"""Every scenario file in scenarios/ passes its own bounds (a new file is tested with no new test)."""
from __future__ import annotations

import math

import pytest

from pr_sim.experiment.scenario import available, load


KNOWN_FAILING = {
    # issue 15: the follow scenarios carry the bounds; follow_error_rms <= 0.15 m (and the zigzag's
    # support margin) are not met yet -- see tests/test_follow.py and docs/follow.md
    "follow-street": "follow_error_rms 0.30 > 0.15",
    "follow-u-turn": "follow_error_rms 0.31 > 0.15",
    "follow-zigzag": "follow_error_rms 0.24 > 0.15, min_support_margin 0.49 < 0.5",
}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=KNOWN_FAILING[n]))
                                  if n in KNOWN_FAILING else n for n in available()])
def test_scenario_within_its_bounds(run_scenario, name: str) -> None:
    run = run_scenario(name)
    failed = [f"{r['metric']} {r['op']} {r['limit']}: {r['value']}" for r in run.checks if not r["pass"]]
    assert not failed, failed
    assert load(name).description


def test_bump_matches_or_beats_the_paper(run_scenario) -> None:
    m = run_scenario("bump").metrics
    assert m["status"] == "ok"
    assert m["max_abs_roll"] <= 0.02  # paper: 0.014 rad
    assert m["window_max_abs_roll"] < 0.005  # upright on the plateau once settled
    assert m["min_fz_right"] > 0.0  # the flat-side wheel is never lifted by the roll actuator


def test_bump_locked_tilts_like_a_rigid_axle(run_scenario) -> None:
    m = run_scenario("bump-locked").metrics
    rigid = math.asin(0.03 / 0.40)
    assert abs(m["max_abs_roll"] - rigid) <= 0.15 * rigid


def test_bump_overrides_mirror_and_scale(run_scenario) -> None:
    left = run_scenario("bump-locked")
    right = run_scenario("bump-locked", side="right")
    low = run_scenario("bump-locked", height=0.02)
    k = int(3.0 / 1e-3)  # on the plateau
    assert left.trace["roll"][k] == pytest.approx(math.asin(0.03 / 0.4), rel=0.05)
    assert right.trace["roll"][k] == pytest.approx(-math.asin(0.03 / 0.4), rel=0.05)
    assert low.trace["roll"][k] == pytest.approx(math.asin(0.02 / 0.4), rel=0.05)
