"""`pr-sim replay DIR [--out DIR2] [--overwrite] [--no-recording]`: repeat a run from its own output.

Reads ``DIR/metrics.json`` (written by ``pr-sim run``), warns on stderr if it
was written by another pr-sim, MuJoCo or NumPy version or if a model or
controller file it read has changed since, runs the same scenario again with
the stored parameters, disturbances, bounds and seed, and compares the new
trace with ``DIR/trace.parquet`` bit for bit.

Everything the run needs is taken from metrics.json: the scenario file need
not exist any more (nor be unchanged). Relative paths of a model or a
controller file are resolved against the folder the first run was started
from (``cwd`` in metrics.json).

Nothing is written unless ``--out`` is given. Exit status: 0 = identical,
1 = the traces differ, 2 = DIR does not hold a readable run (or bad input).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pr_sim.cli.args import add_no_recording
from pr_sim.errors import InputError, one_line
from pr_sim.status import Status


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="repeat a run from DIR/metrics.json and check its trace is bit-identical")
    p.add_argument("dir", type=Path, metavar="DIR", help="output folder of an earlier `pr-sim run`")
    p.add_argument("--out", type=Path, default=None,
                   help="also write the repeated run into this folder (default: write nothing)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier run in the --out folder")
    add_no_recording(p, "with --out: do not write recording.rrd")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.experiment.replay import (common_rows, compare_traces, file_warnings, load_record, replay_inputs,
                                          version_warnings)
    from pr_sim.io.atomic import prepare_dir
    from pr_sim.io.trace import read_parquet
    from pr_sim.experiment.outputs import write
    from pr_sim.experiment.runner import finish, prepare
    from pr_sim.io.signals import hold_signals

    d: Path = args.dir
    rec = load_record(d)
    trace_path = d / "trace.parquet"
    if not trace_path.is_file():
        raise InputError(f"{d} holds no trace.parquet to compare with")
    try:
        old = read_parquet(trace_path)
    except Exception as exc:  # pyarrow raises its own error types
        raise InputError(f"cannot read {trace_path}: {one_line(exc)}") from None
    for w in version_warnings(rec) + file_warnings(rec):
        print(f"pr-sim: warning: {w}", file=sys.stderr)
    sc, params = replay_inputs(rec, d)
    try:
        sc, params, sim = prepare(sc, params, from_text=False)
    except InputError as exc:
        raise InputError(f"cannot repeat the run in {d}: {exc}") from None
    if args.out is not None:
        prepare_dir(args.out, args.overwrite)
    overrides = rec.get("overrides") if isinstance(rec.get("overrides"), dict) else {}
    with hold_signals(defer=False) as hold:  # as in `pr-sim run`: after the loop, a Ctrl-C waits for the files
        run = finish(sc, overrides, params, sim, after_loop=hold.defer)
        was_cut = rec.get("status") == Status.INTERRUPTED
        diffs = compare_traces(old, common_rows(old, run.trace)[0] if was_cut else run.trace)
        run.extra.update({"rerun_of": str(d.resolve()), "rerun_identical": not diffs})
        if args.out is not None:
            write(run, args.out, overwrite=True, recording=not args.no_recording)
    if run.result.status == Status.INTERRUPTED and rec.get("status") != Status.INTERRUPTED:
        print(f"pr-sim: rerun of {d} interrupted at t = {run.metrics['t_end']:.3f} s: no verdict", file=sys.stderr)
        return 1
    n = len(next(iter(old.values()))) if old else 0
    m = run.metrics
    head = f"rerun of {d} ({sc.name}, seed {params['seed']}): status={m['status']} t_end={m['t_end']:.3f} s"
    if rec.get("status") not in (None, m["status"]):
        head += f" (was {rec['status']})"
    if not diffs and was_cut:
        print(f"{head}: the {n} rows the interrupted run has are identical bit for bit ({len(old)} columns)")
        return 0
    if not diffs:
        print(f"{head}: trace identical bit for bit ({n} rows x {len(old)} columns)")
        return 0
    print(f"{head}: trace DIFFERS ({len(diffs)} difference(s))")
    for line in diffs[:10]:
        print(f"  {line}")
    if len(diffs) > 10:
        print(f"  ... and {len(diffs) - 10} more")
    return 1
