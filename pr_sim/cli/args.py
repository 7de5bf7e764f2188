"""Argument helpers shared by subcommands."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pr_sim.errors import InputError
from pr_sim.experiment.params import parse_set


def add_set_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario parameter (repeatable); `pr-sim list --params` lists them")
    p.add_argument("--seed", type=int, default=None, help="seed of the sensor noise (same as --set seed=N)")
    p.add_argument("--isolate", action="store_true",
                   help="run the controller in a separate process that sees only Measurements and references "
                        "(same as --set isolate=true)")


def overrides(args: argparse.Namespace) -> dict[str, Any]:
    ov: dict[str, Any] = {}
    for item in args.sets:
        k, v = parse_set(item)
        ov[k] = v
    if args.seed is not None:
        if "seed" in ov:
            raise InputError(f"--seed {args.seed} conflicts with --set seed={ov['seed']}; give one of them")
        ov["seed"] = str(args.seed)
    if getattr(args, "isolate", False):
        if "isolate" in ov:
            raise InputError(f"--isolate conflicts with --set isolate={ov['isolate']}; give one of them")
        ov["isolate"] = "true"
    return ov


def out_path(text: str) -> Path:
    """``--out``'s type: a non-empty folder path (an empty one would write into the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty (it would write into the current folder)")
    return Path(text)


def add_no_recording(p: argparse.ArgumentParser, help: str) -> None:
    """``--no-recording`` (the Rerun file); ``--no-rerun``, its old name, is still accepted."""
    p.add_argument("--no-recording", dest="no_recording", action="store_true", help=help)
    p.add_argument("--no-rerun", dest="no_recording", action="store_true", help=argparse.SUPPRESS)
