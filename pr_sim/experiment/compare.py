"""`pr-sim run SCENARIO --compare KEY=V1,V2,...`: variants side by side in one recording.

Each variant runs with ``--set KEY=Vi`` on top of the other overrides and is
written to ``DIR/KEY=Vi/`` (metrics.json, trace.parquet); ``DIR/recording.rrd``
holds every variant, named by its value (see :func:`variant_name`), on the same plots.
"""
from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pr_sim.errors import InputError
from pr_sim.io.atomic import atomic_write, prepare_dir
from pr_sim.experiment.params import parse_set


def parse_compare(spec: str) -> tuple[str, list[str]]:
    """'KEY=V1,V2' -> ('KEY', ['V1', 'V2']); at least two distinct values."""
    key, values = parse_set(spec)
    vals = [v.strip() for v in values.split(",") if v.strip()]
    if len(vals) < 2 or len(set(vals)) != len(vals):
        raise InputError(f"--compare expects KEY=V1,V2[,...] with at least two distinct values, got '{spec}'")
    return key, vals


def variant_name(value: str) -> str:
    """A variant's name in the recording: its value, with characters Rerun would escape replaced."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", value) or "_"


def run_compare(scenario: str, overrides: dict[str, Any], spec: str, out: Path, *, overwrite: bool = False,
                spawn: bool = False, connect: str | None = None, recording: bool = True, judge: bool = True,
                port: int | None = None, progress: Callable[[str], Any] | None = None) -> tuple[str, int]:
    """Run every variant; return the verdict line and exit status (0 if all passed their bounds, 1 otherwise).

    ``judge=False`` (``--no-bounds``) drops the scenario's bounds; each
    variant's own verdict is printed on its line. ``progress(label)``, if
    given, makes a progress line (``update(t, duration)``, ``close()``) per variant.
    """
    import dataclasses

    from pr_sim.experiment.verdict import compare_verdict, verdict
    from pr_sim.experiment.outputs import stream_to_viewer, write
    from pr_sim.experiment.record import record_runs
    from pr_sim.experiment.runner import finish, prepare

    key, values = parse_compare(spec)
    if key in overrides:
        raise InputError(f"--compare {key}=... conflicts with --set {key}=...")
    prepared = [prepare(scenario, {**overrides, key: v}) for v in values]  # all input errors first
    prepare_dir(out, overwrite)
    runs, results = [], []
    for v, (sc, params, sim) in zip(values, prepared):
        ov = {**overrides, key: v}
        if not judge:
            sc = dataclasses.replace(sc, bounds={})
        bar = progress(f"{sc.name} [{key}={v}]") if progress else None
        try:
            run = finish(sc, ov, params, sim, progress=bar.update if bar else None)
        finally:
            if bar:
                bar.close()
        write(run, out / f"{key}={v}", overwrite=True, recording=False)
        m = run.metrics
        results.append(verdict(run.status, run.result.reason, run.checks, judged=judge))
        print(f"{sc.name} [{key}={v}]: status={m['status']} max_abs_roll={m['max_abs_roll']:.4g} "
              f"steady_roll={m['steady_roll']:.4g} steady_a_y_true={m['steady_a_y_true']:.4g} "
              f"max_transient_a_y={m['max_transient_a_y']:.4g}: {results[-1][0]}")
        for r in run.checks:
            if not r["pass"]:
                print(f"  FAILED bound {r['metric']} {r['op']} {r['limit']}: measured {r['value']}")
        runs.append(run)
    names = [variant_name(v) for v in values]
    if recording:
        record_runs(runs, out / "recording.rrd", names=names, save=atomic_write)
        print(f"recording with {len(runs)} variants -> {out / 'recording.rrd'}")
    print(f"  output: {out} (one folder per variant: {', '.join(f'{key}={v}' for v in values)})")
    if spawn or connect:
        stream_to_viewer(runs, spawn, connect, port=port, names=names, files=out)
    return compare_verdict(results)
