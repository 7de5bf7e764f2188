"""Kerb edges from the downward range finder, and the speed at which the follower crosses them.

Each cast of :attr:`pr_sim.interface.Measurements.ground` (beams in the
upper body's x'z' plane, pointing forward and down) gives ground points
ahead; with the estimated pitch they are (X ahead of the roll axis, Z)
in the heading frame. A jump of Z by more than ``step`` between
neighbouring points is a kerb edge between them (up if the far point is
higher), if the two points are within ``spacing``. Edges are kept in the odometry frame, merged within ``merge``,
and used once seen ``confirm`` times. The follower caps its speed demand
so that the robot reaches an edge at ``up_speed`` (a step up) or
``down_speed`` (a step down), braking at ``brake`` from ``lead`` before
it, until the axle is ``past`` beyond it. Between a step up and the next step
down (on a kerb) the robot keeps to the speed from which it can still slow
to ``down_speed`` within what the sensor sees: leaning forward 0.2 rad
(accelerating) its beams reach only 0.8 m ahead instead of 1.5, too late
for a step down at 1.3 m/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pr_sim.interface import Scan


@dataclass(frozen=True)
class KerbParams:
    """Kerb handling (SI units); ``up_speed`` 0: off."""

    up_speed: float = 0.0
    """Speed at a step up [m/s]."""
    down_speed: float = 0.0
    """Speed at a step down [m/s]."""
    brake: float = 0.7
    """Planned deceleration toward the crossing speed [m/s^2]."""
    lead: float = 0.4
    """The crossing speed holds from this far before the edge (the tyre meets the face ahead of the axle, and the
    speed plan lags its demand) [m]."""
    past: float = 0.25
    """... until the axle is this far beyond it [m]."""
    step: float = 0.01
    """A height jump between neighbouring ground points larger than this is an edge [m]."""
    spacing: float = 0.15
    """Only a jump between points closer than this counts (far beams hit the ground up to 0.2 m apart) [m]."""
    merge: float = 0.25
    """Detections of one sign within this are one edge (a running mean) [m]."""
    confirm: int = 2
    """An edge is used once detected this many times."""


class KerbWatch:
    """Edges seen so far (odometry frame) and the speed cap they impose."""

    def __init__(self, p: KerbParams) -> None:
        self.p = p
        self.edges: list[list[float]] = []  # [x, y, dz, count]
        self._seq = 0
        self._ang: np.ndarray | None = None
        self.sight = 0.0
        """How far ahead the last cast reached [m]."""
        self.raised = 0
        """Steps up crossed minus steps down crossed (> 0: on a kerb)."""

    def on_cast(self, g: Scan, pitch: float, pose: tuple[float, float, float]) -> None:
        """Find edges in a new cast (``pitch``: the estimated body pitch, forward positive [rad])."""
        if g.seq == self._seq:
            return
        self._seq = g.seq
        if self._ang is None:
            self._ang = g.angle_min + g.angle_increment * np.arange(len(g.ranges))
        r = g.ranges
        ok = np.isfinite(r)
        if ok.sum() < 2:
            return
        a, r = self._ang[ok], r[ok]
        xb, zb = g.forward + r * np.cos(a), g.height - r * np.sin(a)
        c, s = math.cos(pitch), math.sin(pitch)
        X, Z = xb * c + zb * s, -xb * s + zb * c
        order = np.argsort(X)
        X, Z = X[order], Z[order]
        self.sight = float(X[-1])
        dz = np.diff(Z)
        x0, y0, psi = pose
        for i in np.flatnonzero((np.abs(dz) > self.p.step) & (np.diff(X) < self.p.spacing)):
            xe = 0.5 * (X[i] + X[i + 1])
            self._add(x0 + xe * math.cos(psi), y0 + xe * math.sin(psi), float(dz[i]))

    def _add(self, x: float, y: float, dz: float) -> None:
        for e in self.edges:
            if (e[2] > 0) == (dz > 0) and math.hypot(e[0] - x, e[1] - y) < self.p.merge:
                n = e[3]
                e[0], e[1], e[2] = (e[0] * n + x) / (n + 1), (e[1] * n + y) / (n + 1), (e[2] * n + dz) / (n + 1)
                e[3] = n + 1
                return
        self.edges.append([x, y, dz, 1])

    def _ghost(self, e: list[float]) -> bool:
        """An edge with a more often seen edge of the other sign within ``merge``: the kerb face's own points,
        reordered by the range noise (a kerb's top is wider than ``merge``)."""
        return any((f[2] > 0) != (e[2] > 0) and f[3] > e[3] and math.hypot(f[0] - e[0], f[1] - e[1]) < self.p.merge
                   for f in self.edges)

    def cap(self, x: float, y: float, psi: float) -> float:
        """Largest speed demand the edges ahead allow the robot at (x, y, psi) [m/s] (inf: none)."""
        p, out = self.p, math.inf
        c, s = math.cos(psi), math.sin(psi)
        keep = []
        for e in self.edges:
            if e[3] >= p.confirm and self._ghost(e):
                e[3] = 0  # never used, nor counted as crossed
        for e in self.edges:
            d = (e[0] - x) * c + (e[1] - y) * s
            if d < -p.past:
                if e[3] >= p.confirm:
                    self.raised += 1 if e[2] > 0 else -1
                continue  # crossed
            keep.append(e)
            if e[3] < p.confirm or d > 4.0:
                continue
            v = p.up_speed if e[2] > 0 else p.down_speed
            out = min(out, math.sqrt(v * v + 2.0 * p.brake * max(0.0, d - p.lead)))
        self.edges = keep
        if self.raised > 0:
            vd = p.down_speed
            out = min(out, math.sqrt(vd * vd + 2.0 * p.brake * max(0.0, self.sight - p.lead)))
        return out
