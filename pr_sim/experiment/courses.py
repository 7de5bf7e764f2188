"""The course suite of issue 14: a TOML suite definition (``scenarios/suites/courses.toml``) expanded into
scenarios built from the terrain library, run for each controller, and judged against the bar.

A *family* gives a terrain feature (or a push) and lists of heights / lengths / forces, speeds and sides;
:func:`expand` makes one :class:`Course` per combination, named ``family[-H cm][-L m][-F N]-speed-side``.
:func:`judge` applies the bar of issue 14 to a course's runs (it needs the locked robot's run on the same
course for the relative bound).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib.resources import files
from typing import Any

from pr_sim.errors import InputError
from pr_sim.experiment.scenario import Scenario

CONTROLLERS: dict[str, dict[str, Any]] = {
    "robust": {"roll_controller": "lateral-accel-robust", "yaw_controller": "grip"},
    "robust-heading": {"roll_controller": "lateral-accel-robust", "yaw_controller": "heading"},
    "robust-rate": {"roll_controller": "lateral-accel-robust"},
    "printed": {"roll_controller": "lateral-accel", "lift_guard_rate": 0.0},
    "guard": {"roll_controller": "lateral-accel"},
    "roll-angle": {"roll_controller": "roll-angle"},
    "locked": {"roll_controller": "none", "roll_lock": True},
}
"""Controllers the suite compares: the new configuration (the new roll loop with C_omega's heading hold
damping the yaw through the wheel that grips, controllers/yaw_grip.py), the new roll loop with the heading
hold alone (controllers/yaw_heading.py: the previous configuration, 119 of 121), the new roll loop with Fig.
4's yaw-rate C_omega, the paper's loop as printed, the paper's loop with its course-tuned wheel-lift guard,
the roll-angle loop, and the robot without posture actuator (all but ``robust`` and ``robust-heading`` with
Fig. 4's C_omega: the locked robot is the paper's robot without its roll actuator; with the heading hold it
falls on two 3 cm kerbs it survives without, docs/courses.md)."""

SETTLE_RECOVERY = 2.5
"""Time driven after a course's last feature [s]."""


@dataclass(frozen=True)
class Course:
    name: str
    family: str
    scenario: Scenario
    ci: bool
    push_end: float = math.nan
    """End of the push [s] (nan: no push)."""
    force: float = 0.0
    turn: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


def _fmt(x: float) -> str:
    return f"{x:g}"


def _end_x(t: dict[str, Any]) -> float:
    kind, start = t["kind"], float(t.get("start", 0.0))
    if kind == "bump":
        return start + 0.5 + t["length"] + (0.5 if t.get("exit") == "ramp" else 0.0)
    if kind == "step":
        return start
    return start + float(t.get("length", 0.0))


def _terrain_course(fam: dict[str, Any], v: float, side: str, h: float | None, length: float | None) -> tuple:
    t = dict(fam["terrain"])
    parts = [fam["name"]]
    if h is not None:
        t["height"] = h
        parts.append(f"{_fmt(round(h * 100, 3))}cm")
    if length is not None:
        t["length"] = length
        parts.append(f"{_fmt(length)}m")
    if t.get("side") == "both":
        if t["kind"] == "cross-slope" and side == "right":
            t["angle"] = -t["angle"]
    else:
        t["side"] = side
    turn = float(fam.get("turn", 0.0)) * (1.0 if side != "right" else -1.0)
    dur = min(30.0, _end_x(t) / v + SETTLE_RECOVERY) if not turn else 16.0
    params = dict(duration=round(dur, 3), initial_speed=v, v_ref=v, omega_ref=turn, steady_start=round(dur - 1.0, 3))
    parts += [_fmt(v), side]
    return "-".join(parts), params, [t], [], math.nan, 0.0, turn


def _push_course(fam: dict[str, Any], v: float, side: str, force: float) -> tuple:
    pu = fam["push"]
    t0, d = float(pu["t"]), float(pu["duration"])
    turn = float(fam.get("turn", 0.0))
    if turn:
        psi = turn * (1.5 + (t0 - 7.0))  # heading of the reference at t0 (omega ramp 4-7 s, raised cosine)
        sign = 1.0 if side == "inward" else -1.0  # left turn: inward = body +y
        fvec = [-sign * force * math.sin(psi), sign * force * math.cos(psi), 0.0]
        params = dict(duration=t0 + d + 4.0, v_ref=v, omega_ref=turn, steady_start=t0 + d + 3.0)
    else:
        sign = 1.0 if side == "left" else -1.0
        fvec = [0.0, sign * force, 0.0]
        params = dict(duration=t0 + d + 4.0, v_ref=0.0, omega_ref=0.0, steady_start=t0 + d + 3.0)
    name = f"{fam['name']}-{_fmt(force)}N-{_fmt(v) + '-' if turn else ''}{side}"
    dist = [dict(kind="push", t=t0, duration=d, force=fvec)]
    return name, params, [], dist, t0 + d, force, turn


def expand(suite: dict[str, Any] | None = None) -> list[Course]:
    """Every course of the suite (the packaged one by default)."""
    if suite is None:
        suite = tomllib.loads(files("pr_sim.scenarios").joinpath("suites/courses.toml").read_text("utf-8"))
    out: list[Course] = []
    for fam in suite.get("family", []):
        ci = set(fam.get("ci", []))
        for v in fam["speeds"]:
            for side in fam["sides"]:
                if "push" in fam:
                    combos = [_push_course(fam, v, side, f) for f in fam["forces"]]
                else:
                    combos = [_terrain_course(fam, v, side, h, length)
                              for h in fam.get("heights", [None]) for length in fam.get("lengths", [None])]
                for name, params, terrain, dist, push_end, force, turn in combos:
                    sc = Scenario(name, f"course {name} (suite family {fam['name']})", params=params,
                                  disturbances=dist, terrain=terrain)
                    out.append(Course(name, fam["name"], sc, name in ci, push_end, force, turn))
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        raise InputError("course suite: two courses have the same name")
    missing = {n for fam in suite.get("family", []) for n in fam.get("ci", [])} - set(names)
    if missing:
        raise InputError(f"course suite: ci names no course: {sorted(missing)[0]}")
    return out


def settle_time(t: Any, err: Any, after: float, tol: float) -> float:
    """Time from ``after`` until |err| stays below ``tol`` to the end [s] (inf: never)."""
    import numpy as np

    sel = t >= after
    bad = np.flatnonzero(np.abs(err[sel]) >= tol)
    if not len(bad):
        return 0.0
    i = bad[-1]
    return math.inf if i == int(np.count_nonzero(sel)) - 1 else float(t[sel][i + 1] - after)


def max_roll_about_balance(trace: Any, g: float) -> float:
    """max |roll - theta_bal| [rad], theta_bal = -atan(v omega / g) the balance angle of the turn the robot
    really drives (v, omega: the truth's axle speed along the heading and housing yaw rate; g [m/s^2] the
    model's); on a straight course (omega = 0) it is max |roll|. A fall (a trace ending early) counts as it is:
    the roll it reached."""
    import numpy as np

    roll, v, om = (np.asarray(trace[k], dtype=float) for k in ("roll", "v", "omega"))
    dev = np.abs(roll + np.arctan(v * om / g))
    return float(np.max(dev)) if len(dev) else math.nan


def summarize(course: Course, run: Any) -> dict[str, Any]:
    """The numbers the bar needs from one run."""
    import numpy as np

    m = run.metrics
    row = {"max_abs_roll": m["max_abs_roll"], "status": m["status"], "stop_time": m["stop_time"],
           "stop_at_end": m["stop_time_last"] > 0.0, "fell": m["fell"],
           "steady_roll": m["steady_roll"], "steady_roll_error": m["steady_roll_error"]}
    if course.turn and not math.isfinite(course.push_end):
        row["max_abs_roll_dev"] = max_roll_about_balance(run.trace, run.sim.robot.g)
    if math.isfinite(course.push_end) and m["status"] != "ok":
        row["settle"] = math.inf
    elif math.isfinite(course.push_end):
        t = np.asarray(run.trace["t"])
        roll = np.asarray(run.trace["roll"])
        if course.turn:
            # the balance angle of the steady window (the instantaneous one carries the tyres' +/-0.02 rad jitter)
            row["settle"] = settle_time(t, roll - m["steady_roll_balance"], course.push_end, 0.01)
        else:
            row["settle"] = settle_time(t, roll, course.push_end, 0.01)
    return row


def judge(course: Course, row: dict[str, Any], locked: dict[str, Any]) -> list[str]:
    """The bar of issue 14 for one controller's row; returns the failures (empty: passes)."""
    fails = []
    mx = row["max_abs_roll"]
    if row["status"] != "ok":
        fails.append(f"status {row['status']}")
    if row["stop_time"] > 0.5 or row["stop_at_end"]:
        fails.append(f"on the stop {row['stop_time']:.2f} s")
    if math.isfinite(course.push_end):
        if course.turn:
            if not row["settle"] <= 2.0:
                fails.append(f"balance angle regained after {row['settle']:.2f} s > 2")
        elif course.force == 100.0:
            if not mx <= 0.1:
                fails.append(f"max |roll| {mx:.3f} > 0.1")
            if not row["settle"] <= 1.5:
                fails.append(f"under 0.01 rad after {row['settle']:.2f} s > 1.5")
        return fails
    # turning courses: roll about the turn's balance angle, the locked robot's too (docs/courses.md)
    key, what = ("max_abs_roll_dev", "max |roll - balance|") if "max_abs_roll_dev" in row else ("max_abs_roll",
                                                                                                  "max |roll|")
    mx = row[key]
    if locked["fell"]:
        if not mx <= 0.05:
            fails.append(f"{what} {mx:.3f} > 0.05 (locked falls)")
    elif not mx <= 0.5 * locked[key]:
        fails.append(f"{what} {mx:.3f} > 0.5 x locked {locked[key]:.3f}")
    steady = row["steady_roll_error"] if course.turn else row["steady_roll"]
    if not abs(steady) <= 0.005:
        fails.append(f"steady |roll| {abs(steady):.4f} > 0.005")
    if course.name == "bump-edge-3cm-1.11-left" and not mx <= 0.014:
        fails.append(f"paper bump {mx:.3f} > 0.014")
    return fails
