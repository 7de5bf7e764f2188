"""What limits the speed at which the robot crosses a 2 cm kerb (docs/kerb-physics.md): the rigid-wheel theory, which
a stiff, critically damped bare wheel reproduces; the robot's tyre, whose restitution bounces the wheel off the face
and off the lower level where the rigid wheel stays down; the terrain's prism meshes, which behave as boxes."""
from __future__ import annotations

import math

import pytest

from pr_sim.bench import kerb, kerb_wheel

ALPHA = math.acos((kerb_wheel.R - kerb_wheel.H) / kerb_wheel.R)
"""Angle about the edge at which the wheel first touches it (from vertical) [rad]."""


def kelvin_voigt_restitution(zeta: float) -> float:
    """Coefficient of restitution of a linear spring-damper contact of damping ratio ``zeta`` < 1/sqrt(2) that
    only pushes: it lets go when k x + c x' = 0."""
    s = math.sqrt(1.0 - zeta**2)
    phi = math.pi + math.atan(-2.0 * zeta * s / (1.0 - 2.0 * zeta**2))  # omega_d t at separation
    return -math.exp(-zeta * phi / s) * (math.cos(phi) - zeta / s * math.sin(phi))


@pytest.mark.parametrize("v0", [0.8, 0.9])
def test_rigid_wheel_leaves_the_edge_where_theory_says(v0: float) -> None:
    """Stepping down faster than the rigid limit, the stiff bare wheel leaves the edge where v^2 / r = g cos(theta)
    with the speed it gained falling around it: cos(theta) and the speed then within 5 % of the theory."""
    w = kerb_wheel.coast(v0, "down", "rigid")
    c = kerb_wheel.theory_down_leave_cos(v0)
    assert c < 1.0 and v0 > kerb_wheel.theory_down_limit()
    assert math.cos(w.leave_theta) == pytest.approx(c, rel=0.05)
    assert w.leave_speed == pytest.approx(math.sqrt(kerb_wheel.G * kerb_wheel.R * c), rel=0.05)


@pytest.mark.parametrize("v0", [0.5, 0.6])
def test_rigid_wheel_stays_on_the_edge_below_the_limit(v0: float) -> None:
    """Below sqrt(g r ((1 + 2 mu) cos(alpha) - 2 mu)) (0.65 m/s, not the sqrt(g r cos(alpha)) = 0.89 m/s that
    forgets the speed gained around the edge) the stiff bare wheel steps down without leaving the ground."""
    assert v0 < kerb_wheel.theory_down_limit()
    w = kerb_wheel.coast(v0, "down", "rigid")
    assert w.air_s == 0.0 and math.isnan(w.leave_theta)
    assert w.climbed


@pytest.mark.parametrize("v0", [0.6, 0.8, 1.0])
def test_rigid_wheel_impact_on_the_face_keeps_the_momentum_about_the_edge(v0: float) -> None:
    """Stepping up, the stiff, critically damped wheel's speed after the impact is the inelastic impact's
    v0 (m cos(alpha) + I / r^2) / (m + I / r^2) within 5 %."""
    w = kerb_wheel.coast(v0, "up", "rigid")
    assert w.after_impact_speed == pytest.approx(kerb_wheel.theory_up_after_impact(v0), rel=0.05)


def test_the_tyre_contact_is_a_kelvin_voigt_contact() -> None:
    """The robot's tyre (175 kN/m, 1000 N s/m on the bare wheel's 18 kg: damping ratio 0.28) restitutes the
    linear spring-damper's e(zeta) within 5 %, at 0.1 and 0.3 m/s; the stiff critically damped contact under 0.2."""
    zeta = 1000.0 / (2.0 * math.sqrt(1.75e5 * kerb_wheel.MASS))
    e = kelvin_voigt_restitution(zeta)
    for v in (0.1, 0.3):
        assert kerb_wheel.restitution("tyre", v) == pytest.approx(e, rel=0.05)
    assert kerb_wheel.restitution("rigid") < 0.2


@pytest.mark.parametrize(("v0", "direction"), [(0.7, "up"), (0.5, "down")])
def test_the_tyre_bounces_where_the_rigid_wheel_stays_down(v0: float, direction: str) -> None:
    """Coasting bare wheels, no pendulum, no motor: at 0.7 m/s up (under the rigid limit 1.09 m/s) the robot's tyre
    leaves the edge for over 10 ms, the stiff inelastic one stays on it; at 0.5 m/s down (under 0.65 m/s) the tyre
    bounces off the lower level, the stiff one stays down."""
    tyre = kerb_wheel.coast(v0, direction, "tyre")
    rigid = kerb_wheel.coast(v0, direction, "rigid")
    assert tyre.air_s > 0.010
    assert rigid.air_s == 0.0


def test_the_robot_steps_up_half_a_metre_per_second_with_both_wheels_down() -> None:
    """The open-loop window: at 0.5 m/s up both wheels stay on the ground (margin >= 0.5), and the edge's contact
    force pushes along the radius, within 3 deg of alpha from vertical."""
    c = kerb.crossing(0.5, "up")
    assert c.status == "ok"
    assert c.both_off_s == 0.0 and c.margin >= 0.5
    assert c.edge_normal_deg == pytest.approx(math.degrees(ALPHA), abs=3.0)


def test_the_robot_bounces_off_the_face_at_1_m_s_with_or_without_its_torque() -> None:
    """At 1.0 m/s up both wheels leave the ground for over 50 ms; with C_WIP's output zeroed at the edge (the
    wheels coast) still over 30 ms: C_WIP's drive torque adds to the bounce but does not make it."""
    c = kerb.crossing(1.0, "up")
    z = kerb.crossing(1.0, "up", "zero")
    assert c.both_off_s > 0.050
    assert z.both_off_s > 0.030
    assert z.both_off_s < c.both_off_s


@pytest.mark.parametrize(("v", "direction"), [(0.7, "up"), (0.5, "down")])
def test_the_prism_kerb_behaves_as_a_box_kerb(v: float, direction: str) -> None:
    """The terrain library's prism meshes against MuJoCo boxes of the same kerb: both wheels off the ground for the
    same time within 10 ms, peak wheel loads within 10 %."""
    mesh = kerb.crossing(v, direction)
    box = kerb.crossing(v, direction, "box")
    assert mesh.both_off_s > 0.0
    assert abs(mesh.both_off_s - box.both_off_s) <= 0.010
    assert box.peak_load_N == pytest.approx(mesh.peak_load_N, rel=0.10)


def test_a_nearly_inelastic_tyre_steps_down_to_the_rigid_limit() -> None:
    """Stepping down at 0.6 m/s (under the rigid limit 0.65 m/s) the robot leaves the ground on its tyre (1000 N s/m)
    but not on a nearly critically damped one (3000 N s/m, restitution 0.16): the restitution lowers the limit."""
    v = 0.6
    assert v < kerb_wheel.theory_down_limit()
    default = kerb.crossing(v, "down")
    damped = kerb.crossing(v, "down", "c=3000")
    assert default.both_off_s > 0.010
    assert damped.both_off_s == 0.0 and damped.margin >= 0.5


def test_the_impact_cap_prototype_keeps_0_6_m_s_up_clean_and_sleeps_on_flat_ground() -> None:
    """The opt-in C_WIP impact cap (controllers/wip_impact.py, measurements only): at 0.6 m/s up, where C_WIP alone
    lets the wheels leave the ground, both stay down with margin >= 0.5; driving straight on flat ground it never
    fires."""
    import pr_sim
    from pr_sim.controllers.wip_impact import install

    plain = kerb.crossing(0.6, "up")
    capped = kerb.crossing(0.6, "up", "impact-cap")
    assert plain.both_off_s > 0.005 and plain.margin < 0.5
    assert capped.status == "ok" and capped.both_off_s == 0.0 and capped.margin >= 0.5
    sim = pr_sim.load("straight", engine="python", duration=6.0)
    w = install(sim.controller)
    sim.run()
    assert w.impacts == 0
