"""The speed plan in and out of tight corners (round 4 of the follow envelope; docs/follow-envelope.md, "Round 4").

Two falls of round 3's follower, and one of a half-way fix, on envelope paths replayed here as scenarios:

* **into the corner**: the corner cap lowered the speed demand, but the demand kept the person's acceleration as its
  rate, so the plan's preview went on accelerating past the cap, C_WIP leaned forward for it (0.15 rad for 0.8 s)
  and the robot ran to 1.9 m/s with the plan at 1.0, into the person's tight corner (run-00758: 6 cm from the
  person, then on its back; run-00767). With ``corner_holds_rate`` the capped demand carries no rate.
* **out of it**: rolling out of a tight turn pushes the robot back (docs/follow.md, "C_WIP in tight turns"); with
  the plan accelerating away at 1.5 m/s^2, C_WIP fell 0.6-0.9 m/s behind it and leaned 0.3 rad to catch up, and
  the housing met the ground (run-00472, with ``corner_holds_rate`` alone). With ``plan_lead_max`` the plan runs at
  most 0.4 m/s ahead of the measured speed.

The issue's bounds are asserted where round 4 meets them; where it does not yet (the support margin in the first two
paths), a strict xfail keeps the bound with the measured value.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import pr_sim
from pr_sim.controllers.follower import ROUND3_PLAN, FollowerBlock, planned_params

INTO_A_TIGHT_CORNER_FROM_A_STOP = """description = "Envelope path: 1.06 m/s, a stop inside a tight corner, the robot sets off into it (follow-envelope run-00758)"
[params]
duration = 23.6
follower = "leg-tracker-plan"
wip_feedforward = true
wip_coriolis = true
preview = true
steady_start = 23.6
transient_start = 0.5
transient_end = 23.6
[person]
start = [1.0, 0.0]
waypoints = [[4.18158986362741, 0.0], [4.915400089060317, 1.1181215048250863], [5.649210314493224, 2.2362430096501726], [3.384857052624556, 5.912707082336292], [3.242151208954189, 4.82034004657058], [3.099445365283822, 3.727973010804869]]
speed = 1.0576080661510425
corner_radius = 0.8410909534617999
pauses = [{ at = 1, duration = 2.3971156135332343 }, { at = 4, duration = 1.7798005104634058 }]
"""
INTO_A_TIGHT_CORNER_FROM_A_STOP_SEED = 1086856261

FAST_INTO_TIGHT_CORNERS = """description = "Envelope path: 1.42 m/s, arcs down to 0.18 m and a stop (follow-envelope run-00767)"
[params]
duration = 21.3
follower = "leg-tracker-plan"
wip_feedforward = true
wip_coriolis = true
preview = true
steady_start = 21.3
transient_start = 0.5
transient_end = 21.3
[person]
start = [1.0, 0.0]
waypoints = [[4.1448132257168755, 0.0], [3.2929904345125007, 4.794759878546088], [4.820857405525368, 8.554129119547348], [5.097684815010673, 7.518700481793802], [5.3745122244959775, 6.4832718440402575]]
speed = 1.4216544438520218
corner_radius = 0.22378256460214827
pauses = [{ at = 3, duration = 2.420246591645828 }]
"""
FAST_INTO_TIGHT_CORNERS_SEED = 1184650315

OUT_OF_A_TIGHT_CORNER_FAST = """description = "Envelope path: 1.73 m/s, two tight corners 0.86 m apart, then a long leg (follow-envelope run-00472)"
[params]
duration = 13.7
follower = "leg-tracker-plan"
wip_feedforward = true
wip_coriolis = true
preview = true
steady_start = 13.7
transient_start = 0.5
transient_end = 13.7
[person]
start = [1.0, 0.0]
waypoints = [[3.0575023042531453, 0.0], [3.0575023042531453, 0.8601096481636269], [-1.6634989985275062, 0.8601096481636274], [1.0168147270231778, 4.36068539718213]]
speed = 1.730796961251652
corner_radius = 0.7878805445835118
"""
OUT_OF_A_TIGHT_CORNER_FAST_SEED = 1512428962



def _run(tmp_path: Path, text: str, seed: int, **over: object) -> pr_sim.Run:
    f = tmp_path / "path.toml"
    f.write_text(text)
    return pr_sim.run(str(f), seed=seed, follower=FollowerBlock(replace(planned_params(), **over)))


def _overshoot_in_turns(run: pr_sim.Run) -> float:
    """Largest speed over the follower's v_ref while |omega| > 1.5 rad/s [m/s] (ground truth)."""
    v, ref, w = (np.asarray(run.trace[k]) for k in ("v", "follow_v_ref", "omega"))
    turning = np.abs(w) > 1.5
    return float((v - ref)[turning].max())


@pytest.mark.parametrize("path", ["INTO_A_TIGHT_CORNER_FROM_A_STOP", "FAST_INTO_TIGHT_CORNERS"])
def test_the_plan_does_not_accelerate_past_the_corner_cap(path: str, tmp_path: Path) -> None:
    """Round 4: no fall, never closer than 0.5 m to the person, never lost for 1 s, and the robot's speed over its
    plan in the turns at least 0.15 m/s lower than round 3's (measured: 0.61 against 0.99 m/s, 0.71 against 0.90),
    where round 3's follower falls (run-00758 after coming within 6 cm of the person, run-00767 within 0.34 m)."""
    text, seed = globals()[path], globals()[f"{path}_SEED"]
    r4 = _run(tmp_path, text, seed)
    m = r4.metrics
    assert m["status"] == "ok" and not m["unstable"], m["reason"]
    assert m["min_person_distance"] >= 0.5 and m["person_lost_time"] <= 1.0
    r3 = _run(tmp_path, text, seed, **ROUND3_PLAN)
    assert r3.metrics["status"] == "fell", r3.metrics["status"]
    assert _overshoot_in_turns(r4) <= _overshoot_in_turns(r3) - 0.15


@pytest.mark.xfail(strict=True, reason="round 4 keeps these tight-corner paths upright but not the margin: "
                   "min_support_margin 0.454 (run-00758) and 0.409 (run-00767), as the robot, still 0.6-0.7 m/s over "
                   "its plan, turns at up to 2.9 rad/s (docs/follow-envelope.md, 'Round 4')")
@pytest.mark.parametrize("path", ["INTO_A_TIGHT_CORNER_FROM_A_STOP", "FAST_INTO_TIGHT_CORNERS"])
def test_tight_corners_keep_the_support_margin(path: str, tmp_path: Path) -> None:
    m = _run(tmp_path, globals()[path], globals()[f"{path}_SEED"]).metrics
    assert m["status"] == "ok" and m["min_support_margin"] >= 0.5


def test_catching_up_out_of_a_tight_corner_keeps_the_housing_off_the_ground(tmp_path: Path) -> None:
    """Round 4 on run-00472's path: no fall, support margin >= 0.5, never closer than 0.5 m, the body's forward lean
    under 0.3 rad (where the housing meets the ground; measured 0.26); with ``corner_holds_rate`` but the plan free
    to run ahead of the robot (``plan_lead_max`` 0) the robot falls leaving the second corner."""
    r4 = _run(tmp_path, OUT_OF_A_TIGHT_CORNER_FAST, OUT_OF_A_TIGHT_CORNER_FAST_SEED)
    m = r4.metrics
    assert m["status"] == "ok" and not m["unstable"], m["reason"]
    assert m["min_support_margin"] >= 0.5 and m["min_person_distance"] >= 0.5 and m["person_lost_time"] <= 1.0
    assert float(np.max(np.asarray(r4.trace["pitch"]))) < 0.3
    free = _run(tmp_path, OUT_OF_A_TIGHT_CORNER_FAST, OUT_OF_A_TIGHT_CORNER_FAST_SEED, plan_lead_max=0.0)
    assert free.metrics["status"] == "fell", free.metrics["status"]
