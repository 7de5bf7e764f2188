"""Running a study: validate, open the folder (resuming), run on an engine, write the summary and the report.

Signals: before the runs start, SIGINT or SIGTERM stops at once with
nothing written. While they run, the first SIGINT/SIGTERM stops the study:
no new run starts, running runs end as ``interrupted`` (their files are
written, as ``pr-sim run`` does), and the summary and report are written
with every run's status (done, failed, interrupted, not-run); then
:class:`~pr_sim.io.signals.Interrupted` is raised (exit 128 + signal). A
second signal kills the running workers at once. No worker outlives the
study.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from pr_sim import __version__
from pr_sim.errors import OutputError, one_line
from pr_sim.experiment.study import plan, store
from pr_sim.experiment.study.engines import Stop
from pr_sim.experiment.study.plan import RunSpec
from pr_sim.experiment.study.progress import Progress
from pr_sim.experiment.study.spec import Study
from pr_sim.experiment.study.worker import result_row
from pr_sim.io.signals import Interrupted, handling
from pr_sim.status import Status


@dataclass
class StudyResult:
    study: Study
    runs: list[RunSpec]
    rows: list[dict[str, Any]]
    """One per run, in order: index, status, passed, reason, metrics, checks, wall_s (resumed: True if skipped)."""
    out: Path
    engine: str
    workers: int
    wall_s: float
    """The whole command: validation, runs, summary, report [s]."""
    validate_s: float
    run_wall_s: float
    """From the first run handed to the engine to the last one returned [s]."""
    ran: int
    skipped: int
    fingerprint: str
    interrupted: int = 0
    """The signal that stopped the study (0: it ran to the end)."""
    counts: dict[str, int] = field(default_factory=dict)
    engine_choice: str = ""
    """Why this engine ran (the default engine's choice, or ``given``)."""

    @property
    def passed(self) -> bool:
        return all(r["passed"] for r in self.rows)


class _Signals:
    """SIGINT/SIGTERM: raise at once while validating; set ``stop`` (then ``stop.forced``) while running."""

    def __init__(self, stop: Stop) -> None:
        self.stop, self.running = stop, False

    def handler(self, signum: int, frame: object) -> None:
        if not self.running:
            raise Interrupted(signum)
        if self.stop:
            self.stop.forced = True
        else:
            self.stop.signum = signum


@contextlib.contextmanager
def _signals(stop: Stop) -> Iterator[_Signals]:
    s = _Signals(stop)
    with handling(s.handler):
        yield s


SPOOL = ".spool"
"""The study folder's hidden spool: a local pool's workers write each run's files there; the client renames
them into the run's folder (removed when the study ends, and at the start of the next one after a kill)."""


def _counts(rows: list[dict[str, Any]]) -> dict[str, int]:
    c = {"passed": 0, "failed": 0, "interrupted": 0, "not-run": 0}
    for r in rows:
        if r["status"] == Status.NOT_RUN:
            c["not-run"] += 1
        elif r["status"] == Status.INTERRUPTED:
            c["interrupted"] += 1
        else:
            c["passed" if r["passed"] else "failed"] += 1
    return c


def _prepare(study: Study, out: Path, overwrite: bool, bar: Progress) -> tuple[Any, list[RunSpec], str, bool]:
    from pr_sim.experiment.scenario import load

    sc = load(study.scenario)
    if study.bounds is not None:  # the study's pass criteria replace the scenario's
        import dataclasses

        sc = dataclasses.replace(sc, bounds=study.bounds)
    runs = plan.build(study, sc.person)
    runs = plan.validate(sc, runs, bar.tick)
    fp = plan.fingerprint(sc, runs)
    return sc, runs, fp, store.open_folder(out, fp, overwrite)


def run_study(study: Study, out: str | Path, *, engine: Any = None,
              overwrite: bool = False, recording: bool = False, progress: TextIO | None = None,
              report: bool = True) -> StudyResult:
    """Run ``study`` into ``out``; the result (see the module's docstring for signals).

    Raises :class:`~pr_sim.errors.InputError` before anything runs or is written on any bad input.
    A script calling this with the local pool must guard its top level with ``if __name__ == "__main__":``.
    """
    t0 = time.perf_counter()
    bar = Progress(progress)
    if engine is None:
        from pr_sim.experiment.study.batch_pool import AutoEngine

        engine = AutoEngine()
    bar.note(f"{study.n_runs} run(s) of {study.scenario} on the {engine.describe()}; validating")
    out = Path(out).absolute()
    stop = Stop()
    with _signals(stop) as sigs, contextlib.ExitStack() as stack:
        stack.callback(engine.close)
        engine.start()
        sc, runs, fp, resume = _prepare(study, out, overwrite, bar)
        validate_s = time.perf_counter() - t0
        rows: list[dict[str, Any] | None] = [store.verified(out, r, fp) if resume else None for r in runs]
        engine.ready()  # an unreachable scheduler is refused before anything is written
        doc = {"fingerprint": fp, "version": __version__, "study": study.to_json(), "runs": len(runs)}
        store.write_plan(out, doc, runs)
        sigs.running = True
        skipped = sum(r is not None for r in rows)
        if resume:
            bar.note(f"resuming in {out}: {skipped} of {len(runs)} run(s) done and verified, skipped")
        tasks = [{"index": r.index, "name": r.name, "scenario": plan.scenario_for(sc, r), "overrides": r.overrides,
                  "fingerprint": fp, "recording": recording, "cwd": os.getcwd()}
                 for r, row in zip(runs, rows) if row is None]
        if tasks and callable(getattr(engine, "decide", None)):
            engine.decide(sc, tasks)  # the default engine: batch mode for runs that share a model and compile
        if getattr(engine, "spools", False) and tasks:
            spool = out / SPOOL
            shutil.rmtree(spool, ignore_errors=True)  # a killed study's leftovers
            spool.mkdir()
            stack.callback(shutil.rmtree, spool, True)
            for t in tasks:
                t["spool"] = str(spool)
        choice = f" ({engine.note})" if getattr(engine, "note", "").startswith("local pool:") else ""
        bar.note(f"validated in {validate_s:.1f} s; running {len(tasks)} run(s) on the {engine.describe()}{choice}")
        bar.start_runs(len(runs), skipped)

        def on_result(row: dict[str, Any]) -> None:
            run = runs[row["index"]]
            try:
                store.write_run(out, run, row)
            except OutputError as exc:
                row.update(status=Status.ERROR.value, passed=False, reason=one_line(exc))
            row["files"] = {}
            row.pop("spooled", None)
            rows[row["index"]] = row
            verdict = "" if row["passed"] else (" (a bound failed)" if row["status"] == Status.OK else " FAILED")
            bar.update(f"{run.name}: {row['status']}{verdict}", bool(row["passed"]))

        t_run = time.perf_counter()
        if tasks:
            engine.run(tasks, on_result, stop)
        run_wall = time.perf_counter() - t_run
    bar.close()
    done = [r if r is not None else result_row(i, Status.NOT_RUN.value, "the study stopped before it started")
            for i, r in enumerate(rows)]
    res = StudyResult(study, runs, done, out, engine.describe(), engine.workers, 0.0, validate_s, run_wall,
                      len(tasks) - sum(r is None for r in rows), skipped, fp, stop.signum, _counts(done),
                      engine_choice=getattr(engine, "note", "given"))
    _finish(res, sc, doc, bar, report, t0)
    if stop:
        raise Interrupted(stop.signum)
    return res


def _finish(res: StudyResult, sc: Any, doc: dict[str, Any], bar: Progress, report: bool, t0: float) -> None:
    """The summary, the report, the session's figures in study.json, and the closing line."""
    head, recs = store.summary_records(res.runs, res.rows)
    store.write_summary(res.out, head, recs)
    if report:
        from pr_sim.experiment.study.report import write_report

        write_report(res.out, res.study, sc, res.runs, res.rows)
    res.wall_s = time.perf_counter() - t0
    c = res.counts
    per_run = res.run_wall_s / res.ran if res.ran else float("nan")
    doc["session"] = {"engine": res.engine, "engine_choice": res.engine_choice, "workers": res.workers, "wall_s": res.wall_s,
                      "validate_s": res.validate_s, "run_wall_s": res.run_wall_s, "ran": res.ran,
                      "skipped": res.skipped, "wall_s_per_run": per_run, "interrupted": res.interrupted, **c}
    store.update_study(res.out, doc)
    stopped = f"stopped by {Interrupted(res.interrupted).args[0]}: " if res.interrupted else ""
    bar.note(f"{stopped}{len(res.rows)} run(s): {c['passed']} passed, {c['failed']} failed, "
             f"{c['interrupted']} interrupted, {c['not-run']} not run ({res.skipped} resumed); "
             f"{res.wall_s:.1f} s in all, {res.validate_s:.1f} s validating, {res.run_wall_s:.1f} s running "
             f"{res.ran} on the {res.engine} ({per_run:.3f} s per run) -> {res.out / store.SUMMARY_CSV}")
