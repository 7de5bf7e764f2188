"""A recording written chunk by chunk while a long run runs: memory that does not grow with the run's length.

:class:`ChunkedRecording` opens one ``RecordingStream`` to a file sink, and
each :meth:`~ChunkedRecording.add` sends one chunk of the run (a
:class:`~pr_sim.io.recording.record.RunRecord` of its rows) with the same
calls :func:`~pr_sim.io.recording.stream.write_recording` makes for a whole
run (body poses, the followed frame, acceleration arrows, plots, all as
``send_columns``), then flushes the stream so the chunk is on disk and out of
memory. :meth:`~ChunkedRecording.close` adds what needs the whole run (the
model's floor sized to the path driven, the floor path, decimated to at most
:data:`PATH_POINTS` points) and closes the file.

Same entities, same time stamps, every sample: a chunked recording differs
from the whole-run one only in smoothed plot lines (a smoothed line is
smoothed within each chunk, so its few samples next to a chunk boundary use
the shorter window of a run's ends) and in the laser scans and the person's
and track's paths, which a chunked recording leaves out (long runs have no
person columns).
"""
from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np
import rerun as rr

from pr_sim.io.recording.blueprint import build_blueprint
from pr_sim.io.recording.geometry import log_model
from pr_sim.io.recording.plots import send_plots
from pr_sim.io.recording.record import RunRecord, base_points, check_runs, time_column, time_ns, world_root
from pr_sim.io.recording.stream import (_free_orphaned_recordings, _send_arrows, _send_follow, _send_path,
                                        _send_poses, _set_sinks)

PATH_POINTS = 20_000
"""Most points of the drawn floor path of a chunked run (the path is decimated to them)."""


class ChunkedRecording:
    """``add`` the chunks of one run in time order, then ``close`` (or ``abort``) once."""

    def __init__(self, path: Path | str, app_id: str = "pr-sim", recording_id: str | None = None) -> None:
        self.path = Path(path)
        self.app_id = app_id
        self.recording_id = recording_id if recording_id is not None else str(uuid.uuid4())
        self.rec: rr.RecordingStream | None = None
        self.first: RunRecord | None = None
        self._path_pts: list[np.ndarray] = []
        self._path_every = 1
        self._last_pt: np.ndarray | None = None
        self.samples = 0

    def _open(self, run: RunRecord) -> None:
        rec = rr.RecordingStream(self.app_id, recording_id=self.recording_id, send_properties=False)
        _set_sinks(rec, [rr.FileSink(str(self.path))], build_blueprint([run]))
        rec.send_recording_name(run.name)
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(world_root(run.name), rr.Transform3D(translation=np.zeros(3, dtype=np.float32)), static=True)
        self.rec, self.first = rec, run

    def add(self, run: RunRecord) -> None:
        """Send one chunk (its rows only; the chunk starts on a pose sample) and flush it to the file."""
        check_runs([run])
        if self.rec is None:
            self._open(run)
        rec = self.rec
        assert rec is not None
        root = world_root(run.name)
        ns = time_ns(run.t)
        pose_ns = ns[:: run.pose_stride][: run.body_pos.shape[0]]
        _send_follow(rec, run, pose_ns)
        _send_poses(rec, root, run, pose_ns)
        _send_arrows(rec, root, run, pose_ns, 0)
        send_plots(rec, run, 0, time_column(ns), self.first.layout if self.first else run.layout, 1)
        pts = base_points(run)
        if pts is not None:
            self._keep_path(pts[:: run.pose_stride])
            self._last_pt = pts[-1:]
        rec.flush()
        self.samples += len(run.t)

    def _keep_path(self, pts: np.ndarray) -> None:
        """Keep every ``_path_every``-th pose point; halve the density whenever PATH_POINTS is exceeded."""
        self._path_pts.append(pts[:: self._path_every])
        while sum(len(p) for p in self._path_pts) > PATH_POINTS:
            self._path_every *= 2
            whole = np.concatenate(self._path_pts)
            self._path_pts = [whole[::2]]

    def close(self) -> None:
        """The model (floor sized to the path), the floor path; the file closed."""
        rec, run = self.rec, self.first
        if rec is None or run is None:
            return
        try:
            strip = np.concatenate(self._path_pts + ([self._last_pt] if self._last_pt is not None else [])) \
                if self._path_pts else None
            root = world_root(run.name)
            log_model(rec, root, run.model, strip)
            _send_path(rec, root, strip, 1, 0)
            rec.flush()
        finally:
            self.abort()

    def abort(self) -> None:
        """Close the stream (what was sent stays in the file) and free its native side."""
        rec, self.rec = self.rec, None
        if rec is not None:
            try:
                rec.disconnect()
            finally:
                del rec
                _free_orphaned_recordings()
