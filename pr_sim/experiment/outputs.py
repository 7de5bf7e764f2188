"""Writing a finished run's files (metrics.json, trace.parquet, recording.rrd), and streaming it to a viewer."""
from __future__ import annotations

import sys
from pathlib import Path

from pr_sim.errors import OutputError, one_line
from pr_sim.experiment.run import Run
from pr_sim.io.atomic import commit, discard, json_text, stage
from pr_sim.io.lock import lock_dir
from pr_sim.io.trace import parquet_writer
from pr_sim.io.signals import hold_signals


def trace_metadata(run: Run) -> dict[str, str]:
    return {"scenario": run.scenario.name, "seed": str(run.params["seed"])}


def write(run: Run, out: Path, *, overwrite: bool = False, recording: bool = True,
          spawn: bool = False, connect: str | None = None) -> None:
    """Write metrics.json, trace.parquet and (unless disabled) recording.rrd into ``out``.

    Every file is staged under a temporary name first and the set is then
    renamed into place together, metrics.json last (:func:`pr_sim.io.atomic.commit`):
    a failure or a signal while writing leaves the earlier files as they
    were. A recording.rrd of an earlier run is removed when this run writes none.
    """
    staged: dict[str, Path] = {}
    with lock_dir(out, overwrite), hold_signals():  # the caller's lock if it holds one (pr-sim run)
        try:
            staged["trace.parquet"] = stage(out / "trace.parquet", parquet_writer(run.trace, trace_metadata(run)))
            if recording:
                from pr_sim.experiment.record import record_runs

                staged["recording.rrd"] = stage(out / "recording.rrd", lambda p: record_runs([run], p))
            text = json_text(run.to_record())
            staged["metrics.json"] = stage(out / "metrics.json", lambda p: p.write_text(text, encoding="utf-8"))
            commit(out, staged, remove=("recording.rrd",))
        except OSError as exc:
            discard(staged)
            raise OutputError(f"cannot write the outputs to {out}: {exc.strerror or exc}") from exc
        except (MemoryError, ImportError, RuntimeError) as exc:  # out of memory; Rerun's own write errors
            discard(staged)
            raise OutputError(f"cannot write the outputs to {out}: {type(exc).__name__}: {one_line(exc)}") from exc
        except BaseException:
            discard(staged)
            raise
    if spawn or connect:
        stream_to_viewer(run, spawn, connect)


def stream_to_viewer(run: Run, spawn: bool = False, connect: str | None = None) -> None:
    """Send the run to a Rerun viewer (a new one with ``spawn``, or the one at ``connect``).

    A viewer that does not answer gives a one-line warning, not an error:
    the files are written already.
    """
    from pr_sim.experiment.record import record_runs

    try:
        record_runs([run], None, spawn=spawn, connect=connect)
    except RuntimeError as exc:
        print(f"pr-sim: warning: streaming to the viewer failed: {' '.join(str(exc).split())}", file=sys.stderr)
