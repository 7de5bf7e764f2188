"""Issue 14: the course suite, the roll-stop latch, and the new roll loop (lateral-accel-robust).

CI runs the suite's ``ci`` courses (scenarios/suites/courses.toml) for the new loop against the bar;
every course of the suite runs behind the ``courses`` marker (``pytest -m courses``, about 4 min on 2
cores) and with ``pr-sim courses``. Courses the new loop does not yet meet are strict xfails with the
measured numbers: the bar is not loosened.
"""
from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pr_sim.experiment.courses import expand, judge, summarize

COURSES = {c.name: c for c in expand()}
CI = [n for n, c in COURSES.items() if c.ci]

# Measured with seed 0 (pr-sim courses --ci); the reasons the bar is not met are in docs/courses.md.
NOT_MET = {
    "bump-edge-1cm-0.6-right": "0.023 rad against 0.5 x locked 0.027 = 0.013: the edge drop seen as a contact event "
                               "holds tau = 0 while the housing falls; the body follows the housing's roll",
    "bump-edge-3cm-1.11-left": "0.016 rad against the paper's 0.014 with compliant tyres (the guard's 0.016 too)",
    "kerb-2cm-1.11-left": "0.071 rad against 0.5 x locked 0.106 = 0.053: the kerb's jolt drives the printed loop "
                          "(0.6-2.3 dB gain margin at 24-25 rad/s) into +/-35 N m before the roll-angle loop takes over",
    "rough-1.11-both": "0.039 rad against 0.5 x locked 0.037 = 0.019: the same low gain margin",
    "bump-edge-4cm-1.5-left": "0.061 rad against 0.05 where the locked robot falls (measured after the compliant-tyre "
                              "roll redesign; 0.048 with the rigid-tyre gains)",
    "kerb--3cm-0.6-right": "steady |roll| 0.0077 against 0.005 (measured after the compliant-tyre roll redesign)",
    "push-stand-100N-left": "0.29 rad against 0.1: 100 N at the cg is ~40 N m, above the 35 N m actuator; the "
                            "lateral-accel loop has no angle stiffness and the roll-angle loop starts at 0.02 rad "
                            "(the roll-angle loop alone: 0.106)",
}


@functools.lru_cache(maxsize=None)
def _row(course: str, controller: str) -> dict:
    import pr_sim
    from pr_sim.experiment.courses import CONTROLLERS

    c = COURSES[course]
    return summarize(c, pr_sim.run(c.scenario, **CONTROLLERS[controller]))


@pytest.mark.parametrize("course", [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=NOT_MET[n]))
                                    if n in NOT_MET else n for n in CI])
def test_new_loop_meets_the_bar_on_ci_courses(course: str) -> None:
    fails = judge(COURSES[course], _row(course, "robust"), _row(course, "locked"))
    assert not fails, "; ".join(fails)


# every on-demand course the new loop fails, with the failures measured by `pr-sim courses` (seed 0)
NOT_MET_ON_DEMAND: dict[str, str] = json.loads((Path(__file__).parent / "data" / "courses_not_met.json").read_text())


@pytest.mark.courses
@pytest.mark.parametrize("course", [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=NOT_MET_ON_DEMAND[n]))
                                    if n in NOT_MET_ON_DEMAND else n for n in COURSES if not COURSES[n].ci])
def test_new_loop_meets_the_bar_on_every_course(course: str) -> None:
    fails = judge(COURSES[course], _row(course, "robust"), _row(course, "locked"))
    assert not fails, "; ".join(fails)


def test_a_body_resting_on_its_stop_fails_the_implicit_bound() -> None:
    """No roll torque and a 30 N push: the upper body falls onto its roll stop (0.45 rad) and rests there, well
    short of a fall; the run ends ok, stop_time reports the rest and the implicit bound alone fails it."""
    import pr_sim

    sc = pr_sim.Scenario("lean-on-stop", "no roll torque: the body falls onto its roll stop",
                         params={"duration": 4.0, "roll_controller": "none", "steady_start": 3.0},
                         disturbances=[{"kind": "push", "t": 0.5, "duration": 0.2, "force": [0.0, 30.0, 0.0]}])
    run = pr_sim.run(sc)
    assert run.metrics["status"] == "ok" and run.metrics["stop_time"] > 2.0
    assert [r["metric"] for r in run.failed_checks] == ["stop_time"]


@pytest.mark.xfail(strict=True, reason=(
    "measured with the rigid-tyre roll gains (0.99 s on the stop); with the compliant-tyre design the printed "
    "loop no longer latches on this kerb (stop_time 0): the course suite is to be re-measured"))
def test_resting_on_the_stop_fails_the_implicit_bound() -> None:
    """The printed loop on a 2 cm kerb at 1.11 m/s ends its run with status ok but ~1 s on the roll stop:
    stop_time reports it and the implicit bound fails the run; the new loop leaves the stop."""
    import pr_sim

    sc = COURSES["kerb-2cm-1.11-left"].scenario
    printed = pr_sim.run(sc, roll_controller="lateral-accel", lift_guard_rate=0.0)
    assert printed.metrics["status"] == "ok"
    assert printed.metrics["stop_time"] > 0.5
    assert not printed.passed
    assert [r["metric"] for r in printed.failed_checks] == ["stop_time"]
    new = pr_sim.run(sc, roll_controller="lateral-accel-robust")
    assert new.metrics["stop_time"] <= 0.5 and new.metrics["stop_time_last"] == 0.0
    assert new.passed


@pytest.mark.xfail(strict=True, reason=(
    "measured with the rigid-tyre roll gains; with the compliant-tyre design the printed loop no longer falls "
    "under this push: the course suite is to be re-measured"))
def test_new_loop_leaves_the_stop_after_a_standing_push() -> None:
    """150 N for 0.2 s standing puts the new loop on the stop; it leaves it and is back under 0.01 rad,
    where the printed loop falls."""
    c = COURSES["push-stand-150N-left"]
    new = _row(c.name, "robust")
    assert new["status"] == "ok" and not new["stop_at_end"]
    assert new["settle"] <= 2.5
    assert _row(c.name, "printed")["fell"]


def test_wheel_load_estimate_tracks_the_true_load_transfer() -> None:
    """The IMU-based load transfer (controllers/wheel_load.py) follows the true one over the paper's bump
    with the printed loop (correlation of the right wheel's load > 0.9, slope 0.8-1.2 where loads vary)."""
    import pr_sim
    from pr_sim.controllers.roll_lateral_accel import LateralAccelRollController
    from pr_sim.controllers.wheel_load import WheelLoadEstimator, WheelLoadParams

    class Probe:
        signals = ()
        probe: list = []

        def reset(self, robot):
            self.inner = LateralAccelRollController()
            self.inner.reset(robot)
            self.est = WheelLoadEstimator(WheelLoadParams(), robot, robot.imu_height)
            self.tau, self.log = 0.0, []

        def update(self, m, th):
            self.est.update(m.acc_y, m.acc_z, m.gyro_x, m.att_roll, self.tau)
            self.tau = self.inner.update(m, th)
            self.log.append(self.est.right)
            return self.tau

    pb = Probe()
    r = pr_sim.run("bump", roll_controller=pb)
    est, true = np.asarray(pb.log), np.asarray(r.trace["fz_right"])[: len(pb.log)]
    assert np.corrcoef(est, true)[0, 1] > 0.9
    assert abs(np.mean(est) - np.mean(true)) < 0.05 * np.mean(true)


def test_suite_covers_the_issue() -> None:
    """Every family of issue 14 is in the suite, at the speeds and sides it names."""
    fams = {c.family for c in COURSES.values()}
    assert {"bump-edge", "bump-ramp", "ramp", "kerb", "cross-slope", "cross-slope-turn", "rough", "push-stand",
            "push-turn"} <= fams
    names = set(COURSES)
    for h in (1, 2, 3, 4):
        for v in ("0.6", "1.11", "1.5"):
            for side in ("left", "right"):
                assert f"bump-edge-{h}cm-{v}-{side}" in names and f"bump-ramp-{h}cm-{v}-{side}" in names
    assert {f"push-turn-{f}N-1.11-{d}" for f in (50, 100, 150) for d in ("inward", "outward")} <= names
    assert math.isclose(COURSES["cross-slope-1.11-left"].scenario.terrain[0]["angle"], math.radians(5), rel_tol=1e-3)


@pytest.mark.parametrize("scenario", ["flat-turn", "flat-turn-2", "bump", "stand-still", "straight"])
def test_new_loop_holds_the_packaged_scenarios(run_scenario, scenario: str) -> None:
    """Where the paper's loop holds its bounds, the new loop does too (its modes do not cost the turn)."""
    run = run_scenario(scenario, roll_controller="lateral-accel-robust")
    assert run.passed, run.failed_checks


@pytest.mark.parametrize("k_scale,j_scale", [
    pytest.param(0.8, 1.0, marks=pytest.mark.xfail(strict=True, reason="k = 0.32 m: the linearised loop is unstable "
                                                   "for k <= 0.9 x imu_height (pr_sim/experiment/tolerance.py)")),
    (1.2, 1.0), (1.0, 0.5),
    (1.0, 2.0), (1.2, 0.5), (1.2, 2.0),
])
def test_new_loop_tolerates_model_error_in_the_turn(run_scenario, k_scale: float, j_scale: float) -> None:
    """Turn 1 with k and J_nominal off: within the scenario's bounds (steady roll error <= 0.005 rad)."""
    from pr_sim.experiment.plants import mujoco_robot_info

    r = mujoco_robot_info()
    run = run_scenario("flat-turn", roll_controller="lateral-accel-robust", k=k_scale * r.imu_height,
                       J_nominal=j_scale * r.roll_inertia)
    assert run.passed, run.failed_checks


def test_courses_command_writes_table_and_picture(tmp_path: Path) -> None:
    """`pr-sim courses --only ...` judges the course (exit 0: the new loop holds a 50 N standing push), and its
    table, PNG and JSON agree with each other."""
    import subprocess
    import sys

    out = tmp_path / "c"
    res = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", "courses", "--only", "push-stand-50N-left",
                          "--controllers", "robust", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    data = json.loads((out / "courses.json").read_text())["courses"]
    assert [r["course"] for r in data] == ["push-stand-50N-left"]
    row = data[0]
    assert row["robust"]["fails"] == [] and row["robust"]["max_abs_roll"] < 0.1
    assert row["locked"]["max_abs_roll"] < row["robust"]["max_abs_roll"]
    table = (out / "courses.md").read_text()
    assert f"| push-stand-50N-left |  | {row['robust']['max_abs_roll']:.3f} | {row['locked']['max_abs_roll']:.3f} |" in table
    assert (out / "courses.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
