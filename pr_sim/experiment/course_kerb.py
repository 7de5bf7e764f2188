"""The 3 cm kerb at 1.5 m/s (issue 14): the landing strategies tried, run on any courses (docs/courses.md,
"The 3 cm kerb at 1.5 m/s: what the landing is, and what was tried").

``python -m pr_sim.experiment.course_kerb [--variants NAME,...] COURSE ...`` runs each course with the new
configuration (``robust``: lateral-accel-robust + the heading hold) changed as each variant says, judges it
against the bar (the locked robot's run on the same course) and prints one table row per course and variant.
A variant changes only study options that are off by default (``RobustParams.turn_ff*``, the heading hold's
``slip_damping``), set on the built controller before its first step; ``default`` is the configuration as it is.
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
}
"""Study variants: the heading hold's ``slip_damping`` and the roll loop's ``turn_ff`` options (see
controllers/yaw_heading.py and controllers/roll_robust.py)."""


def _apply(sim: Any, variant: dict[str, Any]) -> None:
    """Set a variant's options on the built Fig. 4 controller (before its first step, whose reset reads them)."""
    c = sim.controller
    rest = dict(variant)
    if "slip_damping" in rest:
        c.yaw.slip_damping = rest.pop("slip_damping")
    if rest:
        c.roll.params = replace(c.roll.params, **rest)


def variant_row(course: Any, variant: str, locked: dict[str, Any], seed: int = 0) -> dict[str, Any]:
    """One course with one variant: the course summary with ``fails`` (the bar) and ``status``."""
    from pr_sim.experiment.courses import CONTROLLERS, judge, summarize
    from pr_sim.experiment.runner import finish, prepare, split_blocks

    overrides = {**CONTROLLERS["robust"], "seed": seed}
    sc, params, sim = prepare(course.scenario, overrides, from_text=False)
    _apply(sim, VARIANTS[variant])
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
