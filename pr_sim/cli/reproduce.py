"""`pr-sim reproduce [--out DIR]`: the paper's experiments, Figs. 7, 8, 9, 12 and report.md."""
from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="run every experiment of the paper; figures and a paper-vs-simulation table")
    p.add_argument("--out", type=Path, default=Path("out/reproduce"), help="output folder (default out/reproduce)")
    p.add_argument("--workers", type=int, default=None, help="parallel runs (default: one per core)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.io.atomic import prepare_dir
    from pr_sim.experiment.reproduce import reproduce

    prepare_dir(args.out, overwrite=True)
    res = reproduce(args.out, args.workers)
    print(res["report"])
    return 0
