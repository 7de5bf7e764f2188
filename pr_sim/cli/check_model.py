"""`pr-sim check-model [FILE ...]`: a model compiles and steps 1 s under random controls with no MuJoCo warning."""
from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check-model", help="check MJCF scenes: compile, required names, 1 s of random "
                                           "control noise with no MuJoCo warning (all packaged scenes by default)")
    p.add_argument("files", nargs="*", type=Path, help="MJCF scene files (default: every packaged scene)")
    p.add_argument("--duration", type=float, default=1.0, help="simulated seconds (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the control noise")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.errors import InputError
    from pr_sim.sim.model_check import check_model, load_checked, packaged_scenes

    if not (0.0 < args.duration <= 3600.0):
        raise InputError(f"--duration must be in (0, 3600] s, got {args.duration}")
    files = args.files or packaged_scenes()
    models = [load_checked(f) for f in files]  # every bad file refused before any is stepped
    reports = [check_model(f, args.duration, args.seed, model=m) for f, m in zip(files, models)]
    for r in reports:
        print(f"{r.path}: {'ok' if r.ok else 'FAIL'} ({r.steps} steps)" + "".join(f"; {p}" for p in r.problems))
    return 0 if all(r.ok for r in reports) else 1
