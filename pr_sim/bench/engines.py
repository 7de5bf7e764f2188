"""Study engines timed: the same N-run study on the local pool with 1 and 2 workers and on a Dask LocalCluster.

Each row is a whole :func:`~pr_sim.experiment.study.execute.run_study`
(validation, worker start-up, runs, summary; no report) into a temporary
folder: what a user waits for. Figures: wall time per row, the local pool's
speed-up from 1 to 2 workers, and Dask's wall time relative to the local
pool's with the same number of workers. Every row's ``summary.csv`` must be
the same (the engines give one result); a difference is reported.
"""
from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROWS = ("local, 1 worker", "local, 2 workers", "dask LocalCluster, 2 workers")
BATCH_ROW = "batch, 2 threads of a worker process"
"""With ``batch=True``: the study in batch mode (what ``pr-sim study`` picks by default for runs that share a model)."""


def bench_engines(scenario: str = "flat-turn", runs: int = 32, log: Callable[[str], None] = print,
                  dask: bool = True, batch: bool = False) -> dict[str, Any]:
    """Time the rows of :data:`ROWS` (and :data:`BATCH_ROW`); a dict of figures (seconds, ratios)."""
    import io
    import json

    from pr_sim.experiment.study.engines import DaskEngine, LocalPool
    from pr_sim.experiment.study.execute import run_study
    from pr_sim.experiment.study.spec import Study

    study = Study(scenario, {}, (("seed", tuple(str(s) for s in range(1, runs + 1))),))
    engines = [(ROWS[0], lambda: LocalPool(1)), (ROWS[1], lambda: LocalPool(2))]
    if dask:
        engines.append((ROWS[2], lambda: DaskEngine(local_workers=2)))
    if batch:
        from pr_sim.experiment.study.batch_pool import IsolatedBatch

        engines.append((BATCH_ROW, lambda: IsolatedBatch(2, reason="bench")))
    out: dict[str, Any] = {"scenario": scenario, "runs": runs, "rows": {}}
    summaries = {}
    with tempfile.TemporaryDirectory(prefix="pr-sim-bench-engines-") as tmp:
        for name, make in engines:
            log(f"{name}: {runs} runs of {scenario}")
            t0 = time.perf_counter()
            res = run_study(study, Path(tmp) / name.replace(" ", "_").replace(",", ""), engine=make(),
                            progress=io.StringIO(), report=False)
            wall = time.perf_counter() - t0
            loops = sorted(json.loads(f.read_text())["wall_time_s"] for f in res.out.glob("*/metrics.json"))
            waits = sorted(r["wait_s"] for r in res.rows if r.get("wait_s") is not None)
            out["rows"][name] = {"wall_s": wall, "run_wall_s": res.run_wall_s, "validate_s": res.validate_s,
                                 "s_per_run": res.run_wall_s / runs, "loop_s_median": loops[len(loops) // 2],
                                 "wait_ms_median": 1e3 * waits[len(waits) // 2] if waits else None}
            summaries[name] = (res.out / "summary.csv").read_bytes()
            log(f"{name}: {wall:.2f} s")
    r = out["rows"]
    out["speedup_1_to_2"] = r[ROWS[0]]["wall_s"] / r[ROWS[1]]["wall_s"]
    if dask:
        out["dask_over_local"] = r[ROWS[2]]["wall_s"] / r[ROWS[1]]["wall_s"]
    if batch:
        out["batch_over_local"] = r[BATCH_ROW]["wall_s"] / r[ROWS[1]]["wall_s"]
    out["loop_contention"] = r[ROWS[1]]["loop_s_median"] / r[ROWS[0]]["loop_s_median"]
    out["same_summary"] = len(set(summaries.values())) == 1
    return out


def format_engines(res: dict[str, Any]) -> str:
    lines = [f"Study engines: {res['runs']} runs of {res['scenario']} (whole study: validation, start-up, runs, "
             "summary)", "", "| engine | wall [s] | running [s] | s per run | loop per run, median [s] | "
             "worker idle before a run, median [ms] |", "|---|---|---|---|---|---|"]
    for name, row in res["rows"].items():
        wait = row.get("wait_ms_median")
        lines.append(f"| {name} | {row['wall_s']:.2f} | {row['run_wall_s']:.2f} | {row['s_per_run']:.3f} | "
                     f"{row['loop_s_median']:.3f} | {'-' if wait is None else f'{wait:.1f}'} |")
    lines += ["", f"local pool speed-up from 1 to 2 workers: {res['speedup_1_to_2']:.2f}x (target >= 1.8x)"]
    if "dask_over_local" in res:
        lines.append(f"Dask LocalCluster / local pool, 2 workers: {res['dask_over_local']:.3f}x (target <= 1.15x)")
    if "batch_over_local" in res:
        lines.append(f"batch mode / local pool, 2 workers: {res['batch_over_local']:.3f}x (wall time of the whole study)")
    lines.append("summary.csv identical on every engine: " + ("yes" if res["same_summary"] else "NO"))
    if "loop_contention" in res:
        lines.append(f"closed loop per run, 2 workers / 1 worker: {res['loop_contention']:.2f}x (1.00x on an idle "
                     "machine; above it, other processes were using the CPUs and the ratios understate the engines)")
    return "\n".join(lines)
