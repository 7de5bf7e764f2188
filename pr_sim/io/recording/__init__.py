"""Rerun recordings of pr-sim runs: the robot in 3D beside the paper's plots.

:func:`write_recording` turns one or several :class:`RunRecord` (one per
controller variant) into a single Rerun ``.rrd`` file, headless by default,
and optionally streams the same data to a viewer. Everything is sent in
columns (``RecordingStream.send_columns``): there is no per-step ``log`` call,
so a 16 s run at 1 kHz costs a few tens of milliseconds to write.

Entity layout (``{run}`` is the run's name, escaped for entity paths)::

    /                                     ViewCoordinates RIGHT_HAND_Z_UP (static)
    /{run}/world                          Transform3D: the run's offset (static)
    /{run}/world/bodies/{body}            Transform3D over sim_time (world pose)
    /{run}/world/bodies/{body}/geom_{g}   Transform3D (geom in body) + shape (static)
    /{run}/world/bodies/world/geom_{g}    floor / terrain at their world pose (static)
    /{run}/world/path                     LineStrips3D: base_x, base_y on the floor (static)
    /{run}/world/accel/centripetal        Arrows3D over sim_time at the IMU: a_cg
    /{run}/world/accel/lateral            Arrows3D over sim_time at the IMU: a_y * y'
    /plots/{plot}/{run}                   Scalars over sim_time, one line per column

Body and geom names come from the model (``body_{i}`` / ``geom_{i}`` when
unnamed). All runs share the world frame by default (``spacing=0``), so the
variants' robots and paths overlay; pass ``spacing`` [m] to set them side by
side along world y.

Units: SI throughout (s, m, rad, rad/s, m/s^2, N, N m). Time is the
``sim_time`` duration timeline, sent as integer nanoseconds.
"""
from __future__ import annotations

import os
import uuid
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = [
    "RunRecord",
    "PlotSpec",
    "SeriesSpec",
    "PAPER_PLOTS",
    "OTHER_PLOTS",
    "TIMELINE",
    "ACCEL_ARROW_SCALE",
    "build_blueprint",
    "grpc_url",
    "write_recording",
]

TIMELINE = "sim_time"
"""Name of the Rerun timeline (a duration, in ns)."""
ACCEL_ARROW_SCALE = 0.2
"""Arrow length per unit of acceleration [m per m/s^2]."""
DEFAULT_PORT = 9876
"""Rerun's default gRPC port."""
PATH_LIFT = 0.004
"""Height of the drawn floor path above z = 0 [m], so it is not hidden by the floor."""
PLANE_MARGIN = 1.5
"""Margin around the robot's path when an infinite plane is drawn [m]."""
PLANE_MIN_HALF = 2.0
"""Smallest half-size of a drawn infinite plane [m]."""
PLANE_THICKNESS = 0.002
"""Thickness of the box that stands for a plane [m] (top face at the plane)."""
GRID_SPACING = 1.0
"""Spacing of the grid lines drawn on a plane [m] (a tenth of it on planes under 2 m)."""
MAX_GRID_LINES = 200
"""At most about this many grid lines are drawn on a plane, per direction."""
VISIBLE_GEOM_GROUPS = (0, 1, 2)
"""Geom groups shown in the 3D view (MuJoCo's default); the others are in the file but hidden."""
_MJ_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)


# --------------------------------------------------------------------------
# Public records
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class RunRecord:
    """One simulated run, buffered for recording.

    ``trace`` holds (T,) float64 columns in SI units (see the module's
    ``PAPER_PLOTS`` / ``OTHER_PLOTS`` for the names plotted; ``a_d`` is
    optional, and any missing column is simply left out of the recording).
    """

    name: str
    """Variant label, e.g. ``"lateral-accel"``; used in entity paths."""
    model: mujoco.MjModel
    """The compiled model that was simulated."""
    t: np.ndarray
    """(T,) float64 time of each control step [s]."""
    body_pos: np.ndarray
    """(Tp, nbody, 3) world body positions ``MjData.xpos`` at ``t[::pose_stride]`` [m]."""
    body_quat: np.ndarray
    """(Tp, nbody, 4) world body quaternions ``MjData.xquat`` (w, x, y, z)."""
    pose_stride: int
    """Body poses are stored every ``pose_stride`` control steps."""
    trace: Mapping[str, np.ndarray]
    """(T,) float64 columns by name (SI units)."""


@dataclass(frozen=True)
class SeriesSpec:
    """One line of a plot: a trace column, its legend label and its colour."""

    column: str
    label: str
    color: tuple[int, int, int]


@dataclass(frozen=True)
class PlotSpec:
    """One time-series view: entity ``/plots/{key}/{run}`` and its title (with units)."""

    key: str
    title: str
    series: tuple[SeriesSpec, ...]
    legend: str = "RightBottom"
    """Corner of the legend (a ``rrb.Corner2D`` member name)."""


_RED = (228, 26, 28)
_BLUE = (55, 126, 230)
_GREEN = (77, 175, 74)
_ORANGE = (255, 140, 0)
_PURPLE = (170, 90, 200)
_GREY = (170, 170, 170)

PAPER_PLOTS: tuple[PlotSpec, ...] = (
    PlotSpec("wheel_speed", "(a) wheel angular velocity [rad/s]", (
        SeriesSpec("wheel_speed_left", "left wheel", _RED),
        SeriesSpec("wheel_speed_right", "right wheel", _BLUE),
    )),
    PlotSpec("roll", "(b) roll angle [rad]", (
        SeriesSpec("roll_balance", "roll_balance", _GREEN),
        SeriesSpec("roll_ref", "roll_ref", _RED),
        SeriesSpec("roll", "roll", _BLUE),
    ), legend="LeftBottom"),
    PlotSpec("lateral_accel", "(c) lateral acceleration [m/s^2]", (
        SeriesSpec("a_d", "a_d", _ORANGE),
        SeriesSpec("a_y_true", "a_y true", _GREY),
        SeriesSpec("a_y", "a_y (IMU)", _BLUE),
    ), legend="LeftBottom"),
)
"""The three panels of the paper's Fig. 8 / Fig. 9 (lines listed bottom to top: the
paper's main signal is drawn last, on top)."""

OTHER_PLOTS: tuple[PlotSpec, ...] = (
    PlotSpec("pitch", "pitch angle [rad]", (SeriesSpec("pitch", "pitch", _BLUE),)),
    PlotSpec("torque", "torques [N m]", (
        SeriesSpec("tau_left", "tau_left", _RED),
        SeriesSpec("tau_right", "tau_right", _BLUE),
        SeriesSpec("tau_roll", "tau_roll", _GREEN),
    )),
    PlotSpec("normal_force", "wheel normal forces [N]", (
        SeriesSpec("fz_left", "fz_left", _RED),
        SeriesSpec("fz_right", "fz_right", _BLUE),
    )),
    PlotSpec("speed", "forward speed [m/s]", (
        SeriesSpec("v", "v", _BLUE),
        SeriesSpec("v_ref", "v_ref", _RED),
    )),
    PlotSpec("yaw_rate", "yaw rate [rad/s]", (
        SeriesSpec("omega", "omega", _BLUE),
        SeriesSpec("omega_ref", "omega_ref", _RED),
    )),
)
"""The other series, shown in tabs."""

_RUN_COLORS = ((255, 200, 0), (140, 230, 90), (235, 235, 235), (255, 140, 0), (150, 150, 255))
"""Per-run colour of the floor path [RGB]."""
_ARROW_COLORS = {"centripetal": (240, 70, 200), "lateral": (0, 210, 255)}
"""Arrow colours: magenta for the centripetal a_cg, cyan for the measured a_y along y'."""


# --------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------


def _shade(color: tuple[int, int, int], k: int) -> tuple[int, int, int]:
    """Colour of run ``k`` for a signal whose run-0 colour is ``color``.

    Odd runs are lighter, even runs (k >= 2) darker, so variants on the same
    plot stay distinguishable and keep the paper's hue.
    """
    if k == 0:
        return color
    level = (k + 1) // 2
    if k % 2:
        s = 1.0 - 0.5 ** level  # 0.5, 0.75, ...
        mixed = [c + (255 - c) * s * 0.8 for c in color]
    else:
        s = 1.0 - 0.6 ** level  # 0.4, 0.64, ...
        mixed = [c * (1.0 - s) for c in color]
    return tuple(int(round(c)) for c in mixed)  # type: ignore[return-value]


def _time_ns(t: np.ndarray) -> np.ndarray:
    """Seconds (float) -> ``timedelta64[ns]`` integer nanoseconds (rounded)."""
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64).view("timedelta64[ns]")


def _time_column(ns: np.ndarray) -> rr.TimeColumn:
    """A ``sim_time`` duration column from ``timedelta64[ns]`` stamps."""
    return rr.TimeColumn(TIMELINE, duration=ns)


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternion(s) -> Rerun (x, y, z, w), float32."""
    q = np.asarray(q_wxyz, dtype=np.float32)
    return q[..., [1, 2, 3, 0]]


def _part(name: str, prefix: str, index: int) -> str:
    """Entity path part for a named or unnamed model element."""
    return rr.escape_entity_path_part(name if name else f"{prefix}_{index}")


def _rgba_u8(rgba: np.ndarray) -> np.ndarray:
    """RGBA in [0, 1] -> uint8 RGBA."""
    return np.clip(np.rint(np.asarray(rgba, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8)


def _texture_mean_rgb(model: mujoco.MjModel, tex_id: int) -> np.ndarray:
    """Mean colour of a texture in [0, 1] (RGB), e.g. the average of a checker floor's two colours."""
    n_ch = int(model.tex_nchannel[tex_id])
    size = int(model.tex_width[tex_id]) * int(model.tex_height[tex_id]) * n_ch
    adr = int(model.tex_adr[tex_id])
    flat = np.asarray(model.tex_data[adr:adr + size])
    npix = max(1, size // n_ch)
    # strided integer sums per channel: ~10x faster than a float mean over (N, n_ch)
    sums = [int(flat[c::n_ch].sum(dtype=np.int64)) for c in range(min(3, n_ch))]
    rgb = np.array(sums if n_ch >= 3 else sums * 3, dtype=np.float64) / (255.0 * npix)
    return rgb.astype(np.float32)


def _material_rgba(model: mujoco.MjModel, matid: int) -> np.ndarray:
    """A material's colour in [0, 1]: its rgba, times the mean colour of its RGB texture if any."""
    rgba = np.array(model.mat_rgba[matid], dtype=np.float32)
    texids = np.atleast_1d(model.mat_texid[matid])
    role = int(mujoco.mjtTextureRole.mjTEXROLE_RGB)
    tex = int(texids[role]) if texids.size > role else -1
    if tex >= 0 and model.tex_data.size:
        rgba[:3] *= _texture_mean_rgb(model, tex)
    return rgba


def _geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    """Geom colour as MuJoCo renders it, with textures averaged out, uint8 RGBA.

    The geom's own rgba wins unless it is the internal default and the geom
    has a material, in which case the material's colour is used.
    """
    rgba = np.asarray(model.geom_rgba[g], dtype=np.float32)
    matid = int(model.geom_matid[g])
    if matid >= 0 and np.array_equal(rgba, _MJ_DEFAULT_RGBA):
        rgba = _material_rgba(model, matid)
    return _rgba_u8(rgba)


def _grid_rgba(rgba: np.ndarray) -> np.ndarray:
    """Opaque grid-line colour that contrasts with a surface of colour ``rgba`` (uint8)."""
    luminance = float(np.dot(rgba[:3], [0.2126, 0.7152, 0.0722])) / 255.0
    shift = -70 if luminance > 0.5 else 45
    out = np.clip(rgba.astype(np.int32) + shift, 0, 255).astype(np.uint8)
    out[3] = 255
    return out


def _vertex_normals(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals of a triangle mesh, float32 (V, 3)."""
    v = verts.astype(np.float64)
    tri = v[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(v)
    for corner in range(3):
        np.add.at(normals, faces[:, corner], fn)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals /= np.where(length > 0.0, length, 1.0)
    return normals.astype(np.float32)


def _mesh_arrays(model: mujoco.MjModel, mesh_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices [m] (V, 3) float32 and triangles (F, 3) uint32 of a compiled mesh."""
    va, vn = int(model.mesh_vertadr[mesh_id]), int(model.mesh_vertnum[mesh_id])
    fa, fn = int(model.mesh_faceadr[mesh_id]), int(model.mesh_facenum[mesh_id])
    verts = np.asarray(model.mesh_vert[va:va + vn], dtype=np.float32)
    faces = np.asarray(model.mesh_face[fa:fa + fn], dtype=np.uint32)
    return verts, faces


def _hfield_arrays(model: mujoco.MjModel, hf_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Top surface of a height field as vertices [m] (float32) and triangles (uint32).

    MuJoCo's hfield spans x in [-size0, size0] along columns and y in
    [-size1, size1] along rows (row 0 at -size1); elevation = data * size2.
    """
    nrow, ncol = int(model.hfield_nrow[hf_id]), int(model.hfield_ncol[hf_id])
    adr = int(model.hfield_adr[hf_id])
    sx, sy, sz, _base = (float(s) for s in model.hfield_size[hf_id])
    data = np.asarray(model.hfield_data[adr:adr + nrow * ncol], dtype=np.float64).reshape(nrow, ncol)
    x = np.linspace(-sx, sx, ncol)
    y = np.linspace(-sy, sy, nrow)
    gx, gy = np.meshgrid(x, y)  # (nrow, ncol)
    verts = np.stack([gx, gy, data * sz], axis=-1).reshape(-1, 3).astype(np.float32)
    idx = np.arange(nrow * ncol, dtype=np.uint32).reshape(nrow, ncol)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.uint32)
    return verts, faces


def _mesh3d(verts: np.ndarray, faces: np.ndarray, rgba: np.ndarray) -> rr.Mesh3D:
    """A lit, double-sided Rerun mesh of one colour."""
    return rr.Mesh3D(
        vertex_positions=verts,
        triangle_indices=faces,
        vertex_normals=_vertex_normals(verts, faces),
        albedo_factor=rgba,
        face_rendering=rr.components.MeshFaceRendering.DoubleSided,
    )


def _grid_lines(hx: float, hy: float, spacing: float, z: float) -> np.ndarray:
    """Grid line segments over [-hx, hx] x [-hy, hy] at height z [m], shape (N, 2, 3)."""

    def ticks(half: float) -> np.ndarray:
        n = int(min(MAX_GRID_LINES // 2, max(1, np.floor(half / spacing))))
        return np.arange(-n, n + 1, dtype=np.float64) * spacing

    tx, ty = ticks(hx), ticks(hy)
    xs = np.empty((tx.size, 2, 3))
    xs[:, :, 0] = tx[:, None]
    xs[:, 0, 1], xs[:, 1, 1] = -hy, hy
    ys = np.empty((ty.size, 2, 3))
    ys[:, :, 1] = ty[:, None]
    ys[:, 0, 0], ys[:, 1, 0] = -hx, hx
    lines = np.concatenate([xs, ys])
    lines[:, :, 2] = z
    return lines.astype(np.float32)


def _plane_half_sizes(model: mujoco.MjModel, g: int, extent_pts: np.ndarray | None) -> tuple[float, float]:
    """Half-sizes [m] of the quad drawn for a plane geom.

    A finite plane keeps its size; an infinite one (size 0) covers the
    run's floor path plus ``PLANE_MARGIN`` (at least ``PLANE_MIN_HALF``).
    For planes on world-body geoms, ``extent_pts`` are world points (N, 3).
    """
    sx, sy = float(model.geom_size[g][0]), float(model.geom_size[g][1])
    if sx > 0.0 and sy > 0.0:
        return sx, sy
    half = PLANE_MIN_HALF
    if extent_pts is not None and extent_pts.size and int(model.geom_bodyid[g]) == 0:
        reach = float(np.max(np.linalg.norm(extent_pts - model.geom_pos[g], axis=1)))
        half = max(half, float(np.ceil(reach + PLANE_MARGIN)))
    return (sx if sx > 0.0 else half), (sy if sy > 0.0 else half)


def _geom_archetypes(model: mujoco.MjModel, g: int, extent_pts: np.ndarray | None) -> list:
    """Rerun archetypes (in the geom's own frame) that draw geom ``g``.

    Returns an empty list for a geom type Rerun cannot draw (e.g. an SDF
    geom without a mesh).
    """
    gtype = int(model.geom_type[g])
    size = np.asarray(model.geom_size[g], dtype=np.float64)
    rgba = _geom_rgba(model, g)
    solid = rr.components.FillMode.Solid
    T = mujoco.mjtGeom
    if gtype == T.mjGEOM_PLANE:
        hx, hy = _plane_half_sizes(model, g, extent_pts)
        box = rr.Boxes3D(half_sizes=[[hx, hy, PLANE_THICKNESS / 2]],
                         centers=[[0.0, 0.0, -PLANE_THICKNESS / 2]], colors=[rgba], fill_mode=solid)
        spacing = GRID_SPACING if min(hx, hy) >= 2 * GRID_SPACING else GRID_SPACING / 10
        grid = _grid_lines(hx, hy, spacing, 0.001)
        return [box, rr.LineStrips3D(grid, colors=[_grid_rgba(rgba)], radii=[0.004])]
    if gtype == T.mjGEOM_SPHERE:
        return [rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[rgba], fill_mode=solid)]
    if gtype == T.mjGEOM_ELLIPSOID:
        return [rr.Ellipsoids3D(half_sizes=[size[:3]], colors=[rgba], fill_mode=solid)]
    if gtype == T.mjGEOM_CAPSULE:
        # Rerun's capsule starts at the origin along +z; MuJoCo's is centred.
        return [rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]],
                              translations=[[0.0, 0.0, -size[1]]], colors=[rgba], fill_mode=solid)]
    if gtype == T.mjGEOM_CYLINDER:
        return [rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[rgba], fill_mode=solid)]
    if gtype == T.mjGEOM_BOX:
        return [rr.Boxes3D(half_sizes=[size[:3]], colors=[rgba], fill_mode=solid)]
    if gtype in (T.mjGEOM_MESH, T.mjGEOM_SDF) and int(model.geom_dataid[g]) >= 0:
        verts, faces = _mesh_arrays(model, int(model.geom_dataid[g]))
        return [_mesh3d(verts, faces, rgba)] if faces.size else []
    if gtype == T.mjGEOM_HFIELD:
        verts, faces = _hfield_arrays(model, int(model.geom_dataid[g]))
        return [_mesh3d(verts, faces, rgba)]
    return []


def _body_parts(model: mujoco.MjModel) -> list[str]:
    """Entity path part for each body (index = body id)."""
    return [_part(model.body(b).name, "body", b) for b in range(model.nbody)]


def _hidden_geoms(run: RunRecord) -> list[str]:
    """Entity paths of geoms MuJoCo would not draw by default (group >= 3, or alpha 0)."""
    bodies, geoms = _body_parts(run.model), _geom_parts(run.model)
    root = f"/{rr.escape_entity_path_part(run.name)}/world/bodies"
    m = run.model
    alpha = np.where((m.geom_matid >= 0) & np.all(m.geom_rgba == _MJ_DEFAULT_RGBA, axis=1),
                     m.mat_rgba[np.maximum(m.geom_matid, 0), 3] if m.nmat else m.geom_rgba[:, 3], m.geom_rgba[:, 3])
    hidden = [g for g in range(m.ngeom) if int(m.geom_group[g]) not in VISIBLE_GEOM_GROUPS or alpha[g] == 0]
    return [f"{root}/{bodies[int(run.model.geom_bodyid[g])]}/{geoms[g]}" for g in hidden]


def _geom_parts(model: mujoco.MjModel) -> list[str]:
    """Entity path part ``geom_{name or i}`` for each geom (index = geom id)."""
    return ["geom_" + rr.escape_entity_path_part(model.geom(g).name or str(g)) for g in range(model.ngeom)]


# --------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------


def _pose_count(run: RunRecord) -> int:
    """Number of pose samples implied by ``len(t)`` and ``pose_stride``."""
    return -(-len(run.t) // int(run.pose_stride))


def _check_run(run: RunRecord) -> None:
    """Raise ValueError if the run's arrays do not fit together."""
    T = len(run.t)
    nbody = run.model.nbody
    if run.pose_stride < 1:
        raise ValueError(f"run {run.name!r}: pose_stride must be >= 1")
    if T < 1 or np.shape(run.t) != (T,):
        raise ValueError(f"run {run.name!r}: t must be a non-empty (T,) array")
    tp = run.body_pos.shape[0]
    if run.body_pos.shape[1:] != (nbody, 3) or run.body_quat.shape != (tp, nbody, 4):
        raise ValueError(f"run {run.name!r}: body_pos/body_quat must be (Tp, {nbody}, 3/4), got "
                         f"{run.body_pos.shape} / {run.body_quat.shape}")
    if tp < 1 or tp > _pose_count(run):
        raise ValueError(f"run {run.name!r}: {tp} poses but t[::{run.pose_stride}] has {_pose_count(run)} stamps")
    for key, col in run.trace.items():
        if np.shape(col) != (T,):
            raise ValueError(f"run {run.name!r}: trace column {key!r} has shape {np.shape(col)}, expected ({T},)")


def _check_runs(runs: Sequence[RunRecord]) -> None:
    """Validate every run and that names are unique and non-empty."""
    if not runs:
        raise ValueError("write_recording needs at least one RunRecord")
    names = [r.name for r in runs]
    if any(not n for n in names) or len(set(names)) != len(names) or "plots" in names:
        raise ValueError(f"run names must be unique, non-empty and not 'plots', got {names}")
    for run in runs:
        _check_run(run)


# --------------------------------------------------------------------------
# Writers (each one or a few batched calls)
# --------------------------------------------------------------------------


def _base_points(run: RunRecord) -> np.ndarray | None:
    """Floor path of the axle centre (T, 3) [m] at z = PATH_LIFT, or None."""
    if "base_x" not in run.trace or "base_y" not in run.trace:
        return None
    bx = np.asarray(run.trace["base_x"], dtype=np.float64)
    pts = np.empty((bx.size, 3))
    pts[:, 0] = bx
    pts[:, 1] = run.trace["base_y"]
    pts[:, 2] = PATH_LIFT
    return pts


def _log_model(rec: rr.RecordingStream, root: str, model: mujoco.MjModel, extent_pts: np.ndarray | None) -> None:
    """Log every geom once (static) under its body, plus the world body's identity pose."""
    bodies = _body_parts(model)
    geoms = _geom_parts(model)
    rec.log(f"{root}/bodies/{bodies[0]}", rr.Transform3D(translation=[0.0, 0.0, 0.0],
                                                         quaternion=rr.Quaternion(xyzw=[0.0, 0.0, 0.0, 1.0])),
            static=True)
    for g in range(model.ngeom):
        shapes = _geom_archetypes(model, g, extent_pts)
        pose = rr.Transform3D(translation=np.asarray(model.geom_pos[g], dtype=np.float32),
                              quaternion=rr.Quaternion(xyzw=_xyzw(model.geom_quat[g])))
        rec.log(f"{root}/bodies/{bodies[int(model.geom_bodyid[g])]}/{geoms[g]}", pose, *shapes, static=True)


def _send_poses(rec: rr.RecordingStream, root: str, run: RunRecord, pose_ns: np.ndarray) -> None:
    """One Transform3D column per moving body (world pose over sim_time)."""
    bodies = _body_parts(run.model)
    times = _time_column(pose_ns)
    pos = np.asarray(run.body_pos, dtype=np.float32)
    quat = _xyzw(run.body_quat)
    for b in range(1, run.model.nbody):
        rec.send_columns(f"{root}/bodies/{bodies[b]}", indexes=[times],
                         columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=quat[:, b]))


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
    times = _time_column(pose_ns)
    labels = {"centripetal": "a_cg (centripetal)", "lateral": "a_y (IMU, along y')"}
    for key, (origins, vectors) in arrows.items():
        entity = f"{root}/accel/{key}"
        rec.log(entity, rr.Arrows3D.from_fields(colors=[_shade(_ARROW_COLORS[key], k)], radii=[0.012],
                                                labels=[f"{labels[key]} [{run.name}]"], show_labels=False),
                static=True)
        rec.send_columns(entity, indexes=[times],
                         columns=rr.Arrows3D.columns(origins=origins.astype(np.float32),
                                                     vectors=vectors.astype(np.float32)))


def _plot_entity(spec: PlotSpec, run_name: str) -> str:
    """Entity path of one run's lines in one plot."""
    return f"/plots/{spec.key}/{rr.escape_entity_path_part(run_name)}"


def _send_plot(rec: rr.RecordingStream, spec: PlotSpec, run: RunRecord, k: int, times: rr.TimeColumn) -> None:
    """One Scalars column group (all present lines of one plot) + static SeriesLines styling."""
    present = [s for s in spec.series if s.column in run.trace]
    if not present:
        return
    entity = _plot_entity(spec, run.name)
    suffix = f" [{run.name}]"
    rec.log(entity, rr.SeriesLines(colors=[_shade(s.color, k) for s in present],
                                   names=[s.label + suffix for s in present],
                                   widths=[2.0 if k == 0 else 1.5] * len(present)), static=True)
    if len(present) == 1:
        values = np.asarray(run.trace[present[0].column], dtype=np.float64)
    else:
        values = np.column_stack([np.asarray(run.trace[s.column], dtype=np.float64) for s in present])
    rec.send_columns(entity, indexes=[times], columns=rr.Scalars.columns(scalars=values))


def _send_run(rec: rr.RecordingStream, run: RunRecord, k: int, offset: np.ndarray) -> None:
    """Everything of one run: model, poses, path, arrows, plots."""
    root = f"/{rr.escape_entity_path_part(run.name)}/world"
    ns = _time_ns(run.t)
    pose_ns = ns[:: run.pose_stride][: run.body_pos.shape[0]]
    pts = _base_points(run)
    rec.log(root, rr.Transform3D(translation=offset.astype(np.float32)), static=True)
    _log_model(rec, root, run.model, pts)
    _send_poses(rec, root, run, pose_ns)
    _send_path(rec, root, pts, run.pose_stride, k)
    _send_arrows(rec, root, run, pose_ns, k)
    times = _time_column(ns)
    for spec in PAPER_PLOTS + OTHER_PLOTS:
        _send_plot(rec, spec, run, k, times)


# --------------------------------------------------------------------------
# Blueprint
# --------------------------------------------------------------------------


def _root_body(model: mujoco.MjModel) -> int | None:
    """The heaviest child of the world body (the robot's base), or None."""
    roots = [b for b in range(1, model.nbody) if int(model.body_parentid[b]) == 0]
    return max(roots, key=lambda b: float(model.body_subtreemass[b])) if roots else None


def _robot_size(run: RunRecord, root: int) -> float:
    """Radius [m] of a sphere around the root body that holds every moving geom at the first pose."""
    pos0 = np.asarray(run.body_pos[0], dtype=np.float64)
    moving = np.asarray(run.model.geom_bodyid) > 0
    if not moving.any():
        return 0.5
    reach = np.linalg.norm(pos0[run.model.geom_bodyid[moving]] - pos0[root], axis=1) + run.model.geom_rbound[moving]
    return float(np.max(reach))


def _eye(runs: Sequence[RunRecord]) -> rrb.EyeControls3D | None:
    """A fixed orbit eye over the floor paths of all runs, from behind-left and above.

    Its distance grows with the paths' extent (at least six robot radii), so
    the whole manoeuvre is in view; the user can orbit and zoom freely.
    """
    run = runs[0]
    root = _root_body(run.model)
    if root is None or run.body_pos.shape[0] == 0:
        return None
    size = max(0.3, _robot_size(run, root))
    pts = [p for r in runs if (p := _base_points(r)) is not None]
    allp = np.concatenate(pts) if pts else np.asarray(run.body_pos[:, root], dtype=np.float64)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = max(6.0 * size, float(np.max(hi[:2] - lo[:2])))
    target = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, size])
    position = target + np.array([-0.45, -0.7, 0.5]) * span
    return rrb.EyeControls3D(position=position.tolist(), look_target=target.tolist(), eye_up=[0.0, 0.0, 1.0])


def _series_view(spec: PlotSpec) -> rrb.TimeSeriesView:
    """A time-series view spanning every run's lines of one plot."""
    return rrb.TimeSeriesView(origin=f"/plots/{spec.key}", name=spec.title,
                              plot_legend=rrb.PlotLegend(getattr(rrb.Corner2D, spec.legend)))


def build_blueprint(runs: Sequence[RunRecord]) -> rrb.Blueprint:
    """3D view (top left) with the other series in tabs below it, beside the paper's (a), (b), (c)."""
    names = ", ".join(r.name for r in runs)
    contents = ["+ /**", "- /plots/**"] + [f"- {path}" for run in runs for path in _hidden_geoms(run)]
    view3d = rrb.Spatial3DView(origin="/", contents=contents, name=f"3D ({names})",
                               eye_controls=_eye(runs), line_grid=rrb.LineGrid3D(visible=False))
    tabs = rrb.Tabs(*(_series_view(s) for s in OTHER_PLOTS), name="other series")
    left = rrb.Vertical(view3d, tabs, row_shares=[3, 2])
    right = rrb.Vertical(*(_series_view(s) for s in PAPER_PLOTS), name="paper Fig. 8 (a) (b) (c)")
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[1, 1]),
                         rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="following"),
                         rrb.BlueprintPanel(state="hidden"), rrb.SelectionPanel(state="hidden"))


# --------------------------------------------------------------------------
# Sinks and the public entry point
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


def _temp_path(path: Path) -> Path:
    """Hidden temporary name beside ``path`` (same file system, for os.replace)."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def _viewer_sinks(spawn: bool, connect: str | None, port: int) -> list:
    """gRPC sinks for ``spawn`` (a new viewer on ``port``) and/or ``connect``."""
    urls: list[str] = []
    if spawn:
        rr.spawn(port=port, connect=False)
        urls.append(f"rerun+http://127.0.0.1:{port}/proxy")
    if connect is not None and grpc_url(connect) not in urls:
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


def _set_sinks(rec: rr.RecordingStream, sinks: list, blueprint: rrb.Blueprint) -> None:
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


def _stream(sinks: list, runs: Sequence[RunRecord], offsets: Sequence[np.ndarray], blueprint: rrb.Blueprint,
            app_id: str, recording_id: str) -> None:
    """Send everything through a fresh RecordingStream to ``sinks``, flush it and close them.

    The stream is local to this function, so it is unreferenced once it returns.
    Raises RuntimeError if a sink cannot be flushed (e.g. no viewer listening).
    """
    rec = rr.RecordingStream(app_id, recording_id=recording_id, send_properties=False)
    try:
        _set_sinks(rec, sinks, blueprint)
        rec.send_recording_name(" vs ".join(r.name for r in runs))
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for k, run in enumerate(runs):
            _send_run(rec, run, k, offsets[k])
        rec.flush()
    finally:
        rec.disconnect()  # closes the file (footer written) and gRPC connections


def _write_file(path: Path, runs: Sequence[RunRecord], offsets: Sequence[np.ndarray], blueprint: rrb.Blueprint,
                app_id: str, recording_id: str) -> None:
    """Write the .rrd under a temporary name beside ``path``, then move it into place."""
    tmp = _temp_path(path)
    try:
        _stream([rr.FileSink(str(tmp))], runs, offsets, blueprint, app_id, recording_id)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        _free_orphaned_recordings()
    os.replace(tmp, path)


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
) -> None:
    """Write ``runs`` side by side into one Rerun recording.

    Parameters
    ----------
    path:
        The ``.rrd`` file to write. It is written under a hidden temporary
        name in the same folder, then moved into place with ``os.replace``,
        so a reader never sees a half-written file. ``None`` streams only
        (needs ``spawn`` or ``connect``).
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
    """
    _check_runs(runs)
    if path is None and not spawn and connect is None:
        raise ValueError("write_recording: give a path, spawn=True or connect=...")
    offsets = [np.array([0.0, k * spacing, 0.0]) for k in range(len(runs))]
    blueprint = build_blueprint(runs)
    rid = recording_id if recording_id is not None else str(uuid.uuid4())
    if path is not None:
        _write_file(Path(path), runs, offsets, blueprint, app_id, rid)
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
