"""Writing a finished run's files (metrics.json, trace.parquet, recording.rrd), and streaming it to a viewer."""
from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from pr_sim.errors import OutputError, one_line
from pr_sim.io.atomic import commit, discard, json_text, stage
from pr_sim.io.lock import lock_dir
from pr_sim.io.trace import parquet_writer
from pr_sim.io.signals import hold_signals

if TYPE_CHECKING:
    from pr_sim.experiment.record_child import RecordingChild
    from pr_sim.experiment.run import Run


def trace_metadata(run: Run) -> dict[str, str]:
    return {"scenario": run.scenario.name, "seed": str(run.params["seed"])}


def write(run: Run, out: Path, *, overwrite: bool = False, recording: bool = True,
          spawn: bool = False, connect: str | None = None, recorder: RecordingChild | None = None) -> None:
    """Write metrics.json, trace.parquet and (unless disabled) recording.rrd into ``out``.

    Every file is staged under a temporary name first and the set is then
    renamed into place together, metrics.json last (:func:`pr_sim.io.atomic.commit`):
    a failure or a signal while writing leaves the earlier files as they
    were. A recording.rrd of an earlier run is removed when this run writes none.
    ``recorder`` (``pr-sim run``): a child that imported Rerun during the run
    writes the recording while trace.parquet is written here
    (:mod:`pr_sim.experiment.record_child`); the files are the same.
    """
    staged: dict[str, Path] = {}
    with lock_dir(out, overwrite), hold_signals():  # the caller's lock if it holds one (pr-sim run)
        by_child = False
        try:
            by_child = recording and recorder is not None and recorder.begin(run, out / "recording.rrd")
            staged["trace.parquet"] = stage(out / "trace.parquet", parquet_writer(run.trace, trace_metadata(run)))
            if by_child:
                staged["recording.rrd"] = recorder.finish(out / "recording.rrd")
            elif recording:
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
        finally:
            if by_child:
                recorder.close()  # waits for the child if it is still writing; removes what it left
    if spawn or connect:
        stream_to_viewer(run, spawn, connect)


def stream_to_viewer(runs: Run | Sequence[Run], spawn: bool = False, connect: str | None = None, *,
                     port: int | None = None, names: Sequence[str] | None = None,
                     files: Path | None = None, quiet: bool = False) -> bool:
    """Send the run(s) to a Rerun viewer (a new one with ``spawn``, and/or the one at ``connect``).

    Returns True when the data was sent. A viewer that cannot start or does
    not answer gives one line on stderr with the reason, not an error: the
    files (``files``, the run's folder) are written already.
    """
    from pr_sim.experiment.record import record_runs
    from pr_sim.io.recording.viewer import DEFAULT_PORT, spawn_viewer

    runs = list(runs) if isinstance(runs, (list, tuple)) else [runs]
    try:
        targets = []
        if spawn:
            viewer = spawn_viewer(DEFAULT_PORT if port is None else port)
            targets.append(viewer.url)
            how = f"viewer pid {viewer.pid}, started by this run" if viewer.pid else "a viewer already running there"
        if connect is not None:
            from pr_sim.io.recording import grpc_url

            if grpc_url(connect) not in targets:
                targets.append(grpc_url(connect))
        for url in targets:
            record_runs(runs, None, names=names, connect=url)
            if not quiet:
                note = f" ({how})" if spawn and url == targets[0] else ""
                print(f"pr-sim: streamed to the viewer at {url}{note}", file=sys.stderr)
        return True
    except RuntimeError as exc:
        where = f"; the files are written to {files}" if files is not None else ""
        print(f"pr-sim: warning: no viewer: {one_line(exc)}{where}", file=sys.stderr)
        return False
