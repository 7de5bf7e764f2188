"""`pr-sim run SCENARIO`: one headless run into an output folder, ending with one verdict line."""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pr_sim.cli.args import add_no_recording, add_set_args, out_path, overrides
from pr_sim.cli.progress import Progress, add_output_args, progress_enabled, quiet_stdout
from pr_sim.errors import InputError, one_line
from pr_sim.experiment.verdict import default_out, steady_warning, verdict

if TYPE_CHECKING:
    from pr_sim.experiment.record_child import RecordingChild
    from pr_sim.experiment.run import Run


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a scenario headless and write metrics, trace and recording",
                       description="Run a scenario and write metrics.json, trace.parquet and recording.rrd. "
                                   "The last line is the verdict: PASS, FAIL (n of m bounds), or the status "
                                   "(e.g. FELL); exit 0 for PASS, 1 otherwise, 2 for bad input.")
    p.add_argument("scenario", help="scenario name (see `pr-sim list`) or path to a .toml file")
    add_set_args(p)
    p.add_argument("--out", type=out_path, default=None,
                   help="output folder (default out/SCENARIO, or out/SCENARIO-HASH with --set or --compare)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier run in the output folder")
    add_no_recording(p, "do not write recording.rrd")
    p.add_argument("--no-bounds", action="store_true",
                   help="do not judge the scenario's bounds (exploratory work): the verdict is the status")
    p.add_argument("--spawn", action="store_true", help="open a Rerun viewer (on 127.0.0.1) and stream the run to it")
    p.add_argument("--connect", nargs="?", const="rerun+http://127.0.0.1:9876/proxy", default=None,
                   metavar="ADDR", help="stream to a running Rerun viewer (default localhost)")
    p.add_argument("--viewer-port", type=int, default=None, metavar="PORT",
                   help="port of the viewer --spawn starts (default 9876; one already there is reused)")
    p.add_argument("--compare", default=None, metavar="KEY=V1,V2,...",
                   help="run each value of KEY and write all variants into one recording")
    add_output_args(p)
    p.set_defaults(func=main)


def _check_args(args: argparse.Namespace) -> None:
    if args.viewer_port is not None and not 1 <= args.viewer_port <= 65535:
        raise InputError(f"--viewer-port must be in [1, 65535], got {args.viewer_port}")
    if args.viewer_port is not None and not args.spawn:
        raise InputError("--viewer-port needs --spawn")


def main(args: argparse.Namespace) -> int:
    from pr_sim.cli import exit as cli_exit
    from pr_sim.experiment.record_child import RecordingChild, worth_a_child

    # In a `pr-sim` process with a core to spare, a child imports Rerun from now on and writes the recording
    # when the run is over (main() called in-process, or a busy machine: written here).
    wanted = cli_exit.STANDALONE and not (args.no_recording or args.compare)
    child = RecordingChild() if wanted and worth_a_child() else None
    with _reaped(child):
        return _main(args, child)


def _main(args: argparse.Namespace, child: RecordingChild | None) -> int:
    _check_args(args)
    ov = overrides(args)
    extra = " ".join(x for x in (f"--compare {args.compare}" if args.compare else "",
                                 "--no-bounds" if args.no_bounds else "") if x)
    out = args.out or default_out(args.scenario, ov, extra)
    if args.compare:
        from pr_sim.experiment.compare import run_compare

        with quiet_stdout(args.quiet):
            line, code = run_compare(args.scenario, ov, args.compare, out, overwrite=args.overwrite,
                                     spawn=args.spawn, connect=args.connect, recording=not args.no_recording,
                                     judge=not args.no_bounds, port=args.viewer_port,
                                     progress=_bar_factory(args))
        print(line)
        return code
    with quiet_stdout(args.quiet):
        run, long = _run(args, ov, out, child)
    if (args.spawn or args.connect) and not long:  # streaming may wait for a viewer: interruptible
        from pr_sim.experiment.outputs import stream_to_viewer

        stream_to_viewer(run, args.spawn, args.connect, port=args.viewer_port, files=out, quiet=args.quiet)
    line, code = verdict(run.status, run.result.reason, run.checks, judged=not args.no_bounds)
    print(line)
    return code


def _bar_factory(args: argparse.Namespace) -> Callable[[str], Progress] | None:
    """Progress lines for --compare's variants, or None when progress is off."""
    if not progress_enabled(args):
        return None
    return lambda label: Progress(label, True, unit="s simulated")


def _run(args: argparse.Namespace, ov: dict[str, Any], out: Path,
         child: RecordingChild | None = None) -> tuple[Run, bool]:
    """The run and its files; (run, recorded in chunks)."""
    from pr_sim.experiment.longrun import is_long, run_long
    from pr_sim.experiment.outputs import write
    from pr_sim.experiment.runner import finish, precheck, prepare
    from pr_sim.io.lock import lock_dir
    from pr_sim.io.signals import hold_signals

    precheck(args.scenario, ov)  # bad values before any folder is made or user file imported
    # The folder is this run's (locked) from before any user file is imported until its files are in place.
    with lock_dir(out, args.overwrite), hold_signals(defer=False) as hold:
        sc, params, sim = prepare(args.scenario, ov)  # every input error before anything is written
        if args.no_bounds:
            sc = dataclasses.replace(sc, bounds={})
        warning = steady_warning(params)
        if warning and not args.quiet:
            print(f"pr-sim: warning: {warning}", file=sys.stderr)
        long = is_long(sim)
        if long and child is not None:  # recorded in chunks, in this process
            child.close()
        if long:  # recorded, derived and written in chunks: memory that does not grow with its length
            run = run_long(sc, ov, params, sim, out, after_loop=hold.defer, recording=not args.no_recording)
        else:
            bar = Progress(sc.name, progress_enabled(args), unit="s simulated")
            try:  # a Ctrl-C after the loop waits for the files
                run = finish(sc, ov, params, sim, after_loop=hold.defer, progress=bar.update if bar.enabled else None)
            finally:
                bar.close()
            write(run, out, overwrite=True, recording=not args.no_recording, recorder=child)
        print_summary(run, out)
    return run, long


def _reaped(child: RecordingChild | None) -> contextlib.AbstractContextManager[object]:
    """The recording child started for the block and reaped after it (or nothing, without a recording)."""
    return child if child is not None else contextlib.nullcontext()


def print_summary(run: Run, out: Path) -> None:
    m = run.metrics
    rt = m["t_end"] / run.wall_s if run.wall_s else float("nan")
    print(f"{run.scenario.name}: status={m['status']} t_end={m['t_end']:.3f} s "
          f"({run.wall_s:.2f} s wall, {rt:.0f}x real time)")
    keys = ("max_abs_roll", "steady_roll", "steady_roll_balance", "steady_a_y", "steady_a_y_true",
            "steady_v", "steady_omega", "min_fz")
    print("  " + "  ".join(f"{k}={m[k]:.4g}" for k in keys if isinstance(m.get(k), float) and not math.isnan(m[k])))
    follow = ("follow_error_rms", "min_person_distance", "person_lost_time", "max_transient_a_y", "min_support_margin")
    if any(isinstance(m.get(k), float) and not math.isnan(m[k]) for k in follow[:3]):  # a person led the run
        print("  " + "  ".join(f"{k}={m[k]:.4g}" for k in follow if isinstance(m.get(k), float)))
    if run.result.reason:
        print(f"  reason: {one_line(run.result.reason)}")
    for r in run.checks:
        if not r["pass"]:
            print(f"  FAILED bound {r['metric']} {r['op']} {r['limit']}: measured {r['value']}")
    print(f"  output: {out}")
