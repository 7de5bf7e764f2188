"""`pr-sim study FILE`: a study file's runs (grids and random samples) on the local pool or a Dask cluster."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

MAX_FAILURES_SHOWN = 20


def add_engine_args(p: argparse.ArgumentParser) -> None:
    """--engine, --workers, --scheduler, --cluster, --out, --overwrite, --recording, --no-report."""
    p.add_argument("--engine", choices=("local", "dask", "batch"), default=None,
                   help="where the runs run: local (a process pool), dask, or batch (many robots on --workers "
                        "threads of a worker process, compiled loop; docs/performance.md). Default: batch when "
                        "the runs share a model and every run's controller compiles, else local")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local pool: worker processes; batch: threads (default: the number of CPUs)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="dask: the scheduler of an existing cluster (`dask scheduler` / `dask worker`)")
    p.add_argument("--cluster", default=None, metavar="local:N",
                   help="dask: start a LocalCluster of N workers on 127.0.0.1 for this study")
    p.add_argument("--out", type=Path, default=None, help="output folder (a study in it already is resumed)")
    p.add_argument("--overwrite", action="store_true", help="replace what the output folder holds")
    p.add_argument("--recording", action="store_true", help="also write recording.rrd for every run (off by default)")
    p.add_argument("--no-report", dest="report", action="store_false",
                   help="write the summary only (no report.md and figures)")


def make_engine(args: argparse.Namespace) -> Any:
    from pr_sim.errors import InputError
    from pr_sim.experiment.study.engines import DaskEngine, LocalPool, parse_cluster

    engine = args.engine or ("dask" if (args.scheduler or args.cluster) else "auto")
    if engine in ("batch", "auto"):
        from pr_sim.experiment.study.batch_pool import AutoEngine, IsolatedBatch

        if args.scheduler or args.cluster:
            raise InputError("--scheduler and --cluster need --engine dask")
        if engine == "auto":
            return AutoEngine(args.workers)
        return IsolatedBatch(args.workers, reason="--engine batch")
    if engine == "local":
        if args.scheduler or args.cluster:
            raise InputError("--scheduler and --cluster need --engine dask")
        return LocalPool(args.workers)
    if args.workers is not None:
        raise InputError("--workers is for the local pool; with Dask use --cluster local:N")
    if args.scheduler and args.cluster:
        raise InputError("give --scheduler or --cluster, not both")
    return DaskEngine(args.scheduler, parse_cluster(args.cluster) if args.cluster else None)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="run a study file: grids and random samples over a scenario",
                       description="Run every run of a study file (TOML: scenario, [params], [grid], [random], "
                                   "samples, study_seed, [report]), write one folder per run, summary.parquet, "
                                   "summary.csv and report.md. The same study into the same folder resumes. "
                                   "Exit 0 if every run held its bounds, 1 otherwise, 2 on bad input (nothing "
                                   "run), 128 + signal if stopped (the summary is written).")
    p.add_argument("file", type=Path, help="the study file (.toml)")
    p.add_argument("--samples", type=int, default=None, metavar="N", help="override the file's samples")
    add_engine_args(p)
    p.set_defaults(func=main)


def finish(res: Any) -> int:
    """Print the closing lines; the exit status."""
    from pr_sim.experiment.study.report import wilson

    fin = [r for r in res.rows if r["status"] not in ("not-run", "interrupted")]
    k, n = sum(bool(r["passed"]) for r in fin), len(fin)
    lo, hi = wilson(k, n)
    rate = f"pass rate {k}/{n} = {k / n:.1%} (Wilson 95 %: {lo:.1%} to {hi:.1%})" if n else "no finished runs"
    print(f"{len(res.rows)} run(s), {rate}; {res.wall_s:.1f} s -> {res.out / 'summary.csv'}, "
          f"{res.out / 'report.md'}")
    failed = [(run, r) for run, r in zip(res.runs, res.rows) if not r["passed"]]
    for run, r in failed[:MAX_FAILURES_SHOWN]:
        print(f"  FAILED {run.name} {run.label}: {r['status']}" + (f" ({r['reason']})" if r["reason"] else ""),
              file=sys.stderr)
    if len(failed) > MAX_FAILURES_SHOWN:
        print(f"  ... and {len(failed) - MAX_FAILURES_SHOWN} more (see summary.csv)", file=sys.stderr)
    return 0 if res.passed else 1


def main(args: argparse.Namespace) -> int:
    import dataclasses

    from pr_sim.errors import InputError
    from pr_sim.experiment.study.execute import run_study
    from pr_sim.experiment.study.spec import load

    study = load(args.file)
    if args.samples is not None:
        try:
            study = dataclasses.replace(study, samples=args.samples)
        except InputError as exc:
            raise InputError(f"--samples: {exc}") from None
    engine = make_engine(args)
    out = args.out or Path("out") / args.file.stem
    res = run_study(study, out, engine=engine, overwrite=args.overwrite, recording=args.recording,
                    report=args.report)
    return finish(res)
