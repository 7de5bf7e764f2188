"""Tyres with a physical radial stiffness [N/m] and damping [N s/m], and isotropic friction.

MuJoCo's contacts are soft constraints, not springs. For one constraint row
with impedance ``imp`` (solimp), direct solref (-k_s, -b_s) and the row's
approximate inverse mass ``A`` (``efc_diagA``; for a tyre on static ground it
is the wheel body's translational ``body_invweight0``), MuJoCo 4.0.1 computes
(read back from ``efc_KBIP``: K = k_s / imp^2, B = b_s / imp)

    aref = -B v - K imp r,   R = (1 - imp) / imp * A,   f = (aref - a0) / (A_true + R)

(r the signed penetration, v its rate, a0 the unconstrained acceleration).
With a small impedance R is much larger than A_true, and the normal force
becomes a penalty spring-damper independent of the configuration:

    f = (-b_s v - k_s r) / ((1 - imp) A)  (+ imp / (1 - imp) * (-a0) / A: about 1 % of the load)

so a tyre of radial stiffness k and damping c needs

    k_s = k (1 - imp) A,   b_s = c (1 - imp) A.

With the impedance near 1 (the old tyre: 0.99) MuJoCo instead follows aref
almost exactly: the static deflection is (1 - imp) g / (imp^2 K) whatever the
load's mass (4.8 um), and the contact's natural frequency is not sqrt(k/m).
``imp`` = 0.01 here: the model then differs from a physical spring-damper by
about 1 % (the a0 term and the effective mass m / (1 - imp)).

The friction rows share the impedance and the damping B = b_s / imp, and
have no spring: their reference acceleration is -B v_slip. The elliptic
cone's ``impratio`` sets their regulariser, R_friction = R_normal / impratio,
so their effective impedance is d_f = 1 / (1 + x) with
x = (1 - imp) / (imp impratio), and one step changes the slip velocity by the
factor 1 - d_f B dt. With d_f B dt > 2 that factor is below -1: the friction
oscillates at half the sample rate, bounded only by the cone. Measured with
impratio 100 (a first guess to make friction stiff): a_y alternating by
+/-0.44 m/s^2 every step on a robot standing still (noise-free IMU), which the
roll loop took for a signal. So :func:`impratio_for` sets impratio for
d_f B dt = :data:`FRICTION_STEP_GAIN` = 0.5 (the slip halves each step, no
oscillation). Under a steady tangential load the tyre then creeps at about
2 dt a0 (a0 the tangential acceleration the load would give the contact's
effective mass): 8 mm/s at the 35 N a wheel drives in straight running, less
than a real tyre's 1-3 % slip at 1 m/s.

A changes with the model's masses (``mj_setConst`` after a payload): call
:func:`set_contact_params` again so the tyre keeps its N/m.

Numbers (defaults): k = 175 kN/m and c = 1000 N s/m. Static wheel load
36 kg x g / 2 = 176.6 N, so the static deflection is 1.01 mm: the stiff end of
the 40-200 kN/m (1-4 mm) of a small 0.2 m tyre, i.e. a solid (non-pneumatic)
rubber or polyurethane tyre rather than a pneumatic one. The robot bouncing on
its tyres (18 kg per wheel) has omega_n = sqrt(k / m) = 98.6 rad/s (15.7 Hz);
c = 1000 N s/m is a damping ratio of 0.28 there, a loss factor
eta = c omega_n / k = 0.56: a high-hysteresis elastomer (tan delta of
polyurethane and filled rubbers spans about 0.1-0.6 at these frequencies).

Why the stiff, lossy end: with a 100 kN/m, c = 400 N s/m tyre (a pneumatic-like
1.8 mm, eta = 0.3) the paper's roll loop with the designed gains limit-cycles
at rest (about 4 Hz plus 56 Hz, roll 0.15 rad): the linearised loop is unstable,
|L| crossing 1 again near 25 rad/s, as the housing rolls and bounces on its
tyres and the pivot of the upper body is no longer the axle. No gain set on
the design grid meets the margins on that plant (``pr_sim.design.roll_design``);
the best found on a wider grid (a 3 Hz roll-off) is stable with 4.5 dB but
misses the bump's bounds. Even at these defaults the upward gain margin is
only 0.6-2.3 dB (at 24-25 rad/s; it was 8-11 dB with the rigid tyre). Redesigning C_roll for compliant tyres is open (see the issue's
closing note); these defaults are the softest tyre on which the paper's
experiments still pass.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco

from pr_sim.sim.model import Handles

TYRE_SHAPES = ("ellipsoid", "cylinder", "sphere")
FRICTION_STEP_GAIN = 0.5
"""d_f B dt of the tyres' friction rows: the fraction of the slip velocity removed per step (see above)."""
MAX_IMPRATIO = 100.0


@dataclass(frozen=True)
class TyreParams:
    """The tyres' contact model (SI units)."""

    stiffness: float = 1.75e5
    """Radial stiffness of one tyre [N/m]."""
    damping: float = 1000.0
    """Radial damping of one tyre [N s/m]."""
    friction: float = 1.0
    """Sliding friction coefficient mu between tyre and ground (isotropic: elliptic cone)."""
    shape: str = "ellipsoid"
    """Collision shape: ``ellipsoid`` (radius r in the wheel plane, ``half_width`` across: a crowned tyre),
    ``cylinder`` (flat tread, ``half_width`` half-length) or ``sphere`` (radius r, 2 r wide: the old tyre)."""
    half_width: float = 0.025
    """Half-width of the collision shape across the wheel plane [m] (the drawn tyre is 0.05 m wide)."""
    impedance: float = 0.01
    """MuJoCo solimp of the tyre contacts (constant): small = penalty spring-damper."""


def configure_spec(spec: mujoco.MjSpec, tyre: TyreParams, tyre_names: tuple[str, ...]) -> None:
    """Shape, impedance and friction of the tyre geoms; elliptic cone. Before compiling.

    The solref (which needs the compiled model's inverse masses) is set by
    :func:`set_contact_params` after compiling.
    """
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    for name in tyre_names:
        g = spec.geom(name)
        if g is None:
            continue
        r = float(g.size[0])
        if tyre.shape == "ellipsoid":
            g.type, g.size = mujoco.mjtGeom.mjGEOM_ELLIPSOID, [r, r, tyre.half_width]
        elif tyre.shape == "cylinder":
            g.type, g.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [r, tyre.half_width, 0.0]
        else:
            g.type, g.size = mujoco.mjtGeom.mjGEOM_SPHERE, [r, 0.0, 0.0]
        imp = tyre.impedance
        g.solimp = [imp, imp, 0.001, 0.5, 2.0]
        g.priority = 1
        g.condim = 3
        g.friction = [tyre.friction, 0.005, 0.0001]


def solref_for(tyre: TyreParams, inv_mass: float) -> tuple[float, float]:
    """Direct solref (-k_s, -b_s) [1/s^2, 1/s] giving ``tyre.stiffness`` N/m and ``tyre.damping`` N s/m.

    ``inv_mass``: the contact row's approximate inverse mass A [1/kg] (the wheel's
    ``body_invweight0[:, 0]`` against static ground).
    """
    scale = (1.0 - tyre.impedance) * inv_mass
    return -tyre.stiffness * scale, -tyre.damping * scale


def impratio_for(tyre: TyreParams, inv_mass: float, dt: float) -> float:
    """The elliptic cone's impratio that gives the tyres' friction rows d_f B dt = FRICTION_STEP_GAIN."""
    imp = tyre.impedance
    b_dt = -solref_for(tyre, inv_mass)[1] / imp * dt  # B dt
    x = b_dt / FRICTION_STEP_GAIN - 1.0
    if x <= 0.0:
        return MAX_IMPRATIO
    return min(MAX_IMPRATIO, max(1.0, (1.0 - imp) / (imp * x)))


def set_contact_params(m: mujoco.MjModel, h: Handles, tyre: TyreParams) -> None:
    """Write each tyre geom's solref, and impratio, from the compiled model's inverse masses (again after
    mj_setConst)."""
    inv = []
    for geom, body in ((h.tyre_left, h.wheel_left_body), (h.tyre_right, h.wheel_right_body)):
        inv.append(float(m.body_invweight0[body, 0]))
        m.geom_solref[geom] = solref_for(tyre, inv[-1])
    m.opt.impratio = impratio_for(tyre, max(inv), float(m.opt.timestep))


def static_deflection(total_mass: float, tyre: TyreParams, g: float) -> float:
    """Static deflection of each of two tyres carrying ``total_mass`` [m]: m g / (2 k), g the model's gravity."""
    return total_mass * g / (2.0 * tyre.stiffness)


def contact_half_width(tyre: TyreParams, radius: float, depth: float = 0.0) -> float:
    """How far from the wheel's mid-plane the collision shape reaches at ``depth`` above its lowest point [m]."""
    z = radius - depth
    if tyre.shape == "sphere":
        return math.sqrt(max(0.0, radius**2 - z**2))
    if tyre.shape == "cylinder":
        return tyre.half_width
    return tyre.half_width * math.sqrt(max(0.0, 1.0 - (z / radius) ** 2))
