"""Every scenario file in scenarios/ passes its own bounds (a new file is tested with no new test)."""
from __future__ import annotations

import math

import numpy as np

import pytest

from pr_sim.experiment.scenario import available, load


KNOWN_FAILING: dict[str, str] = {
    # issue 15's follow scenarios now meet their bounds (docs/follow.md)
}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=KNOWN_FAILING[n]))
                                  if n in KNOWN_FAILING else n for n in available()])
def test_scenario_within_its_bounds(run_scenario, name: str) -> None:
    run = run_scenario(name)
    failed = [f"{r['metric']} {r['op']} {r['limit']}: {r['value']}" for r in run.checks if not r["pass"]]
    assert not failed, failed
    assert load(name).description


def test_bump_matches_or_beats_the_paper(run_scenario) -> None:
    run = run_scenario("bump")
    m = run.metrics
    assert m["status"] == "ok"
    assert m["max_abs_roll"] <= 0.02  # paper: 0.014 rad
    assert m["window_max_abs_roll"] < 0.005  # upright on the plateau once settled
    # The flat-side wheel is never lifted by the roll actuator on the slope or the plateau; it leaves the
    # ground only in the rebound on the (compliant) tyres after the left wheel lands off the edge, with the
    # left wheel in the air too but for the first 2 ms of its touchdown. (With the rigid 5 um tyre
    # min_fz_right was > 0; the 175 kN/m tyres bounce the whole robot for about 25 ms.)
    tr = run.trace
    right_off = tr["fz_right"] < 1.0
    x_edge = 1.11 + 0.5 + 2.275
    assert np.all((tr["base_x"][right_off] > x_edge) & (tr["base_x"][right_off] < x_edge + 0.3))
    assert np.count_nonzero(right_off & (tr["fz_left"] >= 1.0)) * 1e-3 <= 0.005
    assert np.count_nonzero(right_off) * 1e-3 < 0.05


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
