"""Run the course suite: every course for every controller, judged against the bar (table rows)."""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from functools import partial
from typing import Any

from pr_sim.experiment.courses import CONTROLLERS, Course, judge, summarize
from pr_sim.status import Status


def run_course(course: Course, controllers: Sequence[str] = tuple(CONTROLLERS), seed: int = 0,
               overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """One course for each controller: {"course", "ci", controller: row with "fails"} (the locked robot always runs)."""
    from pr_sim.experiment.runner import execute

    names = list(dict.fromkeys([*controllers, "locked"]))
    rows: dict[str, Any] = {}
    for name in names:
        extra = (overrides or {}) if name != "locked" else {}
        params = {**CONTROLLERS[name], **extra, "seed": seed}
        run = execute(course.scenario, params, from_text=False)
        if run.status == Status.INTERRUPTED:  # SIGINT/SIGTERM end the run cleanly; end the suite with it
            raise KeyboardInterrupt(f"course {course.name} interrupted")
        rows[name] = summarize(course, run)
    for name in names:
        rows[name]["fails"] = judge(course, rows[name], rows["locked"]) if name != "locked" else []
    return {"course": course.name, "family": course.family, "ci": course.ci, **rows}


def run_suite(courses: Sequence[Course], controllers: Sequence[str] = tuple(CONTROLLERS), seed: int = 0,
              progress: Callable[[dict[str, Any]], None] | None = None, jobs: int = 1) -> list[dict[str, Any]]:
    """Every course in order; ``progress`` is called with each course's result. ``jobs`` > 1 runs courses in
    that many worker processes (each run is deterministic: the same results, in the same order)."""
    if jobs <= 1:
        results = (run_course(c, controllers, seed) for c in courses)
        return _collect(results, progress)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        return _collect(pool.map(partial(run_course, controllers=tuple(controllers), seed=seed), courses), progress)


def _collect(results: Iterable[dict[str, Any]], progress: Callable[[dict[str, Any]], None] | None) -> list[dict[str, Any]]:
    out = []
    for res in results:
        out.append(res)
        if progress:
            progress(res)
    return out
