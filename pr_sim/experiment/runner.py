"""One scenario run end to end: resolve parameters, build, simulate, derive truth and metrics."""
from __future__ import annotations

import contextlib
import hashlib
import inspect
import numbers
import os
import platform
import re
import reprlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from pr_sim import __version__
from pr_sim.errors import InputError
from pr_sim.sim.loop import RunResult
from pr_sim.experiment.metrics import check, compute, implicit_bounds
from pr_sim.io.atomic import OutputError, commit, discard, json_text, parquet_writer, prepare_dir, stage
from pr_sim.experiment.params import resolve
from pr_sim.experiment.scenario import Scenario, load
from pr_sim.sim.truth import trace_columns

if TYPE_CHECKING:
    from pr_sim.experiment.assembly import Simulation

RECORD_FORMAT = 2
"""Version of the metrics.json layout (2: scenario_path, cwd, bounds and input_files for `pr-sim replay`)."""


def is_file_ref(name: str) -> bool:
    """True for a user's ``FILE.py:CLASS`` controller reference."""
    return ":" in name and name.rpartition(":")[0].endswith(".py")


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


_INCLUDE = re.compile(rb"<include\s+file\s*=\s*[\"']([^\"']+)[\"']")


def input_files(sc: Scenario, params: dict[str, Any], cwd: str | None = None) -> dict[str, dict[str, str | None]]:
    """The files a run read (absolute path and SHA-256 of each), so `pr-sim replay` can tell if one changed.

    Roles: ``scenario``, ``model`` (the default scene when none is given) and
    the files it ``<include>``s (``model_include_1``, ...), ``controller`` and
    ``roll_controller`` when they are a user's FILE.py. Relative paths are
    taken from ``cwd`` (default: the current folder).
    """
    from pr_sim.sim.model import DEFAULT_SCENE

    base = Path(cwd or os.getcwd())
    model = base / params["model"] if params.get("model") else DEFAULT_SCENE
    files: dict[str, Path] = {"scenario": base / sc.path, "model": model}
    try:
        for i, inc in enumerate(_INCLUDE.findall(model.read_bytes()), 1):
            files[f"model_include_{i}"] = model.parent / inc.decode(errors="replace")
    except OSError:
        pass
    for key in ("controller", "roll_controller"):
        if is_file_ref(str(params.get(key, ""))):
            files[key] = base / params[key].rpartition(":")[0]
    return {k: {"path": str(p.resolve()), "sha256": _sha256(p)} for k, p in files.items()}


@dataclass
class Run:
    """A finished run: what was simulated and what came out."""

    scenario: Scenario
    overrides: dict[str, Any]
    params: dict[str, Any]
    sim: Simulation
    result: RunResult
    trace: dict[str, np.ndarray]
    metrics: dict[str, Any]
    checks: list[dict[str, Any]]
    wall_s: float
    """Wall time of the closed loop alone [s]."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Further entries for metrics.json (e.g. what `pr-sim replay` repeated)."""
    cwd: str = field(default_factory=os.getcwd)
    """The folder relative paths (model, controller files) were read from."""

    @property
    def passed(self) -> bool:
        return all(r["pass"] for r in self.checks)

    def record(self) -> dict[str, Any]:
        """The content of metrics.json (enough to repeat the run: see `pr-sim replay`)."""
        return {
            **self.metrics,
            "reason": " ".join(self.result.reason.split()),
            "scenario": self.scenario.name,
            "seed": self.params["seed"],
            "version": __version__,
            "mujoco_version": mujoco.__version__,
            "numpy_version": np.__version__,
            "python_version": platform.python_version(),
            "wall_time_s": self.wall_s,
            "real_time_factor": (self.metrics["t_end"] / self.wall_s) if self.wall_s > 0 else None,
            "record_format": RECORD_FORMAT,
            "scenario_path": str((Path(self.cwd) / self.scenario.path).resolve()),
            "scenario_description": self.scenario.description,
            "cwd": self.cwd,
            "input_files": input_files(self.scenario, self.params, self.cwd),
            "overrides": self.overrides,
            "params": self.params,
            "disturbances": list(self.scenario.disturbances),
            "terrain": list(self.scenario.terrain),
            "bounds": self.scenario.bounds,
            "checks": self.checks,
            "passed": self.passed,
            **self.extra,
        }


def prepare(scenario: str | Scenario, overrides: dict[str, Any] | None = None,
            from_text: bool = True) -> tuple[Scenario, dict[str, Any], Simulation]:
    """Load, resolve and build: every input problem is raised here, before any simulation."""
    sc = scenario if isinstance(scenario, Scenario) else load(scenario)
    ov = dict(overrides or {})
    params = resolve(sc.params, ov, from_text=from_text)
    from pr_sim.experiment.assembly import build  # after the cheap checks: it imports scipy
    from pr_sim.sim.model import check_simulable

    try:
        sim = build(params, sc.disturbances, sc.terrain)
    except SystemExit as exc:  # a user's controller file calling sys.exit() at import
        raise InputError(f"a controller file exited (SystemExit {exc.code!r}) while it was loaded") from None
    check_simulable(sim.model)
    if is_file_ref(params["controller"]):
        _check_signature(sim.controller, params["controller"], "update(meas, ref, out)", 3)
    elif is_file_ref(params["roll_controller"]) and getattr(sim.controller, "roll", None) is not None:
        _check_signature(sim.controller.roll, params["roll_controller"], "update(meas, theta_ref)", 2)
    return sc, params, sim


def _check_signature(obj: Any, ref: str, update_sig: str, n_update: int) -> None:
    """Refuse a user's controller whose reset/update cannot take the loop's arguments (before the run)."""
    for name, n, sig in (("reset", 1, "reset(robot)"), ("update", n_update, update_sig)):
        try:
            inspect.signature(getattr(obj, name)).bind(*([None] * n))
        except TypeError:
            raise InputError(f"{ref}: {name}() must take {sig.partition('(')[2][:-1]} "
                             f"(def {sig.replace('(', '(self, ', 1)})") from None
        except ValueError:  # no signature (a builtin): let the run tell
            pass


def execute(scenario: str | Scenario, overrides: dict[str, Any] | None = None, from_text: bool = True) -> Run:
    """Run a scenario with overrides (values as text from the command line, or typed)."""
    sc, params, sim = prepare(scenario, overrides, from_text)
    return finish(sc, dict(overrides or {}), params, sim)


# --------------------------------------------------------------------------
# A user's controller is guarded so that whatever it does ends the run as
# status "controller-error" at that step, never as a traceback.
# --------------------------------------------------------------------------


class UserControllerError(RuntimeError):
    """A user's controller broke its contract (reset raised, a non-number torque, SystemExit)."""


def _number(x: Any, what: str) -> float:
    if isinstance(x, numbers.Real) and not isinstance(x, bool):
        return float(x)
    raise UserControllerError(f"{what} is {type(x).__name__} {reprlib.repr(x)}, not a number")


class _Guard:
    """Base: forwards attributes (probe, probe_names, a_d, ...) to the wrapped controller."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self._failed: str | None = None

    def __getattr__(self, name: str) -> Any:
        if name in ("_inner", "_failed"):
            raise AttributeError(name)
        return getattr(self._inner, name)

    def reset(self, robot: Any) -> None:
        self._failed = None
        try:
            self._inner.reset(robot)
        except KeyboardInterrupt:  # a real Ctrl-C before the loop
            raise
        except BaseException as exc:  # reported at the first step, as a controller error
            self._failed = f"reset(robot) raised {type(exc).__name__}: {' '.join(str(exc).split())}"


class _RollGuard(_Guard):
    def update(self, meas: Any, theta_ref: float) -> float:
        if self._failed:
            raise UserControllerError(self._failed)
        try:
            v = self._inner.update(meas, theta_ref)
        except (SystemExit, KeyboardInterrupt) as exc:
            raise UserControllerError(f"update raised {type(exc).__name__}") from None
        return v if type(v) is float else _number(v, "the roll controller's update() result")


class _ControllerGuard(_Guard):
    def update(self, meas: Any, ref: Any, out: Any) -> None:
        if self._failed:
            raise UserControllerError(self._failed)
        try:
            self._inner.update(meas, ref, out)
        except (SystemExit, KeyboardInterrupt) as exc:
            raise UserControllerError(f"update raised {type(exc).__name__}") from None
        if type(out.tau_left) is not float:
            out.tau_left = _number(out.tau_left, "out.tau_left")
        if type(out.tau_right) is not float:
            out.tau_right = _number(out.tau_right, "out.tau_right")
        if type(out.tau_roll) is not float:
            out.tau_roll = _number(out.tau_roll, "out.tau_roll")


def finish(sc: Scenario, overrides: dict[str, Any], params: dict[str, Any], sim: Simulation,
           after_loop: Callable[[], None] | None = None) -> Run:
    """Simulate a prepared run and derive its trace, metrics and checks.

    ``after_loop`` is called as soon as the simulation loop has returned
    (``pr-sim run`` then holds signals until the outputs are written).
    """
    inner = sim.controller
    roll = getattr(inner, "roll", None)
    guard_roll = not is_file_ref(params["controller"]) and is_file_ref(params["roll_controller"]) and roll is not None
    if is_file_ref(params["controller"]):
        sim.controller = _ControllerGuard(inner)
    elif guard_roll:
        inner.roll = _RollGuard(roll)
    t0 = time.perf_counter()
    try:
        res = sim.run()
    finally:
        sim.controller = inner
        if guard_roll:
            inner.roll = roll
    wall = time.perf_counter() - t0
    if after_loop is not None:
        after_loop()
    cols = trace_columns(res, sim.handles, sim.facts.cg_height, sim.facts.imu_height, sim.robot.g, model=sim.model)
    metrics = compute(cols, params, res.status, sim.facts.tread, sim.facts.roll_stop)
    from pr_sim.sim.model import model_facts

    as_built = model_facts(sim.model, sim.handles)  # after the run: with any payload loaded
    metrics.update(upper_mass=as_built.upper_mass, cg_height=as_built.cg_height,
                   roll_inertia=as_built.roll_inertia_axis)
    bounds = {**implicit_bounds(params), **sc.bounds}
    return Run(sc, overrides, params, sim, res, cols, metrics, check(metrics, bounds), wall)


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------


class Interrupted(KeyboardInterrupt):
    """SIGINT/SIGTERM arrived while the outputs were written; raised once they are complete."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    def __reduce__(self) -> tuple[type, tuple[int]]:  # picklable (process pools)
        return (type(self), (self.signum,))


class _Hold:
    def __init__(self, deferring: bool) -> None:
        self.deferring = deferring
        self.caught: list[int] = []

    def defer(self) -> None:
        """From now on, hold SIGINT/SIGTERM until the block ends."""
        self.deferring = True

    def handler(self, signum: int, frame: object) -> None:
        if not self.deferring:
            raise Interrupted(signum)
        self.caught.append(signum)


@contextlib.contextmanager
def hold_signals(defer: bool = True) -> Iterator[_Hold]:
    """Defer SIGINT/SIGTERM until the block is done, then raise :class:`Interrupted`.

    Used while outputs are written, so a Ctrl-C then does not lose the run.
    With ``defer=False`` a signal raises :class:`Interrupted` at once until
    ``.defer()`` is called (e.g. when the simulation loop, which handles
    signals itself, has ended). Only in the main thread; elsewhere a no-op.
    """
    hold = _Hold(defer)
    old: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, hold.handler)
    try:
        yield hold
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if hold.caught:
        raise Interrupted(hold.caught[0])


def trace_metadata(run: Run) -> dict[str, str]:
    return {"scenario": run.scenario.name, "seed": str(run.params["seed"])}


def write(run: Run, out: Path, *, overwrite: bool = False, recording: bool = True,
          spawn: bool = False, connect: str | None = None) -> None:
    """Write metrics.json, trace.parquet and (unless disabled) recording.rrd into ``out``.

    Every file is staged under a temporary name first and the set is then
    renamed into place together, metrics.json last (:func:`pr_sim.io.atomic.commit`):
    a failure or a signal while writing leaves the earlier files as they
    were. A recording.rrd of an earlier run is removed when this run writes none.
    """
    prepare_dir(out, overwrite)
    staged: dict[str, Path] = {}
    with hold_signals():
        try:
            staged["trace.parquet"] = stage(out / "trace.parquet", parquet_writer(run.trace, trace_metadata(run)))
            if recording:
                from pr_sim.experiment.record import record_runs

                staged["recording.rrd"] = stage(out / "recording.rrd", lambda p: record_runs([run], p))
            text = json_text(run.record())
            staged["metrics.json"] = stage(out / "metrics.json", lambda p: p.write_text(text, encoding="utf-8"))
            commit(out, staged, remove=("recording.rrd",))
        except OSError as exc:
            discard(staged)
            raise OutputError(f"cannot write the outputs to {out}: {exc.strerror or exc}") from exc
        except BaseException:
            discard(staged)
            raise
    if spawn or connect:
        stream_to_viewer(run, spawn, connect)


def stream_to_viewer(run: Run, spawn: bool = False, connect: str | None = None) -> None:
    """Send the run to a Rerun viewer (a new one with ``spawn``, or the one at ``connect``).

    A viewer that does not answer gives a one-line warning, not an error:
    the files are written already.
    """
    from pr_sim.experiment.record import record_runs

    try:
        record_runs([run], None, spawn=spawn, connect=connect)
    except RuntimeError as exc:
        print(f"pr-sim: warning: streaming to the viewer failed: {' '.join(str(exc).split())}", file=sys.stderr)
