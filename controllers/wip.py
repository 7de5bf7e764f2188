"""C_WIP of Fig. 4: wheeled-inverted-pendulum pitch balance with forward-speed tracking.

State feedback on (pitch, world wheel rate, pitch rate, integral of the
speed error), gains from the LQR design in :mod:`pr_sim.design.lqr`.
Everything comes from the sensors: pitch from a complementary filter of
the pitch rate and the IMU's pitch output, the world wheel rate from the
encoders' mean speed plus the pitch rate (the encoders measure the wheels
relative to the pitching housing).

The pitch rate is the Z-Y-X Euler rate theta_dot = q cos(phi) - r sin(phi)
from the gyro's y' and z' rates and the IMU's roll phi: when the upper body
leans into a turn, its y' gyro also sees the yaw rate (Omega sin(phi), about
-0.4 rad/s in turn 1), which a plain integration of gyro_y would take for
pitching.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pr_sim.controllers.wip_feedforward import PitchPlan, WipFeedforward
from pr_sim.interface import Measurements, Preview, RobotInfo


@dataclass(frozen=True)
class WipParams:
    """Gains (from :func:`pr_sim.design.lqr.design_wip`) and the pitch-filter time constant."""

    k_pitch: float
    """[N m / rad]"""
    k_wheel_rate: float
    """[N m s / rad]"""
    k_pitch_rate: float
    """[N m s / rad]"""
    k_int: float
    """[N m / m]"""
    wheel_radius: float
    """Nominal r [m]."""
    dt: float
    """Control period [s]."""
    pitch_filter_tau: float = 0.2
    """Complementary-filter crossover time constant [s]: gyro above, attitude output below."""
    int_limit: float = 0.5
    """Anti-windup clamp on the speed-error integral [m]."""
    feedforward: WipFeedforward | None = None
    """Reference feed-forward (the lean and torque of the speed trajectory, :mod:`.wip_feedforward`); None: off."""


class WipController:
    """Block C_WIP: v_ref [m/s] -> tau_v [N m] (discrete, one update per control period).

    Signals: ``v_est`` (forward speed from the encoders [m/s]) and ``pitch_est``
    (the complementary filter's pitch [rad]).
    """

    signals = ("v_est", "pitch_est")

    def __init__(self, p: WipParams) -> None:
        self.p = p
        self._alpha = p.pitch_filter_tau / (p.pitch_filter_tau + p.dt)
        self.probe = [0.0, 0.0]
        self._plan = PitchPlan(p.feedforward, p.wheel_radius, p.dt) if p.feedforward is not None else None
        self.preview: Preview | None = None
        """The references to come (set by the diagram; used by the feed-forward)."""
        self._clear()

    def reset(self, robot: RobotInfo) -> None:
        """Clear the state (the gains and the nominal r come from the design, see :class:`WipParams`)."""
        self._clear()

    def _clear(self) -> None:
        self.probe[0] = self.probe[1] = 0.0
        self.pitch = 0.0
        """Filtered pitch estimate [rad]."""
        self.v = 0.0
        """Forward speed estimate from the encoders [m/s]."""
        self._int = 0.0
        self._init = False
        self._roll, self._cos, self._sin = 0.0, 1.0, 0.0
        if self._plan is not None:
            self._plan.reset()

    def update(self, s: Measurements, v_ref: float) -> float:
        p = self.p
        if not self._init:
            self.pitch = s.att_pitch
            self._init = True
        a = self._alpha
        roll = s.att_roll
        if roll != self._roll:  # the attitude output refreshes at 100 Hz: recompute only then
            self._roll, self._cos, self._sin = roll, math.cos(roll), math.sin(roll)
        pitch_rate = s.gyro_y * self._cos - s.gyro_z * self._sin
        self.pitch = a * (self.pitch + pitch_rate * p.dt) + (1.0 - a) * s.att_pitch
        wheel_rate = 0.5 * (s.wheel_speed_left + s.wheel_speed_right) + pitch_rate
        self.v = p.wheel_radius * wheel_rate
        pr = self.probe
        pr[0] = self.v
        pr[1] = self.pitch
        i = self._int + (self.v - v_ref) * p.dt
        self._int = max(-p.int_limit, min(p.int_limit, i))
        plan = self._plan
        if plan is None:
            return -(p.k_pitch * self.pitch + p.k_wheel_rate * (wheel_rate - v_ref / p.wheel_radius)
                     + p.k_pitch_rate * pitch_rate + p.k_int * self._int)
        plan.update(s.t, v_ref, self.preview)
        return plan.u_ff - (p.k_pitch * (self.pitch - plan.psi_ref)
                            + p.k_wheel_rate * (wheel_rate - v_ref / p.wheel_radius)
                            + p.k_pitch_rate * (pitch_rate - plan.psi_dot_ref) + p.k_int * self._int)
