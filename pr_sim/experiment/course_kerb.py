"""The 3 cm kerb at 1.5 m/s (issue 14): the landing strategies tried, run on any courses (docs/courses.md,
"The 3 cm kerb at 1.5 m/s: what the landing is, and what was tried").

``python -m pr_sim.experiment.course_kerb [--variants NAME,...] COURSE ...`` runs each course with the previous
configuration (``robust-heading``: lateral-accel-robust + the heading hold) changed as each variant says, judges
it against the bar (the locked robot's run on the same course) and prints one table row per course and variant.
A variant changes study options that are off by default (``RobustParams.turn_ff*``, the heading hold's
``slip_damping``, the grip block's ``grip_gain``), set on the built controller before its first step, or the
yaw block (``yaw_controller``); ``default`` is ``robust-heading`` as it is, ``grip`` the new configuration
(``robust``: the yaw damped through the wheel that grips, controllers/yaw_grip.py).
"""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "yaw-gyro": {"slip_damping": "gyro"},
    "yaw-saturated": {"slip_damping": "saturated"},
    "turn-ff": {"turn_ff": True},
    "yaw-gyro+turn-ff": {"slip_damping": "gyro", "turn_ff": True},
    "yaw-gyro+turn-ff-hold": {"slip_damping": "gyro", "turn_ff": True, "turn_ff_gate": "hold"},
    "yaw-saturated+turn-ff": {"slip_damping": "saturated", "turn_ff": True},
    "yaw-saturated+turn-ff-min": {"slip_damping": "saturated", "turn_ff": True, "turn_ff_v": "min"},
    "grip": {"yaw_controller": "grip"},
    "grip-1": {"yaw_controller": "grip", "grip_gain": 1.0},
    "grip-1.5": {"yaw_controller": "grip", "grip_gain": 1.5},
    "grip-3": {"yaw_controller": "grip", "grip_gain": 3.0},
    "grip+turn-ff-hold": {"yaw_controller": "grip", "turn_ff": True, "turn_ff_gate": "hold"},
    "grip+turn-ff-zero": {"yaw_controller": "grip", "turn_ff": True, "turn_ff_gate": "zero"},
    "grip+turn-ff": {"yaw_controller": "grip", "turn_ff": True},
}
"""Study variants: the heading hold's ``slip_damping``, the roll loop's ``turn_ff`` options and the grip block's
``grip_gain`` (see controllers/yaw_heading.py, controllers/roll_robust.py and controllers/yaw_grip.py)."""


def _apply(sim: Any, variant: dict[str, Any]) -> None:
    """Set a variant's options on the built Fig. 4 controller (before its first step, whose reset reads them)."""
    c = sim.controller
    rest = dict(variant)
    for key in ("slip_damping", "grip_gain"):
        if key in rest:
            setattr(c.yaw, key, rest.pop(key))
    if rest:
        c.roll.params = replace(c.roll.params, **rest)


def variant_row(course: Any, variant: str, locked: dict[str, Any], seed: int = 0) -> dict[str, Any]:
    """One course with one variant: the course summary with ``fails`` (the bar) and ``status``."""
    from pr_sim.experiment.courses import CONTROLLERS, judge, summarize
    from pr_sim.experiment.runner import finish, prepare, split_blocks

    v = dict(VARIANTS[variant])
    yaw = {k: v.pop(k) for k in list(v) if k == "yaw_controller"}  # a block choice, not a study option
    overrides = {**CONTROLLERS["robust-heading"], "seed": seed, **yaw}
    sc, params, sim = prepare(course.scenario, overrides, from_text=False)
    _apply(sim, v)
    run = finish(sc, split_blocks(overrides)[0], params, sim)
    row = summarize(course, run)
    row["fails"] = judge(course, row, locked)
    return row


def main(argv: Sequence[str] | None = None) -> int:
    from pr_sim.experiment.courses import CONTROLLERS, expand, summarize
    from pr_sim.experiment.runner import execute

    ap = argparse.ArgumentParser(prog="python -m pr_sim.experiment.course_kerb", description=__doc__.split("\n")[0])
    ap.add_argument("courses", nargs="+")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated, of: " + ", ".join(VARIANTS))
    a = ap.parse_args(argv)
    allc = {c.name: c for c in expand()}
    names = [v for v in a.variants.split(",") if v]
    bad = [n for n in a.courses if n not in allc] + [v for v in names if v not in VARIANTS]
    if bad:
        ap.error(f"unknown course or variant '{bad[0]}'")
    print("| course | variant | max \\|roll\\| [rad] | status | fails |\n|---|---|---|---|---|")
    for n in a.courses:
        course = allc[n]
        locked = summarize(course, execute(course.scenario, {**CONTROLLERS["locked"], "seed": 0}, from_text=False))
        for v in names:
            r = variant_row(course, v, locked)
            print(f"| {n} | {v} | {r['max_abs_roll']:.3f} | {r['status']} | {'; '.join(r['fails']) or 'passes'} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
