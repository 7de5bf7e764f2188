"""`pr-sim sweep SCENARIO --set KEY=V1,V2 --vary KEY=uniform(a,b) --samples N`: a study from the command line."""
from __future__ import annotations

import argparse
from pathlib import Path

from pr_sim.cli.study import add_engine_args, finish, make_engine


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run a grid of values and random samples of a scenario in parallel",
                       description="Run every combination of the values given with --set (and, with --vary, "
                                   "--samples random draws per combination), each in its own folder, and write "
                                   "summary.parquet, summary.csv and report.md. It is a study (see `pr-sim "
                                   "study`) given on the command line: resumable, on the local pool or Dask. "
                                   "Exit 0 if every run held its bounds, 1 otherwise, 2 on bad input (nothing "
                                   "run), 128 + signal if stopped (the summary is written).")
    p.add_argument("scenario", help="scenario name (see `pr-sim list`) or path to a .toml file")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a grid axis and its comma-separated values (repeatable; a single value is allowed); "
                        "`pr-sim list --params` lists the parameters")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=SAMPLER",
                   help="a random axis: uniform(a,b), normal(mu,sigma), loguniform(a,b), randint(a,b), "
                        "choice([v1,v2]) (repeatable)")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help="random samples per grid combination (default 1; needs --vary)")
    p.add_argument("--study-seed", type=int, default=0, metavar="S", help="seed of the random draws (default 0)")
    p.add_argument("--seed", type=int, default=None,
                   help="noise seed of every run (or vary it: --set seed=1,2,3 or --vary seed=randint(0,999999))")
    p.add_argument("--heatmap", default=None, metavar="X,Y", help="the report's heat-map axes (default: the first two)")
    p.add_argument("--heatmap-of", default="passed", metavar="METRIC",
                   help="what the heat map shows: passed (pass rate, default) or a metric")
    add_engine_args(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.errors import InputError
    from pr_sim.experiment.study.execute import run_study
    from pr_sim.experiment.study.spec import Study, parse_grid, parse_vary

    grid, rnd = parse_grid(args.sets), parse_vary(args.vary)
    fixed = {"seed": str(args.seed)} if args.seed is not None else {}
    if args.samples is not None and args.samples < 1:
        raise InputError(f"--samples must be >= 1, got {args.samples}")
    hm = tuple(s.strip() for s in args.heatmap.split(",")) if args.heatmap else None
    study = Study(args.scenario, fixed, tuple(grid), tuple(rnd), args.samples or 1, args.study_seed,
                  heatmap=hm, heatmap_of=args.heatmap_of)
    out = args.out or Path("out") / f"{Path(args.scenario).stem}-sweep"
    res = run_study(study, out, engine=make_engine(args), overwrite=args.overwrite, recording=args.recording,
                    report=args.report)
    return finish(res)
