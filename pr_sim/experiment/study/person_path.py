"""A study's walking person: ``person.KEY`` axes and the seeded random path of a ``[person_path]`` table.

``person.speed``, ``person.corner_radius``, ``person.accel`` and
``person.turn_accel`` may be given in a study's ``[params]``, ``[grid]`` or
``[random]`` like any parameter: they set that key of the scenario's
``[person]`` table (see :mod:`pr_sim.sim.person`) for the run.

A ``[person_path]`` table draws each sample's path (its waypoints and
pauses; the person's ``start`` stays the scenario's)::

    [person_path]
    corners = [1, 3]              # ordinary corners per path (integers, both ends included)
    leg = [2.0, 5.0]              # length of each straight leg [m]
    turn_deg = [20.0, 150.0]      # |turn| of an ordinary corner [deg] (left or right at random), <= 170
    u_turn = 0.3                  # probability that the path has a U-turn (two 90 deg corners the same way)
    u_turn_width = [0.8, 1.6]     # the U-turn's short leg between them [m]
    pause = 0.25                  # probability of a pause at the middle of each leg
    pause_duration = [1.0, 3.0]   # [s]
    clearance = 2.0               # legs that are not neighbours stay this far apart [m]
                                  # (a U-turn's way back: its width from the way there)
    settle = 4.0                  # the run lasts the walk plus this [s]

Sample ``j``'s path is drawn from its own stream,
``rng_for(study_seed, j, "person_path")`` (as every random axis, see
:mod:`pr_sim.experiment.study.samplers`): the same path at every grid point,
whatever the other axes. The path heads along +x from ``start`` (the robot
starts behind the person, facing +x); draws whose legs come closer than
``clearance`` are drawn again from the same stream. Each run's ``duration``
(and ``steady_start``, ``transient_end``, as the follow scenarios set them) is
the person's walk time plus ``settle``, rounded up to 0.1 s. A generated path
is data: the run's whole ``[person]`` table is in its ``plan.json`` entry and
its ``metrics.json`` (``pr-sim replay`` repeats it), and the path's summary
(:data:`PATH_COLUMNS`) is in the study's summary as axes.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from pr_sim.errors import InputError, closest

PREFIX = "person."
PERSON_KEYS = ("speed", "corner_radius", "accel", "turn_accel")
"""The ``[person]`` keys a study may vary (numbers; their ranges are :func:`pr_sim.sim.person.validate`'s)."""
PATH_COLUMNS = ("person_path.corners", "person_path.u_turn", "person_path.pauses", "person_path.max_turn_deg",
                "person_path.min_radius_m", "person_path.length_m", "person_path.walk_time_s")
"""What each generated path is, as the study's summary columns: ordinary corners, U-turn or not, pauses, the
largest ordinary turn [deg], the tightest arc as walked [m] (0: a corner without arc), length [m], walk time
including pauses [s]."""
DERIVED = ("duration", "steady_start", "transient_end")
"""Parameters a ``[person_path]`` sets per run (walk time + settle)."""
MAX_ATTEMPTS = 1000
"""Draws of one sample's path before the study is refused (none kept its legs ``clearance`` apart)."""
MAX_CORNERS = 12
ROBOT_BEHIND = 1.0
"""The robot starts this far behind the path's start [m]: the clearance check keeps the path off that stretch."""


def is_person_key(key: str) -> bool:
    return key.startswith(PREFIX) or key.startswith("person_path.")


def check_key(key: str, where: str) -> None:
    """Refuse a ``person.KEY`` that is not one of :data:`PERSON_KEYS`."""
    if key.startswith("person_path."):
        raise InputError(f"{where}: '{key}' is a column of the generated path, not something to set")
    name = key[len(PREFIX):]
    if name not in PERSON_KEYS:
        options = [PREFIX + k for k in PERSON_KEYS]
        raise InputError(f"{where}: unknown person key '{key}'{closest(key, options)}; accepted: "
                         f"{', '.join(options)}")


def person_value(key: str, value: Any) -> float:
    """A ``person.KEY`` value as a number (from the command line it is text); :class:`InputError` if it is not."""
    try:
        if isinstance(value, bool):
            raise ValueError
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"'{key}' must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"'{key}' must be a finite number, got {value!r}")
    return v


def typed(key: str, value: Any) -> Any:
    """A run's value of an axis, typed as the summary and heat map use it (parameters through their coercion)."""
    if is_person_key(key):
        return value if key.startswith("person_path.") else person_value(key, value)
    from pr_sim.experiment.params import coerce

    return coerce(key, value, from_text=True)


def _range(raw: Mapping[str, Any], key: str, default: tuple[float, float], lo: float, hi: float,
           integer: bool = False) -> tuple[float, float]:
    v = raw.get(key, list(default))
    kind = "integers" if integer else "numbers"
    ok = (isinstance(v, list) and len(v) == 2
          and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
          and (not integer or all(float(x).is_integer() for x in v)) and lo <= v[0] <= v[1] <= hi)
    if not ok:
        raise InputError(f"[person_path] {key} must be two {kind} [min, max] with {lo:g} <= min <= max <= "
                         f"{hi:g}, got {v!r}")
    return (int(v[0]), int(v[1])) if integer else (float(v[0]), float(v[1]))


def _number(raw: Mapping[str, Any], key: str, default: float, lo: float, hi: float) -> float:
    v = raw.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise InputError(f"[person_path] {key} must be a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


@dataclass(frozen=True)
class PathSampler:
    """A checked ``[person_path]`` table (see the module's docstring; lengths [m], angles [deg], times [s])."""

    corners: tuple[int, int] = (1, 3)
    leg: tuple[float, float] = (2.0, 5.0)
    turn_deg: tuple[float, float] = (20.0, 150.0)
    u_turn: float = 0.3
    u_turn_width: tuple[float, float] = (0.8, 1.6)
    pause: float = 0.25
    pause_duration: tuple[float, float] = (1.0, 3.0)
    clearance: float = 2.0
    settle: float = 4.0

    def to_json(self) -> dict[str, Any]:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v) for f in fields(self)}

    def draw(self, rng: Any, start: tuple[float, float]) -> tuple[list[list[float]], list[dict[str, Any]],
                                                                  dict[str, Any]]:
        """(waypoints, pauses, facts) of one path from ``rng``; :class:`InputError` if no draw keeps clear."""
        for _ in range(MAX_ATTEMPTS):
            drawn = self._attempt(rng, start)
            if drawn is not None:
                return drawn
        raise InputError(f"[person_path]: no path in {MAX_ATTEMPTS} draws kept its legs {self.clearance:g} m "
                         "apart; give fewer corners, shorter legs or a smaller clearance")

    def _attempt(self, rng: Any, start: tuple[float, float]) -> tuple | None:
        n = int(rng.integers(self.corners[0], self.corners[1], endpoint=True))
        has_u = bool(rng.uniform() < self.u_turn)
        u_at = int(rng.integers(0, n, endpoint=True))  # the U-turn comes after this many ordinary corners
        events: list[tuple[str, float]] = []
        for _ in range(n):
            events.append(("corner", float(rng.uniform(*self.turn_deg)) * (1.0 if rng.uniform() < 0.5 else -1.0)))
        if has_u:
            events.insert(u_at, ("u", float(rng.uniform(*self.u_turn_width)) * (1.0 if rng.uniform() < 0.5 else -1.0)))
        legs = [float(rng.uniform(*self.leg)) for _ in range(len(events) + 1)]
        if has_u and u_at > 0:  # the way back ends before the corner the person came round (by the clearance)
            legs[u_at + 1] = min(legs[u_at + 1], max(self.leg[0], legs[u_at] - self.clearance))
        pauses = [float(rng.uniform(*self.pause_duration)) if rng.uniform() < self.pause else 0.0 for _ in legs]
        x, y, h = float(start[0]), float(start[1]), 0.0
        corners_xy: list[tuple[float, float]] = [(x - ROBOT_BEHIND, y), (x, y)]
        main: list[int] = []  # index in corners_xy of each main leg's far end
        near: dict[int, float] = {}  # a U-turn's way there (segment index) -> its width
        for i, leg in enumerate(legs):
            x, y = x + leg * math.cos(h), y + leg * math.sin(h)
            corners_xy.append((x, y))
            main.append(len(corners_xy) - 1)
            if i == len(events):
                break
            kind, val = events[i]
            if kind == "corner":
                h += math.radians(val)
            else:
                h += math.copysign(math.pi / 2, val)
                x, y = x + abs(val) * math.cos(h), y + abs(val) * math.sin(h)
                corners_xy.append((x, y))
                h += math.copysign(math.pi / 2, val)
                seg = len(corners_xy) - 2  # segment index of the short leg (segment k: corners_xy[k] -> [k+1])
                near[seg - 1] = abs(val)
                if seg - 1 == 1:  # the first leg: the robot's stretch behind the start is its extension
                    near[0] = abs(val)
        if not _clear(corners_xy, near, self.clearance):
            return None
        return _table(corners_xy, main, pauses, n, has_u, events)


def _seg_dist(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float], d: tuple[float, float]) -> float:
    """Shortest distance between segments ab and cd [m]."""
    def point(p: tuple[float, float], q: tuple[float, float], r: tuple[float, float]) -> float:
        dx, dy = r[0] - q[0], r[1] - q[1]
        L2 = dx * dx + dy * dy
        f = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - q[0]) * dx + (p[1] - q[1]) * dy) / L2))
        return math.hypot(p[0] - q[0] - f * dx, p[1] - q[1] - f * dy)

    def cross(o: tuple[float, float], p: tuple[float, float], q: tuple[float, float]) -> float:
        return (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])

    if (cross(a, b, c) * cross(a, b, d) < 0) and (cross(c, d, a) * cross(c, d, b) < 0):
        return 0.0
    return min(point(a, c, d), point(b, c, d), point(c, a, b), point(d, a, b))


def _clear(pts: list[tuple[float, float]], near: dict[int, float], clearance: float) -> bool:
    """True if no two segments of the polyline but neighbours come closer than ``clearance``.

    Segment 0 (the robot's stretch behind the start) and segment 1 (the first leg) are one straight line.
    A U-turn's way there (segment i in ``near``) has its way back at the U-turn's width: every later
    segment keeps that width from it (instead of ``clearance``), and the way back keeps it from every
    segment before.
    """
    segs = [(pts[k], pts[k + 1]) for k in range(len(pts) - 1)]
    for i in range(len(segs)):
        for k in range(i + 2, len(segs)):
            if i == 0 and k == 2:  # 0 and 1 are one line: 2 is the first leg's neighbour
                continue
            if i in near:
                need = near[i]
            elif k - 2 in near:  # k is a way back: it keeps its U-turn's width from the segments before
                need = near[k - 2]
            else:
                need = clearance
            need *= 1.0 - 1e-9 if need != clearance else 1.0
            if _seg_dist(*segs[i], *segs[k]) < need:
                return False
    return True


def _table(pts: list[tuple[float, float]], main: list[int], pauses: list[float], n: int, has_u: bool,
           events: list[tuple[str, float]]) -> tuple[list[list[float]], list[dict[str, Any]], dict[str, Any]]:
    """Waypoints (with a mid-leg waypoint for each pause) and pauses of the person table, and the path's facts."""
    wps: list[list[float]] = []
    out_pauses: list[dict[str, Any]] = []
    leg = 0
    for k in range(2, len(pts)):
        if k in main:
            if pauses[leg] > 0:
                (ax, ay), (bx, by) = pts[k - 1], pts[k]
                wps.append([0.5 * (ax + bx), 0.5 * (ay + by)])
                out_pauses.append({"at": len(wps) - 1, "duration": pauses[leg]})
            leg += 1
        wps.append([pts[k][0], pts[k][1]])
    turns = [abs(v) for kind, v in events if kind == "corner"]
    facts = {"person_path.corners": n, "person_path.u_turn": has_u, "person_path.pauses": len(out_pauses),
             "person_path.max_turn_deg": max(turns) if turns else 0.0}
    return wps, out_pauses, facts


def parse(raw: Any) -> PathSampler:
    """A ``[person_path]`` table -> :class:`PathSampler`; every problem is a one-line :class:`InputError`."""
    if not isinstance(raw, Mapping):
        raise InputError("[person_path] must be a table")
    names = [f.name for f in fields(PathSampler)]
    bad = sorted(set(raw) - set(names))
    if bad:
        raise InputError(f"[person_path]: unknown key '{bad[0]}'{closest(bad[0], names)}; accepted: "
                         f"{', '.join(names)}")
    d = PathSampler()
    return PathSampler(
        corners=_range(raw, "corners", d.corners, 0, MAX_CORNERS, integer=True),
        leg=_range(raw, "leg", d.leg, 0.5, 50.0),
        turn_deg=_range(raw, "turn_deg", d.turn_deg, 0.0, 170.0),
        u_turn=_number(raw, "u_turn", d.u_turn, 0.0, 1.0),
        u_turn_width=_range(raw, "u_turn_width", d.u_turn_width, 0.2, 10.0),
        pause=_number(raw, "pause", d.pause, 0.0, 1.0),
        pause_duration=_range(raw, "pause_duration", d.pause_duration, 0.1, 60.0),
        clearance=_number(raw, "clearance", d.clearance, 0.0, 20.0),
        settle=_number(raw, "settle", d.settle, 0.0, 60.0),
    )


def run_person(base: Mapping[str, Any] | None, sampler: PathSampler | None, values: Mapping[str, Any],
               rng: Any, where: str) -> tuple[dict[str, Any] | None, dict[str, Any], dict[str, Any]]:
    """One run's ``[person]`` table, the path's facts (:data:`PATH_COLUMNS`) and the parameters it sets.

    ``base`` is the scenario's table, ``values`` the run's ``person.KEY`` values (already numbers), ``rng``
    the sample's path stream (used only with a ``sampler``). (None, {}, {}) when nothing of the person varies.
    """
    if sampler is None and not values:
        return None, {}, {}
    if base is None:
        raise InputError(f"{where}: the scenario has no [person] table for person.* keys or [person_path]")
    table = {k: v for k, v in base.items()}
    facts: dict[str, Any] = {}
    if sampler is not None:
        start = table.get("start", [0.0, 0.0])
        table["waypoints"], table["pauses"], facts = sampler.draw(rng, (float(start[0]), float(start[1])))
    for k, v in values.items():
        table[k[len(PREFIX):]] = v
    from pr_sim.sim.person import build_path, validate

    path = build_path(validate(table, where), where)
    set_params: dict[str, Any] = {}
    if sampler is not None:
        walk = float(path.T[-2])  # the last knot before the person's final stand
        arcs = abs(path.curvature[path.curvature != 0.0])
        tightest = float(1.0 / arcs.max()) if len(arcs) else (0.0 if facts["person_path.corners"] or
                                                               facts["person_path.u_turn"] else math.inf)
        facts.update({"person_path.min_radius_m": tightest,
                      "person_path.length_m": float(path.s[-1]), "person_path.walk_time_s": walk})
        duration = math.ceil((walk + sampler.settle) * 10.0 - 1e-9) / 10.0
        set_params = {k: duration for k in DERIVED}
    return table, facts, set_params
