"""Tests of pr_sim.io.recording: write .rrd files, read them back with Rerun's own reader.

The reading side uses only ``rr.chunk.RrdReader`` and pyarrow (no code from
pr_sim.io.recording), so a writer bug cannot hide behind a shared helper.
"""
from __future__ import annotations

import dataclasses
import time
import warnings
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr

from pr_sim.io.recording import RunRecord, write_recording

MJCF = """
<mujoco model="recording-test">
  <compiler angle="radian"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <asset>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.4 0.5 0.6"
             width="64" height="64"/>
    <material name="floor_mat" texture="checker" texrepeat="4 4"/>
    <mesh name="tet" vertex="0 0 0  0.08 0 0  0 0.08 0  0 0 0.08"
          face="0 2 1  0 1 3  0 3 2  1 2 3"/>
    <hfield name="bumps" nrow="5" ncol="6" size="0.5 0.4 0.05 0.02"
            elevation="0 0 0 0 0 0  0 1 2 2 1 0  0 2 4 4 2 0  0 1 2 2 1 0  0 0 0 0 0 0"/>
  </asset>
  <worldbody>
    <light pos="0 0 3"/>
    <geom name="floor" type="plane" size="0 0 1" material="floor_mat"/>
    <geom name="terrain" type="hfield" hfield="bumps" pos="2 0 0" rgba="0.5 0.4 0.3 1"/>
    <body name="base" pos="0 0 0.3">
      <freejoint/>
      <geom name="chassis" type="box" size="0.1 0.15 0.05" rgba="0.8 0.2 0.2 1"/>
      <geom name="mast" type="capsule" fromto="0 0 0.05 0 0 0.4" size="0.02"/>
      <geom type="ellipsoid" size="0.05 0.03 0.02" pos="0 0 0.45"/>
      <geom name="collision" type="box" size="0.05 0.05 0.02" group="3"/>
      <body name="wheel_left" pos="0 0.18 -0.05">
        <joint name="wl" type="hinge" axis="0 1 0"/>
        <geom name="wheel_left" type="cylinder" size="0.2 0.02" euler="1.5708 0 0" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="wheel_right" pos="0 -0.18 -0.05">
        <joint name="wr" type="hinge" axis="0 1 0"/>
        <geom name="wheel_right" type="cylinder" size="0.2 0.02" euler="1.5708 0 0" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body pos="0 0 0.5">
        <joint type="hinge" axis="1 0 0" damping="0.01"/>
        <geom name="head" type="sphere" size="0.05" rgba="0.2 0.6 0.9 1"/>
        <geom name="tet" type="mesh" mesh="tet" pos="0 0 0.05"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

STEPS = 300
STRIDE = 5
TRACE_COLUMNS = (
    "t roll pitch roll_ref roll_balance v omega v_ref omega_ref a_y a_y_true a_d "
    "tau_left tau_right tau_roll wheel_speed_left wheel_speed_right fz_left fz_right "
    "cg_x cg_y cg_z a_cg_x a_cg_y imu_x imu_y imu_z imu_yx imu_yy imu_yz base_x base_y"
).split()


# --------------------------------------------------------------------------
# Fixtures: a simulated model and synthetic traces
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(MJCF)


def simulate(model: mujoco.MjModel, steps: int = STEPS, stride: int = STRIDE, seed: int = 0,
             with_a_d: bool = True, name: str = "lateral-accel") -> RunRecord:
    """Run mj_step ``steps`` times, buffering poses every ``stride`` steps and a synthetic trace."""
    data = mujoco.MjData(model)
    data.qvel[:6] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.5]
    rng = np.random.default_rng(seed)
    tp = -(-steps // stride)
    pos = np.empty((tp, model.nbody, 3))
    quat = np.empty((tp, model.nbody, 4))
    t = np.empty(steps)
    base = np.empty((steps, 3))
    for k in range(steps):
        t[k] = data.time
        base[k] = data.xpos[1]
        if k % stride == 0:
            pos[k // stride] = data.xpos
            quat[k // stride] = data.xquat
        mujoco.mj_step(model, data)
    trace = {c: rng.standard_normal(steps) for c in TRACE_COLUMNS}
    trace["t"] = t.copy()
    trace["base_x"], trace["base_y"] = base[:, 0].copy(), base[:, 1].copy()
    trace["imu_x"], trace["imu_y"] = base[:, 0] + 0.0, base[:, 1] + 0.0
    trace["imu_z"] = np.full(steps, 0.8)
    trace["imu_yx"], trace["imu_yy"], trace["imu_yz"] = np.zeros(steps), np.ones(steps), np.zeros(steps)
    if not with_a_d:
        del trace["a_d"]
    return RunRecord(name=name, model=model, t=t, body_pos=pos, body_quat=quat,
                     pose_stride=stride, trace=trace)


def synthetic_run(model: mujoco.MjModel, steps: int, stride: int, name: str, seed: int = 0) -> RunRecord:
    """A long run without simulation (random poses), for the cost measurement."""
    rng = np.random.default_rng(seed)
    tp = -(-steps // stride)
    q = rng.standard_normal((tp, model.nbody, 4))
    q /= np.linalg.norm(q, axis=2, keepdims=True)
    trace = {c: rng.standard_normal(steps) for c in TRACE_COLUMNS}
    t = np.arange(steps) * 1e-3
    trace["t"] = t
    return RunRecord(name=name, model=model, t=t, body_pos=rng.standard_normal((tp, model.nbody, 3)),
                     body_quat=q, pose_stride=stride, trace=trace)


# --------------------------------------------------------------------------
# Reading back (Rerun's reader + pyarrow only)
# --------------------------------------------------------------------------


class Rrd:
    """The chunks of one .rrd, indexed by entity path."""

    def __init__(self, path: Path) -> None:
        self.reader = rr.chunk.RrdReader(str(path))
        store = self.reader.stream().collect()
        self.temporal: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        self.static: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        for chunk in store.stream():
            target = self.static if chunk.is_static else self.temporal
            target[chunk.entity_path].append(chunk.to_record_batch())

    def static_columns(self, entity: str) -> set[str]:
        return {n for b in self.static.get(entity, []) for n in b.schema.names}

    def static_value(self, entity: str, column: str) -> list:
        for b in self.static.get(entity, []):
            if column in b.schema.names:
                return b.column(column).to_pylist()
        raise KeyError((entity, column))

    def series(self, entity: str, column: str) -> tuple[np.ndarray, list]:
        """(time stamps in ns, values) of one temporal component, sorted by sim_time."""
        tables = [pa.Table.from_batches([b]).select(["sim_time", column])
                  for b in self.temporal.get(entity, []) if column in b.schema.names]
        if not tables:
            raise KeyError((entity, column))
        table = pa.concat_tables(tables)
        ns = table.column("sim_time").cast(pa.int64()).to_numpy()
        order = np.argsort(ns, kind="stable")
        values = table.column(column).to_pylist()
        return ns[order], [values[i] for i in order]


def expected_ns(t: np.ndarray) -> np.ndarray:
    return np.rint(t * 1e9).astype(np.int64)


def body_name(model: mujoco.MjModel, b: int) -> str:
    return model.body(b).name or f"body_{b}"


def geom_name(model: mujoco.MjModel, g: int) -> str:
    return "geom_" + (model.geom(g).name or str(g))


SHAPE_COMPONENT = {
    mujoco.mjtGeom.mjGEOM_PLANE: "Boxes3D:half_sizes",
    mujoco.mjtGeom.mjGEOM_HFIELD: "Mesh3D:vertex_positions",
    mujoco.mjtGeom.mjGEOM_SPHERE: "Ellipsoids3D:half_sizes",
    mujoco.mjtGeom.mjGEOM_CAPSULE: "Capsules3D:lengths",
    mujoco.mjtGeom.mjGEOM_ELLIPSOID: "Ellipsoids3D:half_sizes",
    mujoco.mjtGeom.mjGEOM_CYLINDER: "Cylinders3D:lengths",
    mujoco.mjtGeom.mjGEOM_BOX: "Boxes3D:half_sizes",
    mujoco.mjtGeom.mjGEOM_MESH: "Mesh3D:vertex_positions",
}


# --------------------------------------------------------------------------
# Tests
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def one_run(model: mujoco.MjModel, tmp_path_factory: pytest.TempPathFactory) -> tuple[RunRecord, Rrd, Path]:
    run = simulate(model)
    path = tmp_path_factory.mktemp("rec") / "recording.rrd"
    write_recording(path, [run])
    return run, Rrd(path), path


def test_model_has_every_geom_type(model: mujoco.MjModel) -> None:
    assert set(SHAPE_COMPONENT) <= {mujoco.mjtGeom(int(x)) for x in model.geom_type}


def line_index(rrd: Rrd, entity: str, label: str) -> int:
    """Position of the line whose legend name starts with ``label`` in an entity's Scalars."""
    names = rrd.static_value(entity, "SeriesLines:names")[0]
    hits = [i for i, n in enumerate(names) if n.split(" [")[0] == label]
    assert len(hits) == 1, names
    return hits[0]


def test_roll_series_round_trips_exactly(one_run) -> None:
    run, rrd, _ = one_run
    entity = "/plots/roll/lateral-accel"
    ns, values = rrd.series(entity, "Scalars:scalars")
    np.testing.assert_array_equal(ns, expected_ns(run.t))
    for label, col in (("roll", "roll"), ("roll_ref (eq. 2)", "roll_ref")):
        i = line_index(rrd, entity, label)
        np.testing.assert_array_equal(np.array([v[i] for v in values]), run.trace[col], err_msg=label)
    # the balance angle is drawn as its 0.1 s mean in (b), and raw in its own panel
    from pr_sim.io.recording.plots import smooth

    i = line_index(rrd, entity, "balance angle (0.1 s mean)")
    np.testing.assert_allclose(np.array([v[i] for v in values]), smooth(run.trace["roll_balance"], run.t, 0.1))
    ns, values = rrd.series("/plots/balance/lateral-accel", "Scalars:scalars")
    i = line_index(rrd, "/plots/balance/lateral-accel", "balance angle (raw)")
    np.testing.assert_array_equal(np.array([v[i] for v in values]), run.trace["roll_balance"])


def test_every_trace_column_is_plotted(one_run) -> None:
    run, rrd, _ = one_run
    # raw columns (a smoothed line, drawn last, follows the raw ones in "lateral_accel")
    plotted = {"wheel_speed": ["wheel_speed_left", "wheel_speed_right"],
               "lateral_accel": ["a_d", "a_y", "a_y_true"], "pitch": ["pitch"],
               "torque": ["tau_left", "tau_right", "tau_roll"], "normal_force": ["fz_left", "fz_right"],
               "speed": ["v_ref", "v"], "yaw_rate": ["omega_ref", "omega"]}
    for key, cols in plotted.items():
        ns, values = rrd.series(f"/plots/{key}/lateral-accel", "Scalars:scalars")
        got = np.array(values, dtype=np.float64).reshape(len(ns), -1)
        assert got.shape[1] == len(cols) + (key == "lateral_accel"), key
        np.testing.assert_array_equal(got[:, :len(cols)], np.column_stack([run.trace[c] for c in cols]),
                                      err_msg=key)


def test_every_body_has_a_transform_series(one_run, model: mujoco.MjModel) -> None:
    run, rrd, _ = one_run
    pose_ns = expected_ns(run.t)[::run.pose_stride]
    assert "Transform3D" in str(rrd.static_columns("/lateral-accel/world/bodies/world"))
    for b in range(1, model.nbody):
        entity = f"/lateral-accel/world/bodies/{body_name(model, b)}"
        ns, trans = rrd.series(entity, "Transform3D:translation")
        np.testing.assert_array_equal(ns, pose_ns, err_msg=entity)
        np.testing.assert_allclose(np.array(trans)[:, 0], run.body_pos[:, b], rtol=1e-6, atol=1e-6)
        _, quat = rrd.series(entity, "Transform3D:quaternion")
        wxyz = np.array(quat)[:, 0][:, [3, 0, 1, 2]]
        np.testing.assert_allclose(wxyz, run.body_quat[:, b], atol=1e-6)


def test_every_geom_has_a_static_shape(one_run, model: mujoco.MjModel) -> None:
    _, rrd, _ = one_run
    for g in range(model.ngeom):
        entity = (f"/lateral-accel/world/bodies/{body_name(model, int(model.geom_bodyid[g]))}/"
                  f"{geom_name(model, g)}")
        cols = rrd.static_columns(entity)
        want = SHAPE_COMPONENT[mujoco.mjtGeom(int(model.geom_type[g]))]
        assert want in cols, (entity, cols)
        assert "Transform3D:translation" in cols, entity
        assert entity not in rrd.temporal, f"{entity} should be static only"
    box = "/lateral-accel/world/bodies/base/geom_chassis"
    np.testing.assert_allclose(rrd.static_value(box, "Boxes3D:half_sizes")[0], [[0.1, 0.15, 0.05]], rtol=1e-6)
    floor = "/lateral-accel/world/bodies/world/geom_floor"
    rgba = rrd.static_value(floor, "Boxes3D:colors")[0][0]  # packed 0xRRGGBBAA
    rgb = [(rgba >> 24) & 255, (rgba >> 16) & 255, (rgba >> 8) & 255]
    np.testing.assert_allclose(rgb, [0.3 * 255, 0.4 * 255, 0.5 * 255], atol=2)  # the checker's mean colour
    mesh = f"/lateral-accel/world/bodies/body_{model.nbody - 1}/geom_tet"
    assert len(rrd.static_value(mesh, "Mesh3D:triangle_indices")[0]) == 4


def test_path_and_arrows(one_run) -> None:
    run, rrd, _ = one_run
    strip = rrd.static_value("/lateral-accel/world/path", "LineStrips3D:strips")[0][0]
    np.testing.assert_allclose(np.array(strip)[0, :2], [run.trace["base_x"][0], run.trace["base_y"][0]], atol=1e-6)
    for key in ("centripetal", "lateral"):
        ns, vecs = rrd.series(f"/lateral-accel/world/accel/{key}", "Arrows3D:vectors")
        assert len(ns) == run.body_pos.shape[0]
    _, vecs = rrd.series("/lateral-accel/world/accel/lateral", "Arrows3D:vectors")
    idx = np.arange(0, len(run.t), run.pose_stride)
    np.testing.assert_allclose(np.array(vecs)[:, 0, 1], 0.2 * run.trace["a_y"][idx], rtol=1e-5, atol=1e-6)


def test_blueprint_is_stored(one_run) -> None:
    _, rrd, _ = one_run
    blueprints = rrd.reader.blueprints()
    assert len(blueprints) == 1 and blueprints[0].application_id == "pr-sim"
    store = rrd.reader.stream(store=blueprints[0]).collect()
    origins, names = set(), set()
    for chunk in store.stream():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:space_origin" in batch.schema.names:
            origins.update(x for v in batch.column("ViewBlueprint:space_origin").to_pylist() for x in (v or []))
            names.update(x for v in batch.column("ViewBlueprint:display_name").to_pylist() for x in (v or []))
    # the 3D view's origin follows the robot (FOLLOW_ENTITY)
    assert {"/follow", "/plots/wheel_speed", "/plots/roll", "/plots/lateral_accel", "/plots/torque"} <= origins
    assert any(n.startswith("(b) roll") for n in names)
    queries = [q for chunk in store.stream() for batch in [chunk.to_record_batch()]
               if "ViewContents:query" in batch.schema.names
               for v in batch.column("ViewContents:query").to_pylist() for q in (v or [])]
    # geoms of MuJoCo's hidden groups (3-5) are in the file but left out of the 3D view
    assert "- /lateral-accel/world/bodies/base/geom_collision" in queries


def test_no_temporary_file_left_and_file_is_complete(one_run) -> None:
    _, _, path = one_run
    assert [p.name for p in path.parent.iterdir()] == ["recording.rrd"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the reader warns about a file without its footer
        rr.chunk.RrdReader(str(path)).store()


def test_two_runs_share_the_plots(model: mujoco.MjModel, tmp_path: Path) -> None:
    a = simulate(model, name="lateral-accel", seed=1)
    b = simulate(model, name="posture-only", seed=2, with_a_d=False, steps=200)
    path = tmp_path / "two.rrd"
    write_recording(path, [a, b], spacing=1.0)
    rrd = Rrd(path)
    for run in (a, b):
        entity = f"/plots/roll/{run.name}"
        ns, values = rrd.series(entity, "Scalars:scalars")
        np.testing.assert_array_equal(ns, expected_ns(run.t))
        i = line_index(rrd, entity, "roll")
        np.testing.assert_array_equal(np.array([v[i] for v in values]), run.trace["roll"])
        assert f"/{run.name}/world/bodies/wheel_left" in rrd.temporal
    # in a compare the raw noisy lines (a_d, raw a_y) are left out: a_y true and the filtered a_y remain
    for name in ("posture-only", "lateral-accel"):
        _, lat = rrd.series(f"/plots/lateral_accel/{name}", "Scalars:scalars")
        assert len(lat[0]) == 2, name
    offset = rrd.static_value("/posture-only/world", "Transform3D:translation")[0]
    np.testing.assert_allclose(offset, [[0.0, 1.0, 0.0]])


def test_rejects_bad_input(model: mujoco.MjModel, tmp_path: Path) -> None:
    run = simulate(model, steps=20)
    with pytest.raises(ValueError):
        write_recording(tmp_path / "x.rrd", [run, run])
    with pytest.raises(ValueError):
        write_recording(None, [run])
    with pytest.raises(ValueError):
        write_recording(tmp_path / "x.rrd", [dataclasses.replace(run, name="plots")])
    bad = RunRecord(run.name, model, run.t, run.body_pos[:, :2], run.body_quat, run.pose_stride, run.trace)
    with pytest.raises(ValueError):
        write_recording(tmp_path / "x.rrd", [bad])
    assert not list(tmp_path.iterdir())


def test_write_cost_16000_rows(model: mujoco.MjModel, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """16 s at 1 kHz (16,000 rows x 33 columns, 1,600 poses x nbody): well under 80 ms."""
    run = synthetic_run(model, 16_000, 10, "lateral-accel")
    write_recording(tmp_path / "warm.rrd", [run])  # first call pays one-off set-up
    best = np.inf
    for i in range(5):
        t0 = time.perf_counter()
        write_recording(tmp_path / f"cost{i}.rrd", [run])
        best = min(best, time.perf_counter() - t0)
    size = (tmp_path / "cost0.rrd").stat().st_size
    with capsys.disabled():
        print(f"\nwrite_recording: 16,000 rows x {len(run.trace)} columns + {run.body_pos.shape[0]} poses x "
              f"{model.nbody - 1} bodies: best of 5 = {best * 1e3:.1f} ms, file {size / 1e6:.2f} MB")
    assert best < 0.2  # generous for a loaded CI machine; the target is < 80 ms


def test_repeated_writes_leak_no_threads(model: mujoco.MjModel, tmp_path: Path) -> None:
    """Rerun keeps recordings alive natively unless freed; write_recording frees its own."""

    def os_threads() -> int:
        return len(list(Path("/proc/self/task").iterdir()))

    if not Path("/proc/self/task").exists():
        pytest.skip("needs /proc")
    run = simulate(model, steps=50)
    write_recording(tmp_path / "a.rrd", [run])
    before = os_threads()
    for i in range(5):
        write_recording(tmp_path / "a.rrd", [run])
    assert os_threads() <= before


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the server's --save file has none
def test_connect_streams_to_a_viewer_server(model: mujoco.MjModel, tmp_path: Path) -> None:
    """connect= streams the same data: a headless `rerun --serve-grpc --save` receives it."""
    import shutil
    import signal
    import socket
    import subprocess
    import sys

    try:  # the binary itself: the `rerun` launcher would leave it running if killed
        import rerun_cli

        exe = Path(rerun_cli.__file__).with_name("rerun")
    except ImportError:
        exe = Path(sys.executable).with_name("rerun")
    binary = str(exe) if exe.exists() else shutil.which("rerun")
    if binary is None:
        pytest.skip("rerun viewer binary not found")
    port = _free_port()
    received = tmp_path / "received.rrd"
    server = subprocess.Popen([binary, "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port),
                               "--save", str(received)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    pytest.skip("could not start a rerun gRPC server")
                time.sleep(0.1)
        run = simulate(model)
        write_recording(tmp_path / "local.rrd", [run], connect=f"127.0.0.1:{port}")
        size, deadline = -1, time.monotonic() + 10
        while time.monotonic() < deadline:  # wait until the server has written everything
            time.sleep(0.3)
            now = received.stat().st_size if received.exists() else -1
            if now > 0 and now == size:
                break
            size = now
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
    for path in (received, tmp_path / "local.rrd"):
        rrd = Rrd(path)
        entity = "/plots/roll/lateral-accel"
        ns, values = rrd.series(entity, "Scalars:scalars")
        np.testing.assert_array_equal(ns, expected_ns(run.t))
        i = line_index(rrd, entity, "roll")
        np.testing.assert_array_equal(np.array([v[i] for v in values]), run.trace["roll"])
        assert rrd.reader.blueprints(), path


def test_file_is_kept_when_no_viewer_answers(model: mujoco.MjModel, tmp_path: Path) -> None:
    """connect= to a port nobody listens on: the file is written, a warning says why streaming failed.

    The address is checked before streaming, so there are no 10 s of Rerun retries.
    """
    run = simulate(model, steps=50)
    path = tmp_path / "kept.rrd"
    with pytest.warns(RuntimeWarning, match="streaming to the viewer failed: no viewer listens at"):
        write_recording(path, [run], connect=f"127.0.0.1:{_free_port()}")
    ns, _ = Rrd(path).series("/plots/roll/lateral-accel", "Scalars:scalars")
    np.testing.assert_array_equal(ns, expected_ns(run.t))
