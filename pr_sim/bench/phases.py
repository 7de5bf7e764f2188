"""Where a fresh ``pr-sim`` process spends its time.

``python -m pr_sim.bench.phases run flat-turn --out DIR --overwrite`` starts a
fresh interpreter (as :mod:`pr_sim.bench.startup` does) that runs that command
line with timestamps (ms since the interpreter's first line, and since the
previous mark) around the runner's import, ``precheck``, ``prepare``, the
loop, ``derive``, ``outputs.write`` and its staged files, and the recording
child's hand-over and wait, and leaves as the ``pr-sim`` console script does
(the recording child used as there, :func:`fast_exit` at the end). The marks
go to stderr; the command's own output is dropped. The interpreter's start
(about 20 ms) is before the first mark.
"""
from __future__ import annotations

import subprocess
import sys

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
"""(module, attribute, label) of the timed calls."""

_PROGRAM = r'''
import time
T0 = time.perf_counter()
import functools, importlib, sys
MARKS = []
def mark(label):
    MARKS.append((time.perf_counter() - T0, label))
def wrap(module, attr, label):
    obj = importlib.import_module(module)
    *owners, name = attr.split(".")
    for o in owners:
        obj = getattr(obj, o)
    f = getattr(obj, name)
    @functools.wraps(f)
    def timed(*a, **k):
        mark(label + " start")
        try:
            return f(*a, **k)
        finally:
            mark(label + " end")
    setattr(obj, name, timed)
mark("python up")
import pr_sim.cli.exit as cli_exit
import pr_sim.cli.main as cli
cli_exit.STANDALONE = True  # as the console script sets it: the recording child is used
mark("pr_sim.cli.main imported")
importlib.import_module("pr_sim.experiment.runner")
mark("runner imported (MuJoCo, numpy, the blocks)")
for module, attr, label in WRAPPED:
    wrap(module, attr, label)
code = cli.main(sys.argv[1:])
mark("main returned")
prev = 0.0
for t, label in MARKS:
    print(f"{t * 1e3:8.1f} ms (+{(t - prev) * 1e3:6.1f})  {label}", file=sys.stderr)
    prev = t
cli_exit.fast_exit(code)
'''


def main(argv: list[str]) -> int:
    """Run ``pr-sim ARGV`` in a fresh interpreter with the marks; its exit status."""
    program = f"WRAPPED = {WRAPPED!r}\n{_PROGRAM}"
    return subprocess.run([sys.executable, "-c", program, *argv], stdout=subprocess.DEVNULL).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
