"""`pr-sim courses`: run the course suite of issue 14 for each controller; write a table and a PNG."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("courses", help="run the course suite (bumps, ramps, kerbs, cross-slopes, rough ground, "
                                       "pushes) for each controller",
                       description="Expand scenarios/suites/courses.toml into courses, run each for every "
                                   "controller and the locked robot, judge them against the bar of issue 14 and "
                                   "write DIR/courses.md (max |roll| table), DIR/courses.png and "
                                   "DIR/courses.json. Exit 0 if the new loop passes every course run, 1 if not.")
    p.add_argument("--ci", action="store_true", help="only the courses CI checks (tests/test_courses.py)")
    p.add_argument("--only", default=None, metavar="TEXT", help="only courses whose name contains TEXT")
    p.add_argument("--controllers", default="robust,printed,roll-angle,locked",
                   help="comma-separated: robust (the new loop, its yaw damped through the wheel that grips), "
                        "robust-heading (the new loop with the heading hold alone), robust-rate (the new loop with "
                        "Fig. 4's yaw-rate C_omega), printed, guard, roll-angle, locked (default: robust, printed, "
                        "roll-angle, locked)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=1, help="courses run in this many processes (default 1)")
    p.add_argument("--out", type=Path, default=Path("out") / "courses", help="output folder (default out/courses)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.errors import InputError
    from pr_sim.experiment.course_run import run_suite
    from pr_sim.experiment.courses import CONTROLLERS, expand
    from pr_sim.io.atomic import write_json
    from pr_sim.io.course_report import failures, write_png, write_table

    ctrls = [c.strip() for c in args.controllers.split(",") if c.strip()]
    bad = [c for c in ctrls if c not in CONTROLLERS]
    if bad or not ctrls:
        raise InputError(f"unknown controller '{bad[0] if bad else ''}' in --controllers; accepted: "
                         f"{', '.join(CONTROLLERS)}")
    if not 1 <= args.jobs <= 64:
        raise InputError(f"--jobs must be 1 to 64, got {args.jobs}")
    courses = [c for c in expand() if (c.ci or not args.ci) and (args.only is None or args.only in c.name)]
    if not courses:
        raise InputError("no course matches --only/--ci")
    args.out.mkdir(parents=True, exist_ok=True)

    def show(r: dict) -> None:
        print(f"{r['course']:<34} " + " ".join(f"{c}={r[c]['max_abs_roll']:.3f}{'x' if r[c]['fails'] else ''}"
                                               for c in ctrls), flush=True)

    results = run_suite(courses, ctrls, seed=args.seed, progress=show, jobs=args.jobs)
    cols = list(dict.fromkeys([*ctrls, "locked"]))
    write_table(args.out / "courses.md", results, cols)
    write_png(args.out / "courses.png", results, cols)
    write_json(args.out / "courses.json", {"courses": results})
    main_ctrl = ctrls[0]
    fails = failures(results, main_ctrl) if main_ctrl != "locked" else []
    print(f"{len(results)} course(s); {main_ctrl} fails {len(fails)} -> {args.out}/courses.md, courses.png")
    for f in fails:
        print(f"  FAILED {f}", file=sys.stderr)
    return 0 if not fails else 1
