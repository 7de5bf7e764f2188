"""The bag's view of a_y = 0: turn 1 on tyres 5 % small with a free bag held on the tray only by friction."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def bag_runs(run_scenario):
    def go(controller: str, mu: float):
        return run_scenario("flat-turn-worn-tyres", roll_controller=controller, bag=True, bag_friction=mu).metrics

    return go


@pytest.mark.parametrize("controller", ["lateral-accel", "lateral-accel-adaptive"])
def test_lateral_accel_keeps_the_bag_in_place_on_a_mu_04_tray(bag_runs, controller) -> None:
    m = bag_runs(controller, 0.4)
    assert m["status"] == "ok"
    assert not m["bag_lost"]
    assert m["bag_slip"] <= 0.01
    assert m["bag_friction_use"] <= 0.03  # the tray barely has to hold it sideways


def test_roll_angle_loop_loads_the_tray_sideways(bag_runs) -> None:
    la, ra = bag_runs("lateral-accel", 0.4), bag_runs("roll-angle", 0.4)
    assert ra["status"] == "ok" and not ra["bag_lost"]
    # upright-ish roll reference: the bag needs 4x the friction the lateral-accel loop asks of the tray
    assert ra["bag_friction_use"] >= 3.0 * la["bag_friction_use"]
    assert ra["bag_friction_use"] >= 0.05


def test_on_a_slippery_tray_the_roll_angle_loop_loses_the_bag_and_lateral_accel_does_not(bag_runs) -> None:
    la, ra = bag_runs("lateral-accel", 0.08), bag_runs("roll-angle", 0.08)
    assert la["status"] == "ok" and ra["status"] == "ok"  # the robot itself is fine either way
    assert not la["bag_lost"] and la["bag_slip"] <= 0.01
    assert ra["bag_lost"] and ra["bag_slip"] > 0.16
