"""Scenarios as data: one TOML file per scenario in ``scenarios/``.

Format (every key optional except ``description``)::

    description = "one line shown by `pr-sim list`"

    [params]            # any key of pr_sim.experiment.params.PARAMS; `--set KEY=VALUE` overrides
    duration = 16.0
    v_ref = 1.67

    [[disturbances]]    # timed events, see pr_sim.sim.disturbances
    kind = "push"
    t = 6.0
    duration = 0.2
    force = [0.0, 40.0, 0.0]

    [[terrain]]         # features along the path, see pr_sim.sim.terrain_library
    kind = "step"
    side = "left"
    start = 2.0
    height = 0.025

    [bounds]            # pass/fail checks on metrics (see pr_sim.experiment.metrics)
    max_abs_roll = { max = 0.02 }
    steady_a_y_true = { abs_max = 0.05 }

A scenario is found by name in ``scenarios/`` (NAME.toml) or given as a
path to a .toml file, so a user adds one by adding a file.
"""
from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pr_sim.sim.disturbances import validate as validate_disturbances
from pr_sim.sim.person import validate as validate_person
from pr_sim.errors import InputError
from pr_sim.errors import closest
from pr_sim.experiment.params import coerce

from pr_sim.scenarios import DIRECTORY as SCENARIO_DIR
BOUND_OPS = ("max", "min", "abs_max", "equals")


TOP_LEVEL = ("description", "params", "disturbances", "bounds", "terrain", "recording", "person", "payload")
"""The tables and keys a scenario file may have."""


@dataclass(frozen=True)
class Scenario:
    """A checked scenario: from a TOML file (:func:`load`) or built in Python.

    Built in Python, every field is checked as a file's would be, and a bad
    one raises :class:`~pr_sim.errors.InputError` with the same message::

        Scenario("my-turn", "a tighter turn", params={"v_ref": 1.2, "omega_ref": 2.0, "duration": 12.0},
                 bounds={"steady_a_y_true": {"abs_max": 0.05}})
    """

    name: str
    description: str = ""
    params: Mapping[str, Any] = field(default_factory=dict)
    disturbances: Sequence[Mapping[str, Any]] = ()
    bounds: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    path: Path | None = None
    """The file it was read from (None when built in Python)."""
    recording: Mapping[str, Any] = field(default_factory=dict)
    """The ``[recording]`` table: layout and panels of its Rerun recording (see :mod:`pr_sim.io.panels`)."""
    person: Mapping[str, Any] | None = None
    """The ``[person]`` table: a walking person the robot follows (see :mod:`pr_sim.sim.person`)."""
    terrain: Sequence[Mapping[str, Any]] = ()
    """The ``[[terrain]]`` tables: features along the path (see :mod:`pr_sim.sim.terrain_library`)."""
    payload: Sequence[Any] = ()
    """The ``[[payload]]`` tables: baggage loaded and unloaded during the run (see :mod:`pr_sim.sim.payload`)."""

    def __post_init__(self) -> None:
        where = f"scenario {self.name}"
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError("a scenario needs a non-empty name")
        if not isinstance(self.description, str):
            raise InputError(f"{where}: 'description' must be text")
        if not isinstance(self.params, Mapping):
            raise InputError(f"{where}: [params] must be a table")
        try:
            params = {k: coerce(k, v) for k, v in self.params.items()}
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
        dist = self.disturbances
        if isinstance(dist, (str, bytes)) or not isinstance(dist, Sequence) or \
                not all(isinstance(d, Mapping) for d in dist):
            raise InputError(f"{where}: 'disturbances' must be an array of tables ([[disturbances]])")
        _check_bounds(self.bounds, where)
        from pr_sim.io.panels import check_recording_table

        problem = check_recording_table(self.recording, where)
        if problem:
            raise InputError(problem)
        object.__setattr__(self, "recording", dict(self.recording))
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "disturbances", validate_disturbances([dict(d) for d in dist], where))
        object.__setattr__(self, "bounds", {k: dict(v) for k, v in self.bounds.items()})
        object.__setattr__(self, "description", self.description.strip())
        validate_person(self.person, where)
        terrain = self.terrain
        if isinstance(terrain, (str, bytes)) or not isinstance(terrain, Sequence) or \
                not all(isinstance(t, Mapping) for t in terrain):
            raise InputError(f"{where}: 'terrain' must be an array of tables ([[terrain]])")
        from pr_sim.sim.terrain_library import validate as validate_terrain

        object.__setattr__(self, "terrain", validate_terrain([dict(t) for t in terrain], where))
        from pr_sim.sim.payload import PayloadEvent, check_duration, validate as validate_payload

        pl = self.payload
        if not all(isinstance(e, PayloadEvent) for e in pl) or not isinstance(pl, tuple):
            pl = validate_payload(pl, where)
        if "duration" in params:
            check_duration(pl, params["duration"], where)
        object.__setattr__(self, "payload", pl)

    @classmethod
    def from_mapping(cls, raw: Mapping[str, Any], name: str, path: Path | None = None) -> Scenario:
        """A scenario from the parsed tables of a file (or any mapping of the same layout)."""
        where = f"scenario {name}"
        unknown = set(raw) - set(TOP_LEVEL)
        if unknown:
            raise InputError(f"{where}: unknown top-level key '{sorted(unknown)[0]}'; accepted: {', '.join(TOP_LEVEL)}")
        desc = raw.get("description", "")
        if not isinstance(desc, str) or not desc.strip():
            raise InputError(f"{where}: needs a one-line 'description'")
        return cls(name, desc, raw.get("params", {}), raw.get("disturbances", []), raw.get("bounds", {}), path,
                   raw.get("recording", {}), raw.get("person"), raw.get("terrain", []),
                   raw.get("payload", []))


def available(directory: Path = SCENARIO_DIR) -> list[str]:
    """Names of the scenarios in ``directory``, sorted."""
    return sorted(p.stem for p in directory.glob("*.toml"))


def find(name: str, directory: Path = SCENARIO_DIR) -> Path:
    """Path of a scenario given by name or by file path."""
    from pr_sim.paths import probe, shown

    if not isinstance(name, str) or not name.strip():
        raise InputError("a scenario name or .toml path is needed, got an empty one")
    p = Path(name)
    if p.suffix == ".toml" or "/" in name or os.sep in name:
        if probe(p, "scenario file") is None:
            raise InputError(f"scenario file not found: {shown(name)}")
        if not p.is_file():
            raise InputError(f"scenario file {shown(name)} is not a file")
        if p.suffix != ".toml":
            raise InputError(f"scenario file {shown(name)} must be a .toml file")
        return p
    if len(name) > 200 or "\0" in name:
        raise InputError(f"unknown scenario '{shown(name)}'; `pr-sim list` shows them")
    cand = directory / f"{name}.toml"
    if probe(cand, "scenario file") is None or not cand.is_file():
        raise InputError(f"unknown scenario '{name}'{closest(name, available(directory))}; "
                         f"`pr-sim list` shows them")
    return cand


def load(name: str, directory: Path = SCENARIO_DIR) -> Scenario:
    """Read and check a scenario file; every problem is a one-line :class:`InputError`."""
    path = find(name, directory)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read scenario file {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"scenario file {path} is not valid TOML: {exc}") from None
    return Scenario.from_mapping(raw, path.stem, path)


def _check_bounds(bounds: Any, where: str) -> None:
    from pr_sim.experiment.metrics import METRICS

    if not isinstance(bounds, Mapping):
        raise InputError(f"{where}: [bounds] must be a table")
    for metric, spec in bounds.items():
        if metric not in METRICS:
            raise InputError(f"{where}: bound on unknown metric '{metric}'{closest(metric, list(METRICS))}")
        if not isinstance(spec, Mapping) or not spec or any(op not in BOUND_OPS for op in spec):
            raise InputError(f"{where}: bound '{metric}' must be a table of {', '.join(BOUND_OPS)}")
        for op, v in spec.items():
            ok = isinstance(v, bool) if op == "equals" else (isinstance(v, (int, float)) and not isinstance(v, bool))
            if not ok:
                raise InputError(f"{where}: bound '{metric}.{op}' has a bad value {v!r}")
