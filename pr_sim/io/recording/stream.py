"""Sending runs to Rerun: the recording stream, its sinks (file, spawned or running viewer), the data.

:func:`write_recording` sends every run through a fresh ``RecordingStream``
to a file and/or viewers; each run is its static model, one ``Transform3D``
column per body, the floor path, the acceleration arrows and the plots, all
in columns (``send_columns``). Rerun 0.41 never frees a Python-created
stream by itself: :func:`_set_sinks` and :func:`_free_orphaned_recordings`
work around that leak.
"""
from __future__ import annotations

import uuid
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pr_sim.io.panels import VARIANT_COLORS
from pr_sim.io.recording.blueprint import build_blueprint
from pr_sim.io.recording.columns import ARROW_ORIGINS, ARROW_VECTORS, transform_columns, vectors_column
from pr_sim.io.recording.follow import send_follow
from pr_sim.io.recording.geometry import body_parts, log_model, xyzw
from pr_sim.io.recording.plots import send_plots, shade
from pr_sim.io.recording.record import (FOLLOW_ENTITY, RunRecord, base_points, check_runs, time_column, time_ns,
                                        world_root)
from pr_sim.io.recording.viewer import DEFAULT_PORT

if TYPE_CHECKING:
    from rerun.sinks import LogSinkLike

ACCEL_ARROW_SCALE = 0.2
"""Arrow length per unit of acceleration [m per m/s^2]."""
_RUN_COLORS = tuple(c for _, c in VARIANT_COLORS)
"""Per-run colour of the floor path [RGB] (the variant's colour in the plots)."""
_ARROW_COLORS = {"centripetal": (240, 70, 200), "lateral": (0, 210, 255)}
"""Arrow colours: magenta for the centripetal a_cg, cyan for the measured a_y along y'."""

Save = Callable[[Path, Callable[[Path], None]], None]
"""``save(path, write)``: call ``write`` on a file and leave the result at ``path``
(e.g. :func:`pr_sim.io.atomic.atomic_write`)."""


# --------------------------------------------------------------------------
# One run's data (each one or a few batched calls)
# --------------------------------------------------------------------------


def _send_poses(rec: rr.RecordingStream, root: str, run: RunRecord, pose_ns: np.ndarray) -> None:
    """One Transform3D column per moving body (world pose over sim_time)."""
    bodies = body_parts(run.model)
    times = time_column(pose_ns)
    # body-major float32 copies: each body's (Tp, 3) and (Tp, 4) block is contiguous, sent as it is
    pos = np.ascontiguousarray(np.asarray(run.body_pos, dtype=np.float32).transpose(1, 0, 2))
    quat = np.ascontiguousarray(xyzw(run.body_quat).transpose(1, 0, 2))
    for b in range(1, run.model.nbody):
        rec.send_columns(f"{root}/bodies/{bodies[b]}", indexes=[times],
                         columns=transform_columns(pos[b], quat[b]))


def _send_path(rec: rr.RecordingStream, root: str, pts: np.ndarray | None, stride: int, k: int) -> None:
    """The floor path as one static line strip (decimated to the pose stride).

    Run ``k``'s path is lifted by a further ``k`` mm so overlaid paths do not z-fight.
    """
    if pts is None:
        return
    strip = pts[::stride].copy()
    if (len(pts) - 1) % stride:
        strip = np.concatenate([strip, pts[-1:]])
    strip[:, 2] += 0.001 * k
    rec.log(f"{root}/path", rr.LineStrips3D([strip.astype(np.float32)], colors=[_RUN_COLORS[k % len(_RUN_COLORS)]],
                                            radii=[0.006]), static=True)


def _arrow_vectors(run: RunRecord, idx: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]] | None:
    """Origins (IMU) [m] and vectors [m] of the acceleration arrows at samples ``idx``."""
    tr = run.trace
    need = ("imu_x", "imu_y", "imu_z")
    if not all(c in tr for c in need):
        return None
    origins = np.stack([np.asarray(tr[c])[idx] for c in need], axis=1)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if "a_cg_x" in tr and "a_cg_y" in tr:
        vec = np.zeros_like(origins)
        vec[:, 0] = np.asarray(tr["a_cg_x"])[idx]
        vec[:, 1] = np.asarray(tr["a_cg_y"])[idx]
        out["centripetal"] = (origins, vec * ACCEL_ARROW_SCALE)
    if all(c in tr for c in ("a_y", "imu_yx", "imu_yy", "imu_yz")):
        axis = np.stack([np.asarray(tr[c])[idx] for c in ("imu_yx", "imu_yy", "imu_yz")], axis=1)
        out["lateral"] = (origins, axis * (np.asarray(tr["a_y"])[idx] * ACCEL_ARROW_SCALE)[:, None])
    return out


def _send_arrows(rec: rr.RecordingStream, root: str, run: RunRecord, pose_ns: np.ndarray, k: int) -> None:
    """Arrows3D columns at the IMU: centripetal a_cg and measured a_y along y'."""
    idx = np.arange(0, len(run.t), run.pose_stride)[: len(pose_ns)]
    arrows = _arrow_vectors(run, idx)
    if not arrows:
        return
    times = time_column(pose_ns)
    labels = {"centripetal": "a_cg (centripetal)", "lateral": "a_y (IMU, along y')"}
    for key, (origins, vectors) in arrows.items():
        entity = f"{root}/accel/{key}"
        rec.log(entity, rr.Arrows3D.from_fields(colors=[shade(_ARROW_COLORS[key], k)], radii=[0.012],
                                                labels=[f"{labels[key]} [{run.name}]"], show_labels=False),
                static=True)
        rec.send_columns(entity, indexes=[times],  # the order of rr.Arrows3D.columns: vectors, origins
                         columns=[vectors_column(ARROW_VECTORS, vectors), vectors_column(ARROW_ORIGINS, origins)])


def _send_follow(rec: rr.RecordingStream, run: RunRecord, pose_ns: np.ndarray) -> None:
    """The frame the 3D view follows: run 0's axle centre on the floor (or its root body), over sim_time."""
    pts = base_points(run)
    if pts is not None:
        idx = np.arange(0, len(run.t), run.pose_stride)[: len(pose_ns)]
        xyz = pts[idx].copy()
    else:
        xyz = np.asarray(run.body_pos[: len(pose_ns), min(1, run.model.nbody - 1)], dtype=np.float64).copy()
    xyz[:, 2] = 0.0
    rec.send_columns(FOLLOW_ENTITY, indexes=[time_column(pose_ns)],
                     columns=transform_columns(xyz.astype(np.float32)))


def _send_run(rec: rr.RecordingStream, run: RunRecord, k: int, offset: np.ndarray,
              runs: Sequence[RunRecord] = ()) -> None:
    """Everything of one run: model, poses, path, arrows, plots."""
    root = world_root(run.name)
    ns = time_ns(run.t)
    pose_ns = ns[:: run.pose_stride][: run.body_pos.shape[0]]
    pts = base_points(run)
    rec.log(root, rr.Transform3D(translation=offset.astype(np.float32)), static=True)
    log_model(rec, root, run.model, pts)
    if k == 0:
        _send_follow(rec, run, pose_ns)
    _send_poses(rec, root, run, pose_ns)
    _send_path(rec, root, pts, run.pose_stride, k)
    _send_arrows(rec, root, run, pose_ns, k)
    layout = runs[0].layout if runs else run.layout
    send_follow(rec, root, run)
    send_plots(rec, run, k, time_column(ns), layout, max(1, len(runs)))


# --------------------------------------------------------------------------
# Sinks and streams
# --------------------------------------------------------------------------


def grpc_url(addr: str) -> str:
    """Viewer address -> Rerun gRPC URL.

    ``""`` / ``"default"`` -> localhost on Rerun's default port; ``"PORT"``,
    ``"HOST"`` or ``"HOST:PORT"`` are expanded; ``rerun+http://...`` URLs pass through.
    """
    addr = addr.strip()
    if addr.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        return addr
    if addr in ("", "default"):
        return f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"
    if addr.isdigit():
        return f"rerun+http://127.0.0.1:{addr}/proxy"
    host, _, port = addr.rpartition(":") if ":" in addr else (addr, "", str(DEFAULT_PORT))
    return f"rerun+http://{host}:{port}/proxy"


def _viewer_sinks(spawn: bool, connect: str | None, port: int) -> list[LogSinkLike]:
    """gRPC sinks for ``spawn`` (a new viewer on 127.0.0.1:``port``) and/or ``connect``.

    Raises :class:`~pr_sim.io.recording.viewer.ViewerUnavailable` (a RuntimeError) when
    a viewer cannot be started or nothing listens at ``connect``.
    """
    from pr_sim.io.recording.viewer import check_reachable, spawn_viewer

    urls: list[str] = []
    if spawn:
        urls.append(spawn_viewer(port).url)
    if connect is not None and grpc_url(connect) not in urls:
        check_reachable(grpc_url(connect))
        urls.append(grpc_url(connect))
    return [rr.GrpcSink(u) for u in urls]


def _free_orphaned_recordings() -> None:
    """Free the native side of recordings that Python no longer references.

    Rerun keeps every Python-created recording alive natively (two threads and
    the data sent, about 6 MB per 16 s run; upstream issue rerun-io/rerun#2116)
    until ``flush_and_cleanup_orphaned_recordings`` runs, which ``rr.init``
    also calls for the same reason. Without it, writing many recordings in
    one process leaks memory and threads.
    """
    cleanup = getattr(rr.bindings, "flush_and_cleanup_orphaned_recordings", None)
    if cleanup is not None:
        cleanup()


def _set_sinks(rec: rr.RecordingStream, sinks: Sequence[LogSinkLike], blueprint: rrb.Blueprint) -> None:
    """``rec.set_sinks(*sinks, default_blueprint=blueprint)`` without its leak.

    Rerun 0.41 turns the blueprint into an in-memory blueprint stream that is
    never freed (two threads and a few MB per call). This does the same
    steps as ``rerun.blueprint.api.create_in_memory_blueprint`` and then
    disconnects that stream, which frees it. Falls back to the public call
    if those internals change.
    """
    try:
        native = rr.bindings.new_blueprint(application_id=rec.get_application_id(), make_default=False,
                                           make_thread_default=False, default_enabled=True)
        bp_stream = rr.RecordingStream._from_native(native)
    except (AttributeError, TypeError):
        rec.set_sinks(*sinks, default_blueprint=blueprint)
        return
    try:
        bp_stream.set_time("blueprint", sequence=0)
        blueprint.to_blueprint()._log_to_stream(bp_stream)
        storage = bp_stream.memory_recording().storage
        rr.bindings.set_sinks(list(sinks), default_blueprint=storage, recording=rec.to_native())
    finally:
        bp_stream.disconnect()


class Calls:
    """Stands for a ``RecordingStream`` while a recording's data is built: keeps its ``log`` and
    ``send_columns`` calls, in order, and makes them on a real stream in one go (:meth:`replay`).

    Rerun's own threads encode and write what a stream is sent while Python goes on; numpy
    work between the sends (smoothing, stacking, casting) then competes with them, which made
    a 16 s run's recording about a third slower (under load, median) than sending everything
    built beforehand. The stream gets the same calls in the same order.
    """

    __slots__ = ("calls",)

    def __init__(self) -> None:
        self.calls: list[tuple[bool, str, Any, Any]] = []

    def log(self, entity: str, *archetypes: Any, static: bool = False) -> None:
        self.calls.append((False, entity, archetypes, static))

    def send_columns(self, entity: str, indexes: Any, columns: Any) -> None:
        self.calls.append((True, entity, indexes, columns))

    def replay(self, rec: rr.RecordingStream) -> None:
        for columnar, entity, a, b in self.calls:
            if columnar:
                rec.send_columns(entity, indexes=a, columns=b)
            else:
                rec.log(entity, *a, static=b)


def _stream(sinks: Sequence[LogSinkLike], runs: Sequence[RunRecord], offsets: Sequence[np.ndarray],
            blueprint: rrb.Blueprint, app_id: str, recording_id: str) -> None:
    """Send everything through a fresh RecordingStream to ``sinks``, flush it and close them.

    The stream is local to this function, so it is unreferenced once it returns.
    Raises RuntimeError if a sink cannot be flushed (e.g. no viewer listening).
    """
    calls = Calls()  # every archetype and column built first, then sent in one go (see Calls)
    calls.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for k, run in enumerate(runs):
        _send_run(calls, run, k, offsets[k], runs)
    rec = rr.RecordingStream(app_id, recording_id=recording_id, send_properties=False)
    try:
        _set_sinks(rec, sinks, blueprint)
        rec.send_recording_name(" vs ".join(r.name for r in runs))
        calls.replay(rec)
        rec.flush()
    finally:
        rec.disconnect()  # closes the file (footer written) and gRPC connections


def _write_file(path: Path, runs: Sequence[RunRecord], offsets: Sequence[np.ndarray], blueprint: rrb.Blueprint,
                app_id: str, recording_id: str, free_native: bool = True) -> None:
    """Write the .rrd at ``path`` itself (not atomically: see :func:`write_recording`'s ``save``)."""
    try:
        _stream([rr.FileSink(str(path))], runs, offsets, blueprint, app_id, recording_id)
    finally:
        if free_native:
            _free_orphaned_recordings()


def _write_in_place(path: Path, write: Callable[[Path], None]) -> None:
    """The default ``save``: ``write`` the file at ``path`` directly."""
    write(path)


def write_recording(
    path: Path | str | None,
    runs: Sequence[RunRecord],
    *,
    app_id: str = "pr-sim",
    spawn: bool = False,
    connect: str | None = None,
    spacing: float = 0.0,
    recording_id: str | None = None,
    port: int = DEFAULT_PORT,
    save: Save | None = None,
    free_native: bool = True,
) -> None:
    """Write ``runs`` side by side into one Rerun recording.

    Parameters
    ----------
    path:
        The ``.rrd`` file to write. It is written in place, not atomically:
        a failure can leave part of a file there. For a file that appears
        whole or not at all, write a temporary through
        :mod:`pr_sim.io.atomic` (``stage``/``commit``, ``atomic_write``, or
        ``save=atomic_write``). ``None`` streams only (needs ``spawn`` or ``connect``).
    runs:
        One :class:`RunRecord` per variant (unique names). Their series share
        the plots (entity ``/plots/{plot}/{run}``); their robots share the 3D view.
    app_id:
        Rerun application id (the blueprint is stored for it).
    spawn:
        Also start a native viewer on ``port`` and stream to it.
    connect:
        Stream to a running viewer at this address (``""`` = localhost on
        Rerun's default port; ``"host:port"``; or a ``rerun+http://`` URL).
        Streaming goes through a second RecordingStream with the same
        recording id, after the file is written: if no viewer answers
        (Rerun gives up after about 10 s), the file is kept and a
        RuntimeWarning is issued; with ``path=None`` the RuntimeError is raised.
    spacing:
        Offset between runs' worlds along world y [m]; 0 overlays them.
    recording_id:
        Fixed recording id (default: a random one). Two files with the same
        id are merged when opened together in one viewer.
    port:
        Port of the viewer started by ``spawn``.
    save:
        How the file gets to ``path``: ``save(path, write)`` (see :data:`Save`),
        done before any streaming. Default: ``write(path)``.
    free_native:
        Free Rerun's native side of the finished stream (:func:`_free_orphaned_recordings`).
        False only in a process that ends with ``os._exit`` right after (the recording
        child of ``pr-sim run``): the clean-up would only delay its answer.
    """
    check_runs(runs)
    if path is None and not spawn and connect is None:
        raise ValueError("write_recording: give a path, spawn=True or connect=...")
    offsets = [np.array([0.0, k * spacing, 0.0]) for k in range(len(runs))]
    blueprint = build_blueprint(runs)
    rid = recording_id if recording_id is not None else str(uuid.uuid4())
    if path is not None:
        (save or _write_in_place)(Path(path), lambda p: _write_file(p, runs, offsets, blueprint, app_id, rid,
                                                                               free_native))
    if spawn or connect is not None:
        try:
            _stream(_viewer_sinks(spawn, connect, port), runs, offsets, blueprint, app_id, rid)
        except RuntimeError as err:
            if path is None:
                raise
            warnings.warn(f"recording written to {path}, but streaming to the viewer failed: {err}",
                          RuntimeWarning, stacklevel=2)
        finally:
            _free_orphaned_recordings()
