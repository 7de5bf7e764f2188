"""`pr-sim run SCENARIO --compare KEY=V1,V2,...`: variants side by side in one recording.

Each variant runs with ``--set KEY=Vi`` on top of the other overrides and is
written to ``DIR/KEY=Vi/`` (metrics.json, trace.parquet; the folder name made safe by
:func:`pr_sim.io.names.folder_name`, so it stays inside DIR whatever the value); ``DIR/recording.rrd``
holds every variant, named by its value (see :func:`variant_name`), on the same plots.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

from pr_sim.errors import InputError
from contextlib import ExitStack

from pr_sim.io.atomic import atomic_write
from pr_sim.io.lock import lock_dir
from pr_sim.io.names import inside, unique_names
from pr_sim.experiment.params import parse_set


def parse_compare(spec: str) -> tuple[str, list[str]]:
    """'KEY=V1,V2' -> ('KEY', ['V1', 'V2']); at least two distinct values."""
    key, values = parse_set(spec)
    vals = [v.strip() for v in values.split(",")]
    if any(not v for v in vals):
        raise InputError(f"--compare {key}=...: an empty value in '{values}' (two commas, or one at an end)")
    if len(vals) < 2 or len(set(vals)) != len(vals):
        raise InputError(f"--compare expects KEY=V1,V2[,...] with at least two distinct values, got '{spec}'")
    return key, vals


def variant_name(value: str) -> str:
    """A variant's name in the recording: its value, with characters Rerun would escape replaced."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", value) or "_"


def run_compare(scenario: str, overrides: dict[str, Any], spec: str, out: Path, *, overwrite: bool = False,
                spawn: bool = False, connect: str | None = None, recording: bool = True) -> int:
    """Run every variant; exit status 0 if all passed their bounds, 1 otherwise."""
    from pr_sim.experiment.runner import precheck, prepare

    key, values = parse_compare(spec)
    if key in overrides:
        raise InputError(f"--compare {key}=... conflicts with --set {key}=...")
    folders = [inside(out, n) for n in unique_names([f"{key}={v}" for v in values], "--compare")]
    for v in values:  # bad values before any folder is made or user file imported
        precheck(scenario, {**overrides, key: v})
    with ExitStack() as held:  # every folder is this command's from before the first import to its last file
        held.enter_context(lock_dir(out, overwrite))
        for f in folders:
            held.enter_context(lock_dir(f, overwrite))
        prepared = [prepare(scenario, {**overrides, key: v}) for v in values]  # all input errors first
        return _run_variants(key, values, prepared, folders, out, overrides, spawn, connect, recording)


def _run_variants(key: str, values: list[str], prepared: list, folders: list[Path], out: Path,
                  overrides: dict[str, Any], spawn: bool, connect: str | None, recording: bool) -> int:
    from pr_sim.experiment.record import record_runs
    from pr_sim.experiment.outputs import write
    from pr_sim.experiment.runner import finish

    runs = []
    for v, folder, (sc, params, sim) in zip(values, folders, prepared):
        ov = {**overrides, key: v}
        run = finish(sc, ov, params, sim)
        write(run, folder, overwrite=True, recording=False)
        m = run.metrics
        print(f"{sc.name} [{key}={v}]: status={m['status']} max_abs_roll={m['max_abs_roll']:.4g} "
              f"steady_roll={m['steady_roll']:.4g} steady_a_y_true={m['steady_a_y_true']:.4g}")
        for r in run.checks:
            if not r["pass"]:
                print(f"  FAILED bound {r['metric']} {r['op']} {r['limit']}: measured {r['value']}", file=sys.stderr)
        runs.append(run)
    if not recording:
        (out / "recording.rrd").unlink(missing_ok=True)  # an earlier comparison's, replaced by nothing
    if recording or spawn or connect:
        record_runs(runs, out / "recording.rrd" if recording else None, names=[variant_name(v) for v in values],
                    spawn=spawn, connect=connect, save=atomic_write)
        if recording:
            print(f"recording with {len(runs)} variants -> {out / 'recording.rrd'}")
    return 0 if all(r.passed for r in runs) else 1
