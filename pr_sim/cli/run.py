"""`pr-sim run SCENARIO`: one headless run into an output folder."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pr_sim.cli.args import add_no_recording, add_set_args, out_path, overrides
from pr_sim.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a scenario headless and write metrics, trace and recording")
    p.add_argument("scenario", help="scenario name (see `pr-sim list`) or path to a .toml file")
    add_set_args(p)
    p.add_argument("--out", type=out_path, default=None, help="output folder (default out/SCENARIO)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier run in the output folder")
    add_no_recording(p, "do not write recording.rrd")
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer on the run")
    p.add_argument("--connect", nargs="?", const="rerun+http://127.0.0.1:9876/proxy", default=None,
                   metavar="ADDR", help="stream to a running Rerun viewer (default localhost)")
    p.add_argument("--compare", default=None, metavar="KEY=V1,V2,...",
                   help="run each value of KEY and write all variants into one recording")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.io.lock import lock_dir
    from pr_sim.experiment.outputs import stream_to_viewer, write
    from pr_sim.experiment.longrun import is_long, run_long
    from pr_sim.experiment.runner import finish, precheck, prepare
    from pr_sim.io.signals import hold_signals

    ov = overrides(args)
    out = args.out or Path("out") / Path(args.scenario).stem
    if args.compare:
        try:
            from pr_sim.experiment.compare import run_compare
        except ModuleNotFoundError as exc:
            if exc.name != "pr_sim.experiment.compare":
                raise
            raise InputError("--compare is not available in this version of pr-sim (no pr_sim.experiment.compare)") from None

        return run_compare(args.scenario, ov, args.compare, out, overwrite=args.overwrite,
                           spawn=args.spawn, connect=args.connect, recording=not args.no_recording)
    precheck(args.scenario, ov)  # bad values before any folder is made or user file imported
    # The folder is this run's (locked) from before any user file is imported until its files are in place.
    with lock_dir(out, args.overwrite), hold_signals(defer=False) as hold:
        sc, params, sim = prepare(args.scenario, ov)  # every input error before anything is written
        if is_long(sim):  # recorded, derived and written in chunks: memory that does not grow with its length
            run = run_long(sc, ov, params, sim, out, after_loop=hold.defer)
        else:
            run = finish(sc, ov, params, sim, after_loop=hold.defer)  # a Ctrl-C after the loop waits for the files
            write(run, out, overwrite=True, recording=not args.no_recording)
        print_summary(run, out)
    if (args.spawn or args.connect) and not is_long(sim):  # streaming may wait for a viewer: interruptible
        stream_to_viewer(run, args.spawn, args.connect)
    return 0 if run.passed else 1


def print_summary(run, out: Path) -> None:
    m = run.metrics
    rt = m["t_end"] / run.wall_s if run.wall_s else float("nan")
    print(f"{run.scenario.name}: status={m['status']} t_end={m['t_end']:.3f} s "
          f"({run.wall_s:.2f} s wall, {rt:.0f}x real time) -> {out}")
    keys = ("max_abs_roll", "steady_roll", "steady_roll_balance", "steady_a_y", "steady_a_y_true",
            "steady_v", "steady_omega", "min_fz")
    print("  " + "  ".join(f"{k}={m[k]:.4g}" for k in keys if isinstance(m.get(k), float)))
    if run.result.reason:
        print(f"  reason: {' '.join(run.result.reason.split())}")
    for r in run.checks:
        if not r["pass"]:
            print(f"  FAILED bound {r['metric']} {r['op']} {r['limit']}: measured {r['value']}", file=sys.stderr)
