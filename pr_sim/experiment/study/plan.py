"""The runs of a study: their overrides and folder names, validated fast, and the study's fingerprint.

Validation has two tiers, so 1000 combinations are checked in a second or
two: every run's parameters are resolved and range-checked
(:func:`pr_sim.experiment.params.resolve`, microseconds each), and one
representative run per *structural key* is fully prepared (model built and
compiled, controller designed: ~0.1 s each). The structural key is every
parameter that is not a float, plus the timestep: what selects files,
controllers, terrain and the model's structure. A run whose float values
make its build fail is reported as that run's ``error`` and the rest go on.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pr_sim.errors import InputError
from pr_sim.experiment.params import PARAMS, resolve
from pr_sim.experiment.scenario import Scenario
from pr_sim.experiment.study.person_path import is_person_key, person_value, run_person
from pr_sim.experiment.study.samplers import draw_table, rng_for
from pr_sim.experiment.study.spec import Study


@dataclass(frozen=True)
class RunSpec:
    """One run of a study."""

    index: int
    name: str
    """Its folder inside the study folder."""
    values: dict[str, Any]
    """The varied parameters' values (grid, then random)."""
    overrides: dict[str, Any]
    """Everything the run sets over the scenario: the study's fixed parameters and ``values``."""
    seed: int = 0
    """The run's resolved noise seed."""
    person: dict[str, Any] | None = None
    """The run's whole ``[person]`` table when the study varies the person (None: the scenario's)."""

    @property
    def label(self) -> str:
        return ",".join(f"{k}={_text(v)}" for k, v in self.values.items())


def _text(v: Any) -> str:
    """A value as the command line takes it back exactly (floats as their shortest round-trip repr)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def folder_name(values: dict[str, Any]) -> str:
    """``KEY=V,KEY2=W`` as one safe path component (:func:`pr_sim.io.names.folder_name`: no separator, no
    leading dot, at most 100 characters, a hash of the full text when cut): it stays inside the study's folder
    whatever the values."""
    from pr_sim.io.names import folder_name as component

    return component(",".join(f"{k}={_text(v)}" for k, v in values.items()))


def combinations(grid: tuple[tuple[str, tuple[Any, ...]], ...] | list) -> list[dict[str, Any]]:
    """The Cartesian product of the grid axes, the first axis varying slowest."""
    keys = [k for k, _ in grid]
    return [dict(zip(keys, vals)) for vals in itertools.product(*(v for _, v in grid))]


def scenario_for(sc: Scenario, run: RunSpec) -> Scenario:
    """The scenario as this run runs it: with the run's own ``[person]`` table if the study varies it."""
    return sc if run.person is None else dataclasses.replace(sc, person=run.person)


def _person(study: Study, person: Mapping[str, Any] | None, values: dict[str, Any], j: int, name: str
            ) -> tuple[dict[str, Any] | None, dict[str, Any], dict[str, Any]]:
    """(the run's person table, the path's facts, the parameters the path sets): see ``person_path``."""
    given = {**study.fixed, **values}
    try:
        pvals = {k: person_value(k, v) for k, v in given.items() if is_person_key(k)}
        rng = rng_for(study.study_seed, j, "person_path") if study.person_path is not None else None
        return run_person(person, study.person_path, pvals, rng, "scenario")
    except InputError as exc:
        raise InputError(f"{name}: {exc}") from None


def build(study: Study, person: Mapping[str, Any] | None = None) -> list[RunSpec]:
    """Every run of the study, in order: grid combinations (slowest) x samples.

    ``person`` is the scenario's ``[person]`` table (needed when the study varies the person).
    """
    draws = draw_table(dict(study.random), study.study_seed, study.samples)
    combos = combinations(study.grid) or [{}]
    runs: list[RunSpec] = []
    for combo in combos:
        for j, d in enumerate(draws):
            values = {**combo, **d}
            i = len(runs)
            name = f"run-{i:05d}" if study.random or study.person_path is not None else folder_name(values)
            table, facts, derived = _person(study, person, values, j, name)
            params = {k: v for k, v in {**study.fixed, **values}.items() if not is_person_key(k)}
            runs.append(RunSpec(i, name, {**values, **facts}, {**params, **derived}, person=table))
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputError(f"two combinations map to the same folder '{dup}'")
    return runs


def structural_key(params: dict[str, Any]) -> tuple:
    """What selects the model's structure, files and controllers (every non-float parameter but the seed)."""
    return tuple((k, params[k]) for k, p in PARAMS.items() if (p.type is not float and k != "seed")
                 or k == "timestep")


def validate(sc: Scenario, runs: list[RunSpec], tick: Callable[[str, int, int], None] | None = None
             ) -> list[RunSpec]:
    """Resolve every run's parameters, prepare one run per structural key; the runs with their seeds.

    Raises :class:`InputError` naming the run on the first bad value. ``tick(phase, done, total)`` is
    called often (the caller rate-limits its output).
    """
    from pr_sim.experiment.runner import prepare

    reps: dict[tuple, RunSpec] = {}
    out: list[RunSpec] = []
    for i, r in enumerate(runs):
        try:
            p = resolve(sc.params, r.overrides, from_text=True)
        except InputError as exc:
            raise InputError(f"{r.label or r.name}: {exc}") from None
        reps.setdefault(structural_key(p), r)
        out.append(RunSpec(r.index, r.name, r.values, r.overrides, int(p["seed"]), r.person))
        if tick is not None and i % 64 == 0:
            tick("resolving parameters", i + 1, len(runs))
    for j, r in enumerate(reps.values()):
        if tick is not None:
            tick("building one run per distinct model/controller", j, len(reps))
        try:
            prepare(scenario_for(sc, r), r.overrides)
        except InputError as exc:
            raise InputError(f"{r.label or r.name}: {exc}") from None
    return out


def fingerprint(sc: Scenario, runs: list[RunSpec]) -> str:
    """SHA-256 of what determines the study's results: the scenario's tables and every run's overrides."""
    doc = {"scenario": {"name": sc.name, "params": dict(sc.params), "disturbances": list(sc.disturbances),
                        "bounds": dict(sc.bounds)},
           "runs": [[r.name, r.overrides] + ([r.person] if r.person is not None else []) for r in runs]}
    text = json.dumps(doc, sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()
