"""The terrain library: every kind built, driven over, drawn, and refused when malformed."""
from __future__ import annotations

import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from pr_sim.errors import InputError
from pr_sim.experiment.runner import execute
from pr_sim.experiment.scenario import load
from pr_sim.sim.terrain_library import ground_height, terrain_geoms

HEAD = 'description = "terrain test"\n[params]\nduration = 6.0\nv_ref = 1.0\ninitial_speed = 1.0\n'

# kind -> (table, a point (x, side) and the ground height expected there [m])
KINDS = {
    "bump": ('kind = "bump"\nside = "left"\nstart = 1.0\nheight = 0.02\nlength = 1.0\nexit = "ramp"\n',
             [(1.25, "left", 0.01), (2.0, "left", 0.02), (2.75, "left", 0.01), (2.0, "right", 0.0)]),
    "ramp": ('kind = "ramp"\nside = "both"\nstart = 1.0\nheight = 0.03\nlength = 1.0\n',
             [(1.5, "left", 0.015), (4.0, "right", 0.03), (0.5, "left", 0.0)]),
    "step": ('kind = "step"\nside = "right"\nstart = 2.0\nheight = -0.02\n',
             [(1.0, "right", 0.0), (3.0, "right", -0.02), (3.0, "left", 0.0)]),
    "cross-slope": ('kind = "cross-slope"\nside = "both"\nstart = 1.0\nangle = 0.05\nlength = 3.0\n',
                    [(2.5, "left", 0.2 * math.tan(0.05)), (2.5, "right", -0.2 * math.tan(0.05))]),
    "rough": ('kind = "rough"\nside = "both"\nstart = 1.0\nrms = 0.003\ncorrelation = 0.1\nlength = 3.0\n', []),
    "friction": ('kind = "friction"\nside = "left"\nstart = 1.0\nmu = 0.1\nlength = 2.0\n',
                 [(2.0, "left", 0.004), (2.0, "right", 0.0)]),
}


def _scenario(tmp_path, name: str, tables: str, head: str = HEAD):
    p = tmp_path / f"{name}.toml"
    p.write_text(head + tables, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def driven(tmp_path_factory):
    """Each kind driven over at 1 m/s (one run per kind)."""
    tmp = tmp_path_factory.mktemp("terrain")
    return {k: execute(str(_scenario(tmp, k.replace("-", "_"), "[[terrain]]\n" + t)), {}, from_text=False)
            for k, (t, _) in KINDS.items()}


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_is_built_where_it_says(kind: str, driven) -> None:
    run = driven[kind]
    m = run.sim.model
    assert terrain_geoms(m), kind
    for x, side, z in KINDS[kind][1]:
        y = 0.2 if side == "left" else -0.2
        assert ground_height(m, x, y) == pytest.approx(z, abs=5e-4), (kind, x, side)


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_is_driven_over(kind: str, driven) -> None:
    """The robot crosses the feature: status ok, past its end, no scrape, no fall."""
    run = driven[kind]
    assert run.metrics["status"] == "ok", run.result.reason
    assert run.trace["base_x"][-1] > 4.5
    assert run.metrics["scrape_time"] == 0.0


def test_the_wheel_follows_the_ground(driven) -> None:
    """On the one-sided bump's plateau the axle is tilted by asin(h / d) (the ground really is there)."""
    run = driven["bump"]
    tr = run.trace
    on = (tr["base_x"] > 1.8) & (tr["base_x"] < 2.2)
    tilt = run.trace["roll"][on] - run.trace["roll_joint"][on]
    assert np.mean(tilt) == pytest.approx(math.asin(0.02 / 0.4), rel=0.1)


def test_rough_patch_has_the_asked_rms_and_shakes_the_wheels(driven) -> None:
    from pr_sim.sim.terrain_library import rough_field, validate

    f = validate([{"kind": "rough", "side": "both", "start": 1.0, "rms": 0.003, "correlation": 0.1,
                   "length": 3.0}], "t")[0]
    z = rough_field(f, 0.48)
    core = z[:, 20:-20]
    assert np.std(core) == pytest.approx(0.003, rel=0.25)
    assert z.min() == pytest.approx(0.0, abs=1e-12)
    assert np.array_equal(z, rough_field(f, 0.48))  # seeded
    tr = driven["rough"].trace
    on = (tr["base_x"] > 1.5) & (tr["base_x"] < 3.5)
    off = (tr["base_x"] > 0.2) & (tr["base_x"] < 0.9)
    assert np.std(tr["fz_left"][on]) > 3 * np.std(tr["fz_left"][off])


def test_friction_patch_uses_its_mu(driven) -> None:
    """On the plate the left tyre's contact has mu = 0.1; the right tyre, beside it, keeps the floor's 1.0."""
    run = driven["friction"]
    m, h = run.sim.model, run.sim.handles
    d = mujoco.MjData(m)
    mus = {}
    for lift, want in ((0.0, "right"), (0.004, "left")):  # resting on the floor (right), on the plate (left)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[0] = 2.0
        d.qpos[2] += lift
        mujoco.mj_forward(m, d)
        for i in range(d.ncon):
            g = set(d.contact.geom[i])
            side = "left" if h.tyre_left in g else ("right" if h.tyre_right in g else None)
            if side == want:
                mus.setdefault(side, set()).add(round(float(d.contact.friction[i][0]), 9))
    assert mus["left"] == {0.1}
    assert mus["right"] == {1.0}


def test_shorthand_bump_is_a_terrain_feature() -> None:
    """The existing terrain = "bump" parameters build the same strip; bump_exit = ramp ends it with a ramp."""
    from pr_sim.experiment.runner import prepare

    _, _, edge = prepare("bump", {})
    _, _, ramp = prepare("bump", {"bump_exit": "ramp"})
    x_end = 1.11 + 0.5 + 2.275
    assert ground_height(edge.model, x_end - 0.01, 0.2) == pytest.approx(0.03, abs=1e-4)
    assert ground_height(edge.model, x_end + 0.01, 0.2) == pytest.approx(0.0, abs=1e-4)
    assert ground_height(ramp.model, x_end + 0.25, 0.2) == pytest.approx(0.015, abs=2e-4)


def test_every_feature_is_drawn_in_the_recording(tmp_path) -> None:
    from test_recording import Rrd

    from pr_sim.experiment.record import record_runs

    tables = "".join(f"[[terrain]]\n{t}" for t in (
        KINDS["bump"][0], KINDS["rough"][0].replace("start = 1.0", "start = 3.5"),
        KINDS["friction"][0].replace("start = 1.0", "start = 7.0").replace('side = "left"', 'side = "right"')))
    run = execute(str(_scenario(tmp_path, "all", tables, HEAD.replace("6.0", "0.2"))), {}, from_text=False)
    rrd_path = tmp_path / "rec.rrd"
    record_runs([run], rrd_path)
    rrd = Rrd(rrd_path)
    m = run.sim.model
    drawn = " ".join(rrd.static)
    for g in terrain_geoms(m):
        assert f"geom_{m.geom(g).name}" in drawn or f"geom_{g}" in drawn, m.geom(g).name


BAD = [
    ('kind = "lava"\nside = "left"\nstart = 1.0\n', "unknown kind 'lava'"),
    ('kind = "step"\nside = "left"\nstart = 1.0\n', "needs field 'height'"),
    ('kind = "bump"\nside = "left"\nstart = 1.0\nheight = 0.02\n', "needs field 'length'"),
    ('kind = "ramp"\nside = "up"\nstart = 1.0\nheight = 0.02\nlength = 1.0\n', "field 'side' must be one of"),
    ('kind = "cross-slope"\nside = "both"\nstart = 1.0\nlength = 2.0\n', "needs field 'angle'"),
    ('kind = "rough"\nside = "both"\nstart = 1.0\nrms = 0.003\nlength = 2.0\n', "needs field 'correlation'"),
    ('kind = "friction"\nside = "left"\nstart = 1.0\nlength = 2.0\n', "needs field 'mu'"),
    ('kind = "friction"\nside = "left"\nstart = 1.0\nlength = 2.0\nmu = 0.1\ncolour = "red"\n',
     "unknown field 'colour'"),
    ('kind = "step"\nside = "left"\nstart = 1.0\nheight = 0.5\n', "out of range"),
    ('kind = "bump"\nside = "left"\nstart = 1.0\nheight = 0.02\nlength = 1.0\nexit = "cliff"\n',
     "field 'exit' must be one of"),
]


@pytest.mark.parametrize("table, message", BAD)
def test_malformed_feature_is_refused(table: str, message: str, tmp_path) -> None:
    with pytest.raises(InputError, match=message):
        load(str(_scenario(tmp_path, "bad", "[[terrain]]\n" + table)))


@pytest.mark.parametrize("a, b", [('"left"', '"left"'), ('"left"', '"both"'), ('"both"', '"right"')])
def test_overlap_on_one_side_is_refused(a: str, b: str, tmp_path) -> None:
    t = (f'[[terrain]]\nkind = "ramp"\nside = {a}\nstart = 1.0\nheight = 0.02\nlength = 2.0\n'
         f'[[terrain]]\nkind = "friction"\nside = {b}\nstart = 2.5\nmu = 0.2\nlength = 1.0\n')
    with pytest.raises(InputError, match="overlaps"):
        load(str(_scenario(tmp_path, "overlap", t)))


def test_features_on_different_sides_may_overlap(tmp_path) -> None:
    t = ('[[terrain]]\nkind = "ramp"\nside = "left"\nstart = 1.0\nheight = 0.02\nlength = 2.0\n'
         '[[terrain]]\nkind = "friction"\nside = "right"\nstart = 1.5\nmu = 0.2\nlength = 1.0\n')
    assert len(load(str(_scenario(tmp_path, "sides", t))).terrain) == 2


def test_cli_refuses_with_exit_2_and_one_line(tmp_path) -> None:
    p = _scenario(tmp_path, "cli", '[[terrain]]\nkind = "lava"\nside = "left"\nstart = 1.0\n')
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "pr_sim", "run", str(p), "--out", str(out), "--no-rerun"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "unknown kind 'lava'" in lines[0]
    assert not out.exists()


def test_one_sided_cross_slope_tilts_that_lane_only(tmp_path) -> None:
    t = '[[terrain]]\nkind = "cross-slope"\nside = "left"\nstart = 1.0\nangle = 0.1\nlength = 2.0\n'
    run = execute(str(_scenario(tmp_path, "crossl", t)), {}, from_text=False)
    m = run.sim.model
    hw = 0.04
    assert ground_height(m, 2.0, 0.2) == pytest.approx(math.tan(0.1) * hw, abs=2e-4)
    assert ground_height(m, 2.0, 0.2 + 0.03) - ground_height(m, 2.0, 0.2 - 0.03) == pytest.approx(
        math.tan(0.1) * 0.06, abs=2e-4)
    assert ground_height(m, 2.0, -0.2) == pytest.approx(0.0, abs=1e-6)
    assert run.metrics["status"] == "ok"


def test_height_field_keeps_the_tyre_stiffness() -> None:
    """A flat 1 cm height field under the tyre: the static deflection is the tyre's own, fz / k, at any grid
    phase (MuJoCo makes one contact per prism; the field's solref is divided by the calibrated factor)."""
    from pr_sim.experiment.params import resolve
    from pr_sim.sim import plant
    from pr_sim.sim.model import DEFAULT_SCENE, Handles, compile_spec, load_spec
    from pr_sim.sim.terrain_library import HFIELD_CELL, TERRAIN_PREFIX

    p = resolve({}, {}, from_text=False)
    spec = load_spec(DEFAULT_SCENE)
    plant.configure_tyres(spec, p)
    n = int(round(2.0 / HFIELD_CELL)) + 1
    spec.add_hfield(name="hf", size=[1.0, 1.0, 0.01, 0.005], nrow=n, ncol=n, userdata=[1.0] * (n * n))
    spec.worldbody.add_geom(name=TERRAIN_PREFIX + "rough_flat", type=mujoco.mjtGeom.mjGEOM_HFIELD,
                            hfieldname="hf", contype=0, conaffinity=1, priority=2)
    m = compile_spec(spec)
    m.hfield_data[:] = 1.0  # flat at 0.01 m (a constant field normalises to 0)
    h = Handles.resolve(m)
    plant.finish_model(m, h, p)
    d = mujoco.MjData(m)
    expected = 36.0 * 9.81 / 2 / p["tyre_stiffness"]
    for x0 in np.linspace(0.0, HFIELD_CELL, 4):
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[0], d.qpos[1], d.qpos[2] = x0, 0.003, d.qpos[2] + 0.01
        for _ in range(1500):  # held upright, settling on the field
            d.qvel[0:2] = 0.0
            d.qvel[3:6] = 0.0
            d.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
            mujoco.mj_step(m, d)
        assert 0.11 - d.qpos[2] == pytest.approx(expected, rel=0.06), x0
        assert d.ncon > 2  # several prisms do touch each tyre


def test_outward_makes_a_one_sided_feature_a_half_plane_on_its_side() -> None:
    """``outward``: a kerb down on the left is at -2 cm from its lane's inner edge (y 0.16 m, which the housing
    at |y| <= 0.15 m never overhangs) to 0.24 + 3 m; the right side and the middle stay at 0 (the level-0 ground
    beside a lowered floor is built per side); without ``outward`` the lane ends at 0.24 m as before."""
    import pr_sim

    def heights(outward: float) -> list[float]:
        sc = pr_sim.Scenario("outward", "a kerb down on the left", params={"duration": 1.0},
                             terrain=[{"kind": "step", "side": "left", "start": 1.0, "height": -0.02,
                                       "outward": outward}])
        m = pr_sim.load(sc).model
        return [round(ground_height(m, 2.0, y), 4) for y in (0.17, 0.2, 0.3, 3.2, 3.3, 0.0, -0.2, -3.0)]

    assert heights(3.0) == [-0.02, -0.02, -0.02, -0.02, 0.0, 0.0, 0.0, 0.0]
    assert heights(0.0) == [-0.02, -0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("height", [0.02, -0.02])
def test_outward_on_both_sides_is_a_kerb_across_the_street(height: float) -> None:
    """A step on ``both`` with ``outward`` = 10: the new level spans the lanes, the middle and 10 m beyond each
    lane's outer edge (a corner after it stays on it), and the old level stays before it; without ``outward`` the
    raised or lowered level is the lanes only (|y| <= 0.245 m for the default robot and lane)."""
    import pr_sim

    def heights(outward: float, beyond: float) -> list[float]:
        sc = pr_sim.Scenario("kerb", "a kerb across the street", params={"duration": 1.0},
                             terrain=[{"kind": "step", "side": "both", "start": 2.0, "height": height,
                                       "outward": outward}])
        m = pr_sim.load(sc).model
        return [round(ground_height(m, x, y), 4) for x, y in ((3.0, 0.0), (3.0, 0.2), (3.0, 5.0), (9.0, -8.0),
                                                              (3.0, beyond), (1.0, 0.0), (1.0, 5.0))]

    assert heights(10.0, 10.5) == [height, height, height, height, 0.0, 0.0, 0.0]
    assert heights(0.0, 0.5) == [height, height, 0.0, 0.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("table", [{"kind": "rough", "side": "left", "start": 1.0, "rms": 0.003,
                                    "correlation": 0.1, "length": 1.0, "outward": 1.0},
                                   {"kind": "step", "side": "left", "start": 1.0, "height": 0.02, "outward": -1.0}])
def test_outward_is_refused_where_it_means_nothing(table: dict) -> None:
    from pr_sim.sim.terrain_library import validate

    with pytest.raises(InputError, match="outward"):
        validate([table], "test")


def test_a_wide_cross_slope_is_one_plane_to_turn_on() -> None:
    """``outward`` on a cross-slope on both sides: one plane z = y tan(angle) from the centre line to 3 m beyond
    the lanes (no band steps: the middle band and the lanes lie on it), level ground beyond its x ends."""
    import pr_sim

    a = 0.0873
    sc = pr_sim.Scenario("wide-slope", "a wide cross-slope", params={"duration": 1.0},
                         terrain=[{"kind": "cross-slope", "side": "both", "start": -2.0, "length": 8.0, "angle": a,
                                   "outward": 3.0}])
    m = pr_sim.load(sc).model
    for x, y in [(0.0, 0.0), (1.0, 0.16), (1.0, 0.2), (2.0, -0.2), (3.0, 2.5), (5.5, -3.2)]:
        assert ground_height(m, x, y) == pytest.approx(y * math.tan(a), abs=5e-4), (x, y)
    assert ground_height(m, 7.0, 1.0) == pytest.approx(0.0, abs=5e-4)
    with pytest.raises(InputError, match="outward"):
        from pr_sim.sim.terrain_library import validate

        validate([{"kind": "cross-slope", "side": "left", "start": 1.0, "angle": a, "length": 2.0, "outward": 1.0}],
                 "test")
