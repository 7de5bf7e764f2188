"""`pr-sim check [SCENARIO ...]`: run scenarios and compare their metrics with their bounds."""
from __future__ import annotations

import argparse
import sys
from pr_sim.status import Status


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="run scenarios (all by default) and check their bounds")
    p.add_argument("scenarios", nargs="*", help="scenario names or .toml paths (default: all in scenarios/)")
    p.add_argument("--seed", type=int, default=None, help="seed for every run")
    p.add_argument("--isolate", action="store_true", help="run each controller in a separate process (isolate = true)")
    p.set_defaults(func=main)


def fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def main(args: argparse.Namespace) -> int:
    from pr_sim.experiment.runner import finish, prepare
    from pr_sim.experiment.scenario import available

    names = args.scenarios or available()
    ov = {"seed": str(args.seed)} if args.seed is not None else {}
    if args.isolate:
        ov["isolate"] = "true"
    prepared = [prepare(n, ov) for n in names]  # refuse bad input before running anything
    failed = []
    print(f"{'scenario':26s} {'metric':22s} {'bound':>18s} {'measured':>12s}  result")
    for n, (sc, params, sim) in zip(names, prepared):
        run = finish(sc, ov, params, sim)
        for r in run.checks:
            bound = f"{r['op']} {fmt(r['limit'])}"
            print(f"{n:26s} {r['metric']:22s} {bound:>18s} {fmt(r['value']):>12s}  {'ok' if r['pass'] else 'FAIL'}")
            if not r["pass"]:
                failed.append((n, r))
        sys.stdout.flush()
        if run.result.status == Status.INTERRUPTED:  # Ctrl-C / SIGTERM: stop here, do not start the next
            print(f"pr-sim: check interrupted during {n} ({run.result.reason})", file=sys.stderr)
            return 1
    if failed:
        print(f"\n{len(failed)} bound(s) failed:", file=sys.stderr)
        for n, r in failed:
            print(f"  {n}: {r['metric']} {r['op']} {fmt(r['limit'])}, measured {fmt(r['value'])}", file=sys.stderr)
        return 1
    print(f"\nall {len(names)} scenario(s) within bounds")
    return 0
