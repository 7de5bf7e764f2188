"""C_WIP for baggage (issue 13): the same state feedback as :mod:`.wip`, gains that hold 0-20 kg, cg 0.3-0.8 m.

The nominal C_WIP's LQR is designed on the unloaded robot; with 15-20 kg at 0.8 m its pitch loop is
unstable (rigid-rolling model: slowest closed-loop pole +1.7 and +3.2 1/s) and the loaded robot pitches
over in every manoeuvre. :data:`ENVELOPE_GAINS` is the same LQR (the same Bryson weights) designed on
the envelope's heaviest, highest corner, 20 kg at 0.8 m (:func:`pr_sim.design.wip_envelope.design_envelope_wip`):
its slowest pole is -1.2 1/s or faster at every grid point, unloaded included. Frozen here because a
block may not import the design layer; ``tests/test_baggage_wip.py`` checks the numbers against the design.

Stiffer pitch gains cost something on the light robot: with the envelope gains the lateral-accel roll loop
and the pitch loop couple in a steady turn (10 kg at 0.55 m, turn 1: a 0.5 Hz roll/pitch oscillation,
roll std 0.015 rad even with the true J in the roll loop, against 0.0026 with the nominal C_WIP). So
:class:`ScheduledWipController` blends the two designs on the roll loop's load estimate J_hat
(:mod:`.roll_adaptive`; sensors only): alpha = clip((J_hat - J_LIGHT) / (J_HEAVY - J_LIGHT), 0, 1),
gains = nominal + alpha (envelope - nominal). Every grid point stays stable with alpha off by +-0.3
(rigid-rolling model: slowest pole -1.6 1/s or faster; ``tests/test_baggage_wip.py``).

Selected by the parameter ``wip_design``: ``"nominal"`` (the default: C_WIP as before), ``"envelope"``
(fixed envelope gains), ``"scheduled"`` (the blend; needs a C_roll that exposes ``load_estimate``).
"""
from __future__ import annotations

from dataclasses import replace
from pr_sim.controllers.wip import WipController, WipParams
from pr_sim.interface import Measurements, RobotInfo

ENVELOPE_GAINS = (-687.984, -17.8502, -184.519, -156.805)
"""(k_pitch [N m/rad], k_wheel_rate [N m s/rad], k_pitch_rate [N m s/rad], k_int [N m/m]) designed on
20 kg at 0.8 m; the nominal design (unloaded) is about (-463.4, -16.6, -102.3, -156.1)."""

J_LIGHT = 6.5
"""J_hat at and below which the scheduled C_WIP uses the nominal gains [kg m^2] (10 kg at 0.55 m: 6.33)."""
J_HEAVY = 12.5
"""J_hat at and above which it uses the envelope gains [kg m^2] (15 kg at 0.8 m: 12.96)."""

DESIGNS = ("nominal", "envelope", "scheduled")
"""Values of the parameter ``wip_design``."""


def wip_params(nominal: WipParams, design: str) -> WipParams:
    """``nominal`` (from the unloaded LQR), or the same with :data:`ENVELOPE_GAINS` for ``"envelope"``."""
    if design == "nominal":
        return nominal
    if design not in DESIGNS:
        raise ValueError(f"wip_design must be one of {', '.join(DESIGNS)}, got {design!r}")
    return blend(nominal, 1.0)


def blend(nominal: WipParams, alpha: float) -> WipParams:
    """Gains nominal + alpha (envelope - nominal)."""
    kp, kw, kd, ki = ENVELOPE_GAINS
    return replace(nominal, k_pitch=nominal.k_pitch + alpha * (kp - nominal.k_pitch),
                   k_wheel_rate=nominal.k_wheel_rate + alpha * (kw - nominal.k_wheel_rate),
                   k_pitch_rate=nominal.k_pitch_rate + alpha * (kd - nominal.k_pitch_rate),
                   k_int=nominal.k_int + alpha * (ki - nominal.k_int))


class ScheduledWipController(WipController):
    """C_WIP with its gains blended between the nominal and the envelope design on a load estimate.

    ``source`` is the block that estimates the load (its ``load_estimate``: J_hat [kg m^2], updated by the
    roll loop). The gains are recomputed only when alpha moves by more than :attr:`step` (a few times at
    most per retune of the roll loop; no allocation on the other steps). Signal ``wip_alpha``.
    """

    signals = WipController.signals + ("wip_alpha",)
    step = 0.01

    def __init__(self, nominal: WipParams, source: object) -> None:
        if not hasattr(source, "load_estimate"):
            raise ValueError("wip_design = scheduled needs a roll controller with a load estimate "
                             "(roll_controller = lateral-accel-adaptive)")
        self.nominal = nominal
        self.source = source
        self.alpha = 0.0
        super().__init__(nominal)
        self.probe = [0.0, 0.0, 0.0]

    def reset(self, robot: RobotInfo) -> None:
        self.p = self.nominal
        self.alpha = 0.0
        super().reset(robot)
        self.probe[2] = 0.0

    def update(self, s: Measurements, v_ref: float) -> float:
        j = self.source.load_estimate
        a = (j - J_LIGHT) / (J_HEAVY - J_LIGHT)
        a = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
        if abs(a - self.alpha) > self.step or (a != self.alpha and a in (0.0, 1.0)):
            self.alpha = a
            self.p = blend(self.nominal, a)
            self.probe[2] = a
        return super().update(s, v_ref)
