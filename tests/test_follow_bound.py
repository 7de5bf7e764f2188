"""The kinematic bound on the following error (pr_sim/bench/follow_bound.py; docs/follow-envelope.md, "The kinematic
bound"): the least rms error a point robot with foresight reaches on a person's path, within the robot's limits.

The dynamic programme agrees with an independent convex optimiser where the problem is convex (a straight walk); a
robot as agile as the person copies a straight walk exactly; a tight corner costs more the less the robot may turn and
the less it may close up; and every follow scenario's measured error is above the bound with generous limits. Bad
input is refused with one line and exit 2.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from pr_sim.bench import follow_bound as FB
from pr_sim.sim.person import build_path, validate


def _path(**person: object):
    base = {"start": [1.0, 0.0], "waypoints": [[9.0, 0.0]], "speed": 1.2, "corner_radius": 0.5}
    return build_path(validate({**base, **person}, "test"))


def test_a_robot_as_agile_as_the_person_copies_a_straight_walk() -> None:
    """The person sets off at 0.8 m/s^2 to 1.2 m/s and stops 8 m on; a robot allowed 1.5 m/s^2 drives the same speed
    profile 1 m behind: the least error is the grid's (under 1 cm rms)."""
    b = FB.follow_bound(_path(), 12.0)
    assert b.rms < 0.01 and not b.at_band_edge
    assert np.max(np.abs(b.error)) < 0.02


def _convex_optimum(path, duration: float, lim: FB.Limits, dt: float = 0.1) -> float:
    """The same problem on a straight path, solved independently: speeds v_k on a 0.1 s grid, positions their
    trapezoid sum, |v_k+1 - v_k| <= a dt, 0 <= v <= v_max, gap >= min_gap; the objective is convex (SLSQP)."""
    t = np.arange(0.0, duration, dt)
    _, _, _, pv, sp = path.pose(t)
    walk = np.asarray(pv) > 0.2
    n = len(t)
    sr0 = -float(path.x[0])

    def pos(v: np.ndarray) -> np.ndarray:
        return sr0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])

    def cost(v: np.ndarray) -> float:
        e = sp - pos(v) - 1.0
        return float(np.mean(e[walk] ** 2))

    cons = [{"type": "ineq", "fun": lambda v: lim.accel * dt - np.diff(v)},
            {"type": "ineq", "fun": lambda v: lim.accel * dt + np.diff(v)},
            {"type": "ineq", "fun": lambda v: sp - pos(v) - lim.min_gap},
            {"type": "eq", "fun": lambda v: v[:1]}]
    r = minimize(cost, np.clip(np.gradient(sp, dt), 0, lim.v_max), method="SLSQP", constraints=cons,
                 bounds=[(0.0, lim.v_max)] * n, options={"maxiter": 500, "ftol": 1e-12})
    assert r.success, r.message
    return float(np.sqrt(r.fun))


@pytest.mark.parametrize("speed, person_accel, robot_accel", [(1.6, 3.0, 1.0), (1.2, 2.5, 0.8), (1.8, 3.0, 1.2)])
def test_the_programme_agrees_with_an_independent_optimiser(speed: float, person_accel: float,
                                                             robot_accel: float) -> None:
    """A person who sets off faster than the robot may (3 m/s^2 against 1 m/s^2, and two cases beside it whose
    acceleration limits are no multiple of the programme's first speed step) walks and stops: the robot must lag,
    then catch up. The dynamic programme's least rms error is the convex optimiser's within 5 % (two grids, two
    methods; measured 0.6 %, 0.4 %, 0.4 %), and it is a real lag (over 5 cm)."""
    path = _path(speed=speed, accel=person_accel, waypoints=[[11.0, 0.0]])
    lim = FB.Limits(accel=robot_accel)
    dp = FB.follow_bound(path, 10.0, lim=lim)
    ref = _convex_optimum(path, 10.0, lim)
    assert dp.rms > 0.05 and not dp.at_band_edge
    assert abs(dp.rms - ref) <= 0.05 * ref, (dp.rms, ref)


def test_a_tight_corner_costs_more_the_less_the_robot_may_turn_or_close_up() -> None:
    """A person at 1.6 m/s turns 120 deg on a 0.3 m corner (slowing to 0.77 m/s at 2 m/s^2) and walks on: a robot held
    to the same lateral acceleration falls behind while it drives the arc. More lateral acceleration lowers the
    least error; forbidding it to come closer than the 1 m it follows at (no banking before the corner) raises it."""
    path = _path(speed=1.6, corner_radius=0.3, waypoints=[[5.0, 0.0], [3.0, 3.4641], [1.0, 6.9282]])
    free = math.inf
    lo, mid, hi = (FB.follow_bound(path, 14.0, lim=FB.Limits(lat=a, omega_max=free)).rms for a in (2.0, 2.5, 4.0))
    assert lo > mid > hi and lo > 0.02
    closed = FB.follow_bound(path, 14.0, lim=FB.Limits(lat=2.0, omega_max=free, min_gap=1.0)).rms
    assert closed > 1.5 * lo, (closed, lo)
    # at 4 m/s^2 the 0.3 m arc allows 1.10 m/s, the follower's 3 rad/s yaw-rate clip 0.90: the clip costs
    clipped = FB.follow_bound(path, 14.0, lim=FB.Limits(lat=4.0, omega_max=3.0)).rms
    assert clipped > 1.2 * hi, (clipped, hi)


@pytest.mark.parametrize("scenario", ["follow-street", "follow-u-turn", "follow-zigzag"])
def test_every_follow_scenario_is_above_the_bound(run_scenario, scenario: str) -> None:
    """The measured following error (seed 0) is at least the least error of a robot with foresight and limits no
    follower of this robot reached (lateral 4 m/s^2, 3 m/s^2, 2.5 m/s, 10 rad/s): the bound and the metric measure
    one thing."""
    r = run_scenario(scenario)
    path = build_path(validate(dict(r.scenario.person), scenario))
    b = FB.follow_bound(path, float(r.params["duration"]), float(r.params["follow_distance"]),
                        FB.Limits(lat=4.0, accel=3.0, v_max=2.5, omega_max=10.0))
    assert not b.at_band_edge
    assert r.metrics["follow_error_rms"] >= b.rms, (r.metrics["follow_error_rms"], b.rms)


def _study(tmp_path: Path, person: dict | None) -> Path:
    run = tmp_path / "study" / "run-00000"
    run.mkdir(parents=True)
    (run / "metrics.json").write_text(json.dumps({"params": {"duration": 10.0, "follow_distance": 1.0},
                                                  "person": person, "follow_error_rms": 0.1}))
    return run.parent


@pytest.mark.parametrize("argv, message", [
    (["/no/such/study"], "scenario file not found"),
    (["straight"], "has no [person]"),
    (["{empty}"], "has no run-*/metrics.json"),
    (["{study}", "--lat", "0"], "limits out of range"),
    (["{study}", "--omega-max", "0.1"], "limits out of range"),
    (["{study}", "--every", "0"], "--every and --workers must be at least 1"),
    (["{study}", "--json", "/no/such/dir/out.json"], "no such folder"),
    (["{study}", "--plot", "{tmp}/b.png"], "--plot and --run go together"),
    (["{study}", "--plot", "{tmp}/b.svg", "--run", "run-00000"], "a .png file in an existing folder"),
    (["{study}", "--plot", "{tmp}/b.png", "--run", "run-00009"], "no such path"),
])
def test_bad_input_is_one_line_exit_2(tmp_path: Path, capsys, argv: list[str], message: str) -> None:
    study = _study(tmp_path, {"start": [1.0, 0.0], "waypoints": [[5.0, 0.0]], "speed": 1.0})
    (tmp_path / "empty").mkdir()
    argv = [a.replace("{study}", str(study)).replace("{empty}", str(tmp_path / "empty")).replace("{tmp}", str(tmp_path))
            for a in argv]
    assert FB.main(argv) == 2
    assert not list(tmp_path.glob("b.*"))
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_study_without_person_paths_is_refused(tmp_path: Path, capsys) -> None:
    assert FB.main([str(_study(tmp_path, None))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a follow run" in err[0], err


def test_the_command_prints_the_table_and_writes_the_rows(tmp_path: Path, capsys) -> None:
    study = _study(tmp_path, {"start": [1.0, 0.0], "waypoints": [[5.0, 0.0]], "speed": 1.0})
    out = tmp_path / "rows.json"
    assert FB.main([str(study), "--workers", "1", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "run-00000: person at 1 m/s, least following error 0.00" in text and "(measured 0.100)" in text, text
    rows = json.loads(out.read_text())
    assert rows[0][0] == "run-00000" and rows[0][2] < 0.01


def test_a_scenario_is_bounded_by_name(capsys) -> None:
    """A scenario's own person: follow-u-turn's U-turn at 1.2 m/s is within reach (under 5 cm rms)."""
    assert FB.main(["follow-u-turn"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("follow-u-turn: person at 1.2 m/s, least following error ")
    assert float(line.split("error ")[1].split()[0]) < 0.05


ENVELOPE = Path(__file__).resolve().parent.parent / "studies" / "follow-envelope.toml"


def test_a_study_file_gives_the_paths_its_runs_walk() -> None:
    """The envelope study's paths are drawn from its file without running it: as many as its samples, each with the
    run's own duration (the walk plus the settle time) and the scenario's following distance."""
    walks = FB.walks_of(str(ENVELOPE))
    assert len(walks) == 1000 and walks[0][0] == "run-00000" and walks[11][0] == "run-00011"
    assert all(w[3] == 1.0 and w[2] > 4.0 for w in walks)
    assert len({json.dumps(w[1], sort_keys=True) for w in walks}) == 1000


@pytest.mark.slow
def test_every_envelope_path_is_within_reach_but_some_only_closing_up() -> None:
    """All 1000 paths of the follow envelope (drawn from the study file, about 6 min on 2 cores): with foresight
    every one can be held to 0.15 m rms (measured: the largest bound 0.146 m), but not without closing up before a
    corner (measured: 59 paths over 0.15 m, up to 0.361 m, when the robot may not come closer than 1 m)."""
    import multiprocessing as mp

    walks = FB.walks_of(str(ENVELOPE))
    with mp.get_context("fork").Pool(2) as pool:
        near = pool.map(FB._job, [(w, FB.Limits()) for w in walks], chunksize=8)
        kept = pool.map(FB._job, [(w, FB.Limits(min_gap=1.0)) for w in walks], chunksize=8)
    assert max(r[2] for r in near) <= 0.15
    assert sum(r[2] > 0.15 for r in kept) >= 25


def test_the_optimum_is_drawn_for_one_path(tmp_path: Path, capsys) -> None:
    png = tmp_path / "zigzag.png"
    assert FB.main(["follow-zigzag", "--run", "follow-zigzag", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not list(tmp_path.glob("*.part"))
    assert "follow-zigzag: least following error 0.00" in capsys.readouterr().out
