"""`pr-sim bench`: the closed loop's speed against the physics limit, start-up time, and a profile."""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

from pr_sim.cli.args import add_set_args, overrides
from pr_sim.cli.progress import add_output_args, progress_enabled


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure the closed loop against bare physics (and start-up, profile)",
                       description="Time bare MuJoCo physics, the Python loop, the compiled loop, the compiled "
                                   "loop with truth, metrics and the recording, batch mode (robots per step on 1 "
                                   "and 2 threads) and the fixed start-up of pr-sim run; "
                                   "--json keys bare_us, loop_python_us, loop_compiled_us, loop_full_us, "
                                   "batch_us_per_robot_step, startup_s. Every row in this process, median and "
                                   "min-max of --repeat runs.")
    p.add_argument("--scenario", default="flat-turn", help="scenario to measure (default flat-turn)")
    add_set_args(p)
    p.add_argument("--repeat", type=int, default=5, metavar="N", help="repetitions per row (default 5)")
    p.add_argument("--profile", action="store_true",
                   help="also show where the closed loop's time goes (sensors, each controller block, "
                        "bookkeeping, physics)")
    p.add_argument("--engines", type=int, default=None, metavar="N",
                   help="instead: time an N-run study (e.g. 32) on the local pool (1, 2 workers) and Dask")
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write every figure to FILE")
    p.add_argument("--no-startup", dest="startup", action="store_false",
                   help="skip the fresh-process start-up figures (fixed cost, a whole pr-sim run)")
    add_output_args(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from pr_sim.errors import InputError

    if args.repeat < 1:
        raise InputError(f"--repeat must be >= 1, got {args.repeat}")
    if args.json is not None:
        parent = args.json.parent if str(args.json.parent) else Path(".")
        if not parent.is_dir():
            raise InputError(f"--json: folder {parent} does not exist")
        if args.json.is_dir():
            raise InputError(f"--json: {args.json} is a folder")
        existed = args.json.exists()
        try:  # really open it for writing, before the benchmark rather than after it
            os.close(os.open(args.json, os.O_WRONLY | os.O_CREAT, 0o644))
        except OSError as exc:
            raise InputError(f"--json: cannot write {args.json}: {exc.strerror or exc}") from None
        if not existed:
            args.json.unlink(missing_ok=True)
    if args.engines is not None:
        return _engines(args)
    from pr_sim.bench.report import format_report
    from pr_sim.bench.run import run_bench

    show = progress_enabled(args)
    with _each_note_once():
        res = run_bench(args.scenario, args.repeat, overrides=overrides(args), profile=args.profile,
                        startup=args.startup,
                        log=lambda s: print(f"bench: {s}", file=sys.stderr, flush=True) if show else None)
    print(format_report(res))
    if args.json is not None:
        from pr_sim.io.atomic import write_json

        write_json(args.json, res)
        print(f"\n-> {args.json}")
    return 0


class _NotesOnce:
    """stderr, but a line starting with ``pr-sim: `` that was written before is dropped.

    The bench builds its scenario a dozen times per repetition; a run the compiled path cannot take
    (a user's controller) says why each time, the same words. Every other line passes as it is.
    """

    def __init__(self, inner: TextIO) -> None:
        self.inner, self.seen, self.partial = inner, set(), ""

    def write(self, text: str) -> int:
        self.partial += text
        *lines, self.partial = self.partial.split("\n")
        for line in lines:
            if line.startswith("pr-sim: "):
                if line in self.seen:
                    continue
                self.seen.add(line)
            self.inner.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        self.inner.flush()


@contextlib.contextmanager
def _each_note_once() -> Iterator[None]:
    """Within the block, each ``pr-sim: ...`` note reaches stderr once."""
    notes = _NotesOnce(sys.stderr)
    with contextlib.redirect_stderr(notes):  # type: ignore[type-var]
        try:
            yield
        finally:
            if notes.partial:
                notes.inner.write(notes.partial)
            notes.flush()


def _has_numba() -> bool:
    import importlib.util

    return importlib.util.find_spec("numba") is not None


def _engines(args: argparse.Namespace) -> int:
    from pr_sim.errors import InputError

    if args.engines < 2:
        raise InputError(f"--engines needs N >= 2 runs, got {args.engines}")
    from pr_sim.bench.engines import bench_engines, format_engines

    try:
        import distributed  # noqa: F401
        dask = True
    except ImportError:
        dask = False
        print("bench: Dask is not installed (pip install 'pr-sim[cluster]'): local pool only", file=sys.stderr)
    res = bench_engines(args.scenario, args.engines, log=lambda s: print(f"bench: {s}", file=sys.stderr,
                                                                        flush=True), dask=dask,
                       batch=_has_numba())
    print(format_engines(res))
    if args.json is not None:
        from pr_sim.io.atomic import write_json

        write_json(args.json, res)
    return 0
