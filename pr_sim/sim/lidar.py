"""A planar laser range finder on the upper body (like the real robot's), by MuJoCo ray casting.

The scanner sits ``height`` above the roll axis (and ``forward`` ahead of
it) on the upper body, so its scan plane rolls with the body. Every
``interval_steps`` control periods it casts one ray per beam with
``mujoco.mj_multiRay`` (only on the geom groups in ``groups``: the person's
legs and the terrain's obstacles, not the floor or the robot itself), adds
Gaussian range noise, and the scan reaches the controller ``delay_steps``
later as :attr:`pr_sim.interface.Measurements.scan`. Nothing is cast
between scans; all arrays are preallocated. Every delivered scan is also
kept (with the scanner's true pose when it was taken) for the recording.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from pr_sim.interface import Scan


@dataclass(frozen=True)
class LidarParams:
    """Range-finder settings (SI units). Defaults: a 270 deg, 0.5 deg, 25 Hz scanner with 1 cm noise."""

    fov: float = math.radians(270.0)
    """Field of view, centred straight ahead [rad]."""
    resolution: float = math.radians(0.5)
    """Angle between beams [rad]."""
    interval_steps: int = 40
    """Scan interval in control periods (40 = 25 Hz)."""
    delay_steps: int = 20
    """Transport delay from taking a scan to the controller seeing it, in control periods (< interval)."""
    range_noise: float = 0.01
    """Range noise, 1 sigma [m]."""
    range_max: float = 8.0
    """Beams that hit nothing within this report inf [m]."""
    height: float = 0.22
    """Mount height above the roll axis, along the upper body's z' [m] (about 0.32 m over the floor)."""
    forward: float = 0.14
    """Mount offset ahead of the roll axis, along x' [m] (the trunk's front face)."""
    groups: tuple[int, ...] = (1,)
    """Geom groups the beams see (1: the person; the floor and the robot are not in it)."""

    @property
    def n_beams(self) -> int:
        return int(round(self.fov / self.resolution)) + 1


class Lidar:
    """The scanner: :meth:`fire` casts a scan, :meth:`deliver` hands it to the controller's :class:`Scan`."""

    def __init__(self, p: LidarParams, m: mujoco.MjModel, body: int, n_steps: int, seed: int) -> None:
        self.p = p
        self.body = body
        n = p.n_beams
        self.angles = -p.fov / 2 + p.resolution * np.arange(n)
        self._dirs = np.stack([np.cos(self.angles), np.sin(self.angles), np.zeros(n)], axis=1)  # scanner frame
        self._vec = np.zeros((n, 3))
        self._dist = np.zeros(n)
        self._gid = np.zeros(n, dtype=np.int32)
        self._noise = np.zeros(n)
        self._pending = np.full(n, np.inf)
        self._pending_stamp = -1.0
        self._pnt = np.zeros(3)
        self._off = np.array([p.forward, 0.0, p.height])
        self._mask = np.zeros(6, dtype=np.uint8)
        for g in p.groups:
            self._mask[g] = 1
        self._rng = np.random.default_rng([seed, 0x5CA7])
        self.scan = Scan(angle_min=float(self.angles[0]), angle_increment=p.resolution, range_max=p.range_max,
                         height=p.height, forward=p.forward, ranges=np.full(n, np.inf))
        cap = n_steps // p.interval_steps + 2
        self.rec_ranges = np.full((cap, n), np.inf, dtype=np.float32)
        self.rec_stamp = np.full(cap, np.nan)
        self.rec_origin = np.zeros((cap, 3))
        self.rec_xmat = np.zeros((cap, 9))
        self._rec_pose = (np.zeros(3), np.zeros(9))
        self.n_rec = 0

    def fire(self, m: mujoco.MjModel, d: mujoco.MjData, t: float) -> None:
        """Cast the beams from the scanner's pose now (positions of the current instant) [t: s]."""
        R = d.xmat[self.body].reshape(3, 3)
        np.dot(R, self._off, out=self._pnt)
        self._pnt += d.xpos[self.body]
        np.dot(self._dirs, R.T, out=self._vec)
        mujoco.mj_multiRay(m, d, self._pnt, self._vec.reshape(-1), self._mask, 1, self.body, self._gid,
                           self._dist, None, len(self._dist), self.p.range_max)
        pend = self._pending
        self._rng.standard_normal(out=self._noise)
        np.multiply(self._noise, self.p.range_noise, out=pend)
        pend += self._dist
        pend[self._gid < 0] = np.inf
        self._pending_stamp = t
        self._rec_pose[0][:] = self._pnt
        self._rec_pose[1][:] = d.xmat[self.body]

    def deliver(self) -> None:
        """The pending scan reaches the controller (and the record)."""
        sc = self.scan
        sc.ranges[:] = self._pending
        sc.stamp = self._pending_stamp
        sc.seq += 1
        i = self.n_rec
        if i < len(self.rec_stamp):
            self.rec_ranges[i] = self._pending
            self.rec_stamp[i] = self._pending_stamp
            self.rec_origin[i] = self._rec_pose[0]
            self.rec_xmat[i] = self._rec_pose[1]
            self.n_rec = i + 1

    def record(self) -> dict[str, np.ndarray]:
        """The delivered scans: stamps [s], ranges [m] and the scanner's true world pose at each."""
        n = self.n_rec
        return {"scan_stamp": self.rec_stamp[:n], "scan_ranges": self.rec_ranges[:n],
                "scan_origin": self.rec_origin[:n], "scan_xmat": self.rec_xmat[:n], "scan_angles": self.angles}
