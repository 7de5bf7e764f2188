"""MJCF model -> Rerun static shapes: every geom type, meshes, height fields, planes, colours.

Each geom is logged once (static) at ``{root}/bodies/{body}/geom_{g}``, in
its own frame, with MuJoCo's colour (materials and textures averaged out).
Infinite planes are drawn as a thin box with grid lines, sized to the run's
floor path. Geoms MuJoCo hides by default are listed by :func:`hidden_geom_paths`.
"""
from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr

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


def xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternion(s) -> Rerun (x, y, z, w), float32."""
    q = np.asarray(q_wxyz, dtype=np.float32)
    return q[..., [1, 2, 3, 0]]


# --------------------------------------------------------------------------
# Colours and shapes
# --------------------------------------------------------------------------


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


def _geom_archetypes(model: mujoco.MjModel, g: int, extent_pts: np.ndarray | None) -> list[rr.AsComponents]:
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


# --------------------------------------------------------------------------
# Entity paths and logging
# --------------------------------------------------------------------------


def body_parts(model: mujoco.MjModel) -> list[str]:
    """Entity path part ``{name or body_i}`` for each body (index = body id)."""
    return [rr.escape_entity_path_part(model.body(b).name or f"body_{b}") for b in range(model.nbody)]


def _geom_parts(model: mujoco.MjModel) -> list[str]:
    """Entity path part ``geom_{name or i}`` for each geom (index = geom id)."""
    return ["geom_" + rr.escape_entity_path_part(model.geom(g).name or str(g)) for g in range(model.ngeom)]


def _geom_paths(model: mujoco.MjModel, root: str) -> list[str]:
    """Entity path ``{root}/bodies/{body}/geom_{g}`` of each geom (index = geom id)."""
    bodies, geoms = body_parts(model), _geom_parts(model)
    return [f"{root}/bodies/{bodies[int(model.geom_bodyid[g])]}/{geoms[g]}" for g in range(model.ngeom)]


def hidden_geom_paths(model: mujoco.MjModel, root: str) -> list[str]:
    """Entity paths of geoms MuJoCo would not draw by default (group >= 3, or alpha 0)."""
    m = model
    alpha = np.where((m.geom_matid >= 0) & np.all(m.geom_rgba == _MJ_DEFAULT_RGBA, axis=1),
                     m.mat_rgba[np.maximum(m.geom_matid, 0), 3] if m.nmat else m.geom_rgba[:, 3], m.geom_rgba[:, 3])
    hidden = [g for g in range(m.ngeom) if int(m.geom_group[g]) not in VISIBLE_GEOM_GROUPS or alpha[g] == 0]
    paths = _geom_paths(model, root)
    return [paths[g] for g in hidden]


def log_model(rec: rr.RecordingStream, root: str, model: mujoco.MjModel, extent_pts: np.ndarray | None) -> None:
    """Log every geom once (static) under its body, plus the world body's identity pose."""
    identity = rr.Transform3D(translation=[0.0, 0.0, 0.0], quaternion=rr.Quaternion(xyzw=[0.0, 0.0, 0.0, 1.0]))
    rec.log(f"{root}/bodies/{body_parts(model)[0]}", identity, static=True)
    for g, path in enumerate(_geom_paths(model, root)):
        shapes = _geom_archetypes(model, g, extent_pts)
        pose = rr.Transform3D(translation=np.asarray(model.geom_pos[g], dtype=np.float32),
                              quaternion=rr.Quaternion(xyzw=xyzw(model.geom_quat[g])))
        rec.log(path, pose, *shapes, static=True)
