"""A downward-looking range finder on the upper body's front: it sees the ground ahead (a kerb edge before the wheels).

The planar scanner (:mod:`pr_sim.sim.lidar`) lies at the upper body's height
and sees only the person's legs: it cannot see a 2 cm kerb. This second
sensor casts a fan of beams in the upper body's x'z' plane, pointing
forward and down (depression angles ``angle_min`` .. ``angle_max`` below
x'), from ``forward`` ahead of and ``height`` above the roll axis (the same
mount as the scanner), with ``mujoco.mj_multiRay`` on the ground's geom
group (0: floor and terrain; the upper body excluded; the beams pass in
front of the wheels and the housing). On flat ground and level it hits
0.3-1.5 m ahead. Every ``interval_steps`` control periods it casts, adds
Gaussian range noise (its own random stream: the scanner's noise is
unchanged), and the result reaches the controller ``delay_steps`` later as
:attr:`pr_sim.interface.Measurements.ground`, a :class:`~pr_sim.interface.Scan`
whose beam i points ``angle_min + i * angle_increment`` *below* x' in the
x'z' plane. Nothing is cast between scans; arrays are preallocated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from pr_sim.interface import Scan


@dataclass(frozen=True)
class GroundRangerParams:
    """Settings (SI units). Defaults: 24 beams 12-47 deg below the body's x' axis, 100 Hz, 5 ms delay, 2 mm noise."""

    angle_min: float = math.radians(12.0)
    """Depression of beam 0 below x' [rad] (about 1.5 m ahead on flat ground)."""
    angle_increment: float = math.radians(1.5)
    """Angle between beams [rad]."""
    n_beams: int = 24
    interval_steps: int = 10
    """Cast interval in control periods (10 = 100 Hz)."""
    delay_steps: int = 5
    """Delay from casting to the controller seeing it, in control periods (< interval)."""
    range_noise: float = 0.002
    """Range noise, 1 sigma [m]."""
    range_max: float = 3.0
    """Beams that hit nothing within this report inf [m]."""
    height: float = 0.22
    forward: float = 0.14
    """Mount above / ahead of the roll axis along z' / x' [m] (the scanner's)."""


class GroundRanger:
    """:meth:`fire` casts, :meth:`deliver` hands the result to :attr:`scan` (the controller's view)."""

    def __init__(self, p: GroundRangerParams, body: int, seed: int) -> None:
        self.p = p
        self.body = body
        n = p.n_beams
        a = p.angle_min + p.angle_increment * np.arange(n)
        self._dirs = np.stack([np.cos(a), np.zeros(n), -np.sin(a)], axis=1)  # body frame
        self._vec = np.zeros((n, 3))
        self._dist = np.zeros(n)
        self._gid = np.zeros(n, dtype=np.int32)
        self._noise = np.zeros(n)
        self._pending = np.full(n, np.inf)
        self._stamp = -1.0
        self._pnt = np.zeros(3)
        self._off = np.array([p.forward, 0.0, p.height])
        self._mask = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)
        self._rng = np.random.default_rng([seed, 0x6A0D])
        self.scan = Scan(angle_min=p.angle_min, angle_increment=p.angle_increment, range_max=p.range_max,
                         height=p.height, forward=p.forward, ranges=np.full(n, np.inf))

    def fire(self, m: mujoco.MjModel, d: mujoco.MjData, t: float) -> None:
        """Cast the beams from the sensor's pose now [t: s]."""
        R = d.xmat[self.body].reshape(3, 3)
        np.dot(R, self._off, out=self._pnt)
        self._pnt += d.xpos[self.body]
        np.dot(self._dirs, R.T, out=self._vec)
        mujoco.mj_multiRay(m, d, self._pnt, self._vec.reshape(-1), self._mask, 1, self.body, self._gid,
                           self._dist, None, len(self._dist), self.p.range_max)
        self._rng.standard_normal(out=self._noise)
        np.multiply(self._noise, self.p.range_noise, out=self._pending)
        self._pending += self._dist
        self._pending[self._gid < 0] = np.inf
        self._stamp = t

    def deliver(self) -> None:
        sc = self.scan
        sc.ranges[:] = self._pending
        sc.stamp = self._stamp
        sc.seq += 1
