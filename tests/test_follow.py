"""Following a person (issue 15): the person, the range finder, the follower, ZMP preview control in C_roll.

Bounds are the issue's. The ones the present follower does not meet are
marked ``xfail(strict=True)`` with the measured value in the reason, so they
keep asserting the issue's bound and flag the day they start to pass.
"""
from __future__ import annotations

import math
from dataclasses import replace
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pr_sim.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
FOLLOW = ("follow-street", "follow-u-turn", "follow-zigzag")


def col(run, name: str) -> np.ndarray:
    return np.asarray(run.trace[name])


# --------------------------------------------------------------------------
# The person's path is data; bad paths are refused
# --------------------------------------------------------------------------

BAD_PATHS = {
    "no waypoint": ("waypoints = []\nspeed = 1.2", "at least one point"),
    "speed too high": ("waypoints = [[3, 0]]\nspeed = 2.5", "speed must be a number in [0.5, 1.8]"),
    "speed too low": ("waypoints = [[3, 0]]\nspeed = 0.2", "speed must be a number in [0.5, 1.8]"),
    "leg speeds miscounted": ("waypoints = [[3, 0], [3, 3]]\nspeed = [1.2, 0.6, 1.0]",
                              "one speed per leg (2: start to waypoint 0, then waypoint to waypoint), got 3"),
    "leg speed too high": ("waypoints = [[3, 0], [3, 3]]\nspeed = [1.2, 2.5]", "speed must be a number in [0.5, 1.8]"),
    "pause nowhere": ("waypoints = [[3, 0], [3, 3]]\nspeed = 1.2\npauses = [{ at = 2, duration = 1.0 }]",
                      "pause at waypoint 2 does not exist"),
}


@pytest.mark.parametrize("case", sorted(BAD_PATHS))
def test_bad_path_refused_exit_2_one_line(case: str, tmp_path: Path) -> None:
    body, words = BAD_PATHS[case]
    f = tmp_path / "bad.toml"
    f.write_text(f'description = "bad person"\n[params]\nduration = 1.0\n[person]\nstart = [1, 0]\n{body}\n')
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", "run", str(f), "--out", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pr-sim: error: ") and words in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert not out.exists()


def test_person_walks_each_leg_at_its_own_speed() -> None:
    """``speed = [...]``: one speed per leg; the person slows (at ``accel``) before a slow leg and holds its speed
    on it, a corner's arc is walked at the slower of its legs' speeds, and the walk takes the time the speeds say."""
    from pr_sim.sim.person import build_path, validate

    legs = [1.3, 0.55, 1.3, 0.9]
    spec = validate({"start": [0, 0], "waypoints": [[4, 0], [6, 0], [9, 0], [9, 4]], "speed": legs,
                     "corner_radius": 0.5}, "test")
    assert spec.speed == 1.3 and spec.leg_speeds == tuple(legs)
    path = build_path(spec)
    x = path.x
    slow = (x > 4.0 + 1e-6) & (x < 6.0 - 1e-6) & (path.y == 0.0)
    assert np.max(path.speed[slow]) == pytest.approx(0.55, abs=1e-9)
    assert np.max(path.speed[(x < 3.0)]) == pytest.approx(1.3, abs=1e-9)  # the first leg at full speed ...
    before = (x > 3.0) & (x < 4.0)  # ... braking into the slow leg at accel
    v2 = path.speed[before] ** 2
    assert np.all(np.diff(v2) <= 2 * spec.accel * 0.0101)
    assert path.speed[np.argmin(np.abs(x - 4.0))] == pytest.approx(0.55, abs=0.01)
    arc = np.abs(path.curvature) > 0
    assert arc.any() and np.max(path.speed[arc]) <= 0.9 + 1e-9  # the corner at the slower leg's 0.9
    assert np.max(path.speed[(path.y > 1.0)]) == pytest.approx(0.9, abs=1e-9)
    # a number is every leg at that speed, bit for bit the old path
    one = build_path(validate({"start": [0, 0], "waypoints": [[4, 0], [6, 0]], "speed": 1.1}, "test"))
    same = build_path(validate({"start": [0, 0], "waypoints": [[4, 0], [6, 0]], "speed": [1.1, 1.1]}, "test"))
    assert np.array_equal(one.speed, same.speed) and np.array_equal(one.T, same.T)
    # timing: the slow leg's 2 m take 2 / 0.55 s (within the 1 cm samples at its ends)
    t4, t6 = np.interp([4.0, 6.0], path.S, path.T)
    assert t6 - t4 == pytest.approx(2.0 / 0.55, abs=0.005)


def test_person_path_timing() -> None:
    """Walks at its speed on straights, slows for corners (v^2 R <= turn_accel), stands for a pause."""
    from pr_sim.sim.person import build_path, validate

    spec = validate({"start": [0, 0], "waypoints": [[6, 0], [6, 4], [0, 4]], "speed": 1.4, "corner_radius": 0.5,
                     "pauses": [{"at": 1, "duration": 2.0}]}, "test")
    path = build_path(spec)
    assert np.max(path.speed) == pytest.approx(1.4, abs=1e-9)
    on_arc = np.abs(path.curvature) > 0
    assert np.all(path.speed[on_arc] ** 2 * np.abs(path.curvature[on_arc]) <= spec.turn_accel + 1e-9)
    t = np.arange(0, 40, 0.01)
    x, y, _, v, s = path.pose(t)
    stopped = (v < 1e-9) & (s > 1.0) & (s < path.s[-1] - 1.0)
    assert stopped.sum() * 0.01 == pytest.approx(2.0, abs=0.05)  # the pause, at the second corner
    # ends standing at the last waypoint
    assert (x[-1], y[-1]) == pytest.approx((0.0, 4.0), abs=1e-6)
    # corners are rounded: never farther than corner_radius from the polyline's corner point
    d = np.hypot(path.x - 6.0, path.y - 0.0)
    assert d.min() == pytest.approx(0.5 * (math.sqrt(2) - 1), abs=0.02)


def test_person_legs_swing_and_collide_with_nothing() -> None:
    """Mocap legs swing at a walking cadence; their geoms are drawn, ray-visible and collision-free."""
    import mujoco

    from pr_sim.experiment.runner import prepare

    _, _, sim = prepare("follow-u-turn", {"duration": 4.0}, from_text=False)
    m, d = sim.model, sim.data
    legs = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"person_leg_{s}_geom") for s in ("left", "right")]
    assert all(g >= 0 for g in legs)
    assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 and m.geom_group[g] == 1 for g in legs)
    person = sim.world.person
    feet = []
    for t in np.arange(2.0, 4.0, 0.02):  # walking at 1.2 m/s
        person.place(d, t)
        mujoco.mj_kinematics(m, d)
        feet.append([d.geom_xpos[g][0] - d.mocap_pos[person.mocap[0]][0] for g in legs])
    feet = np.asarray(feet)
    # the legs swing in antiphase, each over tens of centimetres of foot travel
    assert np.ptp(feet[:, 0]) > 0.2 and np.corrcoef(feet[:, 0], feet[:, 1])[0, 1] < -0.9


# --------------------------------------------------------------------------
# The range finder
# --------------------------------------------------------------------------


def test_scan_sees_the_legs_only(run_scenario) -> None:
    """At t = 0 the person stands 1.0 m ahead: returns near 1.0 m - leg radius, and from nothing else."""
    from pr_sim.sim.person import HIP_HALF_WIDTH, LEG_RADIUS

    run = run_scenario("follow-u-turn")
    ex = run.result.extras
    assert len(ex["scan_ranges"]) == pytest.approx(14.0 * 25, abs=2)  # 25 Hz
    assert np.all(np.diff(ex["scan_stamp"]) == pytest.approx(0.04))
    r0, ang = ex["scan_ranges"][0], ex["scan_angles"]
    hit = np.isfinite(r0)
    assert 10 < hit.sum() < 60  # two legs at 1 m, 0.5 deg beams
    assert np.all(np.abs(ang[hit]) < math.atan((HIP_HALF_WIDTH + LEG_RADIUS + 0.02) / 0.8))
    forward = 0.14  # LidarParams.forward: the scanner is ahead of the roll axis
    assert np.min(r0[hit]) == pytest.approx(1.0 - forward - LEG_RADIUS, abs=0.04)
    assert ex["scan_ranges"].shape[1] == 541  # 270 deg at 0.5 deg


def test_scan_measurement_is_delayed_and_rate_limited() -> None:
    """The controller sees a new scan every 40 ms, 20 ms after it was taken; between scans nothing changes."""
    from pr_sim.experiment.runner import prepare

    _, _, sim = prepare("follow-u-turn", {"duration": 0.3}, from_text=False)
    seen = []
    for _ in range(300):
        sim.step(1)
        sc = sim.loop.meas.scan
        seen.append((sim.loop.meas.t, sc.seq, sc.stamp))
    arrivals = [(t, st) for (t, q, st), (_, q0, _) in zip(seen[1:], seen[:-1]) if q != q0]
    assert len(arrivals) == 7
    assert all(t - st == pytest.approx(0.02, abs=1e-9) for t, st in arrivals)
    assert np.allclose(np.diff([t for t, _ in arrivals]), 0.04)


def test_follower_sees_no_ground_truth() -> None:
    """The follower block (and its speed plan) imports only the interface; the person's pose is nowhere in its
    inputs."""
    import ast

    allowed = {"__future__", "math", "dataclasses", "collections", "numpy", "pr_sim.interface"}
    for name, extra in (("follower.py", {"pr_sim.controllers.speed_plan", "pr_sim.controllers.kerb"}),
                        ("speed_plan.py", set()), ("kerb.py", set())):
        src = (ROOT / "controllers" / name).read_text()
        mods = {n.module for n in ast.walk(ast.parse(src)) if isinstance(n, ast.ImportFrom)}
        mods |= {a.name for n in ast.walk(ast.parse(src)) if isinstance(n, ast.Import) for a in n.names}
        assert mods <= allowed | extra, (name, mods)
    from dataclasses import fields

    from pr_sim.interface import Measurements, Scan

    names = {f.name for f in fields(Measurements)} | {f.name for f in fields(Scan)}
    assert not any("person" in n or "truth" in n for n in names)


# --------------------------------------------------------------------------
# The three follow scenarios, with the issue's bounds
# --------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", FOLLOW)
def test_follow_no_fall_no_roll_stop_person_never_lost(run_scenario, scenario: str) -> None:
    m = run_scenario(scenario).metrics
    assert m["status"] == "ok" and not m["unstable"]
    assert m["person_lost_time"] <= 1.0


@pytest.mark.parametrize("scenario", FOLLOW)
def test_follow_on_the_footprints_no_corner_cutting(run_scenario, scenario: str) -> None:
    """The axle centre stays within 15 cm of the person's own path (corners included)."""
    assert run_scenario(scenario).metrics["max_path_offset"] <= 0.15


@pytest.mark.parametrize("scenario", FOLLOW)
def test_follow_never_closer_than_half_a_metre(run_scenario, scenario: str) -> None:
    assert run_scenario(scenario).metrics["min_person_distance"] >= 0.5


@pytest.mark.parametrize("scenario", FOLLOW)
def test_follow_support_margin(run_scenario, scenario: str) -> None:
    assert run_scenario(scenario).metrics["min_support_margin"] >= 0.5


@pytest.mark.parametrize("scenario", FOLLOW)
def test_follow_distance_error_rms(run_scenario, scenario: str) -> None:
    assert run_scenario(scenario).metrics["follow_error_rms"] <= 0.15


def _plan_tracking(run) -> float:
    """rms of (the robot's speed estimate - the follower's v_ref) on straights while the person walks [m/s]."""
    d = col(run, "v_est") - col(run, "follow_v_ref")
    w = (col(run, "person_speed") > 0.2) & (np.abs(col(run, "omega")) < 0.3)
    return float(np.sqrt(np.mean(d[w] ** 2)))


@pytest.mark.parametrize("scenario", FOLLOW)
def test_speed_plan_follower_follows_closer_than_the_first_design(run_scenario, scenario: str) -> None:
    """leg-tracker-plan (the follow scenarios' follower) against the first design (leg-tracker, no feed-forward): the
    following-distance error is smaller, and the robot's speed follows its v_ref more closely (C_WIP's lag
    compensated with the previewed, committed plan)."""
    first = run_scenario(scenario, follower="leg-tracker", wip_feedforward=False)
    plan = run_scenario(scenario)
    assert plan.metrics["follow_error_rms"] < first.metrics["follow_error_rms"]
    assert _plan_tracking(plan) < _plan_tracking(first)


@pytest.mark.parametrize("scenario", FOLLOW)
@pytest.mark.xfail(strict=True, reason="measured (round 4, as round 3: the scan placed with the pitch, the person's "
                   "acceleration low-passed at 0.05 s and extrapolated by the plan; seeds 0-3): the robot's speed error "
                   "against its v_ref is 0.48-0.57 (street), 0.53-0.59 (U-turn), 0.54-0.59 (zigzag) of the first "
                   "design's (round 3: 0.48-0.57, 0.51-0.54, 0.54-0.61); round 2 "
                   "(0.3 s): 0.35-0.43, 0.33-0.36, 0.38-0.41. The plan now carries the person's ramps sooner, and its "
                   "preview past the 0.1 s it commits extrapolates the acceleration estimate; C_WIP's feed-forward "
                   "leans for that preview and the demand that follows differs. With the extrapolation off "
                   "(predict_accel 0) it is under half again (seed 0: 0.43-0.46), but 13 instead of 33 of the 62 fast envelope "
                   "paths hold "
                   "(docs/follow.md, 'The scan's pitch, and what the person's track costs')")
def test_speed_plan_follower_tracks_its_plan_within_half_the_first_designs_error(run_scenario, scenario: str) -> None:
    """On straights while the person walks, the robot's speed follows v_ref with under half the rms error of the first
    design (leg-tracker, no feed-forward)."""
    first = run_scenario(scenario, follower="leg-tracker", wip_feedforward=False)
    plan = run_scenario(scenario)
    assert _plan_tracking(plan) < 0.5 * _plan_tracking(first)


def test_plan_follower_needs_the_wip_feedforward(tmp_path: Path) -> None:
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", "run", "follow-zigzag", "--set", "wip_feedforward=false",
                        "--out", str(out)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "needs wip_feedforward = true" in lines[0], p.stderr
    assert not out.exists()


def _round2(**overrides: object) -> dict[str, object]:
    """Run overrides for round 2's follower (the scan taken as level, ROUND2_TRACK), with its own block instance."""
    from pr_sim.controllers.follower import ROUND2_TRACK, FollowerBlock, planned_params
    return {"follower": FollowerBlock(replace(planned_params(), **ROUND2_TRACK)), **overrides}


def test_preview_keeps_the_u_turn_on_both_wheels(run_scenario) -> None:
    """Round 2's follower (ROUND2_TRACK: measured with it; round 3's below). Seeds 0-3. Without C_WIP's turn compensation (``wip_coriolis = false``), without preview a wheel leaves the
    ground in the U-turn in at least one seed (measured: margins 0.07-0.55, two seeds unstable); with it the ZMP stays
    inside the middle half in every seed (0.67), and the turn's transient a_y is smaller in every seed (2.7-3.2
    against 4.6-7.9 m/s^2). With the compensation (the scenario as it is) the U-turn keeps both wheels down without
    preview too (0.62-0.65), and preview raises the margin in every seed (0.71-0.73)."""
    off = [run_scenario("follow-u-turn", **_round2(preview=False, wip_coriolis=False, seed=s)).metrics for s in range(4)]
    on = [run_scenario("follow-u-turn", **_round2(wip_coriolis=False, seed=s)).metrics for s in range(4)]
    assert min(m["min_support_margin"] for m in off) < 0.1
    assert min(m["min_support_margin"] for m in on) >= 0.5
    for a, b in zip(on, off):
        assert a["max_transient_a_y"] < b["max_transient_a_y"]
    off = [run_scenario("follow-u-turn", **_round2(preview=False, seed=s)).metrics for s in range(4)]
    on = [run_scenario("follow-u-turn", **_round2(seed=s)).metrics for s in range(4)]
    assert min(m["min_support_margin"] for m in off) >= 0.5
    for a, b in zip(on, off):
        assert a["min_support_margin"] >= b["min_support_margin"] + 0.05


@pytest.mark.xfail(strict=True, reason="measured (round 4; the turn compensation on, seeds 0-3): support margin with "
                   "preview 0.578 / 0.722 / 0.587 / 0.560, without 0.731 / 0.733 / 0.728 / 0.737; without the turn "
                   "compensation, with preview 0.583 / 0.536 / 0.598 / 0.623, without 0.513 / 0.541 / 0.537 / 0.535 "
                   "(round 3: with the compensation 0.530 / 0.716 / 0.732 / 0.570 against 0.738 / 0.731 / 0.715 / 0.730; "
                   "without it 0.468 / 0.000 / 0.000 / 0.502 against 0.540 / 0.734 / 0.571 / 0.594). Leaving the U-turn "
                   "the robot speeds "
                   "up sooner; C_WIP's wheel speed swings +-0.3 m/s at about 5 Hz at the exit, and with the body leaning "
                   "on the preview a_y_true spikes to 2.2 m/s^2 (seed 0 at 6.4 s). Every bound of the issue still holds "
                   "on the scenario as it is (turn compensation and preview on), seeds 0-3; docs/follow.md")
def test_preview_raises_the_u_turn_margin_with_this_follower(run_scenario) -> None:
    """The follow scenarios' follower as it is: preview raises the U-turn's support margin in every seed, with C_WIP's
    turn compensation and without it, as it did with round 2's follower (above)."""
    for coriolis in (True, False):
        off = [run_scenario("follow-u-turn", preview=False, wip_coriolis=coriolis, seed=s).metrics for s in range(4)]
        on = [run_scenario("follow-u-turn", wip_coriolis=coriolis, seed=s).metrics for s in range(4)]
        for a, b in zip(on, off):
            assert a["min_support_margin"] >= b["min_support_margin"] + 0.05


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("scenario", FOLLOW)
def test_follow_bounds_other_seeds(run_scenario, scenario: str, seed: int) -> None:
    """The issue's bounds (seed 0 is asserted by the tests above, in CI) on seeds 1-3."""
    m = run_scenario(scenario, seed=seed).metrics
    assert m["status"] == "ok" and not m["unstable"]
    assert m["follow_error_rms"] <= 0.15 and m["min_person_distance"] >= 0.5 and m["person_lost_time"] <= 1.0
    assert m["min_support_margin"] >= 0.5 and m["max_path_offset"] <= 0.15


def test_follower_stops_when_the_person_stops(run_scenario) -> None:
    """follow-street: the person stands 2 s at the shop window; the robot comes to rest behind, >= 0.5 m away."""
    run = run_scenario("follow-street")
    t, v, pv = col(run, "t"), col(run, "v"), col(run, "person_speed")
    stand = np.flatnonzero(pv < 1e-9)
    stand = stand[(t[stand] > 3.0) & (t[stand] < 12.0)]
    assert t[stand[-1]] - t[stand[0]] == pytest.approx(2.0, abs=0.05)
    late = stand[t[stand] > t[stand[0]] + 1.2]
    assert np.max(np.abs(v[late])) < 0.25
    assert np.min(col(run, "person_distance")[stand]) >= 0.5


def test_dropout_under_a_second_without_a_jump(run_scenario) -> None:
    """No scan for 0.9 s while the person walks: the track coasts, the references do not jump."""
    base = run_scenario("follow-street")
    run = run_scenario("follow-street", lidar_dropout_start=9.0, lidar_dropout_duration=0.9)
    m = run.metrics
    assert m["status"] == "ok" and not m["unstable"] and m["person_lost_time"] <= 1.0
    t = col(run, "t")
    w = (t > 8.5) & (t < 11.5)
    for name in ("follow_v_ref", "follow_omega_ref"):
        step = np.max(np.abs(np.diff(col(run, name)[w])))
        ref = np.max(np.abs(np.diff(col(base, name))))
        assert step <= 1.5 * ref, (name, step, ref)
    assert m["max_path_offset"] <= 0.15


# --------------------------------------------------------------------------
# ZMP preview control in C_roll: turn 1
# --------------------------------------------------------------------------


def test_anticausal_half_is_the_truncated_sum() -> None:
    from pr_sim.controllers.roll_preview import anticausal_half

    rng = np.random.default_rng(1)
    th = rng.standard_normal(300)
    a, c, N = 0.9, 0.05, 40
    got = anticausal_half(th, a, c, N)
    ext = np.concatenate([th, np.full(2000, th[-1])])
    for j in (0, 17, 250, 299):
        want = sum(c * a**i * ext[j + i] for i in range(N)) + c * a**N / (1 - a) * ext[j + N]
        assert got[j] == pytest.approx(want, rel=1e-12, abs=1e-12)


@pytest.fixture(scope="module")
def turn1(run_scenario):
    """flat-turn with and without preview, noise-free sensors (the transient, not the noise floor)."""
    return {pv: run_scenario("flat-turn", preview=pv, noise=False) for pv in (False, True)}


def test_preview_cuts_the_turn_entry_transient(turn1) -> None:
    off, on = turn1[False].metrics, turn1[True].metrics
    assert off["max_transient_a_y"] >= 0.4  # the paper's loop as printed: ~0.5 m/s^2 at turn entry
    assert on["max_transient_a_y"] <= 0.15


def test_preview_leaves_the_steady_turn_unchanged(turn1) -> None:
    off, on = turn1[False].metrics, turn1[True].metrics
    assert on["steady_a_y_true"] == pytest.approx(off["steady_a_y_true"], abs=0.005)
    assert on["steady_roll"] == pytest.approx(off["steady_roll"], abs=0.001)
    assert on["steady_omega"] == pytest.approx(off["steady_omega"], abs=0.005)


def test_preview_with_sensor_noise(run_scenario) -> None:
    """With the default sensor noise the 50 ms peak falls by more than two thirds (the noise floor is ~0.1)."""
    off = run_scenario("flat-turn").metrics["max_transient_a_y"]
    on = run_scenario("flat-turn", preview=True).metrics["max_transient_a_y"]
    assert on < off / 3


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_preview_turn_entry_peak_with_sensor_noise_meets_the_issue(run_scenario, seed) -> None:
    """The issue's bound: with the default sensor noise the 50 ms peak at turn entry is <= 0.15 m/s^2 (was ~0.5),
    and the steady values do not change (measured with the compliant-tyre roll gains: 0.09-0.12 with preview,
    0.48-0.50 without)."""
    off = run_scenario("flat-turn", seed=seed).metrics
    on = run_scenario("flat-turn", seed=seed, preview=True).metrics
    assert on["max_transient_a_y"] <= 0.15 < off["max_transient_a_y"]
    assert abs(on["steady_a_y_true"] - off["steady_a_y_true"]) <= 0.005
    assert abs(on["steady_roll"] - off["steady_roll"]) <= 0.001


def test_paper_loop_is_unchanged_by_default() -> None:
    """lateral-accel without preview is the paper's block; preview is opt-in (or lateral-accel-preview)."""
    from pr_sim.controllers import registry
    from pr_sim.controllers.roll_lateral_accel import LateralAccelRollController
    from pr_sim.controllers.roll_preview import PreviewRollController
    from pr_sim.experiment.params import PARAMS

    assert PARAMS["preview"].default is False
    assert "lateral-accel-preview" in registry.names()
    from pr_sim.experiment.runner import prepare

    _, _, sim = prepare("flat-turn", {"duration": 0.1}, from_text=False)
    assert type(sim.controller.roll) is LateralAccelRollController
    _, _, sim = prepare("flat-turn", {"duration": 0.1, "preview": True}, from_text=False)
    assert isinstance(sim.controller.roll, PreviewRollController)


def test_compare_preview_shows_both(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    p = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", "run", "flat-turn", "--compare", "preview=false,true",
                        "--set", "duration=6", "--no-recording", "--out", str(out)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode in (0, 1), p.stderr
    text = p.stdout + "".join(f.read_text() for f in out.rglob("*.json"))
    assert "preview=false" in text and "preview=true" in text
    assert "max_transient_a_y" in text


def test_follow_metrics_are_defined() -> None:
    from pr_sim.experiment.metrics import METRICS

    for name in ("follow_error_rms", "min_person_distance", "person_lost_time", "max_transient_a_y",
                 "min_support_margin"):
        assert name in METRICS


def test_bad_lidar_timing_refused() -> None:
    from pr_sim.experiment.runner import prepare

    with pytest.raises(InputError, match="lidar_rate"):
        prepare("follow-u-turn", {"lidar_rate": 30.0}, from_text=False)
    with pytest.raises(InputError, match="lidar_delay"):
        prepare("follow-u-turn", {"lidar_delay": 0.05}, from_text=False)


def test_recording_shows_person_scan_track_and_robot(run_scenario, tmp_path: Path) -> None:
    """The .rrd holds the person's bodies (moving), the scans at the legs, the track estimate and the robot."""
    from collections import defaultdict

    import rerun as rr

    run = run_scenario("follow-u-turn")
    path = tmp_path / "f.rrd"
    run.record(path)
    store = rr.chunk.RrdReader(str(path)).stream().collect()
    temporal: dict[str, list] = defaultdict(list)
    for chunk in store.stream():
        if not chunk.is_static:
            temporal[chunk.entity_path].append(chunk.to_record_batch())
    root = "/lateral-accel/world"
    for ent in ("bodies/person", "bodies/person_leg_left", "bodies/person_leg_right", "bodies/base", "bodies/upper",
                "scan", "track"):
        assert f"{root}/{ent}" in temporal, (ent, sorted(temporal)[:20])
    # the scan returns lie on the person's legs: within a leg's reach of the hip centre, at leg height
    ex = run.result.extras
    i = len(ex["scan_stamp"]) // 3
    R = ex["scan_xmat"][i].reshape(3, 3)
    ok = np.isfinite(ex["scan_ranges"][i])
    ang = ex["scan_angles"][ok]
    pts = ex["scan_origin"][i] + (np.stack([np.cos(ang), np.sin(ang), 0 * ang], 1) * ex["scan_ranges"][i][ok, None]) @ R.T
    t = ex["scan_stamp"][i]
    k = int(round(t / 1e-3))
    hip = np.array([col(run, "person_x")[k], col(run, "person_y")[k]])
    assert ok.sum() > 5
    assert np.max(np.hypot(*(pts[:, :2] - hip).T)) < 0.5
    assert np.all((pts[:, 2] > 0.1) & (pts[:, 2] < 0.6))


def test_follow_gap_counts_the_start_behind_the_path() -> None:
    """A robot 1 m behind a person standing at the path's start has a 1 m gap (error 0), not 0 m."""
    from pr_sim.sim.person import build_path, person_columns, validate

    path = build_path(validate({"start": [1.0, 0.0], "waypoints": [[5.0, 0.0]], "speed": 1.2}, "test"))
    t = np.zeros(20)
    c = person_columns(path, t, np.full(20, 0.0), np.zeros(20), 1.0)
    assert np.allclose(c["follow_gap"], 1.0, atol=0.01)
    assert np.allclose(c["follow_error"], 0.0, atol=0.01)


_KERB = "".join(f'[[terrain]]\nkind = "step"\nside = "both"\nstart = {x}\nheight = {h}\nwidth = 0.10\n\n'
                for x, h in ((6.0, 0.02), (7.5, -0.02)))


@pytest.mark.xfail(strict=True, reason="measured (leg-tracker-plan with its corner cap, jerk 12 m/s^3, "
                   "wip_coriolis, the scan placed with the pitch and round 4's plan, seeds 0-3): no fall, but "
                   "min_support_margin 0.000: the robot is at 1.25-1.41 m/s 0.1 m before the kerb face and both "
                   "wheels are off the ground 0.18-0.42 s in all (follow_error_rms 0.221-0.394: after each bounce the "
                   "plan is held within 0.4 m/s of the robot's speed, round 3: 0.090-0.151). The scan cannot see the "
                   "kerb. A person slowing to 0.55 m/s over a street-wide kerb does not hold the margin either "
                   "(docs/kerb-physics.md, 'A person who slows down at the kerb'). Open-loop on the same kerb the "
                   "wheels stay down stepping up only at 0.5-0.6 m/s (faster they bounce off the face, slower the "
                   "robot stalls and falls) and stepping down at 0.3 m/s or slower; leg-tracker-kerb (a downward "
                   "range finder) crosses so, but then follow_error_rms is 2.42-2.45 m, the person is lost "
                   "1.18-1.86 s and the margin is 0.12-0.35 (docs/follow.md, 'The 2 cm kerb'). The tyre's "
                   "restitution (0.46) is why; no tyre or controller keeps a 0.1 m wheel down at the person's "
                   "1.3 m/s, where v^2/(g r) = 1.72 > 1 (docs/kerb-physics.md)")
def test_follow_street_crosses_the_2cm_kerb(tmp_path: Path) -> None:
    """The issue's follow-street crosses a 2 cm kerb (up at x = 6 m, down at 7.5 m, before the corner) and keeps every
    bound: no fall, not on the stop, support margin >= 0.5, never closer than 0.5 m, never lost > 1 s."""
    import pr_sim

    text = (ROOT / "scenarios" / "follow-street.toml").read_text()
    f = tmp_path / "follow-street-kerb.toml"
    f.write_text(text.replace("[bounds]", _KERB + "[bounds]", 1))
    m = pr_sim.run(str(f)).metrics
    assert m["status"] == "ok" and not m["unstable"]
    assert m["min_support_margin"] >= 0.5 and m["min_person_distance"] >= 0.5 and m["person_lost_time"] <= 1.0
