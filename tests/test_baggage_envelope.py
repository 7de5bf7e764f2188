"""The baggage envelope (issue 13): corners and centre in turn 1 and on the bump, a load and an unload in the turn.

Every point must hold: no fall, not on the roll stop, steady |a_y| <= 0.05 m/s^2, steady roll within
0.01 rad of the true balance angle, roll std <= 0.005 rad over the steady window; after a load or
unload |roll - balance| <= 0.05 rad and back within 0.01 rad in 1.5 s. The controller is the baggage
configuration (``baggage`` in pr_sim.experiment.envelope: lateral-accel-adaptive, the C_WIP scheduled on
its load estimate, C_omega's rate gain halved, with its heading hold). The whole grid (every manoeuvre, offset 0
and +-0.05 m) is behind the slow marker; CI runs these.
"""
from __future__ import annotations

import numpy as np
import pytest

from pr_sim.experiment.envelope import CONFIGURATIONS, MANOEUVRES, failures, point

NEW = "baggage"

CORNERS = [
    pytest.param(0.0, 0.3, 0.0, id="empty"),
    pytest.param(20.0, 0.3, 0.05, id="20kg-0.3m-left"),
    pytest.param(20.0, 0.3, -0.05, id="20kg-0.3m-right"),
    pytest.param(10.0, 0.55, 0.0, id="centre-10kg-0.55m"),
    pytest.param(20.0, 0.8, 0.05, id="20kg-0.8m-left"),
    pytest.param(20.0, 0.8, -0.05, id="20kg-0.8m-right"),
]


@pytest.fixture(scope="module")
def runs():
    cache: dict = {}

    def go(manoeuvre: str, controller: str, mass: float, height: float, offset: float):
        key = (manoeuvre, controller, mass, height, offset)
        if key not in cache:
            cache[key] = point(manoeuvre, controller, mass, height, offset)
        return cache[key]

    return go


@pytest.mark.parametrize("mass, height, offset", CORNERS)
def test_envelope_corner_holds_in_turn_1(runs, mass, height, offset) -> None:
    """a_y is the specific force at the loaded cg, where the baggage is (see the IMU test below)."""
    r = runs("turn-1", NEW, mass, height, offset)
    assert r["status"] == "ok", r
    assert abs(r["steady_a_y_cg_true"]) <= 0.05
    assert r["steady_roll_std"] <= 0.005
    assert abs(r["steady_roll_error"]) <= 0.01
    assert r["holds"], r["fails"]


@pytest.mark.parametrize("mass, height, offset", [(20.0, 0.8, 0.05), (20.0, 0.8, -0.05)])
def test_at_the_high_corner_the_imu_reads_the_cg_s_specific_force_plus_the_turn_s_height_term(
        runs, mass, height, offset) -> None:
    """The IMU (0.40 m above the roll axis, on the body's axis) and the loaded cg (0.61 m up, y_c = 0.026 m aside)
    are on one rigid body in a steady turn: their lateral specific forces differ by
    omega^2 (-(h_cg - l) sin(phi) cos(phi) + y_c cos(phi)^2) (0.11 +- 0.06 m/s^2 here), so the IMU's |a_y| <= 0.05
    and 'roll within 0.01 rad of the cg's balance' cannot both hold; the loop holds the second."""
    import math

    r = runs("turn-1", NEW, mass, height, offset)
    phi, w = r["steady_roll"], r["steady_omega"]
    y_c = mass * offset / (r["Mh"] / r["cg_height"])
    expected = w * w * (-(r["cg_height"] - 0.40) * math.sin(phi) * math.cos(phi) + y_c * math.cos(phi) ** 2)
    assert abs(expected) > 0.05
    assert r["steady_a_y_true"] - r["steady_a_y_cg_true"] == pytest.approx(expected, rel=0.15)
    assert abs(r["steady_a_y_true"] - r["steady_a_y_cg_true"]) > 0.05  # why the bound is judged at the cg


@pytest.mark.parametrize("mass, height", [(0.0, 0.3), (10.0, 0.55), (20.0, 0.3), (20.0, 0.8)])
def test_bump_corners_hold_with_the_actuator_limit(runs, mass, height) -> None:
    """The paper's bump: with 10 kg or more the command reaches the 35 N m limit; the roll-angle fallback
    holds the posture instead of the loop (no fall, not on the stop, steady bounds met)."""
    r = runs("bump", NEW, mass, height, 0.0)
    assert r["holds"], r["fails"]
    assert r["max_abs_tau_roll"] <= 35.0 + 1e-9


@pytest.mark.parametrize("mass, height, offset", [
    pytest.param(20.0, 0.3, 0.05, id="20kg-0.3m-left"),
    pytest.param(20.0, 0.8, -0.05, id="20kg-0.8m-right"),
    pytest.param(20.0, 0.3, -0.05, id="20kg-0.3m-right"),
    pytest.param(20.0, 0.8, 0.05, id="20kg-0.8m-left"),
])
def test_bump_corners_with_an_offset(runs, mass, height, offset) -> None:
    """With 20 kg 0.05 m aside the offset alone takes M g y_c = 9.8 N m of the 35: the fallback holds the
    straight-ground balance (the upright), not the lean the loop had, so the rest is there for the drop."""
    r = runs("bump", NEW, mass, height, offset)
    assert r["holds"], r["fails"]
    assert r["max_abs_tau_roll"] <= 35.0 + 1e-9


def test_the_high_offset_bump_corner_stays_inside_the_actuator_s_static_capture_angle(runs) -> None:
    """20 kg at 0.8 m, offset +0.05 m: beyond the roll phi* at which gravity's torque on the loaded upper body,
    M h g sin(phi*) + m g y (the offset's), reaches the 35 N m limit, no torque can bring the body back (the
    first two versions fell there at 4.1 s). The run must stay well inside it."""
    import math

    mass, offset = 20.0, 0.05
    r = runs("bump", NEW, mass, 0.8, offset)
    phi_star = math.asin((35.0 - mass * 9.81 * offset) / (r["Mh"] * 9.81))
    assert 0.09 < phi_star < 0.13  # 0.11 rad: what makes this the hardest corner
    assert r["status"] == "ok"
    assert r["max_abs_roll"] <= 0.5 * phi_star


def test_the_paper_loop_as_printed_fails_with_heavy_baggage_on_the_bump(runs) -> None:
    r = runs("bump", "lateral-accel", 10.0, 0.55, 0.0)
    assert not r["holds"] and r["status"] == "fell"


@pytest.mark.parametrize("mass, height, offset", [(10.0, 0.55, 0.0), (20.0, 0.3, 0.05), (20.0, 0.8, 0.05)])
def test_estimator_finds_the_loaded_J(runs, mass, height, offset) -> None:
    r = runs("turn-1", NEW, mass, height, offset)
    assert r["J_hat"] == pytest.approx(r["J"], rel=0.08)


def test_estimator_accuracy_unloaded(runs) -> None:
    """Unloaded the joint's Coulomb friction (0.3 N m against a 0.6 N m dither) biases J_hat high (measured +11 %)."""
    r = runs("turn-1", NEW, 0.0, 0.3, 0.0)
    assert r["J"] < r["J_hat"] <= 1.15 * r["J"]


def test_the_paper_loop_as_printed_fails_with_15kg_in_turn_1(runs) -> None:
    r = runs("turn-1", "lateral-accel", 15.0, 0.55, 0.0)
    assert not r["holds"]
    assert abs(r["steady_roll_error"]) > 0.05 or r["status"] != "ok"


def test_the_new_loop_holds_15kg_in_turn_1(runs) -> None:
    assert runs("turn-1", NEW, 15.0, 0.55, 0.0)["holds"]


@pytest.fixture(scope="module")
def load_unload(run_scenario):
    return run_scenario("flat-turn-load", **CONFIGURATIONS[NEW])


@pytest.mark.parametrize("t_event, what", [(9.0, "load"), (13.0, "unload")])
def test_load_and_unload_in_turn_1(load_unload, t_event, what) -> None:
    from pr_sim.experiment.payload_metrics import balance_error

    run = load_unload
    assert run.metrics["status"] == "ok" and not run.metrics["unstable"]
    tr = run.trace
    t = tr["t"]
    e = np.abs(balance_error({"roll": tr["roll"], "roll_balance": tr["roll_balance"]}, 1e-3))
    w = (t >= t_event) & (t < t_event + 3.0)
    assert e[w].max() <= 0.05, what
    outside = t[w][e[w] > 0.01]
    recovery = 0.0 if not len(outside) else float(outside[-1] - t_event)
    assert recovery <= 1.5, (what, recovery)
    assert failures(run.metrics) == []


def test_a_load_in_a_steady_turn_is_seen_by_the_estimator_within_2_s(load_unload) -> None:
    tr = load_unload.trace
    t, jh = tr["t"], tr["J_hat"]
    before = jh[(t > 8.0) & (t < 9.0)].mean()
    loaded = before + 10.0 * 0.6 ** 2 + 10.0 / 12 * (0.25 ** 2 + 0.25 ** 2)  # + the 10 kg box's J
    assert jh[(t > 11.0) & (t < 13.0)].mean() == pytest.approx(loaded, rel=0.1)
    assert jh[(t > 15.0) & (t < 17.0)].mean() == pytest.approx(before, rel=0.1)  # and the unload


NOT_YET: dict[str, str] = {}


@pytest.mark.slow
@pytest.mark.parametrize("offsets", [(0.0,), (-0.05, 0.05)], ids=["offset-0", "offsets-0.05"])
@pytest.mark.parametrize("manoeuvre", [pytest.param(m, marks=pytest.mark.xfail(strict=True, reason=NOT_YET[m]))
                                       if m in NOT_YET else m for m in MANOEUVRES])
def test_full_envelope(manoeuvre, offsets) -> None:
    """Every manoeuvre x 0-20 kg x 0.3-0.8 m (x offset +-0.05 m): the numbers are in docs/baggage.md."""
    from pr_sim.experiment.envelope import sweep

    rows = sweep([manoeuvre], [NEW], jobs=2, offsets=offsets)
    bad = [(r["mass"], r["height"], r["fails"] or r["status"]) for r in rows if not r["holds"]]
    assert not bad, bad
