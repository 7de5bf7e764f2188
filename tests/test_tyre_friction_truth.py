"""Issue 12: physical tyres, isotropic friction, ground truth of the robot as built, falls vs scrapes, fixes."""
from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from pr_sim.experiment.params import resolve
from pr_sim.experiment.runner import execute, prepare
from pr_sim.sim.sensors import MEAS_FIELDS
from pr_sim.sim.tyre import TyreParams, contact_half_width, solref_for

ROOT = Path(__file__).resolve().parent.parent


def _settled(**ov):
    """Stand still (roll locked, noise-free) and return the run: the robot at rest on its tyres."""
    return execute("stand-still", {"duration": 2.0, "noise": False, "roll_controller": "none", "roll_lock": True, **ov},
                   from_text=False)


@pytest.mark.parametrize("k", [1.75e5, 6.0e4])
def test_static_deflection_is_load_over_stiffness(k: float) -> None:
    """Measured: the axle sinks by fz / k (the solref conversion holds for any k), 1-4 mm at the default."""
    run = _settled(tyre_stiffness=k)
    tr = run.trace
    last = slice(-300, None)
    fz = 0.5 * (tr["fz_left"][last] + tr["fz_right"][last])
    axle_z = run.result.qpos[last, 2]
    deflection = float(np.mean(0.10 - axle_z))
    assert deflection == pytest.approx(float(np.mean(fz)) / k, rel=0.03)
    if k == 1.75e5:
        assert 1.0e-3 <= deflection <= 4.0e-3


def test_stiffness_holds_after_a_payload_changes_the_masses() -> None:
    """mj_setConst changes the contact's effective mass; the tyre keeps its N/m (and carries the load)."""
    run = _settled(payload_mass=15.0, payload_height=0.55, payload_time=0.5)
    tr = run.trace
    last = slice(-300, None)
    fz = 0.5 * (tr["fz_left"][last] + tr["fz_right"][last])
    assert float(np.mean(fz)) == pytest.approx((36.0 + 15.0) * 9.81 / 2, rel=0.01)
    deflection = float(np.mean(0.10 - run.result.qpos[last, 2]))
    assert deflection == pytest.approx(float(np.mean(fz)) / 1.75e5, rel=0.03)


def test_solref_conversion_matches_mujoco_internals() -> None:
    """The compiled model's constraint rows carry K = k_s / imp^2 and B = b_s / imp (efc_KBIP)."""
    _, _, sim = prepare("stand-still", {})
    m, d = sim.model, sim.data
    mujoco.mj_forward(m, d)
    tyre = TyreParams()
    ks, bs = (-x for x in solref_for(tyre, float(m.body_invweight0[sim.handles.wheel_left_body, 0])))
    rows = [i for i in range(d.nefc) if d.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC
            and d.efc_KBIP[i, 0] > 0]
    assert rows
    for i in rows:
        assert d.efc_KBIP[i, 0] == pytest.approx(ks / tyre.impedance**2, rel=1e-9)
        assert d.efc_KBIP[i, 1] == pytest.approx(bs / tyre.impedance, rel=1e-9)


def _strip_contact(shape: str, gap: float) -> bool:
    """Does the left tyre touch a 2 cm high strip whose edge is ``gap`` beside the wheel's mid-plane?"""
    from pr_sim.sim import plant
    from pr_sim.sim.model import DEFAULT_SCENE, Handles, compile_spec, load_spec

    p = resolve({}, {"tyre_shape": shape}, from_text=False)
    spec = load_spec(DEFAULT_SCENE)
    plant.configure_tyres(spec, p)
    y_edge = 0.20 + gap
    spec.worldbody.add_geom(name="kerb_strip", type=mujoco.mjtGeom.mjGEOM_BOX, size=[2.0, 0.1, 0.01],
                            pos=[0.0, y_edge + 0.1, 0.01], contype=0, conaffinity=1)
    m = compile_spec(spec)
    plant.finish_model(m, Handles.resolve(m), p)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    strip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "kerb_strip")
    mujoco.mj_forward(m, d)
    return any(strip in (d.contact.geom[i][0], d.contact.geom[i][1]) for i in range(d.ncon))


def test_contact_stays_within_the_tyre_half_width() -> None:
    """A kerb strip 5 cm beside the wheel's mid-plane is not touched by the 0.05 m wide tyre; the old 0.2 m
    sphere touched it (the check is sharp), and the crowned tyre touches it when its edge is 1 cm away."""
    assert not _strip_contact("ellipsoid", 0.05)
    assert _strip_contact("sphere", 0.05)
    assert _strip_contact("ellipsoid", 0.01)
    assert contact_half_width(TyreParams(), 0.10, depth=1.0) <= 0.03


def test_strip_beside_the_path_changes_nothing_while_driving(tmp_path) -> None:
    """Driving straight with a strip edge 5 cm beside the left wheel: the trace is that of the flat floor."""
    toml = tmp_path / "beside.toml"
    # a 2 cm step lane whose centre is 9 cm outside the wheel: its inner edge is 5 cm beside the mid-plane
    toml.write_text('description = "strip beside the path"\n[params]\nduration = 3.0\nv_ref = 1.0\n'
                    'initial_speed = 1.0\n', encoding="utf-8")
    flat = execute(str(toml), {}, from_text=False)
    m0 = flat.sim.model
    # same run, with a box strip added beside the path through a user scene including the robot
    from pr_sim.models import DEFAULT_SCENE

    scene = tmp_path / "scene.xml"
    robot = DEFAULT_SCENE.parent / "robot.xml"
    src = DEFAULT_SCENE.read_text(encoding="utf-8").replace('file="robot.xml"', f'file="{robot}"')
    src = src.replace("</worldbody>", '<geom name="kerb_strip" type="box" size="20 0.1 0.01" pos="0 0.35 0.01" '
                      'contype="0" conaffinity="1"/>\n  </worldbody>')
    scene.write_text(src, encoding="utf-8")
    beside = execute(str(toml), {"model": str(scene)}, from_text=False)
    assert beside.sim.model.ngeom == m0.ngeom + 1
    for key in ("fz_left", "fz_right", "roll", "v"):
        assert np.array_equal(flat.trace[key], beside.trace[key]), key


def _edge_window(run, half: float = 0.15):
    x_edge = 1.11 + 0.5 + 2.275
    return np.abs(run.trace["base_x"] - x_edge) < half


def test_no_corner_chatter_and_plausible_landing_loads() -> None:
    """At 0.6 m/s over the bump's 3 cm box edge: no 1 ms alternation of the wheel load (the old sphere went
    0 <-> 200 N every step), and the landing peak stays a few times the static load (old: 28x)."""
    run = execute("bump", {"v_ref": 0.6, "initial_speed": 0.6, "duration": 8.5}, from_text=False)
    fz = run.trace["fz_left"]
    sel = _edge_window(run)
    d = np.diff(fz[sel])
    alternations = np.count_nonzero((d[:-1] * d[1:] < 0) & (np.abs(d[:-1]) > 20) & (np.abs(d[1:]) > 20))
    assert alternations <= 2
    static = float(np.median(fz[200:800]))
    after = (run.trace["base_x"] > 1.11 + 0.5 + 2.275) & (run.trace["base_x"] < 1.11 + 0.5 + 2.275 + 0.5)
    peak = float(fz[after].max())
    assert 1.5 * static < peak < 8.0 * static


def test_friction_rows_do_not_oscillate_at_rest() -> None:
    """Noise-free IMU on a robot standing still: a_y is flat (impratio 100 made it alternate by 0.44 m/s^2)."""
    run = _settled()
    ay = run.result.meas[1000:, MEAS_FIELDS.index("acc_y")]
    assert np.max(np.abs(ay)) < 0.01


HEADINGS = (0.0, math.pi / 4, math.pi / 2, 3 * math.pi / 4)


@pytest.mark.parametrize("yaw", HEADINGS)
def test_low_friction_turn_is_the_same_at_every_heading(yaw: float, run_scenario) -> None:
    """mu = 0.3 holds turn 1 (0.25 g at the cg) at every heading, with the same lean and a_y."""
    ref = run_scenario("flat-turn", friction=0.3)
    run = run_scenario("flat-turn", friction=0.3, initial_yaw=yaw)
    assert run.metrics["status"] == "ok"
    assert abs(run.metrics["steady_a_y_true"]) <= 0.05
    assert run.metrics["steady_roll"] == pytest.approx(ref.metrics["steady_roll"], abs=2e-3)
    assert run.metrics["steady_omega"] == pytest.approx(ref.metrics["steady_omega"], abs=0.01)
    # the robot really starts along that heading
    assert math.atan2(run.trace["base_y"][3000], run.trace["base_x"][3000]) == pytest.approx(
        math.atan2(math.sin(yaw), math.cos(yaw)), abs=0.02)


@pytest.mark.parametrize("yaw", (0.0, math.pi / 4))
def test_friction_below_the_turns_demand_slides_at_every_heading(yaw: float, run_scenario) -> None:
    """mu = 0.2 < 0.25 g cannot hold turn 1, whatever the heading (the friction limit is physical)."""
    run = run_scenario("flat-turn", friction=0.2, initial_yaw=yaw)
    assert run.metrics["status"] == "fell"


# ---------------------------------------------------------------------------
# Ground truth of the robot as built
# ---------------------------------------------------------------------------


def _independent_loaded_model(mass: float, height: float) -> mujoco.MjModel:
    """The scene with the payload as its own body welded to the upper body (not the simulator's edit)."""
    from pr_sim.sim.model import DEFAULT_SCENE

    spec = mujoco.MjSpec.from_file(str(DEFAULT_SCENE))
    upper = spec.body("upper")
    b = upper.add_body(name="payload", pos=[0.0, 0.0, height])
    b.mass = mass
    b.ipos = [0.0, 0.0, 0.0]
    b.inertia = [1e-9, 1e-9, 1e-9]
    b.explicitinertial = True
    return spec.compile()


def test_truth_under_payload_matches_an_independent_model() -> None:
    mass, height, t_load = 15.0, 0.55, 1.0
    # The roll-angle loop carries 15 kg through turn 1 (the paper's loop on compliant tyres is marginal with
    # this load until C_roll is redesigned: the truth under payload does not depend on which loop holds it).
    run = execute("flat-turn", {"duration": 9.0, "payload_mass": mass, "payload_height": height,
                                "payload_time": t_load, "noise": False, "roll_controller": "roll-angle"},
                  from_text=False)
    assert run.metrics["status"] == "ok"
    m2 = _independent_loaded_model(mass, height)
    d2 = mujoco.MjData(m2)
    upper = mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_BODY, "upper")
    tr, res = run.trace, run.result
    for k in (500, 4000, 8500):  # before and after loading
        d2.qpos[:] = res.qpos[k]
        mujoco.mj_kinematics(m2, d2)
        mujoco.mj_comPos(m2, d2)
        cg = d2.subtree_com[upper] if k >= t_load * 1000 else d2.xipos[upper]
        got = np.array([tr["cg_x"][k], tr["cg_y"][k], tr["cg_z"][k]])
        assert np.allclose(got, cg, atol=1e-9), k
    # h and J of the loaded upper body, independently: parallel axis over the two bodies
    M = 18.0 + mass
    h = (18.0 * 0.40 + mass * height) / M
    I_cg_xx = 0.32
    J = I_cg_xx + 18.0 * 0.40**2 + mass * height**2
    assert run.metrics["upper_mass"] == pytest.approx(M)
    assert run.metrics["cg_height"] == pytest.approx(h, rel=1e-9)
    assert run.metrics["roll_inertia"] == pytest.approx(J, rel=1e-9)
    assert tr["cg_height"][8500] == pytest.approx(h, abs=1e-6)
    assert tr["cg_height"][500] == pytest.approx(0.40, abs=1e-6)


def test_balance_angle_from_kinematics_matches_finite_differences(run_scenario) -> None:
    """a_cg (mj_objectAcceleration at the cg) against second differences of the recorded cg position."""
    run = run_scenario("flat-turn")
    tr = run.trace
    dt = 1e-3
    cg = np.stack([tr["cg_x"], tr["cg_y"]], axis=1)
    fd = (cg[2:] - 2 * cg[1:-1] + cg[:-2]) / dt**2  # acceleration at rows 1..n-2
    acc = np.stack([tr["a_cg_x"], tr["a_cg_y"]], axis=1)[1:-1]
    steady = tr["t"][1:-1] >= 10.0
    # the heading-left component, averaged over the steady window
    heading = np.stack([np.cos(np.unwrap(np.arctan2(np.gradient(tr["base_y"]), np.gradient(tr["base_x"])))),
                        np.sin(np.unwrap(np.arctan2(np.gradient(tr["base_y"]), np.gradient(tr["base_x"]))))],
                       axis=1)[1:-1]
    left = np.stack([-heading[:, 1], heading[:, 0]], axis=1)
    lat_fd = np.einsum("ij,ij->i", fd, left)[steady]
    lat = np.einsum("ij,ij->i", acc, left)[steady]
    assert np.mean(lat) == pytest.approx(np.mean(lat_fd), rel=5e-3)
    bal_fd = -math.atan2(np.mean(lat_fd), 9.81)
    assert run.metrics["steady_roll_balance"] == pytest.approx(bal_fd, abs=2e-3)
    # sample by sample the two agree to within the one-step offset of the command (not a filtered copy)
    err = acc[steady] - fd[steady]
    assert np.sqrt(np.mean(err**2)) < 0.2 * np.sqrt(np.mean((acc[steady] - acc[steady].mean(0)) ** 2)) + 0.05


def test_zmp_and_support_margin(run_scenario) -> None:
    """Standing: ZMP at the axle centre, margin 1. In turn 1 the ZMP moves outward (to -y, a left turn)."""
    still = run_scenario("stand-still")
    assert np.nanmax(np.abs(still.trace["zmp_y"][2000:])) < 0.01
    assert np.nanmean(still.trace["support_margin"][2000:]) == pytest.approx(1.0, abs=0.03)
    assert np.nanmean(np.abs(still.trace["zmp_x"][2000:])) < 2e-3  # under the axle
    turn = run_scenario("flat-turn")
    tr = turn.trace
    s = tr["t"] >= 10.0
    fl, fr = tr["fz_left"][s], tr["fz_right"][s]
    # the lateral ZMP is the load balance between the wheels, d/2 (fl - fr) / (fl + fr)
    assert np.mean(tr["zmp_y"][s]) == pytest.approx(np.mean(0.2 * (fl - fr) / (fl + fr)), abs=2e-3)
    assert np.all(tr["support_margin"][s] <= 1.0 + 1e-9)
    assert turn.metrics["min_support_margin"] == pytest.approx(float(np.nanmin(tr["support_margin"])))
    bump = run_scenario("bump")
    assert bump.metrics["min_support_margin"] == 0.0  # the left wheel leaves the ground off the edge


# ---------------------------------------------------------------------------
# Falls mean falls; the fixes
# ---------------------------------------------------------------------------


def test_housing_scrape_is_not_a_fall(tmp_path) -> None:
    """A full-width 4.5 cm kerb down at 0.5 m/s: the housing (3.9 cm clearance) scrapes the kerb's edge; the
    robot stays up, and that is a scrape, not a fall."""
    toml = tmp_path / "kerb.toml"
    toml.write_text('description = "kerb down"\n[params]\nduration = 5.0\nv_ref = 0.5\ninitial_speed = 0.5\n'
                    '[[terrain]]\nkind = "step"\nside = "both"\nstart = 1.5\nheight = -0.045\n', encoding="utf-8")
    run = execute(str(toml), {}, from_text=False)
    assert run.metrics["scrape_time"] > 0.0
    assert run.metrics["scrape_count"] >= 1
    assert run.metrics["status"] == "ok" and not run.metrics["fell"]


def test_spike_adds_its_magnitude_once_on_a_held_channel() -> None:
    """A 0.01 rad spike on the 100 Hz attitude output reads clean + 0.01 at every step of the fault window."""
    dist = ({"kind": "sensor", "channel": "att_roll", "fault": "spike", "t": 1.0, "duration": 0.1,
             "magnitude": 0.01},)
    from pr_sim.experiment.scenario import load

    sc = load("stand-still")
    from dataclasses import replace

    clean = execute(replace(sc, disturbances=()), {"duration": 1.3}, from_text=False)
    spiked = execute(replace(sc, disturbances=dist), {"duration": 1.3}, from_text=False)
    i = MEAS_FIELDS.index("att_roll")
    a, b = clean.result.meas[:, i], spiked.result.meas[:, i]
    win = slice(1000, 1100)
    # same plant until the fault, then the measurement differs by the magnitude (the loop reacts a little)
    assert np.allclose(b[:1000], a[:1000])
    held = b[win][::10] - a[win][::10]  # at the refreshes, before the controller's reaction matters
    assert np.allclose(held[:1], 0.01, atol=2e-4)
    step = np.diff(b[win])
    assert np.max(np.abs(step[np.arange(len(step)) % 10 != 9])) < 1e-12  # held: no accumulation between updates
    assert np.max(np.abs(b[win] - a[win])) < 0.012


def test_locked_robot_on_one_wheel_is_not_spun_by_the_yaw_loop() -> None:
    """bump-locked at 1.5 m/s over 2 cm: it stays up and the yaw loop does not spin it (was 5.5 rad/s)."""
    run = execute("bump-locked", {"v_ref": 1.5, "initial_speed": 1.5, "height": 0.02}, from_text=False)
    assert run.metrics["status"] == "ok"
    assert np.max(np.abs(run.trace["omega"])) < 1.0
    assert run.metrics["lift_time"] > 0.0  # it really was on one wheel


def test_both_wheels_off_the_ground_is_no_support(tmp_path) -> None:
    """A robot thrown off a 2 cm kerb's face at 1 m/s has no wheel loaded for tens of ms: the ZMP is undefined
    there (NaN rows), and the run's min_support_margin counts them as 0, so a 'margin >= x throughout'
    bound cannot pass over a jump."""
    import pr_sim

    text = (ROOT / "scenarios" / "straight.toml").read_text()
    kerb = '[[terrain]]\nkind = "step"\nside = "both"\nstart = 5.0\nheight = 0.02\nwidth = 0.10\n\n'
    f = tmp_path / "kerb.toml"
    f.write_text(text.replace("[bounds]", kerb + "[bounds]", 1))
    r = pr_sim.run(str(f), duration=8.0, steady_start=7.0)
    tr = r.trace
    off = (np.asarray(tr["fz_left"]) <= 0) & (np.asarray(tr["fz_right"]) <= 0)
    assert off.sum() >= 10, off.sum()  # at least 10 ms airborne
    assert np.all(np.isnan(np.asarray(tr["support_margin"])[off]))
    assert r.metrics["min_support_margin"] == 0.0
