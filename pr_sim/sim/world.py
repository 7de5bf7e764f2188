"""What moves in the world besides the robot: the walking person, and the range finder that sees it.

The loop calls :meth:`World.tick` at the control steps it asks for (its
return value is the next one), before sampling the sensors: the person's
mocap bodies move at ``person_stride`` (100 Hz by default), the range finder
casts a scan every ``interval_steps`` and delivers it ``delay_steps`` later.
Between those steps the loop does nothing for the world.
"""
from __future__ import annotations

import mujoco
import numpy as np

from pr_sim.sim.ground_ranger import GroundRanger
from pr_sim.sim.lidar import Lidar
from pr_sim.sim.person import Person


class World:
    """The person (optional) and the range finder (optional), stepped by the loop."""

    def __init__(self, person: Person | None, lidar: Lidar | None, dt: float, person_stride: int = 10,
                 dropout: tuple[int, int] = (-1, -1), ground: GroundRanger | None = None) -> None:
        self.person, self.lidar, self.dt = person, lidar, dt
        self.ground = ground
        """The downward range finder (None: not fitted), see :mod:`pr_sim.sim.ground_ranger`."""
        self._g_fire = 0 if ground else -1
        self._g_deliver = -1
        self.dropout = dropout
        """[first, last) control steps during which no scan reaches the controller (a dropout fault)."""
        self.person_stride = person_stride
        self._next_person = 0
        self._next_fire = 0 if lidar else -1
        self._next_deliver = -1

    def tick(self, m: mujoco.MjModel, d: mujoco.MjData, k: int) -> int:
        """Do what is due at control step k; return the next step anything is due (-1: never)."""
        t = k * self.dt
        if self.person is not None and k >= self._next_person:
            self.person.place(d, t + self.dt)  # the pose the next instant's positions will carry
            self._next_person = k + self.person_stride
        lid = self.lidar
        if lid is not None:
            if k == self._next_deliver:
                if not self.dropout[0] <= k < self.dropout[1]:
                    lid.deliver()
                self._next_deliver = -1
            if k >= self._next_fire:
                lid.fire(m, d, t)
                self._next_fire = k + lid.p.interval_steps
                self._next_deliver = k + lid.p.delay_steps
        g = self.ground
        if g is not None:
            if k == self._g_deliver:
                g.deliver()
                self._g_deliver = -1
            if k >= self._g_fire:
                g.fire(m, d, t)
                self._g_fire = k + g.p.interval_steps
                self._g_deliver = k + g.p.delay_steps
        due = [s for s in (self._next_person if self.person else -1, self._next_fire, self._next_deliver,
                           self._g_fire, self._g_deliver) if s >= 0]
        return min(due) if due else -1

    def start(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """Place the person at t = 0 and recompute positions (before the first sample)."""
        if self.person is not None:
            self.person.place(d, 0.0)

    def record(self) -> dict[str, np.ndarray]:
        return self.lidar.record() if self.lidar is not None else {}
