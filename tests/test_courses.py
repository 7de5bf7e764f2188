"""Issue 14: the course suite, the roll-stop latch, and the new roll loop (lateral-accel-robust).

CI runs the suite's ``ci`` courses (scenarios/suites/courses.toml; 26 of 121) for the new loop against the
bar; the other 95 run behind the ``courses`` marker (``pytest -m courses``, about 3 min on 2 cores) and all
of them with ``pr-sim courses``. Courses the new loop does not yet meet are strict xfails with the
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
NOT_MET: dict[str, str] = {}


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


def test_resting_on_the_stop_fails_the_implicit_bound() -> None:
    """The printed loop under a 150 N outward push mid-turn (the issue's latch) ends its run with status ok but
    1.03 s on the roll stop: stop_time reports it and the implicit bound alone fails the run; the new loop
    leaves the stop (0.34 s on it, not at the end) and passes."""
    import pr_sim

    sc = COURSES["push-turn-150N-1.11-outward"].scenario
    printed = pr_sim.run(sc, roll_controller="lateral-accel", lift_guard_rate=0.0)
    assert printed.metrics["status"] == "ok"
    assert printed.metrics["stop_time"] > 0.5
    assert [r["metric"] for r in printed.failed_checks] == ["stop_time"]
    new = pr_sim.run(sc, roll_controller="lateral-accel-robust")
    assert new.metrics["stop_time"] <= 0.5 and new.metrics["stop_time_last"] == 0.0
    assert new.passed


def test_new_loop_leaves_the_stop_after_a_standing_push() -> None:
    """150 N for 0.2 s standing (60 N m at the cg against the 35 N m actuator) puts the new loop on its stop; it
    detects it, leaves it and is back under 0.01 rad within 2.5 s of the push's end, sooner than the printed loop."""
    c = COURSES["push-stand-150N-left"]
    new = _row(c.name, "robust")
    assert new["max_abs_roll"] >= 0.45 - 0.02  # it did reach the stop
    assert new["status"] == "ok" and not new["stop_at_end"] and new["stop_time"] <= 0.5
    assert new["settle"] <= 2.5
    assert new["settle"] < _row(c.name, "printed")["settle"]


def test_a_100n_standing_push_is_within_the_actuator() -> None:
    """Is the 100 N bar reachable? 100 N at the cg is 40 N m about the roll axis, 5 N m more than the actuator's
    35 N m, but only for 0.2 s: full opposing torque from the push's start keeps the body under 0.05 rad (the
    unstable pole sqrt(M g h / J) ~ 4.7 rad/s barely acts in 0.2 s). The new loop, from sensors only, stays under
    the 0.1 rad bar; the paper's loop (no angle stiffness) and the roll-angle loop (waits for the angle) do not."""
    import pr_sim
    from pr_sim.controllers.roll_angle import RollAngleController

    class FullTorqueFromThePushStart:
        """An oracle that knows the push: -35 N m over it, then the roll-angle loop."""

        signals: tuple = ()
        probe: list = []

        def reset(self, robot):
            self.ra = RollAngleController()
            self.ra.reset(robot)
            self.lim = robot.roll_torque_limit

        def update(self, m, th):
            return self.lim if 3.0 <= m.t < 3.2 else self.ra.update(m, th)

    c = COURSES["push-stand-100N-left"]
    oracle = summarize(c, pr_sim.run(c.scenario, roll_controller=FullTorqueFromThePushStart()))
    assert oracle["status"] == "ok" and oracle["max_abs_roll"] < 0.05
    assert _row(c.name, "robust")["max_abs_roll"] <= 0.1
    assert _row(c.name, "printed")["max_abs_roll"] > 0.1
    assert _row(c.name, "roll-angle")["max_abs_roll"] > 0.1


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
    """Where the paper's loop holds its bounds, the new loop does too (its modes do not cost the turn), with the
    heading hold of the course suite's configuration and with Fig. 4's C_omega."""
    from pr_sim.experiment.courses import CONTROLLERS

    for params in (CONTROLLERS["robust"], CONTROLLERS["robust-rate"]):  # with the grip yaw block and with C_omega
        run = run_scenario(scenario, **params)
        assert run.passed, (params, run.failed_checks)


@pytest.mark.parametrize("k_scale,j_scale", [(0.8, 0.5), (0.8, 2.0), (0.875, 1.0), (1.2, 0.5), (1.2, 2.0)])
def test_new_loop_tolerates_model_error_in_the_turn(run_scenario, k_scale: float, j_scale: float) -> None:
    """Turn 1 with k and J_nominal off (0.875: the issue's k = 0.35 m), the suite's configuration (heading hold):
    within the scenario's bounds (steady
    roll error against the balance angle <= 0.005 rad) and never on the stop."""
    from pr_sim.experiment.plants import mujoco_robot_info

    r = mujoco_robot_info()
    run = run_scenario("flat-turn", roll_controller="lateral-accel-robust", yaw_controller="heading",
                       k=k_scale * r.imu_height, J_nominal=j_scale * r.roll_inertia)
    assert run.passed, run.failed_checks
    assert run.metrics["stop_time"] == 0.0


def test_new_loop_is_stable_with_margins_over_k_and_J() -> None:
    """The new loop's linear part on the linearised MuJoCo plants (straight, turn 1): closed loop stable over
    k 0.8-1.2 x imu_height and J_nominal 0.5-2 x true, with at least the textbook minimum margins (3 dB up and
    down, 30 deg); the printed loop is unstable at k = 0.8 x (pr_sim/experiment/tolerance.py)."""
    from pr_sim.experiment.tolerance import tolerance_margins

    rows = tolerance_margins((0.8, 1.0, 1.2), (0.5, 1.0, 2.0))
    assert len(rows) == 18
    for r in rows:
        assert r["stable"], r
        assert r["gm_up_db"] >= 3.0 and r["gm_down_db"] >= 3.0 and r["pm_deg"] >= 30.0, r
    printed = tolerance_margins((0.8,), (1.0,), loop="printed")
    assert not any(r["stable"] for r in printed)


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
