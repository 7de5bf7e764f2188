"""`pr-sim reproduce [--out DIR]`: the paper's experiments, Figs. 7, 8, 9, 12 and report.md."""
from __future__ import annotations

import argparse
from pathlib import Path

from pr_sim.cli.progress import add_output_args, progress_enabled, quiet_stdout


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="run every experiment of the paper; figures and a paper-vs-simulation table")
    p.add_argument("--out", type=Path, default=Path("out/reproduce"), help="output folder (default out/reproduce)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier reproduction in the output folder")
    p.add_argument("--workers", type=int, default=None, help="parallel runs (default: one per core)")
    add_output_args(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.errors import InputError
    from pr_sim.experiment.reproduce import reproduce
    from pr_sim.io.atomic import prepare_dir

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    held = [n for n in ("report.md", "analysis.json", "runs", "fig7-nyquist.png") if (args.out / n).exists()]
    if held and not args.overwrite:
        raise InputError(f"output folder {args.out} already holds a reproduction ({', '.join(held)}); use "
                         "--overwrite to replace it or choose another --out")
    prepare_dir(args.out, overwrite=args.overwrite)
    with quiet_stdout(args.quiet):
        res = reproduce(args.out, args.workers, progress=progress_enabled(args))
        print(res["report"])
        print(f"output: {args.out}")
    bad = [r for r in res["results"].values() if r["metrics"]["status"] not in ("ok", "fell")]
    print("DONE (figures and report written)" if not bad else f"FAIL ({len(bad)} runs ended early)")
    return 0 if not bad else 1
