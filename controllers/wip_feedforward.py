"""C_WIP's reference feed-forward: the pitch and torque that make the robot follow a speed trajectory.

The sagittal model of :func:`pr_sim.design.lqr.reduced_models` (q = (phi,
psi): world wheel angle, pitch) is M q'' + D q' - K q = B u with B = (1, -1):
the wheel torque acts between wheels and body, so their sum carries no
torque and

    (m11 + m12) phi'' + (m12 + m22) psi'' - k22 psi = 0.

To accelerate at phi'' = a / r the body must lean forward by psi; with a
quasi-static lean psi_qs = (m11 + m12) / k22 * phi'' this reads

    psi - psi'' / w^2 = psi_qs,        w^2 = k22 / (m12 + m22),

the non-minimum-phase zero of the plant from torque to speed (w = 4.2 rad/s
here): causally the lean can only start once the acceleration has begun, so
a speed loop without feed-forward lags by about 2 / w (0.5 s) and overshoots
when the reference stops rising. The bounded solution is the two-sided
exponential smoothing of psi_qs with time constant 1 / w (the same
structure as the cart-table ZMP preview of C_roll): its causal half is a
first-order filter of the past, its anticausal half needs the speed
references about 1 s ahead, which :class:`pr_sim.interface.Preview` gives
(the whole timeline in open-loop scenarios, the follower's own plan when it
follows a person). Then

    psi_ref = P + F,  psi_ref' = w (F - P),  psi_ref'' = w^2 (psi_ref - psi_qs),
    u_ff = m11 phi_ref'' + m12 psi_ref'' + d (phi_ref' - psi_ref')

is an exact trajectory of the linear model, and C_WIP's LQR only acts on the
deviation from it. Without a preview the anticausal half holds the present
acceleration (computed from the differenced reference).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pr_sim.interface import Preview


@dataclass(frozen=True)
class WipFeedforward:
    """Model numbers of the feed-forward (from :func:`pr_sim.design.lqr.wip_feedforward`)."""

    m11: float
    """Wheel-angle row of the reduced mass matrix [kg m^2]."""
    m12: float
    """Coupling of wheel angle and pitch [kg m^2]."""
    d: float
    """Wheel-joint viscous damping [N m s / rad]."""
    lean_per_alpha: float
    """Quasi-static pitch per wheel angular acceleration, (m11 + m12) / k22 [rad / (rad/s^2)]."""
    w: float
    """The zero sqrt(k22 / (m12 + m22)) [rad/s]."""
    horizon: float = 1.5
    """How far ahead the preview is used [s] (beyond it the last value is held)."""
    smoothing: float = 0.0
    """Time constant of a first-order low-pass on the previewed half, read that much further ahead [s]: an
    online preview (the follower's) changes in steps when it is replanned, and k_pitch (about 460 N m/rad)
    would pass a step of the planned lean straight to the wheel torque."""


def anticausal(x: np.ndarray, w: float, dt_p: float, a_past: float, horizon: float) -> tuple[list[float], list[float]]:
    """The anticausal half of the two-sided smoothing psi - psi'' / w^2 = x over a preview sampled every ``dt_p`` [s]
    (``w`` [rad/s]; ``a_past`` the causal half's factor; beyond ``horizon`` [s] the last value is held): (F, x) as
    lists, F[j] the anticausal sum from sample j on."""
    n = len(x)
    a_p = math.exp(-w * dt_p)
    c_p = (1.0 - a_p) / (1.0 + a_past)
    N = max(1, round(horizon / dt_p))
    G = np.empty(n)
    accu = c_p * x[-1] / (1.0 - a_p)
    G[-1] = accu
    xl = x.tolist()
    for j in range(n - 2, -1, -1):
        accu = c_p * xl[j] + a_p * accu
        G[j] = accu
    if N < n:
        aN = a_p ** N
        G[:n - N] = G[:n - N] - aN * G[N:] + aN * c_p / (1.0 - a_p) * x[N:]
    return G.tolist(), xl


class PitchPlan:
    """The pitch trajectory psi_ref (and its rates) and the torque u_ff for C_WIP, one step per control period."""

    def __init__(self, ff: WipFeedforward, wheel_radius: float, dt: float) -> None:
        self.ff = ff
        self.r = wheel_radius
        self.dt = dt
        self._a = math.exp(-ff.w * dt)
        self._c = (1.0 - self._a) / (1.0 + self._a)
        self._alpha = dt / (ff.smoothing + dt) if ff.smoothing > 0 else 1.0
        self.reset()

    def reset(self) -> None:
        self._past = 0.0
        self._x_prev = 0.0
        self._v_prev = math.nan
        self._version = -1
        self._pv: Preview | None = None
        self._F: list[float] = []
        self._X: list[float] = []
        self._pt0, self._pdt = 0.0, 1.0
        self._fut_f = self._x_f = 0.0
        self.psi_ref = self.psi_dot_ref = self.u_ff = 0.0

    def _plan(self, pv: Preview) -> None:
        n = pv.n
        v = np.asarray(pv.v_ref[:n], dtype=float)
        dt_p = pv.dt
        acc = np.gradient(v, dt_p) if n >= 2 else np.zeros(n)
        x = self.ff.lean_per_alpha * acc / self.r
        self._F, self._X = anticausal(x, self.ff.w, dt_p, self._a, self.ff.horizon)
        self._pt0, self._pdt = pv.t0, dt_p
        self._version, self._pv = pv.version, pv

    def _future(self, t: float, v_ref: float, pv: Preview | None) -> tuple[float, float]:
        """(anticausal half, quasi-static lean now) at time t [s]."""
        if pv is None or pv.version == 0 or pv.n < 2 or pv.v_ref is None:
            vp = self._v_prev
            acc = 0.0 if math.isnan(vp) else (v_ref - vp) / self.dt
            self._v_prev = v_ref
            x = self.ff.lean_per_alpha * acc / self.r
            return x / (1.0 + self._a), x
        if pv.version != self._version or pv is not self._pv:
            self._plan(pv)
        F, X = self._F, self._X
        s = (t - self._pt0) / self._pdt
        if s <= 0.0:
            return F[0], X[0]
        i = int(s)
        if i >= len(F) - 1:
            return F[-1], X[-1]
        f = s - i
        return F[i] + f * (F[i + 1] - F[i]), X[i] + f * (X[i + 1] - X[i])

    def update(self, t: float, v_ref: float, pv: Preview | None) -> None:
        """Advance to time t [s]: sets ``psi_ref`` [rad], ``psi_dot_ref`` [rad/s] and ``u_ff`` [N m]."""
        future, x = self._future(t + self.ff.smoothing, v_ref, pv)
        al = self._alpha
        self._fut_f += al * (future - self._fut_f)
        self._x_f += al * (x - self._x_f)
        future, x = self._fut_f, self._x_f
        past = self._a * (self._past + self._c * self._x_prev)
        self._past, self._x_prev = past, x
        ff = self.ff
        w = ff.w
        psi = past + future
        psi_dot = w * (future - past)  # d/dt of the two halves: P' = -w P + ..., F' = w F - ...
        psi_dd = w * w * (psi - x)
        alpha = x / ff.lean_per_alpha if ff.lean_per_alpha else 0.0
        self.psi_ref, self.psi_dot_ref = psi, psi_dot
        self.u_ff = ff.m11 * alpha + ff.m12 * psi_dd + ff.d * (v_ref / self.r - psi_dot)
