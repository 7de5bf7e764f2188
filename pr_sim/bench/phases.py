"""Where a fresh ``pr-sim`` process spends its time.

``python -m pr_sim.bench.phases run flat-turn --out DIR --overwrite`` runs the
command line in this process with timestamps (ms since this module started,
and since the previous mark) around the runner's import, ``precheck``,
``prepare``, the loop, ``derive``, ``outputs.write`` and its staged files, and
the recording child's hand-over and wait; prints them on stderr, then leaves
as ``pr-sim`` does (:func:`pr_sim.cli.exit.fast_exit`). The interpreter's own
start (about 20 ms) is before the first mark.
"""
from __future__ import annotations

import time

_T0 = time.perf_counter()

import functools  # noqa: E402
import importlib  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402

MARKS: list[tuple[float, str]] = []

WRAPPED = (
    ("pr_sim.experiment.runner", "precheck", "precheck"),
    ("pr_sim.experiment.runner", "prepare", "prepare"),
    ("pr_sim.experiment.runner", "derive", "derive (truth, metrics)"),
    ("pr_sim.sim.loop", "ClosedLoop.advance", "loop"),
    ("pr_sim.experiment.outputs", "write", "outputs.write"),
    ("pr_sim.experiment.outputs", "stage", "a staged file"),
    ("pr_sim.experiment.outputs", "commit", "commit"),
    ("pr_sim.experiment.record_child", "RecordingChild.begin", "child hand-over"),
    ("pr_sim.experiment.record_child", "RecordingChild.wait", "child wait"),
)


def mark(label: str) -> None:
    MARKS.append((time.perf_counter() - _T0, label))


def _wrap(module: str, attr: str, label: str) -> None:
    obj: Any = importlib.import_module(module)
    *owners, name = attr.split(".")
    for o in owners:
        obj = getattr(obj, o)
    f: Callable[..., Any] = getattr(obj, name)

    @functools.wraps(f)
    def timed(*a: Any, **k: Any) -> Any:
        mark(f"{label} start")
        try:
            return f(*a, **k)
        finally:
            mark(f"{label} end")

    setattr(obj, name, timed)


def main(argv: list[str]) -> int:
    mark("python up")
    import pr_sim.cli.exit as cli_exit
    import pr_sim.cli.main as cli

    cli_exit.STANDALONE = True  # as the console script sets it (the recording child is used)

    mark("pr_sim.cli.main imported")
    importlib.import_module("pr_sim.experiment.runner")
    mark("runner imported (MuJoCo, numpy, the blocks)")
    for module, attr, label in WRAPPED:
        _wrap(module, attr, label)
    code = cli.main(argv)
    mark("main returned")
    prev = 0.0
    for t, label in MARKS:
        print(f"{t * 1e3:8.1f} ms (+{(t - prev) * 1e3:6.1f})  {label}", file=sys.stderr)
        prev = t
    return code


if __name__ == "__main__":
    from pr_sim.cli.exit import fast_exit

    fast_exit(main(sys.argv[1:]))
