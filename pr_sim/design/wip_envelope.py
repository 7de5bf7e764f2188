"""C_WIP for the baggage envelope: one LQR that keeps the pitch loop stable over 0-20 kg, cg 0.3-0.8 m.

Measured (rigid-rolling reduction of the MuJoCo model, :func:`pr_sim.design.lqr.reduced_models`, with the
baggage box on the upper body): the nominal LQR (designed on the unloaded robot) leaves the loaded
robot's pitch loop *unstable* at 15 kg and 20 kg at 0.8 m (slowest closed-loop pole +1.8 and +3.2 1/s:
the sagittal gravity stiffness k22 is 70.6 N m/rad unloaded, 188 and 228 N m/rad there, and the nominal
k_pitch, 463 N m/rad, is too small for the heavier pendulum). The same Bryson weights applied to the
heaviest, highest corner (20 kg at 0.8 m) give gains that keep every grid point stable (slowest pole
-1.1 1/s or faster over 0-20 kg x 0.3-0.8 m): :func:`design_envelope_wip`, checked by
:func:`envelope_poles`. The numbers are frozen in :mod:`pr_sim.controllers.wip_robust` (blocks may not
import the design layer); ``tests/test_baggage_wip.py`` checks they match this design.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import mujoco
import numpy as np

from pr_sim.design.lqr import WipWeights, _zoh, design_wip, reduced_models, sagittal_system
from pr_sim.sim.model import Handles, model_facts
from pr_sim.sim.payload import Payload, PayloadEvent

DESIGN_CORNER = (20.0, 0.8)
"""Baggage (mass [kg], cg height above the roll axis [m]) the envelope's C_WIP is designed on."""
MASSES = (0.0, 5.0, 10.0, 15.0, 20.0)
HEIGHTS = (0.3, 0.55, 0.8)


def loaded_model(m: mujoco.MjModel, mass: float, height: float, offset_y: float = 0.0) -> mujoco.MjModel:
    """A copy of ``m`` with a default baggage box of ``mass`` [kg] at ``height`` [m] on the upper body."""
    out = m.__copy__()
    if mass > 0:
        Payload(out, Handles.resolve(out).upper).apply(out, PayloadEvent(0.0, "load", mass, height, offset_y))
        mujoco.mj_setConst(out, mujoco.MjData(out))
    return out


def design_envelope_wip(m: mujoco.MjModel, dt: float, corner: Sequence[float] = DESIGN_CORNER,
                        w: WipWeights = WipWeights()) -> tuple[float, float, float, float]:
    """(k_pitch, k_wheel_rate, k_pitch_rate, k_int): the nominal LQR's weights on the loaded ``corner``."""
    return design_wip(loaded_model(m, *corner), dt, w)


def envelope_poles(m: mujoco.MjModel, dt: float, gains: Sequence[float],
                   grid: Iterable[tuple[float, float]] | None = None) -> dict[tuple[float, float], float]:
    """Real part of the slowest closed-loop pole [1/s] (> 0: unstable) of C_WIP ``gains`` at each grid point."""
    K = np.asarray(gains, float)[None, :]
    r = model_facts(m).wheel_radius
    pts = grid if grid is not None else [(0.0, HEIGHTS[0])] + [(a, b) for a in MASSES[1:] for b in HEIGHTS]
    out = {}
    for mass, height in pts:
        sag, _ = reduced_models(loaded_model(m, mass, height))
        Ad, Bd = _zoh(*sagittal_system(sag, r), dt)
        z = np.linalg.eigvals(Ad - Bd @ K).astype(complex)
        out[(mass, height)] = float(np.log(z).real.max() / dt)
    return out
