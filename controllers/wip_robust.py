"""C_WIP for baggage (issue 13): the same state feedback as :mod:`.wip`, gains that hold 0-20 kg, cg 0.3-0.8 m.

The nominal C_WIP's LQR is designed on the unloaded robot; with 15-20 kg at 0.8 m its pitch loop is
unstable (rigid-rolling model: slowest closed-loop pole +1.7 and +3.2 1/s) and the loaded robot pitches
over in every manoeuvre. :data:`ENVELOPE_GAINS` is the same LQR (the same Bryson weights) designed on
the envelope's heaviest, highest corner, 20 kg at 0.8 m (:func:`pr_sim.design.wip_envelope.design_envelope_wip`):
its slowest pole is -1.2 1/s or faster at every grid point, unloaded included. Frozen here because a
block may not import the design layer; ``tests/test_baggage_wip.py`` checks the numbers against the design.

Selected by the parameter ``wip_design = "envelope"`` (the default ``"nominal"`` is C_WIP as before).
"""
from __future__ import annotations

from dataclasses import replace
from pr_sim.controllers.wip import WipParams

ENVELOPE_GAINS = (-687.984, -17.8502, -184.519, -156.805)
"""(k_pitch [N m/rad], k_wheel_rate [N m s/rad], k_pitch_rate [N m s/rad], k_int [N m/m]) designed on
20 kg at 0.8 m; the nominal design (unloaded) is about (-463.4, -16.6, -102.3, -156.1)."""

DESIGNS = ("nominal", "envelope")
"""Values of the parameter ``wip_design``."""


def wip_params(nominal: WipParams, design: str) -> WipParams:
    """``nominal`` (from the unloaded LQR), or the same with :data:`ENVELOPE_GAINS` for ``"envelope"``."""
    if design == "nominal":
        return nominal
    if design != "envelope":
        raise ValueError(f"wip_design must be one of {', '.join(DESIGNS)}, got {design!r}")
    kp, kw, kd, ki = ENVELOPE_GAINS
    return replace(nominal, k_pitch=kp, k_wheel_rate=kw, k_pitch_rate=kd, k_int=ki)
