"""The `pr-sim` command line. Each subcommand lives in pr_sim/cli/NAME.py.

Every input problem ends with a one-line message on stderr and exit status 2,
never a traceback.

Start-up: this module imports only the standard library and pr_sim's light
modules (no numpy, MuJoCo or Rerun), and every subcommand module imports its
heavy dependencies inside its ``main``, so ``pr-sim --help``, ``pr-sim CMD
--help`` and ``pr-sim list`` stay cheap (``tests/test_startup.py`` checks
it). The console script is :func:`pr_sim.cli.exit.entry` (``main`` and then
an exit without the interpreter's teardown).
"""
from __future__ import annotations

import argparse
import importlib
import sys

from pr_sim import __version__
from pr_sim.errors import InputError, OutputError, one_line

COMMANDS = ("run", "list", "check", "courses", "check-model", "analyze", "design-roll", "bench", "sweep", "study",
            "reproduce", "replay", "screenshot")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors: one line, status 2
        self.exit(2, f"pr-sim: error: {message}\n")


def parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser: every subcommand, or only ``command`` when it names one.

    A command line that starts with a subcommand's name parses the same with
    that subcommand alone (the others are never consulted), and registering
    it alone spares the import of the other twelve modules.
    """
    ap = _Parser(prog="pr-sim", description="MuJoCo personal-robot simulator (lateral-acceleration roll control)")
    ap.add_argument("--version", action="version", version=f"pr-sim {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in (command,) if command in COMMANDS else COMMANDS:
        importlib.import_module(f"pr_sim.cli.{name.replace('-', '_')}").register(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; return its exit status.

    0 = done (and every bound held); 1 = a bound failed, the run ended early,
    or its outputs could not be written; 2 = bad input, refused before
    anything ran or was written; 128 + signal number = interrupted outside
    the simulation loop (inside it, a run ends as status "interrupted", exit 1).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["rerun"]:
        print("pr-sim: note: `pr-sim rerun` is now `pr-sim replay`", file=sys.stderr)
        argv[0] = "replay"
    from pr_sim.cli.safety import check_environment, last_resort

    try:
        check_environment()
        args = parser(argv[0] if argv else None).parse_args(argv)
        from pr_sim.cli.exit import headless_mujoco

        headless_mujoco(getattr(args, "command", None))
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # a full or closed stdout is reported here, not by the interpreter at exit
        return status
    except InputError as exc:
        print(f"pr-sim: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OutputError as exc:
        print(f"pr-sim: error: {one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        print("pr-sim: interrupted", file=sys.stderr)
        return 128 + getattr(exc, "signum", 2)
    except (OSError, MemoryError, ImportError, RuntimeError) as exc:  # never a traceback
        return last_resort(exc)


if __name__ == "__main__":
    from pr_sim.cli.exit import entry

    entry()
