"""`pr-sim check [SCENARIO ...]`: run scenarios and judge their bounds; reports for CI (JUnit XML, JSON)."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from pr_sim.cli.args import add_set_args, overrides
from pr_sim.cli.progress import Progress, add_output_args, progress_enabled, quiet_stdout
from pr_sim.errors import InputError
from pr_sim.status import Status


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="run scenarios (all by default) and check their bounds",
                       description="Run scenarios (all packaged ones by default) and check each bound. Prints "
                                   "one table row per bound, then one verdict line; exit 0 if every bound "
                                   "held, 1 otherwise, 2 for bad input. --junit and --json write reports for CI.")
    p.add_argument("scenarios", nargs="*", help="scenario names or .toml paths (default: all in scenarios/)")
    add_set_args(p)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="also write each scenario's run into DIR/SCENARIO (metrics, trace, recording)")
    p.add_argument("--overwrite", action="store_true", help="replace earlier runs in DIR")
    p.add_argument("--junit", type=Path, default=None, metavar="FILE",
                   help="write a JUnit XML report: one test case per scenario, one failure per failed bound")
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write every check as JSON")
    p.add_argument("--jobs", "-j", type=int, default=1, metavar="N", help="scenarios run in parallel (default 1)")
    add_output_args(p)
    p.set_defaults(func=main)


def fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _check_file_arg(opt: str, path: Path | None) -> None:
    if path is None:
        return
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{opt}: folder {parent} does not exist")
    if path.is_dir():
        raise InputError(f"{opt}: {path} is a folder")


def _one(name: str, ov: dict[str, Any], out: str | None) -> dict[str, Any]:
    """Run one scenario (in this process or a worker); what the reports need, picklable."""
    from pr_sim.experiment.outputs import write
    from pr_sim.experiment.runner import execute
    from pr_sim.experiment.verdict import verdict

    run = execute(name, ov)
    if out is not None:
        write(run, Path(out), overwrite=True)
    line, code = verdict(run.status, run.result.reason, run.checks)
    return {"scenario": name, "status": str(run.status), "reason": " ".join(run.result.reason.split()),
            "seed": run.params["seed"], "checks": run.checks, "passed": code == 0, "verdict": line,
            "wall_s": run.wall_s, "out": out}


def _run_all(names: list[str], ov: dict[str, Any], dirs: list[str | None], jobs: int, bar: Progress):
    """Yield each scenario's result in the order given (serially, or on ``jobs`` processes)."""
    if jobs <= 1 or len(names) <= 1:
        for i, (n, d) in enumerate(zip(names, dirs)):
            bar.message(f"{i}/{len(names)} done, running {n}")
            yield _one(n, ov, d)
        return
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=min(jobs, len(names))) as pool:
        futs = [pool.submit(_one, n, ov, d) for n, d in zip(names, dirs)]
        try:
            for i, f in enumerate(futs):
                bar.message(f"{i}/{len(names)} done")
                yield f.result()
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def main(args: argparse.Namespace) -> int:
    from pr_sim.experiment.runner import prepare
    from pr_sim.experiment.scenario import available
    from pr_sim.io.atomic import prepare_dir

    if args.jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {args.jobs}")
    _check_file_arg("--junit", args.junit)
    _check_file_arg("--json", args.json)
    names = args.scenarios or available()
    ov = overrides(args)
    for n in names:  # refuse bad input before running anything
        prepare(n, ov)
    dirs: list[str | None] = [None] * len(names)
    if args.out is not None:
        stems = [Path(n).stem for n in names]
        if len(set(stems)) != len(stems):
            raise InputError("--out: two scenarios share a name; check them in separate runs")
        dirs = [str(args.out / s) for s in stems]
        for d in dirs:
            prepare_dir(Path(d), args.overwrite)
    results = []
    with quiet_stdout(args.quiet), Progress("check", progress_enabled(args)) as bar:
        print(f"{'scenario':34s} {'metric':22s} {'bound':>18s} {'measured':>12s}  result")
        for r in _run_all(names, ov, dirs, args.jobs, bar):
            results.append(r)
            _print_rows(r)
            if r["status"] == Status.INTERRUPTED:  # Ctrl-C / SIGTERM: stop here, do not start the next
                print(f"pr-sim: check interrupted during {r['scenario']} ({r['reason']})", file=sys.stderr)
                break
        _print_failures(results)
    _write_reports(args, results)
    failed = [r for r in results if not r["passed"]]
    n_bounds = sum(len(r["checks"]) for r in results)
    n_failed = sum(not c["pass"] for r in results for c in r["checks"])
    if len(results) < len(names):
        print(f"INTERRUPTED ({len(results)} of {len(names)} scenarios run)")
        return 1
    if failed:
        print(f"FAIL ({n_failed} of {n_bounds} bounds, in {len(failed)} of {len(names)} scenarios)")
        return 1
    print(f"PASS ({len(names)} scenarios, {n_bounds} bounds)")
    return 0


def _print_rows(r: dict[str, Any]) -> None:
    n = r["scenario"]
    for c in r["checks"]:
        bound = f"{c['op']} {fmt(c['limit'])}"
        print(f"{n:34s} {c['metric']:22s} {bound:>18s} {fmt(c['value']):>12s}  {'ok' if c['pass'] else 'FAIL'}")
    sys.stdout.flush()


def _print_failures(results: list[dict[str, Any]]) -> None:
    failed = [(r["scenario"], c) for r in results for c in r["checks"] if not c["pass"]]
    if failed:
        print(f"\n{len(failed)} bound(s) failed:")
        for n, c in failed:
            print(f"  {n}: {c['metric']} {c['op']} {fmt(c['limit'])}, measured {fmt(c['value'])}")


def _write_reports(args: argparse.Namespace, results: list[dict[str, Any]]) -> None:
    from pr_sim.io.atomic import atomic_write, write_json

    if args.junit is not None:
        from pr_sim.io.junit import junit_xml

        text = junit_xml(results)
        atomic_write(args.junit, lambda p: p.write_text(text, encoding="utf-8"))
    if args.json is not None:
        write_json(args.json, {"passed": all(r["passed"] for r in results), "scenarios": results,
                               "cwd": os.getcwd()})
