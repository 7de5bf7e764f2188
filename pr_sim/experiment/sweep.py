"""Parameter sweeps: a study (:mod:`pr_sim.experiment.study`) given on the command line.

``pr-sim sweep SCENARIO --set KEY=V1,V2 --set KEY2=W1,W2`` runs every
combination once, each into ``DIR/KEY=V,KEY2=W/``; ``--vary KEY=uniform(a,b)
--samples N`` adds random axes (folders ``DIR/run-00000/``...). Everything
else (validation, engines, resuming, signals, summary and report) is the
study machinery's.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pr_sim.errors import InputError
from pr_sim.experiment.study.plan import combinations as _product
from pr_sim.experiment.study.plan import folder_name
from pr_sim.experiment.study.spec import Study, parse_grid

__all__ = ["parse_axes", "combinations", "folder_name", "run_sweep"]


def parse_axes(items: Sequence[str]) -> list[tuple[str, list[str]]]:
    """``["KEY=V1,V2", ...]`` -> ``[(KEY, [V1, V2]), ...]`` in the order given (values stay text)."""
    axes = [(k, list(v)) for k, v in parse_grid(items)]
    if not axes:
        raise InputError("a sweep needs at least one --set KEY=V1,V2,...")
    return axes


def combinations(axes: Sequence[tuple[str, Sequence[Any]]]) -> list[dict[str, Any]]:
    """The Cartesian product, the first axis varying slowest."""
    return _product([(k, tuple(v)) for k, v in axes])


def run_sweep(scenario: str, axes: Sequence[tuple[str, Sequence[str]]], out: Path, *,
              fixed: dict[str, str] | None = None, workers: int | None = None, overwrite: bool = False,
              recording: bool = False, progress: Any = None, report: bool = True) -> Any:
    """Run a grid sweep (batch mode when its runs share a model and compile, else the local pool); a
    :class:`~pr_sim.experiment.study.execute.StudyResult`."""
    from pr_sim.experiment.study.batch_pool import AutoEngine
    from pr_sim.experiment.study.execute import run_study

    study = Study(scenario, dict(fixed or {}), tuple((k, tuple(v)) for k, v in axes))
    return run_study(study, out, engine=AutoEngine(workers), overwrite=overwrite, recording=recording,
                     progress=progress, report=report)
