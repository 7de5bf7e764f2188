"""`pr-sim run SCENARIO --compare KEY=V1,V2,...`: variants side by side in one recording.

Each variant runs with ``--set KEY=Vi`` on top of the other overrides and is
written to ``DIR/KEY=Vi/`` (metrics.json, trace.parquet; the folder name made
safe and kept inside ``DIR`` whatever the value, :mod:`pr_sim.io.names`);
``DIR/recording.rrd`` holds every variant, named by its value (see
:func:`variant_name`), on the same plots.
"""
from __future__ import annotations

import re
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from pr_sim.errors import InputError
from pr_sim.experiment.params import parse_set
from pr_sim.io.atomic import atomic_write
from pr_sim.io.lock import lock_dir
from pr_sim.io.names import inside, unique_names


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
                spawn: bool = False, connect: str | None = None, recording: bool = True, judge: bool = True,
                port: int | None = None, progress: Callable[[str], Any] | None = None) -> tuple[str, int]:
    """Run every variant; return the verdict line and exit status (0 if all passed their bounds, 1 otherwise).

    ``judge=False`` (``--no-bounds``) drops the scenario's bounds; each
    variant's own verdict is printed on its line. ``progress(label)``, if
    given, makes a progress line (``update(t, duration)``, ``close()``) per variant.
    Every input problem, and an output folder held by another run, is refused
    before any folder is made or any user file imported.
    """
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
        runs, results = _run_variants(key, values, prepared, folders, overrides, judge, progress)
        names = [variant_name(v) for v in values]
        _record(runs, out, names, recording)
    print(f"  output: {out} (one folder per variant: {', '.join(f.name for f in folders)})")
    if spawn or connect:
        from pr_sim.experiment.outputs import stream_to_viewer

        stream_to_viewer(runs, spawn, connect, port=port, names=names, files=out)
    from pr_sim.experiment.verdict import compare_verdict

    return compare_verdict(results)


def _run_variants(key: str, values: list[str], prepared: list, folders: list[Path], overrides: dict[str, Any],
                  judge: bool, progress: Callable[[str], Any] | None) -> tuple[list, list]:
    """Run and write each variant; (runs, verdicts)."""
    import dataclasses

    from pr_sim.experiment.outputs import write
    from pr_sim.experiment.runner import finish
    from pr_sim.experiment.verdict import verdict

    runs, results = [], []
    for v, folder, (sc, params, sim) in zip(values, folders, prepared):
        ov = {**overrides, key: v}
        if not judge:
            sc = dataclasses.replace(sc, bounds={})
        bar = progress(f"{sc.name} [{key}={v}]") if progress else None
        try:
            run = finish(sc, ov, params, sim, progress=bar.update if bar else None)
        finally:
            if bar:
                bar.close()
        write(run, folder, overwrite=True, recording=False)
        m = run.metrics
        results.append(verdict(run.status, run.result.reason, run.checks, judged=judge))
        print(f"{sc.name} [{key}={v}]: status={m['status']} max_abs_roll={m['max_abs_roll']:.4g} "
              f"steady_roll={m['steady_roll']:.4g} steady_a_y_true={m['steady_a_y_true']:.4g} "
              f"max_transient_a_y={m['max_transient_a_y']:.4g}: {results[-1][0]}")
        for r in run.checks:
            if not r["pass"]:
                print(f"  FAILED bound {r['metric']} {r['op']} {r['limit']}: measured {r['value']}")
        runs.append(run)
    return runs, results


def _record(runs: list, out: Path, names: list[str], recording: bool) -> None:
    """The one recording of every variant (or none: an earlier comparison's is then removed)."""
    from pr_sim.experiment.record import record_runs

    if not recording:
        (out / "recording.rrd").unlink(missing_ok=True)
        return
    record_runs(runs, out / "recording.rrd", names=names, save=atomic_write)
    print(f"recording with {len(runs)} variants -> {out / 'recording.rrd'}")
