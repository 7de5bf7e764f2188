"""Argument helpers shared by subcommands."""
from __future__ import annotations

import argparse
from typing import Any

from pr_sim.experiment.params import parse_set


def add_set_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario parameter (repeatable); `pr-sim list --params` lists them")
    p.add_argument("--seed", type=int, default=None, help="seed of the sensor noise (same as --set seed=N)")


def overrides(args: argparse.Namespace) -> dict[str, Any]:
    ov: dict[str, Any] = {}
    for item in args.sets:
        k, v = parse_set(item)
        ov[k] = v
    if args.seed is not None:
        ov["seed"] = str(args.seed)
    return ov


def add_no_recording(p: argparse.ArgumentParser, help: str) -> None:
    """``--no-recording`` (the Rerun file); ``--no-rerun``, its old name, is still accepted."""
    p.add_argument("--no-recording", dest="no_recording", action="store_true", help=help)
    p.add_argument("--no-rerun", dest="no_recording", action="store_true", help=argparse.SUPPRESS)
