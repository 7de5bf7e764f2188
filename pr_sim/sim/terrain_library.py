"""A terrain library as data: the ``[[terrain]]`` tables of a scenario, built as MuJoCo geoms (MjSpec).

Each table is one feature along the path (world x, the robot starts at x = 0
heading +x unless ``initial_yaw`` says otherwise)::

    [[terrain]]
    kind = "step"      # bump | ramp | step | cross-slope | rough | friction
    side = "left"      # left | right | both
    start = 2.0        # x where it begins [m]
    height = 0.025     # [m]; negative = down
    length = 0.5       # [m], where the kind has one

Fields by kind (required unless a default is given):

* ``bump``: ``height``, ``length`` (plateau) [m]; ``slope_length`` = 0.5 m up;
  ``exit`` = ``"edge"`` (straight down, the paper's Fig. 11 as we read it) or
  ``"ramp"`` (down over ``exit_length``, default ``slope_length``).
* ``ramp``: ``height`` (negative = down) reached over ``length``; the new level
  stays for the rest of the course.
* ``step``: ``height`` (a kerb up, or down if negative); the new level stays.
* ``cross-slope``: ``angle`` [rad] (positive = ground rising toward +y, the
  robot's left at yaw 0) over ``length``. On ``both``, the whole path tilts
  about y = 0: each band (left lane, middle, right lane) is raised or lowered
  to the slope's height at its centre line, y tan(angle), with ``ramp_length``
  (default min(0.5, length / 4)) of lead-in and lead-out so the wheels are not
  struck by a step; the band surfaces stay level across (a 0.08 m lane on a
  0.05 rad slope would differ by +/-2 mm at its edges). On one side, that
  wheel's lane is a box tilted by ``angle``, pivoting on its lower edge (its
  centre line |tan(angle)| width / 2 above the level: a small step on entry).
* ``rough``: ``rms`` height [m] and ``correlation`` length [m] over ``length``;
  a seeded (``seed``, default 0) Gaussian random field with that rms and a
  Gaussian correlation, on a 1 cm height field. It sits on the ground (its
  lowest point at the ground level) and is tapered in and out over one
  correlation length.
* ``friction``: ``mu`` over ``length``: a 4 mm plate with 4 cm chamfers at both
  ends (a flush patch cannot be made of MuJoCo geoms: the tyre would touch the
  floor through it) whose contacts with the tyres use ``mu``.

``width`` (optional, every kind): the lane's width on one side [m] (default
0.08 m, centred on the wheel's track; at most 0.10 m so that the axle
housing, +/-0.15 m wide, never overhangs a one-sided feature and cannot
scrape on it). ``both`` covers both lanes and the space between them.

``outward`` (optional, ``bump``, ``ramp`` and ``step`` on any side, ``cross-slope`` on both; default 0): how far
the feature's surface extends beyond its lane's outer edge, away from the robot's centre line [m]. The lane's inner edge stays
where ``width`` puts it (the housing never overhangs it), so a kerb or a lane ramp with ``outward`` > 0 is
a half-plane on its side: a robot that drifts toward that side stays on the feature's level until its
other wheel meets the inner edge (tread - width / 2 - the tyre's half-width of drift, 0.335 m for the
default robot and lane) instead of dropping off a rail (or climbing out of a rut) after 1.5-4 cm. A side's
band is as wide as the largest ``outward`` of its features (each of them is built that wide). A ``cross-slope``
on ``both`` with ``outward`` > 0 is one tilted plane about y = 0, ``outward`` beyond both lanes' outer edges
(wide enough to turn on), without lead-in or lead-out: it meets the level ground at its x ends with a step of
y tan(angle), so a course starts and stays on it; the bands under it drop to the lowered floor.
A ``bump``, ``ramp`` or ``step`` on ``both`` with ``outward`` > 0 spans the lanes, the space between them and
``outward`` beyond each lane's outer edge: a kerb across a street, on whose new level a robot can turn (a
corner after a ``step`` up with ``outward = 10`` stays on the raised level within 10 m of y = 0).

Features on one side may not overlap (``both`` overlaps each side).
Everything is refused with a one-line :class:`~pr_sim.errors.InputError`.

How it is built: each lane (left, middle, right band) gets a piecewise-linear
height profile along x from its features; each straight piece is a convex
prism (a mesh) cut at its ends along the lower of the two lines that meet
there, so that no end face pokes up through the surface where the tyre,
sunk in by its deflection, would strike it (a box's end face did: 500 N
jolts at the foot of the bump's slope); cross-slopes are boxes tilted about
x, rough patches height fields, friction plates convex meshes. When a level
goes below 0 (a step or ramp down) the floor plane is lowered to the lowest
level and level-0 ground is built from boxes. All terrain geoms are static
world geoms in group 0 (the floor's group), so the Rerun recording draws them.

Contact stiffness: a box, mesh or plane face gives one contact per tyre, so the
tyre keeps its N/m. MuJoCo makes one contact per height-field prism the tyre
overlaps, and the tyre's penalty stiffness counts once per contact (a flat
1 cm field with the tyre's solref: 0.26 mm instead of 1.0 mm); the number of
prisms grows with the depth, so the height-field geoms carry the tyre's
solref divided by :data:`HFIELD_CONTACT_FACTOR`, calibrated at the default
tyre (175 kN/m) on a flat 1 cm field: static deflection 1.011 mm against
1.009 mm, 0.992-1.034 mm over six grid phases (``tests/test_terrain_library.py``).
At another ``tyre_stiffness`` a rough patch is stiffer or softer than the tyre
by up to tens of percent. Where two faces meet (the foot of a slope, a kerb's
corner) the tyre touches both, as a real tyre does.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pr_sim.sim.lazy import mujoco
from pr_sim.sim.lazy import numpy as np

from pr_sim.errors import InputError

KINDS: dict[str, dict[str, Any]] = {
    # field: default (None = required)
    "bump": {"height": None, "length": None, "slope_length": 0.5, "exit": "edge", "exit_length": None},
    "ramp": {"height": None, "length": None},
    "step": {"height": None},
    "cross-slope": {"angle": None, "length": None, "ramp_length": None},
    "rough": {"rms": None, "correlation": None, "length": None, "seed": 0},
    "friction": {"mu": None, "length": None},
}
COMMON = {"kind": None, "side": None, "start": None, "width": 0.08, "outward": 0.0}
OUTWARD_KINDS = ("bump", "ramp", "step", "cross-slope")
"""Kinds whose surface may extend outward of the lane (``outward``)."""
MAX_OUTWARD = 20.0
"""Largest ``outward`` [m]."""
SIDES = ("left", "right", "both")
EXITS = ("edge", "ramp")
MAX_LANE_WIDTH = 0.10
"""A one-sided lane wider than this would reach under the axle housing (|y| <= 0.15 m) [m]."""
COURSE_BEGIN, COURSE_END = -20.0, 400.0
"""x extent of built ground when levels go below the floor or persist after a ramp/step [m]."""
HFIELD_CELL = 0.01
"""Grid spacing of rough height fields [m]."""
HFIELD_CONTACT_FACTOR = 6.5
"""Divisor of the tyre's solref on height fields of :data:`HFIELD_CELL`: the static deflection on a flat
field equals the tyre's at the default stiffness (calibrated over six grid phases; see the module docstring)."""
PLATE_THICKNESS, PLATE_CHAMFER = 0.004, 0.04
"""Friction plate [m]."""
BOX_THICKNESS = 0.02
"""Half-thickness of sloped boxes [m]."""
_RGBA = {"bump": [0.55, 0.45, 0.35, 1], "ramp": [0.50, 0.50, 0.40, 1], "step": [0.45, 0.45, 0.50, 1],
         "cross-slope": [0.40, 0.50, 0.45, 1], "rough": [0.45, 0.40, 0.35, 1], "friction": [0.35, 0.55, 0.75, 1],
         "ground": [0.30, 0.35, 0.40, 1]}
TERRAIN_PREFIX = "terrain_"
"""Names of the geoms built here start with this."""


def _num(where: str, key: str, v: Any, *, lo: float | None = None, hi: float | None = None,
         open_lo: bool = False, nonzero: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where} field '{key}' must be a finite number, got {v!r}")
    v = float(v)
    if (lo is not None and (v < lo or (open_lo and v == lo))) or (hi is not None and v > hi) or (nonzero and v == 0):
        rng = f"{'(' if open_lo else '['}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
        raise InputError(f"{where} field '{key}' = {v:g} is out of range {rng}{' and not 0' if nonzero else ''}")
    return v


def validate(items: Sequence[Any], where: str) -> tuple[dict[str, Any], ...]:
    """Check ``[[terrain]]`` tables: kinds, fields, values, no overlap on a side. Returns them with defaults."""
    out: list[dict[str, Any]] = []
    for i, it in enumerate(items):
        w = f"{where}: terrain {i + 1}"
        if not isinstance(it, dict):
            raise InputError(f"{w} must be a table ([[terrain]])")
        kind = it.get("kind")
        if not isinstance(kind, str) or kind not in KINDS:
            raise InputError(f"{w} has unknown kind {kind!r}; accepted: {', '.join(KINDS)}")
        w = f"{w} ({kind})"
        fields = {**COMMON, **KINDS[kind]}
        for key in it:
            if key not in fields:
                raise InputError(f"{w} has unknown field '{key}'; accepted: {', '.join(fields)}")
        for key, default in fields.items():
            if key not in it and default is None and key not in ("exit_length", "ramp_length"):
                raise InputError(f"{w} needs field '{key}'")
        f = {k: it.get(k, d) for k, d in fields.items()}
        if f["side"] not in SIDES:
            raise InputError(f"{w} field 'side' must be one of {', '.join(SIDES)}, got {f['side']!r}")
        f["start"] = _num(w, "start", f["start"], lo=COURSE_BEGIN + 1.0, hi=COURSE_END - 10.0)
        f["width"] = _num(w, "width", f["width"], lo=0.06, hi=MAX_LANE_WIDTH)
        f["outward"] = _num(w, "outward", f["outward"], lo=0.0, hi=MAX_OUTWARD)
        if f["outward"] > 0.0 and (kind not in OUTWARD_KINDS or (kind == "cross-slope" and f["side"] != "both")):
            raise InputError(f"{w} field 'outward' needs a bump, ramp or step, or a cross-slope on both")
        if kind in ("bump", "ramp", "step"):
            lo = 0.0 if kind == "bump" else -0.08
            f["height"] = _num(w, "height", f["height"], lo=lo, hi=0.08, open_lo=kind == "bump",
                               nonzero=kind != "bump")
        if "length" in fields:
            f["length"] = _num(w, "length", f["length"], lo=0.0, hi=200.0, open_lo=True)
        if kind == "bump":
            f["slope_length"] = _num(w, "slope_length", f["slope_length"], lo=0.0, hi=20.0, open_lo=True)
            if f["exit"] not in EXITS:
                raise InputError(f"{w} field 'exit' must be one of {', '.join(EXITS)}, got {f['exit']!r}")
            f["exit_length"] = (f["slope_length"] if f["exit_length"] is None
                                else _num(w, "exit_length", f["exit_length"], lo=0.0, hi=20.0, open_lo=True))
        if kind == "cross-slope":
            f["angle"] = _num(w, "angle", f["angle"], lo=-0.35, hi=0.35, nonzero=True)
            rl = min(0.5, f["length"] / 4) if f["ramp_length"] is None else f["ramp_length"]
            f["ramp_length"] = _num(w, "ramp_length", rl, lo=0.0, hi=f["length"] / 2, open_lo=True)
        if kind == "rough":
            f["rms"] = _num(w, "rms", f["rms"], lo=0.0, hi=0.02, open_lo=True)
            f["correlation"] = _num(w, "correlation", f["correlation"], lo=2 * HFIELD_CELL, hi=5.0)
            if f["length"] > 50.0:
                raise InputError(f"{w} field 'length' = {f['length']:g} is out of range (0, 50] for a rough patch")
            if isinstance(f["seed"], bool) or not isinstance(f["seed"], int) or f["seed"] < 0:
                raise InputError(f"{w} field 'seed' must be an integer >= 0, got {f['seed']!r}")
        if kind == "friction":
            f["mu"] = _num(w, "mu", f["mu"], lo=0.0, hi=3.0, open_lo=True)
        out.append(f)
    _check_overlap(out, where)
    return tuple(out)


def extent(f: dict[str, Any]) -> tuple[float, float]:
    """[x0, x1) a feature occupies [m] (a step: a point)."""
    s, k = f["start"], f["kind"]
    if k == "bump":
        return s, s + f["slope_length"] + f["length"] + (f["exit_length"] if f["exit"] == "ramp" else 0.0)
    if k == "step":
        return s, s
    return s, s + f["length"]


def _check_overlap(feats: Sequence[dict[str, Any]], where: str) -> None:
    for i, a in enumerate(feats):
        for j in range(i):
            b = feats[j]
            if not (a["side"] == b["side"] or "both" in (a["side"], b["side"])):
                continue
            (a0, a1), (b0, b1) = extent(a), extent(b)
            if a0 <= b1 and b0 <= a1:
                side = a["side"] if a["side"] != "both" else b["side"]
                raise InputError(f"{where}: terrain {i + 1} ({a['kind']}, x {a0:g}..{a1:g} m) overlaps terrain "
                                 f"{j + 1} ({b['kind']}, x {b0:g}..{b1:g} m) on side {side}")


def features_from_params(p: dict[str, Any]) -> tuple[dict[str, Any], ...]:
    """The shorthand parameters (terrain = "bump", side, height, ...) as one bump feature."""
    if p.get("terrain") != "bump":
        return ()
    return validate([{"kind": "bump", "side": p["side"], "start": p["bump_start"], "height": p["height"],
                      "length": p["plateau_length"], "slope_length": p["slope_length"],
                      "exit": p.get("bump_exit", "edge"), "width": p["strip_width"]}], "parameters")


# --------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------


@dataclass
class _Band:
    name: str
    y0: float
    y1: float
    pts: list[tuple[float, float]]
    """Profile breakpoints (x, z); equal x = a vertical jump."""
    level: float = 0.0
    outward: float = 0.0
    """Extension of the band's surface beyond the lane's outer edge [m] (the lane stays y0..y1)."""

    @property
    def span(self) -> tuple[float, float]:
        """y extent of the band's built surface [m]."""
        if self.name == "left":
            return self.y0, self.y1 + self.outward
        if self.name == "right":
            return self.y0 - self.outward, self.y1
        return self.y0, self.y1


def _bands(tread: float, width: float) -> dict[str, _Band]:
    h, w = tread / 2, width / 2
    return {"left": _Band("left", h - w, h + w, [(COURSE_BEGIN, 0.0)]),
            "middle": _Band("middle", -h + w, h - w, [(COURSE_BEGIN, 0.0)]),
            "right": _Band("right", -h - w, -h + w, [(COURSE_BEGIN, 0.0)])}


def _band_names(side: str) -> tuple[str, ...]:
    return ("left", "middle", "right") if side == "both" else (side,)


def add_features(spec: mujoco.MjSpec, feats: Sequence[dict[str, Any]], *, tread: float, friction: float) -> None:
    """Build validated features into ``spec``'s world body."""
    width = max(f["width"] for f in feats)
    bands = _bands(tread, width)
    for f in feats:
        for bn in (("left", "right") if f["side"] == "both" else (f["side"],)):
            bands[bn].outward = max(bands[bn].outward, f["outward"])
    specials: list[tuple[dict[str, Any], str, float]] = []  # (feature, band, level) for geoms beyond the profile
    for f in sorted(feats, key=lambda f: f["start"]):
        s, k = f["start"], f["kind"]
        for bn in _band_names(f["side"]):
            b = bands[bn]
            L = b.level
            if k == "step":
                b.pts += [(s, L), (s, L + f["height"])]
                b.level = L + f["height"]
            elif k == "ramp":
                b.pts += [(s, L), (s + f["length"], L + f["height"])]
                b.level = L + f["height"]
            elif k == "bump":
                x1 = s + f["slope_length"]
                x2 = x1 + f["length"]
                b.pts += [(s, L), (x1, L + f["height"]), (x2, L + f["height"])]
                b.pts += [(x2, L)] if f["exit"] == "edge" else [(x2 + f["exit_length"], L)]
            elif k == "cross-slope" and f["side"] == "both" and f["outward"] > 0.0:
                # one tilted plane (built with the middle band); the bands drop to the floor under it
                half_w = tread / 2 + width / 2 + f["outward"]
                z_low = L - half_w * abs(math.tan(f["angle"])) - 0.001
                b.pts += [(s, L), (s, z_low), (s + f["length"], z_low), (s + f["length"], L)]
                if bn == "middle":
                    specials.append((f, bn, L))
            elif k == "cross-slope" and f["side"] == "both":
                yc = 0.5 * (b.y0 + b.y1)
                zc = L + math.tan(f["angle"]) * yc
                rl = f["ramp_length"]
                b.pts += [(s, L), (s + rl, zc), (s + f["length"] - rl, zc), (s + f["length"], L)]
                specials.append((f, bn, L))
            else:  # a lane cross-slope, rough patch, friction plate: flat in the profile, own geoms
                b.pts += [(s, L), (s + f["length"], L)]
                specials.append((f, bn, L))
    for b in bands.values():
        b.pts.append((COURSE_END, b.level))
    z_floor = min(0.0, min(z for b in bands.values() for _, z in b.pts))
    for f, bn, L in specials:
        if f["kind"] == "cross-slope":
            b = bands[bn]
            lo = min(math.tan(f["angle"]) * (y - (0.0 if f["side"] == "both" else 0.5 * (b.y0 + b.y1)))
                     for y in (b.y0, b.y1))
            z_floor = min(z_floor, L + lo - 0.001)
    world = spec.worldbody
    if z_floor < 0.0:
        floor = spec.geom("floor")
        if floor is None:
            raise InputError("terrain below level 0 (a step or ramp down) needs the scene's plane geom 'floor'")
        floor.pos = [floor.pos[0], floor.pos[1], z_floor]
        half_x = 0.5 * (COURSE_END - COURSE_BEGIN)
        cx = 0.5 * (COURSE_END + COURSE_BEGIN)
        for sgn in (1, -1):  # level-0 ground outside the bands (each side's own outer edge)
            outer = bands["left"].span[1] if sgn > 0 else -bands["right"].span[0]
            _box(world, f"{TERRAIN_PREFIX}ground_{'left' if sgn > 0 else 'right'}",
                 [half_x, 5.0, (0.0 - z_floor) / 2], [cx, sgn * (outer + 5.0), z_floor / 2], _RGBA["ground"])
    n = 0
    for b in bands.values():
        n = _build_band(spec, b, z_floor, n)
    for i, (f, bn, L) in enumerate(specials):
        _build_special(spec, f, bands[bn], L, z_floor, tread, friction, f"{TERRAIN_PREFIX}{f['kind']}_{i}_{bn}")


def _box(world: Any, name: str, size: list[float], pos: list[float], rgba: list[float],
         quat: list[float] | None = None) -> Any:
    return world.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos,
                          quat=quat or [1.0, 0.0, 0.0, 0.0], contype=0, conaffinity=1, condim=3, group=0,
                          friction=[1.0, 0.005, 0.0001], rgba=rgba)


def _build_band(spec: mujoco.MjSpec, b: _Band, z_floor: float, n: int) -> int:
    """The band's profile as convex prisms (meshes), one per straight piece, each cut at its ends along the
    lower of the two lines meeting there, so no end face pokes up through the surface where the tyre (which
    sinks in by its deflection) would strike it: only a real kerb face (a vertical jump) is vertical."""
    pts = b.pts
    # pieces: merge collinear consecutive segments; keep vertical jumps as markers (None)
    segs: list[tuple[float, float, float, float] | None] = []
    for (x0, z0), (x1, z1) in zip(pts[:-1], pts[1:]):
        if x1 - x0 <= 1e-12:
            if abs(z1 - z0) > 1e-12:
                segs.append(None)
            continue
        last = segs[-1] if segs else None
        if last is not None and abs(last[2] - x0) < 1e-12 and abs(last[3] - z0) < 1e-12:
            if abs((last[3] - last[1]) / (last[2] - last[0]) - (z1 - z0) / (x1 - x0)) < 1e-12:
                segs[-1] = (last[0], last[1], x1, z1)
                continue
        segs.append((x0, z0, x1, z1))
    slope = lambda sg: (sg[3] - sg[1]) / (sg[2] - sg[0])
    zb = z_floor - 0.03
    ext = 0.3  # [m] along x: a 3.4 deg joint then dips 1.8 cm below the adjoining surface
    for i, sg in enumerate(segs):
        if sg is None:
            continue
        x0, z0, x1, z1 = sg
        if abs(z1 - z0) < 1e-12 and z0 <= z_floor + 1e-12:
            continue  # the floor plane is this piece
        s_i = slope(sg)
        prev = segs[i - 1] if i > 0 else (COURSE_BEGIN - 1.0, 0.0, COURSE_BEGIN, 0.0)
        nxt = segs[i + 1] if i + 1 < len(segs) else (x1, z1, x1 + 1.0, z1)
        prof = []
        if prev is None:  # a kerb face below this piece's start
            prof.append((x0, zb))
        else:
            s_in = max(slope(prev), s_i)
            prof += [(x0 - ext, zb), (x0 - ext, z0 - ext * s_in)]
        prof += [(x0, z0), (x1, z1)]
        if nxt is None:  # an edge: straight down
            prof.append((x1, zb))
        else:
            s_out = min(slope(nxt), s_i)
            prof += [(x1 + ext, z1 + ext * s_out), (x1 + ext, zb)]
        verts = [[x, y, z] for y in b.span for x, z in prof]
        name = f"{TERRAIN_PREFIX}{b.name}_{n}"
        spec.add_mesh(name=f"{name}_mesh", uservert=np.asarray(verts, dtype=float).ravel().tolist())
        spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{name}_mesh", contype=0,
                                conaffinity=1, condim=3, group=0, friction=[1.0, 0.005, 0.0001],
                                rgba=_RGBA["bump" if b.name != "middle" else "ground"])
        n += 1
    return n


def _build_special(spec: mujoco.MjSpec, f: dict[str, Any], b: _Band, L: float, z_floor: float, tread: float,
                   friction: float, name: str) -> None:
    world = spec.worldbody
    s, k = f["start"], f["kind"]
    yc, hw = 0.5 * (b.y0 + b.y1), 0.5 * (b.y1 - b.y0)
    if k == "cross-slope":
        a = f["angle"]
        if f["side"] == "both" and f["outward"] > 0.0:  # one plane z = L + y tan(a) over the whole width
            half_w = tread / 2 + f["width"] / 2 + f["outward"]
            th = BOX_THICKNESS
            _box(world, name, [0.5 * f["length"], half_w / math.cos(a), th],
                 [s + 0.5 * f["length"], th * math.sin(a), L - th * math.cos(a)], _RGBA[k],
                 quat=[math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])
            return
        if f["side"] == "both":
            return  # each band's profile carries the slope's height at its centre line (see add_features)
        # one lane: a box tilted about x by a, pivoting on the lane's lower edge so that no part of it is
        # below the lane's level (a plane or prism there would cut it): its centre line is |tan a| hw up
        zc = L + abs(math.tan(a)) * hw
        th = BOX_THICKNESS
        half_w = hw / math.cos(a)
        cy = yc + th * math.sin(a)
        cz = zc - th * math.cos(a)
        _box(world, name, [0.5 * f["length"], half_w, th], [s + 0.5 * f["length"], cy, cz], _RGBA[k],
             quat=[math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])
    elif k == "rough":
        if f["side"] == "both" and b.name != "middle":
            return  # one field across the whole width, built with the middle band
        y0, y1 = (-(tread / 2 + f["width"] / 2), tread / 2 + f["width"] / 2) if f["side"] == "both" else (b.y0, b.y1)
        z = rough_field(f, y1 - y0)
        nrow, ncol = z.shape
        top = float(z.max()) if z.max() > 0 else 1e-6
        hname = f"{name}_hf"
        spec.add_hfield(name=hname, size=[0.5 * f["length"], 0.5 * (y1 - y0), top, 0.005], nrow=nrow, ncol=ncol,
                        userdata=(z / top).ravel().tolist())
        world.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=hname,
                       pos=[s + 0.5 * f["length"], 0.5 * (y0 + y1), L], contype=0, conaffinity=1, condim=3, group=0,
                       priority=2, friction=[friction, 0.005, 0.0001], rgba=_RGBA[k])
    elif k == "friction":
        x0, x1, t, c = s, s + f["length"], PLATE_THICKNESS, min(PLATE_CHAMFER, f["length"] / 3)
        verts = []
        for y in (b.y0, b.y1):
            verts += [[x0, y, L], [x0 + c, y, L + t], [x1 - c, y, L + t], [x1, y, L]]
        verts += [[x0, b.y0, L - 0.002], [x1, b.y0, L - 0.002], [x0, b.y1, L - 0.002], [x1, b.y1, L - 0.002]]
        mname = f"{name}_mesh"
        spec.add_mesh(name=mname, uservert=np.asarray(verts, dtype=float).ravel().tolist())
        world.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mname, contype=0, conaffinity=1,
                       condim=3, group=0, priority=2, friction=[f["mu"], 0.005, 0.0001], rgba=_RGBA[k])


def rough_field(f: dict[str, Any], width: float) -> np.ndarray:
    """Heights [m] (nrow along y, ncol along x) of a rough patch: seeded, Gaussian correlation, rms ``f['rms']``,
    lowest point 0, tapered to 0 over one correlation length at both ends."""
    cell = HFIELD_CELL
    ncol = max(2, int(round(f["length"] / cell)) + 1)
    nrow = max(2, int(round(width / cell)) + 1)
    rng = np.random.default_rng(f["seed"])
    corr = f["correlation"]
    pad = int(math.ceil(3 * corr / cell))
    white = rng.standard_normal((nrow + 2 * pad, ncol + 2 * pad))
    # Gaussian kernel exp(-r^2 / corr^2): correlation exp(-r^2 / (2 corr^2)) of the filtered field
    k = np.arange(-pad, pad + 1) * cell
    g = np.exp(-(k / corr) ** 2)
    field = np.apply_along_axis(lambda r: np.convolve(r, g, mode="same"), 1, white)
    field = np.apply_along_axis(lambda c: np.convolve(c, g, mode="same"), 0, field)
    field = field[pad:pad + nrow, pad:pad + ncol]
    field = (field - field.mean()) / field.std() * f["rms"]
    x = np.arange(ncol) * cell
    taper = np.clip(np.minimum(x, x[-1] - x) / max(corr, cell), 0.0, 1.0)
    taper = 0.5 - 0.5 * np.cos(np.pi * taper)
    return (field - field.min()) * taper[None, :]


def terrain_geoms(m: mujoco.MjModel) -> list[int]:
    """Ids of the geoms this module built."""
    return [g for g in range(m.ngeom) if (m.geom(g).name or "").startswith(TERRAIN_PREFIX)]


def set_terrain_contact_params(m: mujoco.MjModel, h: Any, tyre: Any) -> None:
    """Terrain geoms of higher priority than the tyres (friction plates, height fields) carry the tyre's
    solref and solimp (a height field's divided by :data:`HFIELD_CONTACT_FACTOR`)."""
    ref = np.array(m.geom_solref[h.tyre_left])
    for g in terrain_geoms(m):
        if m.geom_priority[g] > m.geom_priority[h.tyre_left]:
            factor = HFIELD_CONTACT_FACTOR if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD else 1.0
            m.geom_solref[g] = ref / factor
            m.geom_solimp[g] = m.geom_solimp[h.tyre_left]


def ground_height(m: mujoco.MjModel, x: float, y: float) -> float:
    """Height of the ground (floor and terrain, geom group 0) at (x, y) [m], by a ray from above."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    geomid = np.zeros(1, dtype=np.int32)
    groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)
    top = 10.0
    dist = mujoco.mj_ray(m, d, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), groups, 1, -1, geomid)
    return top - dist if dist >= 0 else 0.0
