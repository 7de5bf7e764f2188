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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pr_sim.sim.disturbances import validate as validate_disturbances
from pr_sim.errors import InputError
from pr_sim.experiment.params import PARAMS, closest, coerce

from pr_sim.scenarios import DIRECTORY as SCENARIO_DIR
BOUND_OPS = ("max", "min", "abs_max", "equals")


@dataclass(frozen=True)
class Scenario:
    """A parsed, checked scenario file."""

    name: str
    path: Path
    description: str
    params: dict[str, Any]
    disturbances: tuple[dict[str, Any], ...] = ()
    bounds: dict[str, dict[str, Any]] = field(default_factory=dict)
    terrain: tuple[dict[str, Any], ...] = ()
    """Validated ``[[terrain]]`` tables (:mod:`pr_sim.sim.terrain_library`)."""


def available(directory: Path = SCENARIO_DIR) -> list[str]:
    """Names of the scenarios in ``directory``, sorted."""
    return sorted(p.stem for p in directory.glob("*.toml"))


def find(name: str, directory: Path = SCENARIO_DIR) -> Path:
    """Path of a scenario given by name or by file path."""
    p = Path(name)
    if p.suffix == ".toml" or "/" in name or os.sep in name:
        if not p.exists():
            raise InputError(f"scenario file not found: {name}")
        if not p.is_file():
            raise InputError(f"scenario file {name} is not a file")
        if p.suffix != ".toml":
            raise InputError(f"scenario file {name} must be a .toml file")
        return p
    cand = directory / f"{name}.toml"
    if not cand.is_file():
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
    where = f"scenario {path.stem}"
    unknown = set(raw) - {"description", "params", "disturbances", "bounds", "terrain"}
    if unknown:
        raise InputError(f"{where}: unknown top-level key '{sorted(unknown)[0]}'; "
                         "accepted: description, params, disturbances, bounds, terrain")
    desc = raw.get("description", "")
    if not isinstance(desc, str) or not desc.strip():
        raise InputError(f"{where}: needs a one-line 'description'")
    params = raw.get("params", {})
    if not isinstance(params, dict):
        raise InputError(f"{where}: [params] must be a table")
    try:
        params = {k: coerce(k, v) for k, v in params.items()}
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    dist_raw = raw.get("disturbances", [])
    if not isinstance(dist_raw, list) or not all(isinstance(d, dict) for d in dist_raw):
        raise InputError(f"{where}: 'disturbances' must be an array of tables ([[disturbances]])")
    dist = validate_disturbances(dist_raw, where)
    bounds = raw.get("bounds", {})
    _check_bounds(bounds, where)
    terrain_raw = raw.get("terrain", [])
    if not isinstance(terrain_raw, list):
        raise InputError(f"{where}: 'terrain' must be an array of tables ([[terrain]])")
    from pr_sim.sim.terrain_library import validate as validate_terrain

    terrain = validate_terrain(terrain_raw, where)
    return Scenario(path.stem, path, desc.strip(), params, dist, bounds, terrain)


def _check_bounds(bounds: Any, where: str) -> None:
    from pr_sim.experiment.metrics import METRICS

    if not isinstance(bounds, dict):
        raise InputError(f"{where}: [bounds] must be a table")
    for metric, spec in bounds.items():
        if metric not in METRICS:
            raise InputError(f"{where}: bound on unknown metric '{metric}'{closest(metric, list(METRICS))}")
        if not isinstance(spec, dict) or not spec or any(op not in BOUND_OPS for op in spec):
            raise InputError(f"{where}: bound '{metric}' must be a table of {', '.join(BOUND_OPS)}")
        for op, v in spec.items():
            ok = isinstance(v, bool) if op == "equals" else (isinstance(v, (int, float)) and not isinstance(v, bool))
            if not ok:
                raise InputError(f"{where}: bound '{metric}.{op}' has a bad value {v!r}")


__all__ = ["Scenario", "available", "find", "load", "PARAMS"]
