"""The follow envelope (issue 15): studies that vary the walking person, and the envelope's bounds.

A study varies the person with ``person.speed`` / ``person.corner_radius`` axes and a seeded
``[person_path]`` generator (docs/study.md, docs/follow-envelope.md). Bad input is refused with one
line and exit 2 before anything runs. The slow end of the envelope holds the issue's bounds (a small
study, run here); the whole envelope (studies/follow-envelope.toml) does not yet: an on-demand test,
``xfail(strict=True)`` with the measured numbers, which flags the day it passes.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from pr_sim.cli.main import main
from pr_sim.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "studies" / "follow-envelope.toml"
ISSUE_BOUNDS = """
[bounds]
follow_error_rms = { max = 0.15 }
min_person_distance = { min = 0.5 }
person_lost_time = { max = 1.0 }
min_support_margin = { min = 0.5 }
unstable = { equals = false }
"""
HEAD = "scenario = 'follow-u-turn'\nsamples = 2\n"


# --------------------------------------------------------------------------
# Refusals: one line, exit 2, nothing written
# --------------------------------------------------------------------------

BAD = [
    (HEAD + "[random]\n'person.sped' = 'uniform(0.5, 1.0)'\n", "unknown person key 'person.sped'"),
    (HEAD + "[grid]\n'person.speed' = [2.5]\n[person_path]\n", "person speed must be a number in [0.5, 1.8]"),
    (HEAD + "[person_path]\ncorners = [3, 1]\n", "corners must be two integers [min, max]"),
    (HEAD + "[person_path]\ncorners = [1.5, 2]\n", "corners must be two integers [min, max]"),
    (HEAD + "[person_path]\nturn_deg = [20, 175]\n",
     "turn_deg must be two numbers [min, max] with 0 <= min <= max <= 170"),
    (HEAD + "[person_path]\nu_turn = 1.5\n", "u_turn must be a number in [0, 1]"),
    (HEAD + "[person_path]\nturns = [1, 2]\n", "unknown key 'turns'"),
    (HEAD + "[params]\nduration = 10.0\n[person_path]\n", "duration: set by [person_path]"),
    (HEAD + "[person_path]\ncorners = [6, 6]\nleg = [2.0, 2.5]\nclearance = 15.0\n", "no path in 1000 draws"),
    (HEAD + "[random]\n'person_path.corners' = 'randint(1, 3)'\n", "a column of the generated path"),
    ("scenario = 'stand-still'\nsamples = 2\n[person_path]\n", "has no [person] table"),
    (HEAD + "[person_path]\n[bounds]\nfollow_eror_rms = { max = 0.15 }\n", "bound on unknown metric 'follow_eror_rms'"),
    (HEAD + "[person_path]\n[report]\nbands = { 'person.speed' = [0.5, 1.0] }\n", "'person.speed' is not an axis"),
    (HEAD + "[random]\n'person.speed' = 'uniform(0.5, 1.8)'\n[report]\nbands = { 'person.speed' = [1.0, 0.5] }\n",
     "needs increasing band edges"),
]


@pytest.mark.parametrize("text, message", BAD, ids=[m for _, m in BAD])
def test_bad_person_study_exit_2_one_line_nothing_written(tmp_path: Path, capsys, text: str, message: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    assert main(["study", str(f), "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("pr-sim: error:")]
    assert len(errors) == 1 and message in errors[0], err
    assert not any(line.startswith("Traceback") for line in err)
    assert not out.exists()


def test_bad_person_path_as_a_command_is_one_line(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(HEAD + "[person_path]\nleg = [3.0]\n")
    p = subprocess.run([sys.executable, "-m", "pr_sim", "study", str(f), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("pr-sim: error: study file"), p.stderr
    assert "[person_path] leg must be two numbers [min, max]" in p.stderr
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------
# The generator: seeded, the path it says, a valid [person] table
# --------------------------------------------------------------------------

def _runs(text: str):
    from pr_sim.experiment.scenario import load as load_scenario
    from pr_sim.experiment.study import plan
    from pr_sim.experiment.study.spec import from_mapping
    import tomllib

    study = from_mapping(tomllib.loads(text))
    return study, plan.build(study, load_scenario(study.scenario).person)


GEN = HEAD.replace("samples = 2", "samples = 40") + """
[random]
"person.speed" = "uniform(0.5, 1.8)"
"person.corner_radius" = "uniform(0.2, 1.0)"
[person_path]
corners = [1, 4]
leg = [2.0, 6.0]
turn_deg = [20.0, 150.0]
u_turn = 0.3
u_turn_width = [0.8, 1.6]
pause = 0.25
pause_duration = [1.0, 3.0]
clearance = 2.0
settle = 4.0
"""


def _turns(wps: list[list[float]], start: list[float]) -> list[float]:
    """Signed turn [deg] at each waypoint but the last (0 at a pause's mid-leg point)."""
    pts = [start] + wps
    out = []
    for a, b, c in zip(pts, pts[1:], pts[2:]):
        h0 = math.atan2(b[1] - a[1], b[0] - a[0])
        h1 = math.atan2(c[1] - b[1], c[0] - b[0])
        out.append(math.degrees(math.remainder(h1 - h0, 2 * math.pi)))
    return out


def test_generated_paths_are_seeded_and_are_what_their_columns_say() -> None:
    from pr_sim.experiment.study.person_path import PATH_COLUMNS
    from pr_sim.sim.person import build_path, validate

    study, runs = _runs(GEN)
    again = _runs(GEN)[1]
    assert [r.person for r in runs] == [r.person for r in again]  # same study seed: the same paths
    other = _runs(GEN.replace("samples = 40", "samples = 40\nstudy_seed = 1"))[1]
    assert [r.person for r in runs] != [r.person for r in other]
    more = _runs(GEN.replace("samples = 40", "samples = 41"))[1]
    assert [r.person for r in more[:40]] == [r.person for r in runs]  # more samples leave the earlier paths
    assert study.axes[-len(PATH_COLUMNS):] == list(PATH_COLUMNS)
    seen_u, seen_pause, seen_sharp = False, False, False
    for r in runs:
        p, v = r.person, r.values
        assert p["start"] == [1.0, 0.0] and p["speed"] == v["person.speed"]
        path = build_path(validate(p, "test"))
        assert v["person_path.length_m"] == pytest.approx(float(path.s[-1]))
        pause_total = sum(q["duration"] for q in p["pauses"])
        assert v["person_path.walk_time_s"] > path.s[-1] / v["person.speed"] + pause_total
        assert r.overrides["duration"] == r.overrides["steady_start"] == r.overrides["transient_end"]
        assert v["person_path.walk_time_s"] + 4.0 <= r.overrides["duration"] < v["person_path.walk_time_s"] + 4.1
        turns = _turns(p["waypoints"], p["start"])
        pauses = {q["at"] for q in p["pauses"]}
        assert len(pauses) == v["person_path.pauses"] and all(abs(turns[i]) < 1e-6 for i in pauses)
        corners = [abs(t) for i, t in enumerate(turns) if i not in pauses]
        assert all(20.0 - 1e-6 <= t <= 150.0 + 1e-6 for t in corners), corners
        if v["person_path.u_turn"]:
            assert len(corners) == v["person_path.corners"] + 2
            seen_u = True
        else:
            assert len(corners) == v["person_path.corners"]
            assert max(corners) == pytest.approx(v["person_path.max_turn_deg"])
        assert 0.0 < v["person_path.min_radius_m"] <= v["person.corner_radius"] + 1e-9
        seen_pause |= bool(pauses)
        seen_sharp |= v["person_path.max_turn_deg"] > 120.0
    assert seen_u and seen_pause and seen_sharp  # the draw covers the envelope's features


def test_u_turn_is_two_right_angles_the_same_way_its_width_apart() -> None:
    _, runs = _runs(GEN)
    u = [r for r in runs if r.values["person_path.u_turn"] and not r.person["pauses"]]
    assert u
    for r in u:
        pts = [r.person["start"]] + r.person["waypoints"]
        turns = _turns(r.person["waypoints"], r.person["start"])
        pairs = [i for i in range(len(turns) - 1)
                 if abs(abs(turns[i]) - 90) < 1e-6 and turns[i] == pytest.approx(turns[i + 1])]
        assert pairs, turns
        i = pairs[0]
        width = math.dist(pts[i + 1], pts[i + 2])
        assert 0.8 <= width <= 1.6


def test_study_json_plan_and_metrics_carry_the_path(tmp_path: Path) -> None:
    """The generated path is data: plan.json has each run's [person]; so does the run's metrics.json (replay)."""
    from pr_sim.experiment.study.execute import run_study
    from pr_sim.experiment.study.engines import LocalPool
    from pr_sim.experiment.study.spec import from_mapping
    import tomllib

    text = SLOW_END.replace("samples = 4", "samples = 1") + ISSUE_BOUNDS
    study = from_mapping(tomllib.loads(text))
    res = run_study(study, tmp_path / "o", engine=LocalPool(1), report=False)
    plan_doc = json.loads((tmp_path / "o" / "plan.json").read_text())
    rec = json.loads((tmp_path / "o" / res.runs[0].name / "metrics.json").read_text())
    assert plan_doc["runs"][0]["person"] == rec["person"] == res.runs[0].person
    assert rec["bounds"] == tomllib.loads(ISSUE_BOUNDS)["bounds"]  # the study's bounds, not the scenario's
    assert json.loads((tmp_path / "o" / "study.json").read_text())["study"]["person_path"]["settle"] == 3.0
    p = subprocess.run([sys.executable, "-m", "pr_sim", "replay", str(tmp_path / "o" / res.runs[0].name)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0 and "identical bit for bit" in p.stdout, p.stdout + p.stderr


def test_person_speed_alone_varies_the_scenarios_own_path() -> None:
    from pr_sim.experiment.scenario import load

    _, runs = _runs("scenario = 'follow-u-turn'\n[grid]\n'person.speed' = [0.6, 1.7]\n")
    base = load("follow-u-turn").person
    assert [r.person["speed"] for r in runs] == [0.6, 1.7]
    assert all(r.person["waypoints"] == base["waypoints"] for r in runs)
    assert all("duration" not in r.overrides for r in runs)  # the scenario's duration: no [person_path]
    assert [r.name for r in runs] == ["person.speed=0.6", "person.speed=1.7"]


def test_unquoted_dotted_keys_are_the_same_axes_as_quoted_ones() -> None:
    """TOML parses `person.speed = ...` unquoted as a nested table; the study reads it as the axis 'person.speed'."""
    quoted = _runs("scenario = 'follow-u-turn'\n[grid]\n'person.speed' = [0.6, 1.7]\n"
                   "[random]\n'person.corner_radius' = 'uniform(0.3, 0.6)'\n")[1]
    dotted = _runs("scenario = 'follow-u-turn'\n[grid]\nperson.speed = [0.6, 1.7]\n"
                   "[random]\nperson.corner_radius = 'uniform(0.3, 0.6)'\n")[1]
    assert [(r.name, r.person) for r in dotted] == [(r.name, r.person) for r in quoted]
    assert [r.person["speed"] for r in dotted] == [0.6, 1.7]


def test_study_without_person_is_unchanged() -> None:
    """A study that does not vary the person builds the same runs as before (no person table, same folders)."""
    from pr_sim.experiment.study import plan
    from pr_sim.experiment.study.spec import Study

    runs = plan.build(Study("flat-turn", {}, (("v_ref", (1.0, 1.67)),)))
    assert [r.person for r in runs] == [None, None] and [r.name for r in runs] == ["v_ref=1.0", "v_ref=1.67"]


# --------------------------------------------------------------------------
# The envelope's slow end holds the issue's bounds (a CI-size study)
# --------------------------------------------------------------------------

SLOW_END = """
description = "the follow envelope's slow end"
scenario = "follow-u-turn"
study_seed = 15
samples = 4

[random]
"person.speed" = "uniform(0.5, 0.7)"
"person.corner_radius" = "uniform(0.5, 1.0)"

[person_path]
corners = [1, 2]
leg = [2.0, 3.0]
turn_deg = [20.0, 90.0]
u_turn = 0.5
u_turn_width = [1.0, 1.6]
pause = 0.0
settle = 3.0
"""


def _summary(out: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(out / "summary.parquet").to_pylist()


def test_slow_end_of_the_envelope_holds_the_issue_bounds(tmp_path: Path) -> None:
    """4 random paths at 0.5-0.7 m/s (a U-turn among them): every bound of the issue holds on every one."""
    f = tmp_path / "slow-end.toml"
    f.write_text(SLOW_END + ISSUE_BOUNDS)
    out = tmp_path / "out"
    rc = main(["study", str(f), "--workers", "1", "--out", str(out)])
    rows = _summary(out)
    assert len(rows) == 4 and any(r["person_path.u_turn"] for r in rows)
    for r in rows:
        assert 0.5 <= r["person.speed"] <= 0.7 and r["status"] == "ok" and r["unstable"] is False, r
        assert r["follow_error_rms"] <= 0.15, r
        assert r["min_person_distance"] >= 0.5, r
        assert r["person_lost_time"] <= 1.0, r
        assert r["min_support_margin"] >= 0.5, r
        assert r["passed"], r
    assert rc == 0
    report = (out / "report.md").read_text()
    assert "**Pass rate: 4/4 = 100.0%**" in report


# --------------------------------------------------------------------------
# The whole envelope (on demand: -m slow; about 15 min on 2 workers)
# --------------------------------------------------------------------------

ENVELOPE_MEASURED = (
    "measured 2026-12-15, round 4 (studies/follow-envelope.toml, 1000 paths, study seed 15; docs/follow-envelope.md): "
    "789/1000 = 78.9 % pass (Wilson 95 %: 76.3-81.3 %; round 3: 80.9 % with 2 falls, round 2: 55.4 %, round 1: 42.5 %); "
    "by speed 0.5-0.9 m/s 99 %, 0.9-1.3 93 %, 1.3-1.8 53 %; failed follow_error_rms <= 0.15 in 198 (worst 0.54 m rms; "
    "182 of the 198 at 1.3-1.8 m/s; 176 runs fail on it alone), min_person_distance >= 0.5 in 4 (down to 0.24 m), "
    "min_support_margin >= 0.5 in 31, person lost > 1 s in none, no fall, one run on the roll stop (run-00552)")


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=ENVELOPE_MEASURED)
def test_every_path_of_the_envelope_holds_the_issue_bounds(tmp_path: Path) -> None:
    """studies/follow-envelope.toml (1000 random paths, 0.5-1.8 m/s): the issue asks every one to hold."""
    out = tmp_path / "envelope"
    rc = main(["study", str(STUDY), "--workers", "2", "--out", str(out)])
    rows = _summary(out)
    assert len(rows) == 1000 and all(r["status"] == "ok" for r in rows)
    failed = [r["run"] for r in rows if not r["passed"]]
    assert not failed, f"{len(failed)} of {len(rows)} paths fail a bound: {failed[:10]}"
    assert rc == 0
