"""The rigid-wheel check of docs/kerb-physics.md: a bare wheel (a mass at its axle, no pendulum, no motor) coasting
over the terrain library's 2 cm step, against the rigid-wheel theory.

``python -m pr_sim.bench.kerb_wheel`` prints, per speed and contact model, what the wheel does at the edge.

Theory (wheel radius r, kerb h, cos(alpha) = (r - h) / r; mass m at the axle, wheel inertia I about it,
mu = m / (m + I / r^2); rolling on the edge without slip):

* down: the axle circles the edge with v^2 = v0^2 + 2 mu g r (1 - cos(theta)), and leaves it where
  v^2 / r = g cos(theta): cos(theta_leave) = (v0^2 / (g r) + 2 mu) / (1 + 2 mu). It stays on the edge down to
  theta = alpha (and meets the lower level there) for v0 < sqrt(g r ((1 + 2 mu) cos(alpha) - 2 mu)).
* up, inelastic impact on the edge (angular momentum about the edge kept):
  v' = v0 (m cos(alpha) + I / r^2) / (m + I / r^2); the wheel stays on the edge if v'^2 / r < g cos(alpha) and
  coasts up if v'^2 / 2 > mu g h.

Contact models, both the penalty spring-damper of pr_sim/sim/tyre.py: ``rigid`` (:data:`RIGID_STIFFNESS`,
critically damped, restitution 0.13, at a 0.1 ms step: nearly rigid and inelastic) and ``tyre`` (the robot's
tyre, ``stiffness`` N/m and ``damping`` N s/m, default 175 kN/m and 1000 N s/m, at the robot's 1 ms step).
MuJoCo's default soft contact is not used for ``rigid``: its penetration is micrometres, where the convex
collider gets a mesh corner's normal wrong (:func:`corner_normal_errors`) and the wheel loses the edge for
single steps.

``--hops`` prints each tyre's restitution and hop threshold (:func:`restitution`, :func:`hop_threshold`),
``--corner-scan`` the collider's corner normals by penetration.
"""
from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

R, H, EDGE_X = 0.10, 0.02, 0.5
"""Wheel radius, kerb height [m], x of the edge [m]."""
MASS, WHEEL_IYY = 18.0, 0.012
"""Mass at the axle [kg] (half the robot's 36 kg) and the wheel's spin inertia [kg m^2] (the robot's wheel)."""
G = -float(mujoco.MjSpec().option.gravity[2])
"""Gravity [m/s^2]: MuJoCo's default, the bare wheel's model's."""
MIN_GAP = 0.003
"""A loss of all contact shorter than this [s] is counted as a flicker, not as leaving the ground."""
LANE_Y = 0.2
"""y of the bare wheel [m]: the terrain library's left lane (tread 0.4 m)."""
RIGID_STIFFNESS = 1.75e6
"""The ``rigid`` contact's stiffness [N/m] (0.1 mm under the static load; critically damped)."""


def theory_mu() -> float:
    """m / (m + I / r^2) of the bare wheel."""
    return MASS / (MASS + WHEEL_IYY / R**2)


def theory_down_leave_cos(v0: float) -> float:
    """cos(theta) where a rigid wheel coasting at ``v0`` [m/s] over the edge leaves it (> 1: at once)."""
    mu = theory_mu()
    return (v0**2 / (G * R) + 2 * mu) / (1 + 2 * mu)


def theory_down_limit() -> float:
    """Largest speed [m/s] at which a rigid wheel stays on the edge all the way down to the lower level."""
    mu, ca = theory_mu(), (R - H) / R
    return math.sqrt(G * R * ((1 + 2 * mu) * ca - 2 * mu))


def theory_up_after_impact(v0: float) -> float:
    """Axle speed [m/s] just after an inelastic impact on the edge at ``v0``."""
    ca, j = (R - H) / R, WHEEL_IYY / R**2
    return v0 * (MASS * ca + j) / (MASS + j)


def build(contact: str, direction: str, stiffness: float = 1.75e5, damping: float = 1000.0) -> mujoco.MjModel:
    """The bare wheel on the terrain library's step (``direction`` up or down) with contact model ``contact``."""
    from pr_sim.sim.terrain_library import add_features, validate
    from pr_sim.sim.tyre import TyreParams, impratio_for, solref_for

    spec = mujoco.MjSpec()
    spec.option.timestep = 1e-4 if contact == "rigid" else 1e-3
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], contype=0,
                            conaffinity=1)
    body = spec.worldbody.add_body(name="wheel", pos=[0, LANE_Y, R])
    body.add_joint(name="x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    body.add_joint(name="z", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    body.add_joint(name="spin", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    body.mass, body.inertia, body.explicitinertial = MASS, [WHEEL_IYY, WHEEL_IYY, WHEEL_IYY], True
    body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # the mass at the axle
    body.add_site(name="touch", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.115, 0, 0])
    tyre = body.add_geom(name="tyre", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=[R, R, 0.025],
                         quat=[math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0], contype=1, conaffinity=0,
                         condim=3, priority=1, friction=[1.0, 0.005, 0.0001], density=0.0)
    spec.add_sensor(name="fz", type=mujoco.mjtSensor.mjSENS_TOUCH, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="touch")
    feats = validate([{"kind": "step", "side": "both", "start": EDGE_X, "height": H if direction == "up" else -H,
                       "width": 0.10}], "kerb_wheel")
    add_features(spec, feats, tread=2 * LANE_Y, friction=1.0)
    m = spec.compile()
    if contact == "rigid":  # ten times the tyre's stiffness, critically damped: nearly rigid and inelastic
        stiffness = RIGID_STIFFNESS
        damping = 2.0 * math.sqrt(RIGID_STIFFNESS * MASS)
    tp = TyreParams(stiffness=stiffness, damping=damping)
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "tyre")
    m.geom_solimp[g] = [tp.impedance, tp.impedance, 0.001, 0.5, 2.0]
    inv = float(m.body_invweight0[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "wheel"), 0])
    m.geom_solref[g] = solref_for(tp, inv)
    m.opt.impratio = impratio_for(tp, inv, float(m.opt.timestep))
    return m


@dataclass
class WheelRun:
    """What the bare wheel did (SI units; angles in rad from vertical, measured about the edge)."""

    v0: float
    direction: str
    contact: str
    leave_theta: float
    """Angle of the axle about the edge when it first lost all contact for MIN_GAP or longer after touching the
    edge (nan: never)."""
    leave_speed: float
    """Axle speed then [m/s] (nan: never)."""
    air_s: float
    """Time with no contact at all, in runs of MIN_GAP or longer, after first touching the edge [s]."""
    climbed: bool
    """Up: the wheel ended on the upper level moving forward. Down: on the lower level."""
    after_impact_speed: float
    """Up: the axle's speed once the impact on the edge is over (the first step its velocity is within 5 deg of
    the tangent to its circle about the edge) [m/s] (nan: not found)."""
    flickers: int = 0
    """Runs without contact shorter than MIN_GAP (single-step losses of the edge contact, see the docs)."""


def coast(v0: float, direction: str, contact: str, **tyre: float) -> WheelRun:
    """Roll the bare wheel at ``v0`` [m/s] at the edge (no torque) and watch it cross."""
    m = build(contact, direction, **tyre)
    d = mujoco.MjData(m)
    d.qpos[0] = EDGE_X - 0.3
    mujoco.mj_forward(m, d)
    for _ in range(int(0.3 / m.opt.timestep)):  # settle on the tyre at rest
        mujoco.mj_step(m, d)
        d.qvel[0] = d.qvel[2] = 0.0
    d.qvel[:] = [v0, 0.0, v0 / R]
    dt, ca = m.opt.timestep, (R - H) / R
    z_edge = H if direction == "up" else 0.0  # the edge's height relative to the start level
    touched, after = False, math.nan
    gap: list[tuple[float, float]] = []  # (theta, speed) at each step of the current run without contact
    gaps: list[tuple[int, float, float]] = []  # (steps, theta, speed) of each run without contact
    steps = int((0.6 / max(v0, 0.05)) / dt)
    for _ in range(steps):
        mujoco.mj_step(m, d)
        x, z, vx, vz = float(d.qpos[0]) - EDGE_X, float(d.qpos[1]) + R, float(d.qvel[0]), float(d.qvel[1])
        on = float(d.sensordata[0]) > 0.0
        theta = math.atan2(x, z - z_edge)
        near = (direction == "up" and -R < x < 0.0) or (direction == "down" and 0.0 <= x < R * math.sqrt(1 - ca**2))
        touched = touched or (on and near)
        if direction == "up" and touched and math.isnan(after) and x < 0 and vx > 0 and abs(
                math.atan2(vz, vx) - math.atan2(-x, z - z_edge)) < math.radians(5):
            after = math.hypot(vx, vz)
        if touched and not on:
            gap.append((theta, math.hypot(vx, vz)))
        elif gap:
            gaps.append((len(gap), *gap[0]))
            gap = []
    if gap:
        gaps.append((len(gap), *gap[0]))
    n_min = int(round(MIN_GAP / dt))
    real = [g for g in gaps if g[0] >= n_min]
    leave = (real[0][1], real[0][2]) if real else (math.nan, math.nan)
    air = sum(g[0] for g in real) * dt
    flickers = sum(1 for g in gaps if g[0] < n_min)
    x, z = float(d.qpos[0]) - EDGE_X, float(d.qpos[1]) + R
    level = H if direction == "up" else -H
    climbed = x > 0.1 and abs(z - R - level) < 0.005
    return WheelRun(v0, direction, contact, leave[0], leave[1], air, climbed, after, flickers)


def restitution(contact: str, v_in: float = 0.3, **tyre: float) -> float:
    """Coefficient of restitution of the contact model: the bare wheel dropped on flat ground at ``v_in`` [m/s]
    without gravity; rebound speed / impact speed."""
    m = build(contact, "up", **tyre)
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    d.qpos[0] = EDGE_X - 0.4
    d.qpos[1] = 0.002
    d.qvel[1] = -v_in
    touched = False
    for _ in range(int(0.5 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        on = float(d.sensordata[0]) > 0.0
        touched = touched or on
        if touched and not on:
            return float(d.qvel[1]) / v_in
    return math.nan


def hop_threshold(stiffness: float = 1.75e5, damping: float = 1000.0) -> float:
    """Smallest downward speed [m/s] which, given to the bare wheel resting on flat ground on the tyre, makes it
    leave the ground for MIN_GAP or longer (bisection to 1 mm/s): the normal impact speed above which the tyre
    hops, with the full weight as preload."""
    def hops(vn: float) -> bool:
        m = build("tyre", "up", stiffness=stiffness, damping=damping)
        d = mujoco.MjData(m)
        d.qpos[0] = EDGE_X - 0.4
        for _ in range(300):
            mujoco.mj_step(m, d)
        d.qvel[1] = -vn
        run = 0
        for _ in range(int(0.3 / m.opt.timestep)):
            mujoco.mj_step(m, d)
            run = run + 1 if float(d.sensordata[0]) <= 0.0 else 0
            if run * m.opt.timestep >= MIN_GAP:
                return True
        return False

    lo, hi = 0.0, 4.0
    while hi - lo > 0.001:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if hops(mid) else (mid, hi)
    return hi


def corner_normal_errors(penetration: float, n: int = 3000, seed: int = 0) -> int:
    """How many of ``n`` random poses of the tyre on the step-down edge's corner (axle 0.5-55 mm past the edge, at
    ``penetration`` [m] into the corner, random spin) get a contact normal more than 0.05 off the radial one
    from MuJoCo's convex collider (ellipsoid against the prism mesh)."""
    m = build("rigid", "down")
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    bad = 0
    for _ in range(n):
        dx = float(rng.uniform(0.0005, 0.055))
        th = math.asin(dx / R)
        d.qpos[:] = [EDGE_X + dx, (R - penetration) * math.cos(th) - R, float(rng.uniform(0.0, 2.0 * math.pi))]
        mujoco.mj_forward(m, d)
        cs = [c for c in d.contact[:d.ncon] if (m.geom(c.geom2).name or "").startswith("terrain_left")]
        if not cs or abs(float(cs[0].frame[2]) + math.cos(th)) > 0.05:
            bad += 1
    return bad


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pr_sim.bench.kerb_wheel", description=__doc__.split("\n")[0])
    ap.add_argument("--speeds", default="0.3,0.5,0.6,0.7,0.8,0.9,1.0,1.1,1.2")
    ap.add_argument("--contact", action="append", default=None)
    ap.add_argument("--corner-scan", action="store_true", help="count wrong corner normals by penetration")
    ap.add_argument("--hops", action="store_true", help="the tyre's hop threshold for a few stiffness/damping")
    a = ap.parse_args(argv)
    if a.hops:
        for k, c in ((1.75e5, 1000.0), (1.0e5, 1000.0), (1.75e5, 2000.0), (1.75e5, 3000.0)):
            print(f"k {k:.3g} N/m, c {c:.0f} N s/m: restitution {restitution('tyre', 0.3, stiffness=k, damping=c):.3f}, "
                  f"hops above a normal impact speed of {hop_threshold(k, c):.3f} m/s")
        return
    if a.corner_scan:
        for pen in (1e-7, 1e-6, 1e-5, 1e-4, 1e-3):
            print(f"penetration {pen:.0e} m: {corner_normal_errors(pen)} of 3000 corner poses with a wrong normal")
        return
    print(f"rigid-wheel theory: mu {theory_mu():.4f}, down limit {theory_down_limit():.3f} m/s, "
          f"up stays on the edge below {math.sqrt(G * R * (R - H) / R) / theory_up_after_impact(1.0):.3f} m/s, "
          f"coasts up above {math.sqrt(2 * theory_mu() * G * H) / theory_up_after_impact(1.0):.3f} m/s")
    for contact in a.contact or ["rigid", "tyre"]:
        print(f"{contact}: restitution {restitution(contact):.3f} at 0.3 m/s, {restitution(contact, 0.1):.3f} at 0.1 m/s")
    print("| v0 [m/s] | dir | contact | leaves at theta [deg] (theory) | speed then [m/s] | airborne [s] | "
          "reached the other level | after impact [m/s] (theory) | flickers |")
    print("|---|---|---|---|---|---|---|---|---|")
    for contact in a.contact or ["rigid", "tyre"]:
        for direction in ("down", "up"):
            for v in (float(s) for s in a.speeds.split(",")):
                w = coast(v, direction, contact)
                c = theory_down_leave_cos(v) if direction == "down" else math.nan
                th = math.degrees(math.acos(c)) if direction == "down" and c <= 1 else math.nan
                print(f"| {v:.2f} | {direction} | {contact} | {math.degrees(w.leave_theta):+.1f} ({th:.1f}) | "
                      f"{w.leave_speed:.3f} | {w.air_s:.4f} | {w.climbed} | {w.after_impact_speed:.3f} "
                      f"({theory_up_after_impact(v):.3f}) | {w.flickers} |", flush=True)


if __name__ == "__main__":
    main()
