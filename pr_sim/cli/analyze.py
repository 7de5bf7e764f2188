"""`pr-sim analyze [--out DIR]`: Nyquist diagram (Fig. 7) and margins of the roll loop."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from pr_sim.cli.progress import Progress, add_output_args, progress_enabled, quiet_stdout


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``analyze`` subcommand."""
    p = sub.add_parser("analyze", help="frequency-domain analysis of the roll loop (Fig. 7): "
                                       "Nyquist PNG and margins JSON")
    p.add_argument("--out", type=Path, default=Path("out/analyze"),
                   help="output directory (default: out/analyze)")
    p.add_argument("--paper-only", action="store_true",
                   help="analyse only the paper's 1-DOF model (skip the linearised MuJoCo plant)")
    add_output_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write nyquist.png and analysis.json; exit 0 if the compensated loop is stable on every plant.

    Exit status 1 if any compensated (derived-k) loop is unstable; the k = 0
    loops are expected to be unstable and do not count.
    """
    from pr_sim.errors import InputError
    from pr_sim.paths import is_dir, probe

    if probe(args.out, "--out") is not None and not is_dir(args.out, "--out"):
        raise InputError(f"--out {args.out} is a file, not a folder")
    try:  # before the analysis, not after it
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output folder {args.out}: {exc.strerror or exc}") from None
    if not os.access(args.out, os.W_OK | os.X_OK):
        raise InputError(f"output folder {args.out} is not writable")
    from pr_sim.design import analysis as an

    from pr_sim.experiment.plants import plant_cases

    bar = Progress("analyze", progress_enabled(args), show_after_s=0.0)
    bar.message("linearising the plants" if not args.paper_only else "the paper's model")
    cases = plant_cases(include_mujoco=not args.paper_only)
    bar.message(f"Nyquist analysis of {len(cases)} plants, figure and margins")
    result = an.write_report(args.out, cases=cases)
    bar.close()
    with quiet_stdout(args.quiet):
        for line in an.summary_lines(result):
            print(line)
        print(f"wrote {args.out / 'nyquist.png'} and {args.out / 'analysis.json'}")
    bad = [n for n, e in result["loops"].items() if n.endswith("/derived") and not e["stable"]]
    print(f"FAIL ({len(bad)} compensated loops unstable)" if bad else "PASS (every compensated loop is stable)")
    return 1 if bad else 0
