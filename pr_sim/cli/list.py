"""`pr-sim list`: the scenarios with a one-line description (and --params: every parameter)."""
from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("list", help="list scenarios (or --params: every scenario parameter)")
    p.add_argument("--params", action="store_true", help="list every parameter with its range and default")
    p.add_argument("--controllers", action="store_true", help="list the registered controller blocks by slot")
    p.set_defaults(func=main)


def _type_name(p) -> str:
    return {str: "text", bool: "bool", int: "int", float: "float"}.get(p.type, p.type.__name__)


def _range_text(p) -> str:
    """The accepted values: a range for numbers, the choices or what the text names for text."""
    if p.type is str and not p.choices:
        return "FILE.py:NAME or a name" if "FILE.py" in p.help else "text (a path; empty = default)"
    return p.describe_range()


def main(args: argparse.Namespace) -> int:
    from pr_sim.experiment.params import PARAMS
    from pr_sim.experiment.scenario import available, load

    if args.controllers:
        from pr_sim.controllers.registry import SLOTS, entries

        for slot in SLOTS:
            for e in entries(slot):
                print(f"{slot:16s} {e.name:28s} {e.description}")
        return 0
    if args.params:
        for k, p in PARAMS.items():
            print(f"{k:26s} {_type_name(p):5s} {_range_text(p):28s} default {p.default!r}: {p.help}")
        return 0
    from pr_sim.errors import InputError, one_line

    bad = 0
    names = available()
    width = max([len(n) for n in names] + [8]) + 2  # long names are never cut
    for name in names:
        try:
            desc = load(name).description
        except InputError as exc:  # one broken file must not hide the others
            bad += 1
            desc = "INVALID: " + one_line(exc)
        print(f"{name:{width}s}{desc}")
    if bad:
        print(f"pr-sim: error: {bad} scenario file(s) are invalid (see above)", file=sys.stderr)
        return 2
    return 0
