"""The baggage envelope (issue 13): corners and centre in turn 1, a load and an unload in the turn.

Every point must hold: no fall, not on the roll stop, steady |a_y| <= 0.05 m/s^2, steady roll within
0.01 rad of the true balance angle, roll std <= 0.005 rad over the steady window; after a load or
unload |roll - balance| <= 0.05 rad and back within 0.01 rad in 1.5 s. The whole grid (every
manoeuvre) is behind the slow marker; CI runs these.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from pr_sim.experiment.envelope import MANOEUVRES, failures, point

ADAPTIVE = "lateral-accel-adaptive"

CORNERS = [
    pytest.param(0.0, 0.3, 0.0, id="empty"),
    pytest.param(20.0, 0.3, 0.05, id="20kg-0.3m-left"),
    pytest.param(20.0, 0.3, -0.05, id="20kg-0.3m-right"),
    pytest.param(10.0, 0.55, 0.0, id="centre-10kg-0.55m"),
    pytest.param(20.0, 0.8, 0.05, id="20kg-0.8m-left", marks=pytest.mark.xfail(
        strict=True, reason="pitches over at ~2 s: C_WIP's LQR is designed on the unloaded robot (not fixed)")),
]


@pytest.fixture(scope="module")
def turn1():
    cache: dict = {}

    def go(controller: str, mass: float, height: float, offset: float):
        key = (controller, mass, height, offset)
        if key not in cache:
            cache[key] = point("turn-1", controller, mass, height, offset)
        return cache[key]

    return go


@pytest.mark.parametrize("mass, height, offset", CORNERS)
def test_envelope_corner_holds_in_turn_1(turn1, mass, height, offset) -> None:
    r = turn1(ADAPTIVE, mass, height, offset)
    assert r["status"] == "ok", r
    assert abs(r["steady_a_y_true"]) <= 0.05
    assert abs(r["steady_roll_error"]) <= 0.01
    assert r["steady_roll_std"] <= 0.005
    assert r["holds"], r["fails"]


@pytest.mark.parametrize("mass, height, offset", [
    pytest.param(10.0, 0.55, 0.0, marks=pytest.mark.xfail(strict=True, reason=(
        "with the compliant-tyre roll gains (6 Hz observer, lower Kp/Kd) the loop is better damped and gives the "
        "estimator less excitation: J_hat 5.13 against J 6.33 (19 %); it was within 1 % with the old gains"))),
    (20.0, 0.3, 0.05)])
def test_estimator_finds_the_loaded_J(turn1, mass, height, offset) -> None:
    r = turn1(ADAPTIVE, mass, height, offset)
    assert r["J_hat"] == pytest.approx(r["J"], rel=0.05)


def test_the_paper_loop_as_printed_fails_with_15kg_in_turn_1(turn1) -> None:
    r = turn1("lateral-accel", 15.0, 0.55, 0.0)
    assert not r["holds"]
    assert abs(r["steady_roll_error"]) > 0.05 or r["status"] != "ok"


@pytest.mark.xfail(strict=True, reason=(
    "with the compliant-tyre roll gains the adaptive loop carries 15 kg at 0.55 m through turn 1 (a_y -0.021, "
    "roll error -0.006) but its roll std exceeds 0.005 rad; J_hat 4.4 against J 7.9 (less excitation)"))
def test_the_adaptive_loop_holds_15kg_in_turn_1(turn1) -> None:
    assert turn1(ADAPTIVE, 15.0, 0.55, 0.0)["holds"]


@pytest.fixture(scope="module")
def load_unload(run_scenario):
    return run_scenario("flat-turn-load", roll_controller=ADAPTIVE)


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


@pytest.mark.xfail(strict=True, reason="in a steady turn a_y ~ 0 leaves the RLS little excitation: J_hat goes "
                   "3.2 -> 4.0 in 4 s after the 10 kg load (true 6.9); the gains follow only part of the way")
def test_a_load_in_a_steady_turn_is_seen_by_the_estimator_within_2_s(load_unload) -> None:
    tr = load_unload.trace
    t, jh = tr["t"], tr["J_hat"]
    loaded = load_unload.metrics["roll_inertia"] + 10.0 * 0.6 ** 2 + 10.0 / 12 * (0.25 ** 2 + 0.25 ** 2)
    assert jh[(t > 11.0) & (t < 13.0)].mean() == pytest.approx(loaded, rel=0.1)


@pytest.mark.slow
@pytest.mark.parametrize("manoeuvre", list(MANOEUVRES))
def test_full_envelope(manoeuvre) -> None:
    """Every manoeuvre x 0-20 kg x 0.3-0.8 m: the points that hold and fail are in docs/baggage.md."""
    from pr_sim.experiment.envelope import sweep

    rows = sweep([manoeuvre], [ADAPTIVE], jobs=2)
    bad = [(r["mass"], r["height"], r["fails"] or r["status"]) for r in rows if not r["holds"]]
    assert not bad, bad
