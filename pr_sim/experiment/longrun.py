"""Long runs in memory that does not grow with their length: the record, trace and metrics in chunks.

A run of more than :data:`LONG_RUN_STEPS` control steps is recorded by the
loop in chunks of :data:`CHUNK_ROWS` rows (:class:`~pr_sim.sim.loop.ClosedLoop`
with a ``sink``). Each chunk becomes trace columns at once
(:func:`pr_sim.sim.truth.trace_columns` is row by row, so the columns are the
same numbers as for the whole run), is appended to the staged
``trace.parquet`` as a row group, and is folded into the metrics
(:class:`MetricsAccumulator`: the same functions as a whole run's metrics,
:mod:`pr_sim.experiment.base_metrics`, so the metrics are the same bit for bit). Then metrics.json
is staged and both files are committed as for any run.

``recording.rrd`` is written chunk by chunk too
(:class:`~pr_sim.io.recording.chunked.ChunkedRecording`, each chunk flushed to
the staged file as it comes), unless ``recording`` is off. ``Run.trace`` of
such a run reads the written ``trace.parquet``.
"""
from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pr_sim.experiment.metrics import EVENT_COLUMNS, check, event_metrics, implicit_bounds
from pr_sim.experiment.run import Run
from pr_sim.experiment.scenario import Scenario
from pr_sim.sim.loop import ClosedLoop, RunResult
from pr_sim.sim.truth import trace_columns
from pr_sim.status import Status

LONG_RUN_STEPS = 600_000
"""Runs longer than this many control steps (600 s) are recorded in chunks."""
CHUNK_ROWS = 16_000
"""Rows per chunk (16 s; some 8 MB of record, 6 MB of trace and the recording's columns); rounded up to a
multiple of pose_stride. (65 000 rows made the 3600 s run's peak about 100 MB larger.)"""

class MetricsAccumulator:
    """The metrics of :func:`pr_sim.experiment.metrics.compute`, from a run recorded in chunks, by the same functions.

    The base metrics fold their sufficient statistics chunk by chunk
    (:class:`~pr_sim.experiment.base_metrics.BaseStats`, exact whatever the chunking: nothing is kept). The event
    and payload metrics (:func:`~pr_sim.experiment.metrics.event_metrics`,
    :func:`~pr_sim.experiment.payload_metrics.compute_payload`) read their few columns
    (:data:`~pr_sim.experiment.metrics.EVENT_COLUMNS`) back from the written ``trace.parquet`` once the loop has
    ended, so nothing grows while the run runs.
    """

    def __init__(self, p: Mapping[str, Any], tread: float, g: float, roll_stop: float, dt: float = 1e-3,
                 load_times: tuple[float, ...] = ()) -> None:
        from pr_sim.experiment.base_metrics import BaseStats

        self.p, self.tread, self.g, self.dt, self.load_times = p, tread, g, dt, load_times
        self.stats = BaseStats(p["steady_start"], (p["window_start"], p["window_end"]), roll_stop)

    def add(self, col: Mapping[str, np.ndarray]) -> None:
        self.stats.add(col)

    def metrics(self, status: Status, trace: Path) -> dict[str, Any]:
        """Every metric; ``trace``: the run's written ``trace.parquet``."""
        from pr_sim.experiment.base_metrics import base_metrics
        from pr_sim.experiment.payload_metrics import compute_payload

        p = dict(self.p)
        out = base_metrics(self.stats, p, status, self.tread, self.g, self.dt)
        full, transient = event_columns(trace, p, self.dt)
        out.update(event_metrics(transient, p, self.dt, self.stats))
        if len(full.get("t", ())):
            steady = (full["t"] >= p["steady_start"] - 1e-9) & (status == Status.OK)
            out.update(compute_payload(full, steady, self.load_times, self.dt, status == Status.OK))
        return out


_FOLLOW_COLUMNS = ("follow_error", "person_speed", "person_distance", "path_offset", "track_age")
TRANSIENT_MARGIN = 200
"""Rows read either side of the turn-transient window (its moving mean reaches 25 rows out)."""


def event_columns(trace: Path, p: Mapping[str, Any], dt: float) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The columns of :data:`~pr_sim.experiment.metrics.EVENT_COLUMNS` in a ``trace.parquet``, read row group by
    row group into one array each (one copy in memory, not two): (the payload's, event_metrics').

    Without following columns, ``a_y_true`` (read by the turn transient only) is read around the transient window
    only: a moving mean away from its array's ends is the same numbers on a slice.
    """
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(trace)
    n, names = pf.metadata.num_rows, pf.schema_arrow.names
    follow = any(k in names for k in _FOLLOW_COLUMNS)
    rows = (0, n)
    if not follow:
        t0 = p["transient_start"] if math.isfinite(p["transient_start"]) else p["omega_ramp_start"]
        t1 = p["transient_end"] if math.isfinite(p["transient_end"]) else p["steady_start"]
        lo = max(0, int(math.floor(t0 / dt)) - TRANSIENT_MARGIN) if math.isfinite(t0) else 0
        hi = min(n, int(math.ceil(t1 / dt)) + TRANSIENT_MARGIN) if math.isfinite(t1) else n
        rows = (min(lo, n), max(min(lo, n), hi))
    full = {k: _read_column(pf, k, 0, n) for k in EVENT_COLUMNS if k in names and k != "a_y_true"}
    transient = {k: full[k] for k in _FOLLOW_COLUMNS if k in full}
    if "t" in names:
        transient["t"] = full["t"][rows[0]:rows[1]]
    if "a_y_true" in names:
        transient["a_y_true"] = _read_column(pf, "a_y_true", *rows)
    return full, transient


def _read_column(pf: Any, name: str, lo: int, hi: int) -> np.ndarray:
    """Rows ``lo:hi`` of one column of a Parquet file, row group by row group."""
    arr, i = np.empty(hi - lo), 0
    for batch in pf.iter_batches(columns=[name], batch_size=CHUNK_ROWS):
        x = batch.column(0).to_numpy(zero_copy_only=False)
        a, b = max(lo, i), min(hi, i + len(x))
        if a < b:
            arr[a - lo:b - lo] = x[a - i:b - i]
        i += len(x)
        if i >= hi:
            break
    return arr


class ChunkWriter:
    """The sink of the loop: each chunk -> trace columns -> a Parquet row group and the metrics."""

    def __init__(self, sim: Any, params: Mapping[str, Any], path: Path, metadata: Mapping[str, str]) -> None:
        self.sim, self.path, self.metadata = sim, path, dict(metadata)
        f = sim.facts
        load_t = tuple(e.step * sim.config.control_dt for e in sim.events if e.label.startswith("payload"))
        self.acc = MetricsAccumulator(params, f.tread, sim.robot.g, f.roll_stop, load_times=load_t)
        self.writer: Any = None
        self.names: list[str] | None = None
        self.all_nan: dict[str, bool] = {}
        self.rows = 0
        self.recorder: Any = None
        """A :class:`~pr_sim.io.recording.chunked.ChunkedRecording` each chunk is also sent to (None: none);
        made at the first chunk, so Rerun is imported after the loop started."""
        self._record: tuple[Path, Callable[[RunResult, Mapping[str, np.ndarray]], Any]] | None = None

    def record_to(self, path: Path, make: Callable[[RunResult, Mapping[str, np.ndarray]], Any]) -> None:
        """Also write each chunk into the recording at ``path`` (``make`` builds its RunRecord)."""
        self._record = (path, make)

    def __call__(self, chunk: RunResult) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        sim = self.sim
        cols = trace_columns(chunk, sim.handles, sim.facts.cg_height, sim.facts.imu_height, sim.robot.g, model=sim.model)
        for i, name in enumerate(chunk.probe_names):  # every probe column, all-NaN ones dropped at the end
            if name != "roll_ref" and name not in cols:
                cols[name] = chunk.probe[:, i]
        if self.names is None:
            self.names = list(cols)
            self.all_nan = {n: True for n in chunk.probe_names if n != "roll_ref"}
        for n in self.all_nan:
            self.all_nan[n] = self.all_nan[n] and bool(np.all(np.isnan(cols[n])))
        self.acc.add(cols)
        table = pa.table({k: np.asarray(cols[k], dtype=np.float64) for k in self.names})
        if self.writer is None:
            table = table.replace_schema_metadata({k.encode(): v.encode() for k, v in self.metadata.items()})
            self.writer = pq.ParquetWriter(self.path, table.schema, compression="zstd")
        self.writer.write_table(table.cast(self.writer.schema))
        self.rows += chunk.n
        if self._record is not None and chunk.n:
            if self.recorder is None:
                from pr_sim.io.recording.chunked import ChunkedRecording

                self.recorder = ChunkedRecording(self._record[0])
            self.recorder.add(self._record[1](chunk, cols))

    def close(self) -> None:
        """Finish the file; drop probe columns that were NaN in every row (as a whole-run trace does)."""
        import pyarrow.parquet as pq

        if self.writer is None:
            return
        self.writer.close()
        drop = [n for n, empty in self.all_nan.items() if empty]
        if drop and self.rows:
            import pyarrow as pa

            keep = [n for n in self.names if n not in drop]
            src = pq.ParquetFile(self.path)
            tmp = self.path.with_name(self.path.name + ".cols.tmp")
            out = None
            for batch in src.iter_batches(columns=keep, batch_size=CHUNK_ROWS):
                t = pa.Table.from_batches([batch])
                if out is None:
                    out = pq.ParquetWriter(tmp, t.schema.with_metadata(src.schema_arrow.metadata),
                                           compression="zstd")
                out.write_table(t.cast(out.schema))
            if out is not None:
                out.close()
                tmp.replace(self.path)


def is_long(sim: Any) -> bool:
    """True if the run is recorded in chunks."""
    return sim.config.n_steps > LONG_RUN_STEPS


def run_long(sc: Scenario, overrides: dict[str, Any], params: dict[str, Any], sim: Any, out: Path,
             after_loop: Callable[[], None] | None = None, recording: bool = True) -> Run:
    """Simulate a prepared long run in chunks; write and commit trace.parquet, recording.rrd (unless
    ``recording`` is false) and metrics.json.

    The caller holds the folder's lock (:func:`pr_sim.io.lock.lock_dir`).
    Returns the :class:`Run` (its trace read from the written file on demand).
    """
    from pr_sim.errors import OutputError, one_line
    from pr_sim.io.atomic import commit, discard, json_text, stage
    from pr_sim.io.signals import hold_signals

    staged: dict[str, Path] = {}
    holder: list[ChunkWriter] = []

    def write_trace(tmp: Path) -> None:
        if recording:  # recording.rrd staged beside trace.parquet, written chunk by chunk as the loop runs
            staged["recording.rrd"] = stage(out / "recording.rrd", lambda rec: simulate(tmp, rec))
        else:
            simulate(tmp, None)

    def simulate(tmp: Path, rec_tmp: Path | None) -> None:
        w = ChunkWriter(sim, params, tmp, {"scenario": sc.name, "seed": str(params["seed"])})
        if rec_tmp is not None:
            w.record_to(rec_tmp, chunk_record(sc, params, sim))
        holder.append(w)
        loop = ClosedLoop(sim.model, sim.data, sim.controller, sim.robot, sim.refs, sim.config, sim.sensors,
                          sim.limits, sim.events, sim.handles, sim.world, sink=w, chunk_rows=CHUNK_ROWS)
        sim.loop = loop
        t0 = time.perf_counter()
        loop.start()
        loop.advance()
        holder.append(time.perf_counter() - t0)  # type: ignore[arg-type]
        if params.get("isolate"):
            getattr(sim.controller, "close", lambda: None)()
        if after_loop is not None:
            after_loop()
        w(loop.result())
        w.close()
        if w.recorder is not None:
            w.recorder.close()

    try:
        staged["trace.parquet"] = stage(out / "trace.parquet", write_trace)
        w, wall = holder[0], float(holder[1])  # type: ignore[arg-type]
        loop = sim.loop
        metrics = w.acc.metrics(loop.status, staged["trace.parquet"])
        from pr_sim.sim.model import model_facts

        as_built = model_facts(sim.model, sim.handles)  # after the run: with any payload loaded
        metrics.update(upper_mass=as_built.upper_mass, cg_height=as_built.cg_height,
                       roll_inertia=as_built.roll_inertia_axis)
        metrics.update(engine=loop.engine, engine_note=loop.engine_note)  # which loop ran (pr_sim.sim.compiled)
        bounds = {**implicit_bounds(params), **sc.bounds}
        res = loop.result()
        run = Run(sc, overrides, params, sim, res, _FileTrace(out / "trace.parquet"), metrics,
                  check(metrics, bounds), wall)
        text = json_text(run.to_record())
        with hold_signals():
            staged["metrics.json"] = stage(out / "metrics.json", lambda p: p.write_text(text, encoding="utf-8"))
            commit(out, staged, remove=("recording.rrd",))
    except OSError as exc:
        discard(staged)
        raise OutputError(f"cannot write the outputs to {out}: {exc.strerror or exc}") from exc
    except (MemoryError, ImportError, RuntimeError) as exc:
        discard(staged)
        raise OutputError(f"cannot write the outputs to {out}: {type(exc).__name__}: {one_line(exc)}") from exc
    except BaseException:
        if holder and holder[0].recorder is not None:
            holder[0].recorder.abort()
        discard(staged)
        raise
    print(f"pr-sim: note: a run of more than {LONG_RUN_STEPS // 1000} s is recorded in chunks of "
          f"{CHUNK_ROWS // 1000} s (trace{' and recording' if recording else ''})", file=sys.stderr)
    return run


def chunk_record(sc: Scenario, params: Mapping[str, Any], sim: Any) -> Callable[[RunResult, Mapping[str, np.ndarray]], Any]:
    """``make(chunk, columns)``: the :class:`~pr_sim.io.recording.record.RunRecord` of one chunk of rows."""
    name = str(params["roll_controller"])
    layout: list[Any] = []

    def make(chunk: RunResult, cols: Mapping[str, np.ndarray]) -> Any:
        from pr_sim.io.recording.record import RunRecord  # Rerun imported once the loop runs

        if not layout:
            from pr_sim.io.panels import layout_for

            layout.append(layout_for(sc.name, dict(params), sc.bounds, sc.recording))
        return RunRecord(name=name, model=sim.model, t=chunk.t[:chunk.n], body_pos=chunk.body_pos,
                         body_quat=chunk.body_quat, pose_stride=chunk.pose_stride, trace=cols, layout=layout[0])

    return make


class _FileTrace:
    """A trace read from its ``trace.parquet`` when first used (a long run's trace is not kept in memory)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._t: Any = None

    def _load(self) -> Any:
        if self._t is None:
            from pr_sim.io.trace import read_parquet

            self._t = read_parquet(self.path)
        return self._t

    def __getitem__(self, name: str) -> np.ndarray:
        return self._load()[name]

    def __iter__(self):
        return iter(self._load())

    def __len__(self) -> int:
        return len(self._load())

    @property
    def rows(self) -> int:
        import pyarrow.parquet as pq

        return pq.read_metadata(self.path).num_rows
