"""A study as data: a base scenario, fixed parameters, grid axes, random axes, a seed and a number of samples.

The study file (TOML)::

    description = "turn 1 of the paper under tyre, payload and sensor spread"
    scenario = "flat-turn"          # a scenario name, or a .toml path (relative to this file)
    study_seed = 2026               # seed of the random draws (default 0)
    samples = 500                   # random samples per grid point (default 1)

    [params]                        # the same for every run
    duration = 16.0

    [grid]                          # every combination of these values (the first axis varies slowest)
    v_ref = [1.0, 1.67]

    [random]                        # drawn per sample: uniform, normal, loguniform, randint, choice
    payload_mass = "uniform(0, 20)"
    seed = "randint(0, 2147483647)" # the run's own noise seed

    [person_path]                   # a seeded random path of the scenario's person per sample
    corners = [1, 3]                # (see pr_sim.experiment.study.person_path; person.speed etc. are axes)

    [bounds]                        # the pass criteria of every run (default: the scenario's [bounds])
    follow_error_rms = { max = 0.15 }

    [report]
    heatmap = ["payload_mass", "accel_bias"]   # two axes (default: the first two)
    heatmap_of = "passed"           # "passed" (pass rate) or a metric name
    worst = 10                      # how many worst runs the report lists
    bands = { "payload_mass" = [0, 10, 20], "roll_controller" = [] }   # pass rate per band of an axis
                                    # (band edges; [] = per value) and which bounds fail there

Runs = (grid combinations) x samples; sample j has the same random draws at
every grid point. On the command line ``pr-sim sweep SCENARIO --set K=V1,V2
--vary K=uniform(0,20) --samples N`` builds the same :class:`Study`.
"""
from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pr_sim.errors import InputError, closest
from pr_sim.experiment.params import PARAMS
from pr_sim.experiment.study import person_path
from pr_sim.experiment.study.person_path import PathSampler
from pr_sim.experiment.study.samplers import Sampler, parse

TOP_LEVEL = ("description", "scenario", "study_seed", "samples", "params", "grid", "random", "person_path", "bounds",
             "report")
REPORT_KEYS = ("heatmap", "heatmap_of", "worst", "bands")
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Study:
    """A checked study (see the module's docstring); every value is checked again per run by ``resolve``."""

    scenario: str
    fixed: Mapping[str, Any]
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    random: tuple[tuple[str, Sampler], ...] = ()
    samples: int = 1
    study_seed: int = 0
    description: str = ""
    heatmap: tuple[str, str] | None = None
    heatmap_of: str = "passed"
    worst: int = 10
    person_path: PathSampler | None = None
    """Each sample's path of the scenario's person (None: the scenario's path)."""
    bounds: Mapping[str, Mapping[str, Any]] | None = None
    """The pass criteria of every run, replacing the scenario's ``[bounds]`` (None: the scenario's)."""
    bands: tuple[tuple[str, tuple[float, ...]], ...] = ()
    """The report's pass rate per band of an axis: (axis, increasing band edges; () = one band per value)."""

    def __post_init__(self) -> None:
        _check(self)

    @property
    def axes(self) -> list[str]:
        """The varied parameters: grid axes, then random axes (then the generated path's columns)."""
        path = list(person_path.PATH_COLUMNS) if self.person_path is not None else []
        return [k for k, _ in self.grid] + [k for k, _ in self.random] + path

    @property
    def n_runs(self) -> int:
        return math.prod(len(v) for _, v in self.grid) * self.samples

    def to_json(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "description": self.description, "study_seed": self.study_seed,
                "samples": self.samples, "params": dict(self.fixed), "grid": {k: list(v) for k, v in self.grid},
                "random": {k: str(s) for k, s in self.random},
                **({"person_path": self.person_path.to_json()} if self.person_path is not None else {}),
                **({"bounds": {k: dict(v) for k, v in self.bounds.items()}} if self.bounds is not None else {})}


def _known(key: str, where: str) -> None:
    if person_path.is_person_key(key):
        person_path.check_key(key, where)
    elif key not in PARAMS:
        raise InputError(f"{where}: unknown parameter '{key}'{closest(key, list(PARAMS))}")


def _check(s: Study) -> None:
    seen: dict[str, str] = {}
    for table, keys in (("params", list(s.fixed)), ("grid", [k for k, _ in s.grid]),
                        ("random", [k for k, _ in s.random])):
        for k in keys:
            _known(k, table)
            if k in seen:
                raise InputError(f"'{k}' is given in both {seen[k]} and {table}; give it once")
            seen[k] = table
            if s.person_path is not None and k in person_path.DERIVED:
                raise InputError(f"{table} {k}: set by [person_path] (the walk time + settle); do not give it")
    if s.bounds is not None:
        from pr_sim.experiment.scenario import _check_bounds

        _check_bounds(s.bounds, "study")
    for k, vals in s.grid:
        if not vals:
            raise InputError(f"grid {k}: needs at least one value")
        for v in vals:
            if isinstance(v, (list, dict)):
                raise InputError(f"grid {k}: values must be numbers, text or true/false, got {v!r}")
            if sum(1 for w in vals if w == v and type(w) is type(v)) > 1:
                raise InputError(f"grid {k}: value '{v}' is listed twice")
    if isinstance(s.samples, bool) or not isinstance(s.samples, int) or s.samples < 1:
        raise InputError(f"samples must be an integer >= 1, got {s.samples!r}")
    if s.samples > 1 and not s.random and s.person_path is None:
        raise InputError(f"samples = {s.samples} needs at least one random axis "
                         "(e.g. --vary seed=randint(0,1000000))")
    if isinstance(s.study_seed, bool) or not isinstance(s.study_seed, int) or not 0 <= s.study_seed < 2**63:
        raise InputError(f"study_seed must be an integer in [0, 2^63 - 1], got {s.study_seed!r}")
    if not s.grid and not s.random and s.person_path is None:
        raise InputError("a study needs at least one axis: a grid (--set KEY=V1,V2) or a random one "
                         "(--vary KEY=uniform(a,b))")
    if s.n_runs > MAX_RUNS:
        raise InputError(f"the study has {s.n_runs} runs; at most {MAX_RUNS} are allowed")
    _check_report(s)


def _check_report(s: Study) -> None:
    from pr_sim.experiment.metrics import METRICS

    if s.heatmap is not None:
        if len(s.heatmap) != 2 or s.heatmap[0] == s.heatmap[1]:
            raise InputError(f"report heatmap needs two different axes, got {list(s.heatmap)!r}")
        for k in s.heatmap:
            if k not in s.axes:
                raise InputError(f"report heatmap: '{k}' is not an axis of the study{closest(k, s.axes)}")
    if s.heatmap_of != "passed" and s.heatmap_of not in METRICS:
        raise InputError(f"report heatmap_of must be 'passed' or a metric, got '{s.heatmap_of}'"
                         f"{closest(s.heatmap_of, list(METRICS))}")
    if isinstance(s.worst, bool) or not isinstance(s.worst, int) or s.worst < 0:
        raise InputError(f"report worst must be an integer >= 0, got {s.worst!r}")
    for k, edges in s.bands:
        if k not in s.axes:
            raise InputError(f"report bands: '{k}' is not an axis of the study{closest(k, s.axes)}")
        ok = all(isinstance(e, (int, float)) and not isinstance(e, bool) and math.isfinite(e) for e in edges)
        if not ok or len(edges) == 1 or any(b <= a for a, b in zip(edges, edges[1:])):
            raise InputError(f"report bands {k}: needs increasing band edges (at least two numbers), or [] for "
                             f"one band per value, got {list(edges)!r}")


def _table(raw: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    t = raw.get(name, {})
    if not isinstance(t, Mapping):
        raise InputError(f"[{name}] must be a table")
    return t


def _dotted(t: Mapping[str, Any]) -> dict[str, Any]:
    """A table whose keys may be TOML dotted keys (``person.speed = ...`` unquoted parses as a nested table) with
    the nesting folded back into dotted axis names: ``{"person": {"speed": x}}`` -> ``{"person.speed": x}``.
    For [grid], [random] and report bands only, whose values are never tables."""
    out: dict[str, Any] = {}
    for k, v in t.items():
        if isinstance(v, Mapping):
            out.update({f"{k}.{kk}": vv for kk, vv in _dotted(v).items()})
        else:
            out[k] = v
    return out


def from_mapping(raw: Mapping[str, Any], base: Path | None = None) -> Study:
    """A study from the parsed tables of a study file; relative scenario paths are taken from ``base``."""
    unknown = sorted(set(raw) - set(TOP_LEVEL))
    if unknown:
        raise InputError(f"unknown top-level key '{unknown[0]}'{closest(unknown[0], TOP_LEVEL)}; "
                         f"accepted: {', '.join(TOP_LEVEL)}")
    sc = raw.get("scenario")
    if not isinstance(sc, str) or not sc.strip():
        raise InputError("needs 'scenario': a scenario name or a .toml path")
    if (sc.endswith(".toml") or "/" in sc) and base is not None and not Path(sc).is_absolute():
        sc = str(base / sc)
    grid = []
    for k, v in _dotted(_table(raw, "grid")).items():
        if not isinstance(v, list):
            raise InputError(f"grid {k}: needs a list of values, e.g. {k} = [1, 2]")
        grid.append((k, tuple(v)))
    rnd = []
    for k, v in _dotted(_table(raw, "random")).items():
        if not isinstance(v, str):
            raise InputError(f"random {k}: needs a sampler as text, e.g. {k} = \"uniform(0, 1)\"")
        rnd.append((k, parse(k, v)))
    rep = _table(raw, "report")
    bad = sorted(set(rep) - set(REPORT_KEYS))
    if bad:
        raise InputError(f"[report]: unknown key '{bad[0]}'; accepted: {', '.join(REPORT_KEYS)}")
    bands = rep.get("bands", {})
    bands = _dotted(bands) if isinstance(bands, Mapping) else bands
    if not isinstance(bands, Mapping) or not all(isinstance(v, list) for v in bands.values()):
        raise InputError("report bands must be a table of AXIS = [edges...] (or [] for one band per value)")
    hm = rep.get("heatmap")
    if hm is not None and not (isinstance(hm, list) and all(isinstance(x, str) for x in hm)):
        raise InputError("report heatmap must be a list of two axis names")
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise InputError("'description' must be text")
    path = person_path.parse(raw["person_path"]) if "person_path" in raw else None
    bounds = dict(_table(raw, "bounds")) if "bounds" in raw else None
    return Study(sc, dict(_table(raw, "params")), tuple(grid), tuple(rnd), raw.get("samples", 1),
                 raw.get("study_seed", 0), desc.strip(), tuple(hm) if hm is not None else None,
                 rep.get("heatmap_of", "passed"), rep.get("worst", 10), path, bounds,
                 tuple((k, tuple(v)) for k, v in bands.items()))


def load(path: str | Path) -> Study:
    """Read and check a study file; every problem is a one-line :class:`InputError` naming the file."""
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"study file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read study file {p}: {getattr(exc, 'strerror', None) or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"study file {p} is not valid TOML: {exc}") from None
    try:
        return from_mapping(raw, p.parent)
    except InputError as exc:
        raise InputError(f"study file {p}: {exc}") from None


def parse_grid(items: Sequence[str]) -> list[tuple[str, tuple[str, ...]]]:
    """``--set KEY=V1,V2`` items -> grid axes (values stay text; one value = a fixed parameter)."""
    axes: list[tuple[str, tuple[str, ...]]] = []
    for item in items:
        if "=" not in item:
            raise InputError(f"--set expects KEY=V1,V2,..., got '{item}'")
        key, text = (s.strip() for s in item.split("=", 1))
        if not key:
            raise InputError(f"--set expects KEY=V1,V2,..., got '{item}'")
        if any(k == key for k, _ in axes):
            raise InputError(f"--set {key} is given twice; list all its values in one --set {key}=V1,V2,...")
        values = tuple(v.strip() for v in text.split(","))
        if any(not v for v in values):
            raise InputError(f"--set {key}: empty value in '{text}'")
        for v in values:
            if values.count(v) > 1:
                raise InputError(f"--set {key}: value '{v}' is listed twice")
        axes.append((key, values))
    return axes


def parse_vary(items: Sequence[str]) -> list[tuple[str, Sampler]]:
    """``--vary KEY=uniform(0,20)`` items -> random axes."""
    out: list[tuple[str, Sampler]] = []
    for item in items:
        if "=" not in item:
            raise InputError(f"--vary expects KEY=SAMPLER, e.g. payload_mass=uniform(0,20), got '{item}'")
        key, text = (s.strip() for s in item.split("=", 1))
        if any(k == key for k, _ in out):
            raise InputError(f"--vary {key} is given twice")
        out.append((key, parse(key, text)))
    return out
