"""The study folder: resumable, one folder per run, and the summary.

Layout of ``OUT/``::

    study.json       the study, its fingerprint, the engine and timings of the latest session
    plan.json        every run: index, folder, the values varied, the overrides, the seed
    NAME/            one per run: metrics.json, trace.parquet (and recording.rrd on request)
    summary.parquet  one row per run: values, seed, status, passed, pass per bound, metrics, reason
    summary.csv      the same as text
    report.md, *.png see pr_sim.experiment.study.report

A run counts as done when its ``metrics.json`` names this study's
fingerprint and run, its status is final (not ``interrupted``), and the
SHA-256 of its ``trace.parquet`` is the one ``metrics.json`` recorded.
Running the same study into the same folder skips those runs; a folder
holding another study (or anything else) is refused unless ``overwrite``.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pr_sim.errors import InputError, OutputError
from pr_sim.experiment.metrics import METRICS
from pr_sim.experiment.study.person_path import typed
from pr_sim.experiment.study.plan import RunSpec
from pr_sim.io.atomic import atomic_write, commit, discard, json_text, prepare_dir, stage, write_json
from pr_sim.status import Status

STUDY_FILE, PLAN_FILE = "study.json", "plan.json"
SUMMARY_CSV, SUMMARY_PARQUET = "summary.csv", "summary.parquet"
UNFINISHED = (Status.INTERRUPTED.value, Status.NOT_RUN.value, Status.WORKER_DIED.value, Status.ERROR.value)
"""Statuses a resumed study runs again."""
SUMMARY_METRICS = tuple(k for k in METRICS if k != "status")


def open_folder(out: Path, fp: str, overwrite: bool) -> bool:
    """Check ``out`` may hold this study; True if it holds it already (a resume). Writes nothing."""
    if out.exists() and not out.is_dir():
        raise InputError(f"output folder {out} is a file, not a folder")
    sj = out / STUDY_FILE
    if sj.is_file():
        try:
            old = json.loads(sj.read_text(encoding="utf-8")).get("fingerprint")
        except (OSError, ValueError, AttributeError):
            old = None
        if old == fp:
            return not overwrite
    elif not out.exists() or not any(out.iterdir()):
        return False
    if not overwrite:
        what = "another study" if sj.is_file() else "other files"
        raise InputError(f"output folder {out} already holds {what}; use --overwrite to replace it "
                         "or choose another --out")
    return False


def write_plan(out: Path, study_doc: dict[str, Any], runs: Sequence[RunSpec]) -> None:
    prepare_dir(out, True)
    write_json(out / PLAN_FILE, {"fingerprint": study_doc["fingerprint"],
                                  "runs": [{"index": r.index, "name": r.name, "values": r.values,
                                            "overrides": r.overrides, "seed": r.seed,
                                            **({"person": r.person} if r.person is not None else {})}
                                           for r in runs]})
    write_json(out / STUDY_FILE, study_doc)


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def verified(out: Path, run: RunSpec, fp: str) -> dict[str, Any] | None:
    """The row of a run already done and intact in ``out`` (see the module's docstring), else None."""
    folder = out / run.name
    try:
        rec = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    st = rec.get("study") or {}
    if st.get("fingerprint") != fp or st.get("index") != run.index or rec.get("status") in UNFINISHED:
        return None
    if rec.get("trace_sha256") is None or _sha256(folder / "trace.parquet") != rec["trace_sha256"]:
        return None
    metrics = {k: (math.nan if rec.get(k) is None and k != "status" else rec.get(k)) for k in METRICS}
    failed = [f"{c['metric']} {c['op']} {c['limit']}" for c in rec.get("checks", []) if not c.get("pass")]
    reason = rec.get("reason", "") or ("bound failed: " + "; ".join(failed) if failed else "")  # as the worker says
    return {"index": run.index, "status": rec["status"], "passed": bool(rec.get("passed")),
            "reason": reason, "metrics": metrics, "checks": rec.get("checks", []),
            "files": {}, "wall_s": rec.get("wall_time_s"), "resumed": True}


def write_run(out: Path, run: RunSpec, row: dict[str, Any]) -> None:
    """Write a returned run's files into ``out/NAME`` (staged, then renamed into place, metrics.json last)."""
    files: dict[str, bytes] = row.get("files") or {}
    spooled: dict[str, str] = row.get("spooled") or {}
    """Files a local pool worker wrote into the study's spool folder (same file system): renamed, not copied."""
    if not files and not spooled:
        return
    folder = out / run.name
    prepare_dir(folder, True)
    staged: dict[str, Path] = {}
    try:
        for name, data in files.items():
            staged[name] = stage(folder / name, lambda p, b=data: p.write_bytes(b))
        for name, src in spooled.items():
            staged[name] = stage(folder / name, lambda p, s=src: os.replace(s, p))
        commit(folder, staged, remove=("recording.rrd",))
    except OSError as exc:
        discard(staged)
        raise OutputError(f"cannot write the outputs to {folder}: {exc.strerror or exc}") from exc
    except BaseException:
        discard(staged)
        raise


def bound_columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """``pass:METRIC.OP`` for every bound any run checked, in first-seen order."""
    cols: dict[str, None] = {}
    for r in rows:
        for c in r.get("checks", []):
            cols[f"pass:{c['metric']}.{c['op']}"] = None
    return list(cols)


def summary_records(runs: Sequence[RunSpec], rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """The summary's header and one record per run (no timing fields: engines give the same summary)."""
    axes = list(runs[0].values) if runs else []
    bcols = bound_columns(rows)
    head = ["index", "run", *axes, *([] if "seed" in axes else ["seed"]), "status", "passed", *bcols,
            *SUMMARY_METRICS, "reason"]
    recs = []
    for run, r in zip(runs, rows):
        checks = {f"pass:{c['metric']}.{c['op']}": bool(c["pass"]) for c in r.get("checks", [])}
        m = r.get("metrics") or {}
        recs.append([run.index, run.name, *(typed(k, run.values[k]) for k in axes), *([] if "seed" in axes else [run.seed]),
                     r["status"], bool(r["passed"]), *(checks.get(c) for c in bcols),
                     *(m.get(k) for k in SUMMARY_METRICS), r.get("reason", "")])
    return head, recs


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)  # shortest text that reads back bit for bit; 'nan' for NaN
    return str(v)


def summary_csv(head: list[str], recs: list[list[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for rec in recs:
        w.writerow([_fmt(v) for v in rec])
    return buf.getvalue()


def _column(values: list[Any]) -> Any:
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.array(values, pa.bool_())
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        if all(isinstance(v, int) for v in present):
            return pa.array(values, pa.int64())
        return pa.array([math.nan if v is None else float(v) for v in values], pa.float64())
    return pa.array([None if v is None else str(v) for v in values], pa.string())


def write_summary(out: Path, head: list[str], recs: list[list[Any]]) -> None:
    """``summary.csv`` and ``summary.parquet``, each written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    text = summary_csv(head, recs)
    table = pa.table({h: _column([r[i] for r in recs]) for i, h in enumerate(head)})
    atomic_write(out / SUMMARY_PARQUET, lambda p: pq.write_table(table, p, compression="zstd"))
    atomic_write(out / SUMMARY_CSV, lambda p: p.write_text(text, encoding="utf-8"))


def update_study(out: Path, doc: dict[str, Any]) -> None:
    atomic_write(out / STUDY_FILE, lambda p: p.write_text(json_text(doc), encoding="utf-8"))
