"""The follower's speed plan: a reference model between the follower's speed demand and C_WIP.

C_WIP lags a new acceleration by about 2 / w = 0.48 s (w = 4.19 rad/s, the
pendulum's right-half-plane zero; docs/wip-feedforward.md): a causal speed
loop cannot start to accelerate before it has leaned forward, and it can
only lean forward by first rolling back. Its reference feed-forward
(:mod:`pr_sim.controllers.wip_feedforward`) removes that lag for a
reference whose future it is given. A demand replanned every 10 ms from a
noisy gap has no such future: handed to C_WIP through a rate limiter, its
planned lean chattered and saturated the wheel torque.

So the follower drives a reference model with its demand, a second-order
system with bounded acceleration and jerk,

    a_dem = clip(k_v (v_dem(t) - v), +-accel),   a' = clip((a_dem - a) / tau_a, +-jerk),   v' = a,

integrated at the control rate, and gives C_WIP the model's speed v as
v_ref, together with the model's own future (:meth:`SpeedPlan.predict`)
as the preview. Two things make that future what the plan then does:

* **commitment**: a demand takes effect ``commit`` seconds after it is
  given, so the next ``commit`` seconds of the plan are fixed when they are
  previewed (without it each replan moved the planned lean in steps: the
  wheel torque saturated 0.1 s per run and the robot ran 0.4 m/s ahead of
  its plan at start-up);
* **the demand's rate**: a demand comes with the rate at which it is
  expected to change (the person's acceleration), extrapolated for
  ``rate_horizon`` seconds.

C_WIP's feed-forward then plans its lean from it, and the robot's speed
follows the plan (measured in docs/follow.md).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SpeedPlanParams:
    """The reference model's settings (SI units)."""

    k_v: float = 2.5
    """Acceleration demanded per m/s of speed error [1/s]."""
    tau_a: float = 0.15
    """The acceleration follows its demand with this time constant [s]."""
    accel: float = 1.5
    """Largest |acceleration| [m/s^2]."""
    jerk: float = 8.0
    """Largest |jerk| [m/s^3]."""
    v_max: float = 1.9
    """Largest speed [m/s] (the plan never reverses: v >= 0)."""
    commit: float = 0.0
    """A demand takes effect this long after it is given [s] (the plan is fixed that far ahead)."""
    rate_horizon: float = 1.0
    """A demand's announced rate of change is extrapolated this far, then held [s]."""


class SpeedPlan:
    """(v, a) of the reference model; :meth:`step` once per control period, :meth:`predict` for the preview.

    A demand given by :meth:`set_demand` takes effect ``commit`` seconds later: the plan over the next ``commit``
    seconds is then fixed, and the preview of it is exact (what C_WIP's feed-forward needs to lean in time)."""

    def __init__(self, p: SpeedPlanParams, dt: float) -> None:
        self.p = p
        self.dt = dt
        self.reset()

    def reset(self) -> None:
        self.v = self.a = 0.0
        self._t = 0.0
        self._active = (0.0, 0.0, 0.0)  # (time it took effect [s], demand [m/s], rate [m/s^2])
        self._queue: deque[tuple[float, float, float]] = deque()

    def set_demand(self, demand: float, rate: float = 0.0) -> None:
        """A new speed demand [m/s], expected to change at ``rate`` [m/s^2]; in effect from ``commit`` s on."""
        self._queue.append((self._t + self.p.commit - 1e-9, demand, rate))

    def step(self) -> float:
        """Advance one control period; returns v [m/s]."""
        q = self._queue
        while q and q[0][0] <= self._t:
            self._active = q.popleft()
        p, h = self.p, self.dt
        e = self._active
        demand = max(0.0, min(p.v_max, e[1] + e[2] * min(self._t - e[0], p.rate_horizon)))
        a_dem = max(-p.accel, min(p.accel, p.k_v * (demand - self.v)))
        a = self.a + max(-p.jerk * h, min(p.jerk * h, (a_dem - self.a) * h / max(p.tau_a, h)))
        v = self.v + a * h
        if v <= 0.0 and a < 0.0:
            v, a = 0.0, 0.0
        elif v >= p.v_max and a > 0.0:
            v, a = p.v_max, 0.0
        self.v, self.a = v, a
        self._t += h
        return v

    def predict(self, out: np.ndarray, dt_p: float, substeps: int = 4) -> None:
        """``out[i]`` = the model's speed at i * dt_p from now [m/s]: the committed demands, then the last one as
        announced (integrated in ``substeps`` steps per sample: 4 at 20 ms keep it within 0.5 cm/s of what
        :meth:`step` then does, at about 0.15 ms per call)."""
        p = self.p
        h = dt_p / substeps
        k_v, acc, jerk_h, v_max, rh = p.k_v, p.accel, p.jerk * h, p.v_max, p.rate_horizon
        tau = max(p.tau_a, h)
        v, a, t = self.v, self.a, self._t
        e0, d0, r0 = self._active
        pending = list(self._queue)
        k, n_pend = 0, len(pending)
        out[0] = v
        for i in range(1, len(out)):
            for _ in range(substeps):
                while k < n_pend and pending[k][0] <= t:
                    e0, d0, r0 = pending[k]
                    k += 1
                dt_e = t - e0
                demand = d0 + r0 * (dt_e if dt_e < rh else rh)
                demand = 0.0 if demand < 0.0 else (v_max if demand > v_max else demand)
                a_dem = k_v * (demand - v)
                a_dem = -acc if a_dem < -acc else (acc if a_dem > acc else a_dem)
                da = (a_dem - a) * h / tau
                a += -jerk_h if da < -jerk_h else (jerk_h if da > jerk_h else da)
                v += a * h
                if v <= 0.0 and a < 0.0:
                    v, a = 0.0, 0.0
                elif v >= v_max and a > 0.0:
                    v, a = v_max, 0.0
                t += h
            out[i] = v
