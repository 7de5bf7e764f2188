"""An opt-in C_WIP wrapper that does not drive the wheels up a kerb's face (docs/kerb-physics.md; a prototype).

When a tyre strikes a kerb's face its speed drops within a few milliseconds (1.0 to 0.6 m/s in 10 ms at a 2 cm
kerb). C_WIP's speed loop answers with full forward torque (20 N m per wheel within 12 ms), and the tyre's
friction at the edge then pushes the wheel along the edge's tangent, up and off it. :class:`ImpactCappedWip`
watches the speed C_WIP estimates from the encoders (nothing else: no ground truth, no range finder); when it
falls faster than ``decel`` it caps C_WIP's output at ``cap`` for ``hold`` seconds (braking stays free).

Not in any built-in diagram: install it on a built Fig. 4 controller with :func:`install` (the default C_WIP is
unchanged; a diagram with it has no compiled twin and runs in Python).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pr_sim.interface import Measurements, RobotInfo


@dataclass(frozen=True)
class ImpactCapParams:
    """When and how much the drive is capped (SI units)."""

    decel: float = 6.0
    """Deceleration of C_WIP's speed estimate over ``window`` that marks an impact [m/s^2] (on flat ground at
    1 m/s the estimate's 5 ms differences stay within 1.2 m/s^2)."""
    window: float = 0.005
    """Span over which the deceleration is measured [s]."""
    cap: float = 5.0
    """Largest C_WIP output while capped [N m] (C_WIP's own output saturates at 20 N m per wheel)."""
    hold: float = 0.15
    """How long the cap lasts after an impact [s]."""


class ImpactCappedWip:
    """C_WIP (a :class:`~pr_sim.controllers.wip.WipController`: ``update(meas, v_ref) -> tau_v``, its speed
    estimate ``v`` and ``p.dt``) whose drive is capped after an impact. Signals: the inner block's (the diagram
    counted them when it was built); :attr:`impacts` counts the impacts."""

    def __init__(self, inner: Any, p: ImpactCapParams | None = None) -> None:
        self.inner = inner
        self.p = p or ImpactCapParams()
        self.signals = tuple(getattr(inner, "signals", ()))
        self.probe = getattr(inner, "probe", [])
        self._clear()

    def _clear(self) -> None:
        self._v: list[float] = []
        self._until = -1.0
        self.impacts = 0
        """Impacts detected since the last reset."""

    @property
    def preview(self) -> Any:
        return getattr(self.inner, "preview", None)

    @preview.setter
    def preview(self, value: Any) -> None:
        if hasattr(self.inner, "preview"):
            self.inner.preview = value

    def reset(self, robot: RobotInfo) -> None:
        self.inner.reset(robot)
        self._clear()

    def update(self, s: Measurements, v_ref: float) -> float:
        u = float(self.inner.update(s, v_ref))
        p = self.p
        n = max(1, round(p.window / self.inner.p.dt))
        self._v.append(float(self.inner.v))
        if len(self._v) > n + 1:
            del self._v[0]
        if s.t > self._until and len(self._v) == n + 1 and (self._v[0] - self._v[-1]) / (n * self.inner.p.dt) > p.decel:
            self.impacts += 1  # one cap per impact: a stall that goes on decelerating is not extended
            self._until = s.t + p.hold
        return min(u, p.cap) if s.t <= self._until else u


def install(controller: Any, p: ImpactCapParams | None = None) -> ImpactCappedWip:
    """Wrap a built Fig. 4 controller's C_WIP (before its first step); returns the wrapper."""
    w = ImpactCappedWip(controller.wip, p)
    controller.wip = w
    blocks = list(controller.blocks)
    blocks[blocks.index(w.inner)] = w
    controller.blocks = tuple(blocks)
    return w
