"""`pr-sim design-roll`: re-run the design of C_roll (Kp, Kd, roll-off, observer bandwidth) on the linearised MuJoCo plants."""
from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design-roll", help="re-run the roll-gain design (grid search, 3-8 min) and print the "
                                           "chosen gains with their margins",
                       description="Grid search of C_fb's Kp, Kd and roll-off and of the disturbance observer's bandwidth on the "
                                   "linearised MuJoCo roll loop "
                                   "(straight drive and turn 1) for gain margins >= 6 dB up and down, phase "
                                   "margin >= 35 deg and crossover >= 6.28 rad/s (pr_sim.design.roll_design).")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.design import analysis as an
    from pr_sim.design.roll_design import design_gains, report
    from pr_sim.experiment.plants import design_cases

    best, feasible = design_gains(design_cases(), verbose=True)
    print(json.dumps(an._jsonable(report(best, an.paper_cases())), indent=2))
    print(f"{len(feasible)} feasible grid points", file=sys.stderr)
    return 0
