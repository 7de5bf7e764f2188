"""A finished run: what was simulated and what came out (the Python API's :class:`Run`)."""
from __future__ import annotations

import hashlib
import os
import platform
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from pr_sim import __version__
from pr_sim.errors import one_line
from pr_sim.experiment.scenario import Scenario
from pr_sim.io.trace import Trace
from pr_sim.sim.loop import RunResult
from pr_sim.status import Status
from pr_sim.userfile import is_file_ref, split_ref

if TYPE_CHECKING:
    from pr_sim.experiment.assembly import Simulation

RECORD_FORMAT = 3
"""Version of the metrics.json layout (3: statuses from one enum, roll_lock; 2: scenario_path, cwd, bounds and
input_files for `pr-sim replay`)."""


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

    base = Path(cwd or working_folder())
    model = base / params["model"] if params.get("model") else DEFAULT_SCENE
    files: dict[str, Path] = {"model": model}
    if sc.path is not None:
        files["scenario"] = base / sc.path
    try:
        for i, inc in enumerate(_INCLUDE.findall(model.read_bytes()), 1):
            files[f"model_include_{i}"] = model.parent / inc.decode(errors="replace")
    except OSError:
        pass
    for key in ("controller", "roll_controller"):
        if is_file_ref(str(params.get(key, ""))):
            files[key] = base / split_ref(params[key])[0]
    return {k: {"path": str(p.resolve()), "sha256": _sha256(p)} for k, p in files.items()}


def working_folder() -> str:
    """The current folder, or ``$PWD`` (or '') if it was deleted while the run ran (no traceback, files still written)."""
    try:
        return os.getcwd()
    except OSError:
        return os.environ.get("PWD", "")


@dataclass
class Run:
    """A finished run: what was simulated and what came out.

    ``status`` (a :class:`~pr_sim.status.Status`), ``metrics`` (a dict, see
    ``pr-sim list --metrics``), ``trace`` (columns as numpy arrays, with
    ``to_arrow()`` and ``to_pandas()``), ``checks`` (one row per bound) and
    ``passed``; ``write(dir)`` writes the same files as ``pr-sim run``,
    ``record(path)`` a Rerun recording.
    """

    scenario: Scenario
    overrides: dict[str, Any]
    params: dict[str, Any]
    sim: Simulation
    result: RunResult
    trace: Trace
    metrics: dict[str, Any]
    checks: list[dict[str, Any]]
    wall_s: float
    """Wall time of the closed loop alone [s]."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Further entries for metrics.json (e.g. what `pr-sim replay` repeated)."""
    cwd: str = field(default_factory=lambda: working_folder())
    """The folder relative paths (model, controller files) were read from."""

    @property
    def status(self) -> Status:
        """How the run ended."""
        return self.result.status

    @property
    def passed(self) -> bool:
        """True when the run ended ``ok`` and every bound held."""
        return all(r["pass"] for r in self.checks)

    @property
    def failed_checks(self) -> list[dict[str, Any]]:
        return [r for r in self.checks if not r["pass"]]

    def write(self, out: str | Path, *, overwrite: bool = False, recording: bool = True) -> Path:
        """Write metrics.json, trace.parquet and recording.rrd into ``out`` (as ``pr-sim run`` does)."""
        from pr_sim.experiment.outputs import write

        out = Path(out)
        write(self, out, overwrite=overwrite, recording=recording)
        return out

    def record(self, path: str | Path) -> Path:
        """Write the Rerun recording of this run to ``path`` (a ``.rrd`` file, written atomically)."""
        from pr_sim.experiment.record import record_runs
        from pr_sim.io.atomic import atomic_write

        path = Path(path)
        atomic_write(path, lambda p: record_runs([self], p))
        return path

    def to_record(self) -> dict[str, Any]:
        """The content of metrics.json (enough to repeat the run: see `pr-sim replay`)."""
        return {
            **self.metrics,
            "reason": one_line(self.result.reason),
            "scenario": self.scenario.name,
            "seed": self.params["seed"],
            "version": __version__,
            "mujoco_version": mujoco.__version__,
            "numpy_version": np.__version__,
            "python_version": platform.python_version(),
            "wall_time_s": self.wall_s,
            "real_time_factor": (self.metrics["t_end"] / self.wall_s) if self.wall_s > 0 else None,
            "record_format": RECORD_FORMAT,
            "scenario_path": (str((Path(self.cwd) / self.scenario.path).resolve())
                              if self.scenario.path is not None else None),
            "scenario_description": self.scenario.description,
            "cwd": self.cwd,
            "input_files": input_files(self.scenario, self.params, self.cwd),
            "overrides": self.overrides,
            "params": self.params,
            "disturbances": list(self.scenario.disturbances),
            "terrain": list(self.scenario.terrain),
            "person": dict(self.scenario.person) if self.scenario.person is not None else None,
            "payload": [asdict(e) for e in self.scenario.payload],
            "bounds": self.scenario.bounds,
            "checks": self.checks,
            "passed": self.passed,
            **self.extra,
        }
