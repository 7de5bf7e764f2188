"""Long runs in memory that does not grow with their length: the record, trace and metrics in chunks.

A run of more than :data:`LONG_RUN_STEPS` control steps is recorded by the
loop in chunks of :data:`CHUNK_ROWS` rows (:class:`~pr_sim.sim.loop.ClosedLoop`
with a ``sink``). Each chunk becomes trace columns at once
(:func:`pr_sim.sim.truth.trace_columns` is row by row, so the columns are the
same numbers as for the whole run), is appended to the staged
``trace.parquet`` as a row group, and is folded into the metrics
(:class:`MetricsAccumulator`: maxima, minima, counts and sums, so means may
differ from the whole-run computation in the last bits). Then metrics.json
is staged and both files are committed as for any run.

``recording.rrd`` is not written for such runs (the recording is not written
in chunks yet); ``pr-sim run`` says so on stderr. ``Run.trace`` of such a run
reads the written ``trace.parquet``.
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
CHUNK_ROWS = 65_000
"""Rows per chunk (65 s; some 30 MB of record and 20 MB of trace); rounded up to a multiple of pose_stride."""

_MEANS = ("roll", "roll_ref", "a_cg_lat", "a_y", "a_y_true", "v", "omega", "v_ref", "omega_ref")


class MetricsAccumulator:
    """The metrics of :func:`pr_sim.experiment.metrics.compute`, folded chunk by chunk."""

    def __init__(self, p: Mapping[str, Any], tread: float, g: float, roll_stop: float, dt: float = 1e-3) -> None:
        self.p, self.tread, self.g, self.roll_stop, self.dt = p, tread, g, roll_stop, dt
        self.n, self.t_end = 0, 0.0
        self.max_roll = self.max_joint = self.max_drift = -math.inf
        self.min_l = self.min_r = math.inf
        self.lift = 0
        self.on_stop, self.stop_trailing = 0, 0
        self.x0: tuple[float, float] | None = None
        self.sums = dict.fromkeys(_MEANS, 0.0)
        self.count = 0
        self.ad = [0, 0.0, 0.0]  # count, mean, M2 (Chan's parallel variance)
        self.has_ad = False
        self.w_max, self.w_sum, self.w_n = -math.inf, 0.0, 0
        self.events: list[dict[str, np.ndarray]] = []
        """The few columns of :data:`~pr_sim.experiment.metrics.EVENT_COLUMNS`, kept whole (about 4 % of a trace)."""

    def add(self, col: Mapping[str, np.ndarray]) -> None:
        t = col["t"]
        if not len(t):
            return
        self.events.append({k: np.asarray(col[k]).copy() for k in EVENT_COLUMNS if k in col})
        self.n += len(t)
        self.t_end = float(t[-1])
        self.max_roll = max(self.max_roll, float(np.max(np.abs(col["roll"]))))
        self.min_l = min(self.min_l, float(col["fz_left"].min()))
        self.min_r = min(self.min_r, float(col["fz_right"].min()))
        self.lift += int(np.count_nonzero(np.minimum(col["fz_left"], col["fz_right"]) < 1.0))
        self.max_joint = max(self.max_joint, float(np.max(np.abs(col["roll_joint"]))))
        on = np.abs(col["roll_joint"]) >= self.roll_stop - 0.01
        self.on_stop += int(np.count_nonzero(on))
        off = np.flatnonzero(~on)
        self.stop_trailing = self.stop_trailing + len(on) if not len(off) else len(on) - (int(off[-1]) + 1)
        if self.x0 is None:
            self.x0 = (float(col["base_x"][0]), float(col["base_y"][0]))
        self.max_drift = max(self.max_drift, float(np.max(np.hypot(col["base_x"] - self.x0[0],
                                                                  col["base_y"] - self.x0[1]))))
        s = t >= self.p["steady_start"] - 1e-9
        ns = int(np.count_nonzero(s))
        if ns:
            self.count += ns
            for k in _MEANS:
                self.sums[k] += float(np.sum(col[k][s]))
            if "a_d" in col:
                self.has_ad = True
                x = col["a_d"][s]
                n0, m0, q0 = self.ad
                m1, q1 = float(np.mean(x)), float(np.sum((x - np.mean(x)) ** 2))
                n = n0 + ns
                d = m1 - m0
                self.ad = [n, m0 + d * ns / n, q0 + q1 + d * d * n0 * ns / n]
        w0, w1 = self.p["window_start"], self.p["window_end"]
        if math.isfinite(w0) and math.isfinite(w1):
            w = (t >= w0) & (t <= w1)
            if w.any():
                r = np.abs(col["roll"][w])
                self.w_max = max(self.w_max, float(np.max(r)))
                self.w_sum += float(np.sum(r))
                self.w_n += int(np.count_nonzero(w))

    def metrics(self, status: Status) -> dict[str, Any]:
        nan = math.nan
        some = self.n > 0
        out: dict[str, Any] = {"status": status, "fell": status == Status.FELL, "t_end": self.t_end}
        out["max_abs_roll"] = self.max_roll if some else nan
        out["min_fz_left"] = self.min_l if some else nan
        out["min_fz_right"] = self.min_r if some else nan
        out["min_fz"] = min(out["min_fz_left"], out["min_fz_right"])
        out["lift_time"] = float(self.lift * self.dt)
        out["unstable"] = out["fell"] or (some and self.max_joint >= self.roll_stop - 0.01)
        out["stop_time"] = float(self.on_stop * self.dt)
        out["stop_time_last"] = float(self.stop_trailing * self.dt)
        out["max_drift"] = self.max_drift if some else nan
        ok = status == Status.OK and self.count > 0
        mean = {k: (self.sums[k] / self.count if ok else nan) for k in _MEANS}
        out["steady_roll"], out["steady_roll_ref"] = mean["roll"], mean["roll_ref"]
        a_cg = mean["a_cg_lat"]
        out["steady_a_cg"] = a_cg
        out["steady_roll_balance"] = -math.atan2(a_cg, self.g) if math.isfinite(a_cg) else nan
        out["steady_roll_error"] = out["steady_roll"] - out["steady_roll_balance"]
        out["steady_roll_ref_error"] = out["steady_roll"] - out["steady_roll_ref"]
        out["steady_a_y"], out["steady_a_y_true"] = mean["a_y"], mean["a_y_true"]
        out["steady_v"], out["steady_omega"] = mean["v"], mean["omega"]
        vr, wr = mean["v_ref"], mean["omega_ref"]
        out["steady_v_error"] = (out["steady_v"] - vr) / abs(vr) if vr else nan
        out["steady_omega_error"] = (out["steady_omega"] - wr) / abs(wr) if wr else nan
        out["steady_a_d_std"] = math.sqrt(self.ad[2] / self.ad[0]) if ok and self.has_ad and self.ad[0] else nan
        w_ok = math.isfinite(self.p["window_start"]) and math.isfinite(self.p["window_end"]) and self.w_n
        out["window_max_abs_roll"] = self.w_max if w_ok else nan
        out["window_mean_abs_roll"] = self.w_sum / self.w_n if w_ok else nan
        out["roll_over_rigid"] = (out["max_abs_roll"] / math.asin(self.p["height"] / self.tread)
                                  if self.p["terrain"] == "bump" else nan)
        if self.events:
            ev = {k: np.concatenate([c[k] for c in self.events]) for k in self.events[0]}
            out.update(event_metrics(ev, dict(self.p), self.dt))
            from pr_sim.experiment.payload_metrics import compute_payload

            steady = (ev["t"] >= self.p["steady_start"] - 1e-9) & (status == Status.OK)
            out.update(compute_payload(ev, steady, (), self.dt, status == Status.OK))
        else:
            out.update(event_metrics({"t": np.zeros(0), "a_y_true": np.zeros(0)}, dict(self.p), self.dt))
        return out


class ChunkWriter:
    """The sink of the loop: each chunk -> trace columns -> a Parquet row group and the metrics."""

    def __init__(self, sim: Any, params: Mapping[str, Any], path: Path, metadata: Mapping[str, str]) -> None:
        self.sim, self.path, self.metadata = sim, path, dict(metadata)
        f = sim.facts
        self.acc = MetricsAccumulator(params, f.tread, sim.robot.g, f.roll_stop)
        self.writer: Any = None
        self.names: list[str] | None = None
        self.all_nan: dict[str, bool] = {}
        self.rows = 0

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
             after_loop: Callable[[], None] | None = None) -> Run:
    """Simulate a prepared long run recording it in chunks; write and commit trace.parquet and metrics.json.

    The caller holds the folder's lock (:func:`pr_sim.io.lock.lock_dir`).
    Returns the :class:`Run` (its trace read from the written file on demand).
    """
    from pr_sim.errors import OutputError, one_line
    from pr_sim.io.atomic import commit, discard, json_text, stage
    from pr_sim.io.signals import hold_signals

    staged: dict[str, Path] = {}
    holder: list[ChunkWriter] = []

    def write_trace(tmp: Path) -> None:
        w = ChunkWriter(sim, params, tmp, {"scenario": sc.name, "seed": str(params["seed"])})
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

    try:
        staged["trace.parquet"] = stage(out / "trace.parquet", write_trace)
        w, wall = holder[0], float(holder[1])  # type: ignore[arg-type]
        loop = sim.loop
        metrics = w.acc.metrics(loop.status)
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
        discard(staged)
        raise
    print(f"pr-sim: note: a run of more than {LONG_RUN_STEPS // 1000} s is recorded in chunks; "
          "recording.rrd is not written for it", file=sys.stderr)
    return run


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
