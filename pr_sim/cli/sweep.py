"""`pr-sim sweep SCENARIO --set KEY=V1,V2,...`: every combination of values, in parallel processes."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

MAX_FAILURES_SHOWN = 20


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run the Cartesian product of parameter values in parallel processes",
                       description="Run every combination of the values given with --set, each in its own "
                                   "folder DIR/KEY=V,KEY2=W/, and write DIR/summary.csv. Exit 0 if every run "
                                   "held its bounds, 1 otherwise, 2 on bad input (nothing run).")
    p.add_argument("scenario", help="scenario name (see `pr-sim list`) or path to a .toml file")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a swept parameter and its comma-separated values (repeatable; a single value "
                        "is allowed); `pr-sim list --params` lists the parameters")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the sensor noise for every run (or sweep it with --set seed=1,2,3)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: the number of CPUs)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default out/SCENARIO-sweep)")
    p.add_argument("--overwrite", action="store_true", help="replace earlier runs in the output folders")
    p.add_argument("--recording", action="store_true", help="also write recording.rrd for every run (off by default)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.experiment.sweep import parse_axes, run_sweep, summary_table

    axes = parse_axes(args.sets)
    fixed = {"seed": str(args.seed)} if args.seed is not None else {}
    out = args.out or Path("out") / f"{Path(args.scenario).stem}-sweep"
    res = run_sweep(args.scenario, axes, out, fixed=fixed, workers=args.workers, overwrite=args.overwrite,
                    recording=args.recording)
    print(summary_table(res.keys, res.combos, res.rows))
    n_ok = sum(bool(r["passed"]) for r in res.rows)
    print(f"\n{len(res.rows)} run(s), {n_ok} passed, {len(res.rows) - n_ok} failed; "
          f"{res.wall_s:.1f} s ({res.startup_s:.1f} s imports and validation, "
          f"{res.run_wall_s:.1f} s running on {res.workers} worker(s)) "
          f"-> {res.out / 'summary.csv'}")
    failed = [(c, r) for c, r in zip(res.combos, res.rows) if not r["passed"]]
    for c, r in failed[:MAX_FAILURES_SHOWN]:
        label = ",".join(f"{k}={v}" for k, v in c.items())
        print(f"  FAILED {label}: {r['status']}" + (f" ({r['reason']})" if r["reason"] else ""), file=sys.stderr)
    if len(failed) > MAX_FAILURES_SHOWN:
        print(f"  ... and {len(failed) - MAX_FAILURES_SHOWN} more (see summary.csv)", file=sys.stderr)
    return 0 if res.passed else 1
