"""The command line's start and end: MuJoCo imported without its OpenGL probe, and an exit without teardown.

* :func:`headless_mujoco`: ``import mujoco`` probes an OpenGL backend (GLFW:
  it loads libglfw and starts a Python subprocess to read its version),
  about 0.1 s of a run's start-up. pr-sim never renders with MuJoCo, so
  subcommands that simulate import it with ``MUJOCO_GL=disable`` when the
  user has not set ``MUJOCO_GL``; the variable is put back at once, so
  processes started later (a viewer, an isolated controller) see the
  environment the user gave.
* :func:`fast_exit`: the interpreter's teardown (freeing every module and
  object) takes 0.05-0.2 s after a run. The ``pr-sim`` entry point ends
  with ``os._exit`` instead, once the ``atexit`` handlers have run
  (isolated controllers closed, pools joined), stdout and stderr are
  flushed, and no thread or child process of ours is left; otherwise it
  exits normally. The files of a run are complete by then (each is
  fsynced and renamed into place, and the folder's lock released, before
  the command returns). Only the console entry point does this: the
  Python API (and ``main()`` called in-process) never ends the process.
"""
from __future__ import annotations

import atexit
import os
import sys
from typing import NoReturn

SIMULATING = frozenset({"run", "check", "courses", "check-model", "analyze", "design-roll", "bench", "sweep",
                        "study", "reproduce"})
"""Subcommands that import MuJoCo anyway (so :func:`headless_mujoco` costs them nothing extra)."""


def headless_mujoco(command: str | None) -> None:
    """Import ``mujoco`` with its OpenGL backend disabled, for a simulating ``command``, unless ``MUJOCO_GL`` is set."""
    if command not in SIMULATING or "mujoco" in sys.modules or "MUJOCO_GL" in os.environ:
        return
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco  # noqa: F401
    except ImportError:  # reported where it is used, as before
        pass
    finally:
        os.environ.pop("MUJOCO_GL", None)


def _alone() -> bool:
    """True when no other thread (Python's) and no multiprocessing child of this process is alive."""
    threading = sys.modules.get("threading")
    if threading is not None and any(t is not threading.main_thread() and t.is_alive()
                                     for t in threading.enumerate()):
        return False
    mp = sys.modules.get("multiprocessing")
    if mp is not None:
        try:
            if mp.active_children():
                return False
        except (OSError, ValueError):
            return False
    return True


def fast_exit(status: int) -> NoReturn:
    """End the process with ``status``: ``os._exit`` once everything is flushed, else a normal ``sys.exit``.

    A flush that fails (a closed or full stdout) is left to the normal exit,
    which reports it as it always has.
    """
    if os.environ.get("PR_SIM_NORMAL_EXIT"):  # for debugging: the interpreter's own teardown
        sys.exit(status)
    atexit._run_exitfuncs()  # noqa: SLF001  (the handlers run once: the list is cleared)
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):
        sys.exit(status)
    if not _alone():
        sys.exit(status)
    os._exit(status)


STANDALONE = False
"""True in a ``pr-sim`` process (set by :func:`entry`): the process is the command's own, so it may fork a
helper (:mod:`pr_sim.experiment.record_child`) and end without teardown. ``main()`` called in-process
(tests, a program embedding the command line) leaves it false and does neither."""


def entry() -> NoReturn:
    """The ``pr-sim`` console script: :func:`pr_sim.cli.main.main`, then :func:`fast_exit`."""
    global STANDALONE
    from pr_sim.cli.main import main

    STANDALONE = True
    fast_exit(main())
