"""A walking person: a kinematic body (not simulated physics) driven by a path given as data.

A scenario's ``[person]`` table::

    [person]
    start = [1.0, 0.0]                  # x, y at t = 0 [m]
    waypoints = [[6, 0], [6, 4], [0, 4]]
    speed = 1.2                         # walking speed on the straights [m/s], 0.5 to 1.8; or one per leg:
                                        # [start to waypoints[0], waypoints[0] to [1], ...]
    corner_radius = 0.3                 # how tightly the person turns at a waypoint [m]
    pauses = [{ at = 1, duration = 2.0 }]   # stand still at waypoints[1] (counted from 0) for 2 s
    accel = 0.8                         # optional: speeding up and slowing down [m/s^2]
    turn_accel = 2.0                    # optional: largest centripetal acceleration in a corner [m/s^2]

The path runs from ``start`` through the waypoints; each corner is rounded
by a circular arc of ``corner_radius`` (smaller where the legs are too
short). The person starts from a standstill, walks at ``speed`` (a leg's own
speed where ``speed`` is an array; a corner's arc at the slower of its two
legs'), slows for
corners so that v^2 / R <= ``turn_accel``, stops at each pause (on a corner:
at the middle of its arc) and at the last waypoint, where the person then
stands. Speed changes are limited to ``accel``.

The body is three mocap bodies: ``person`` (torso and head) and
``person_leg_left`` / ``person_leg_right``, capsules swinging about the hip
at a walking cadence (one stride per ``STRIDE`` metres walked). Their geoms
are in group 1 (drawn, and seen by the range finder, which casts rays on
that group) with contype = conaffinity = 0: they collide with nothing.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pr_sim.sim.lazy import mujoco
from pr_sim.sim.lazy import numpy as np

from pr_sim.errors import InputError

PERSON_GROUP = 1
"""Geom group of the person (drawn by default; the range finder casts rays on it)."""
HIP_HEIGHT = 0.88
"""Hip height [m]: the legs are capsules from the hip to the floor."""
LEG_RADIUS = 0.065
"""Leg (trouser) radius [m]."""
HIP_HALF_WIDTH = 0.10
"""Lateral offset of each leg from the body's centre line [m]."""
STRIDE = 1.3
"""Distance walked per gait cycle (two steps) [m]."""
SWING = 0.38
"""Leg swing amplitude about the hip at full walking speed [rad]."""
KEYS = ("start", "waypoints", "speed", "corner_radius", "pauses", "accel", "turn_accel")
DS = 0.01
"""Spacing of the sampled path [m]."""


@dataclass(frozen=True)
class PersonSpec:
    """A checked ``[person]`` table (SI units)."""

    start: tuple[float, float]
    waypoints: tuple[tuple[float, float], ...]
    speed: float
    """Walking speed on the straights [m/s] (the fastest leg's where the legs have their own)."""
    corner_radius: float = 0.3
    pauses: tuple[tuple[int, float], ...] = ()
    """(waypoint index from 0, duration [s])."""
    accel: float = 0.8
    turn_accel: float = 2.0
    leg_speeds: tuple[float, ...] = ()
    """Each leg's walking speed [m/s] (leg i ends at waypoints[i]); empty: every leg at ``speed``."""


def _point(v: Any, what: str) -> tuple[float, float]:
    if (not isinstance(v, (list, tuple)) or len(v) != 2
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in v)):
        raise InputError(f"{what} must be a point [x, y] of two numbers [m], got {v!r}")
    return float(v[0]), float(v[1])


def _number(table: Mapping[str, Any], key: str, default: float, lo: float, hi: float, where: str) -> float:
    v = table.get(key, default)
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or not lo <= v <= hi:
        raise InputError(f"{where}: person {key} must be a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def validate(table: Any, where: str) -> PersonSpec | None:
    """Check a ``[person]`` table (None when absent); every problem is a one-line :class:`InputError`."""
    if table is None:
        return None
    if not isinstance(table, Mapping):
        raise InputError(f"{where}: [person] must be a table")
    unknown = sorted(set(table) - set(KEYS))
    if unknown:
        raise InputError(f"{where}: unknown person key '{unknown[0]}'; accepted: {', '.join(KEYS)}")
    start = _point(table.get("start", [0.0, 0.0]), f"{where}: person start")
    wps = table.get("waypoints")
    if not isinstance(wps, (list, tuple)) or len(wps) < 1:
        raise InputError(f"{where}: person waypoints must list at least one point [x, y], got {wps!r}")
    points = tuple(_point(w, f"{where}: person waypoint {i}") for i, w in enumerate(wps))
    if "speed" not in table:
        raise InputError(f"{where}: person needs a walking speed (0.5 to 1.8 m/s)")
    raw_speed = table["speed"]
    legs: tuple[float, ...] = ()
    if isinstance(raw_speed, (list, tuple)):
        if len(raw_speed) != len(points):
            raise InputError(f"{where}: person speed as an array needs one speed per leg ({len(points)}: start to "
                             f"waypoint 0, then waypoint to waypoint), got {len(raw_speed)}")
        legs = tuple(_number({"speed": v}, "speed", 1.2, 0.5, 1.8, where) for v in raw_speed)
        speed = max(legs)
    else:
        speed = _number(table, "speed", 1.2, 0.5, 1.8, where)
    radius = _number(table, "corner_radius", 0.3, 0.0, 5.0, where)
    accel = _number(table, "accel", 0.8, 0.1, 3.0, where)
    turn_accel = _number(table, "turn_accel", 2.0, 0.2, 5.0, where)
    raw = table.get("pauses", [])
    if not isinstance(raw, (list, tuple)):
        raise InputError(f"{where}: person pauses must be an array of {{ at = INDEX, duration = SECONDS }}")
    pauses = []
    for p in raw:
        if not isinstance(p, Mapping) or set(p) != {"at", "duration"}:
            raise InputError(f"{where}: a person pause must be {{ at = INDEX, duration = SECONDS }}, got {p!r}")
        at, dur = p["at"], p["duration"]
        if not isinstance(at, int) or isinstance(at, bool) or not 0 <= at < len(points):
            raise InputError(f"{where}: person pause at waypoint {at!r} does not exist (waypoints are numbered "
                             f"0 to {len(points) - 1})")
        if not isinstance(dur, (int, float)) or isinstance(dur, bool) or not 0 < dur <= 3600:
            raise InputError(f"{where}: person pause duration must be in (0, 3600] s, got {dur!r}")
        pauses.append((at, float(dur)))
    allp = (start,) + points
    for i in range(1, len(allp)):
        if math.dist(allp[i - 1], allp[i]) < 0.05:
            raise InputError(f"{where}: person waypoint {i - 1} is less than 5 cm from the point before it")
    return PersonSpec(start, points, speed, radius, tuple(pauses), accel, turn_accel, legs)


@dataclass(frozen=True)
class PersonPath:
    """The sampled path and its timing: s (arc length), x, y, heading, curvature, and t(s)."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    """Planned speed at each sample [m/s]."""
    T: np.ndarray
    """Times of the timing knots [s] (strictly increasing)."""
    S: np.ndarray
    """Arc length at each knot [m] (flat over a pause)."""

    def s_at(self, t: np.ndarray | float) -> np.ndarray:
        return np.interp(t, self.T, self.S)

    def pose(self, t: np.ndarray | float) -> tuple[np.ndarray, ...]:
        """(x, y, heading, speed, s) of the hip centre at time(s) t."""
        s = self.s_at(t)
        x, y = np.interp(s, self.s, self.x), np.interp(s, self.s, self.y)
        h = np.interp(s, self.s, self.heading)
        v = np.interp(s, self.s, self.speed)
        moving = np.interp(t, self.T, _moving(self.T, self.S))
        return x, y, h, v * moving, s


def _moving(T: np.ndarray, S: np.ndarray) -> np.ndarray:
    """1 at knots where the person moves, 0 inside a pause (flat S)."""
    m = np.ones(len(T))
    flat = np.flatnonzero(np.diff(S) == 0.0)
    m[flat] = 0.0
    m[flat + 1] = 0.0
    return m


def _corner(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Tangent points a (on p0-p1) and b (on p1-p2) of the fillet at p1, its radius and signed turn angle."""
    u, w = (p1 - p0) / np.linalg.norm(p1 - p0), (p2 - p1) / np.linalg.norm(p2 - p1)
    turn = math.atan2(u[0] * w[1] - u[1] * w[0], float(u @ w))
    if abs(turn) < 1e-6 or r <= 0:
        return p1, p1, 0.0, turn
    tmax = 0.5 * min(np.linalg.norm(p1 - p0), np.linalg.norm(p2 - p1))
    tl = min(r * math.tan(abs(turn) / 2), tmax)
    rr = tl / math.tan(abs(turn) / 2)
    return p1 - u * tl, p1 + w * tl, rr, turn


def build_path(spec: PersonSpec, where: str = "scenario") -> PersonPath:
    """Sample the rounded path every :data:`DS` metres and time it (speed limits, stops, pauses)."""
    pts = [np.array(spec.start)] + [np.array(p) for p in spec.waypoints]
    xs, ys, ks, caps, stops = [], [], [], [], {}
    legv = spec.leg_speeds or (spec.speed,) * len(spec.waypoints)

    def line(a: np.ndarray, b: np.ndarray, v: float) -> None:
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / DS)))
        f = np.arange(n) / n
        xs.append(a[0] + f * (b[0] - a[0])); ys.append(a[1] + f * (b[1] - a[1])); ks.append(np.zeros(n))
        caps.append(np.full(n, v))

    cur = pts[0]
    for i in range(1, len(pts) - 1):
        a, b, r, turn = _corner(pts[i - 1], pts[i], pts[i + 1], spec.corner_radius)
        if abs(turn) > math.radians(170):
            raise InputError(f"{where}: person turns by more than 170 deg at waypoint {i - 1}; "
                             "make a U-turn of two corners")
        line(cur, a, legv[i - 1])
        if r > 0:
            u = (pts[i] - pts[i - 1]) / np.linalg.norm(pts[i] - pts[i - 1])
            nrm = np.array([-u[1], u[0]]) * math.copysign(1.0, turn)
            c = a + nrm * r
            n = max(2, int(math.ceil(r * abs(turn) / DS)))
            ang0 = math.atan2(a[1] - c[1], a[0] - c[0])
            ang = ang0 + turn * np.arange(n) / n
            stops[i - 1] = sum(len(x) for x in xs) + n // 2
            xs.append(c[0] + r * np.cos(ang)); ys.append(c[1] + r * np.sin(ang))
            ks.append(np.full(n, math.copysign(1.0 / r, turn)))
            caps.append(np.full(n, min(legv[i - 1], legv[i])))
        else:
            stops[i - 1] = sum(len(x) for x in xs)
        cur = b
    line(cur, pts[-1], legv[-1])
    xs.append(np.array([pts[-1][0]])); ys.append(np.array([pts[-1][1]])); ks.append(np.zeros(1))
    caps.append(np.full(1, legv[-1]))
    stops[len(pts) - 2] = sum(len(x) for x in xs) - 1
    x, y, k = np.concatenate(xs), np.concatenate(ys), np.concatenate(ks)
    seg = np.hypot(np.diff(x), np.diff(y))
    s = np.concatenate([[0.0], np.cumsum(seg)])
    heading = np.unwrap(np.arctan2(np.gradient(y), np.gradient(x)))
    v = np.minimum(np.concatenate(caps), np.sqrt(spec.turn_accel / np.maximum(np.abs(k), 1e-9)))
    pause_at = {stops[i]: d for i, d in spec.pauses}
    v[0] = 0.0
    v[-1] = 0.0
    for i in pause_at:
        v[i] = 0.0
    for i in range(1, len(v)):  # accelerate
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * spec.accel * seg[i - 1]))
    for i in range(len(v) - 2, -1, -1):  # brake
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * spec.accel * seg[i]))
    dt = 2 * seg / np.maximum(v[:-1] + v[1:], 1e-9)
    T, S, t = [0.0], [0.0], 0.0
    for i in range(1, len(s)):
        t += dt[i - 1]
        T.append(t); S.append(s[i])
        if i in pause_at:
            t += pause_at[i]
            T.append(t); S.append(s[i])
    T.append(t + 3600.0); S.append(s[-1])  # then the person stands
    return PersonPath(s, x, y, heading, k, v, np.array(T), np.array(S))


def add_person(spec: mujoco.MjSpec) -> None:
    """Add the person's three mocap bodies (torso with head, two legs) to the world body."""
    world = spec.worldbody
    common = dict(group=PERSON_GROUP, contype=0, conaffinity=0, density=0)
    torso = world.add_body(name="person", mocap=True)
    torso.add_geom(name="person_torso", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.16, 0.0, 0.0],
                   fromto=[0, 0, HIP_HEIGHT + 0.12, 0, 0, HIP_HEIGHT + 0.5], rgba=[0.85, 0.35, 0.2, 1], **common)
    torso.add_geom(name="person_head", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.11, 0, 0],
                   pos=[0, 0, HIP_HEIGHT + 0.8], rgba=[0.95, 0.8, 0.65, 1], **common)
    for side in ("left", "right"):
        leg = world.add_body(name=f"person_leg_{side}", mocap=True)
        leg.add_geom(name=f"person_leg_{side}_geom", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                     size=[LEG_RADIUS, 0.0, 0.0], fromto=[0, 0, 0, 0, 0, -(HIP_HEIGHT - LEG_RADIUS)],
                     rgba=[0.2, 0.25, 0.45, 1], **common)


class Person:
    """Moves the person's mocap bodies along its path (kinematic; called by the loop at its own rate)."""

    def __init__(self, path: PersonPath, m: mujoco.MjModel) -> None:
        self.path = path
        B = mujoco.mjtObj.mjOBJ_BODY
        self.mocap = tuple(int(m.body_mocapid[mujoco.mj_name2id(m, B, n)])
                           for n in ("person", "person_leg_left", "person_leg_right"))
        self._pos = np.zeros(3)
        self._quat = np.zeros(4)

    def place(self, d: mujoco.MjData, t: float) -> None:
        """Set the bodies' poses for time t [s]."""
        x, y, h, v, s = (float(a) for a in self.path.pose(t))
        ch, sh = math.cos(h / 2), math.sin(h / 2)
        mt, ml, mr = self.mocap
        d.mocap_pos[mt] = (x, y, 0.0)
        d.mocap_quat[mt] = (ch, 0.0, 0.0, sh)
        phase = 2 * math.pi * s / STRIDE
        amp = SWING * min(1.0, v / 0.8)
        lx, ly = -math.sin(h), math.cos(h)
        for mid, side, sign in ((ml, 1.0, 1.0), (mr, -1.0, -1.0)):
            beta = sign * amp * math.sin(phase)  # swing about the lateral axis (forward foot: beta > 0)
            d.mocap_pos[mid] = (x + side * HIP_HALF_WIDTH * lx, y + side * HIP_HALF_WIDTH * ly, HIP_HEIGHT)
            # yaw h, then pitch -beta about the body's y axis (foot forward)
            cb, sb = math.cos(-beta / 2), math.sin(-beta / 2)
            d.mocap_quat[mid] = (ch * cb, -sh * sb, ch * sb, sh * cb)


def person_columns(path: PersonPath, t: np.ndarray, base_x: np.ndarray, base_y: np.ndarray,
                   distance: float) -> dict[str, np.ndarray]:
    """Ground truth of the person and of the following, one value per control step (never for control).

    ``person_x``, ``person_y``, ``person_speed``: the hip centre and its speed;
    ``person_distance``: from the axle centre to the hip centre [m];
    ``follow_gap``: arc length along the person's own path from the robot's
    projection on it to the person [m] (behind the path's start: along its
    backward extension, so a robot 1 m behind a person standing at the start has a 1 m gap); ``follow_error`` = follow_gap - distance;
    ``path_offset``: the axle centre's distance from the person's path [m]
    (how far the robot cuts corners or strays; nan until the robot reaches the path's start).
    """
    px, py, _, pv, ps = path.pose(t)
    n = len(t)
    stride = 10
    idx = np.arange(0, n, stride)
    sr = np.zeros(len(idx))
    off = np.zeros(len(idx))
    j = 0
    xs, ys, ss = path.x, path.y, path.s
    c0, s0 = math.cos(float(path.heading[0])), math.sin(float(path.heading[0]))
    for q, i in enumerate(idx):
        hi = int(np.searchsorted(ss, ps[i], side="right"))  # only the path already walked
        lo = max(0, min(j, hi - 1) - 50)
        top = max(lo + 1, min(hi, j + 400))
        d2 = (xs[lo:top] - base_x[i]) ** 2 + (ys[lo:top] - base_y[i]) ** 2
        k = int(np.argmin(d2))
        j = lo + k
        sr[q], off[q] = ss[j], (math.sqrt(float(d2[k])) if j > 0 else math.nan)  # nan: not yet on the path
        if j == 0:  # behind the path's start: on its backward extension (the robot starts behind the person)
            sr[q] = min(0.0, (base_x[i] - xs[0]) * c0 + (base_y[i] - ys[0]) * s0)
    if n == 0:  # a run that ended at its first step (a controller error): no rows
        empty = np.zeros(0)
        return {"person_x": px, "person_y": py, "person_speed": pv, "person_distance": empty,
                "follow_gap": empty, "follow_error": empty, "path_offset": empty}
    gap = ps - np.interp(t, t[idx], sr)
    return {"person_x": px, "person_y": py, "person_speed": pv,
            "person_distance": np.hypot(px - base_x, py - base_y),
            "follow_gap": gap, "follow_error": gap - distance,
            "path_offset": np.interp(t, t[idx], off)}
