"""Sensors behave like hardware: one sampling instant, seeded noise, quantisation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pr_sim.experiment.assembly import build
from pr_sim.experiment.params import resolve
from pr_sim.sim.sensors import MEAS_FIELDS


class RollStep:
    """Wheels idle, a 10 N m roll-torque step from the first period on."""

    def reset(self, robot):
        pass

    def update(self, meas, ref, out):
        out.tau_left = out.tau_right = 0.0
        out.tau_roll = 10.0


def _step_run(**ov):
    p = resolve({}, {"noise": False, "duration": 0.06, **ov}, from_text=False)
    sim = build(p)
    sim.controller = RollStep()
    return sim, sim.run()


@pytest.mark.parametrize("timestep", [0.001, 0.0005])
def test_imu_channels_share_one_instant(timestep: float) -> None:
    """From the first sample on, a_y is the specific force of the IMU site's own trajectory at that instant.

    (With the rigid 5 um tyre this was a_y = -h theta'', theta'' the differenced gyro. The compliant tyres
    let the housing counter-roll and the roll axis sway in the first milliseconds, so the upper body pivots
    nearer its cg: a_y / theta'' is about -0.18 m at first, not -h. The instant is checked against the
    site's trajectory instead, which does not depend on where the body pivots.)
    """
    from pr_sim.sim.truth import trace_columns

    sim, r = _step_run(timestep=timestep)
    ay = r.meas[:, MEAS_FIELDS.index("acc_y")]
    gx = r.meas[:, MEAS_FIELDS.index("gyro_x")]
    theta_dd = np.diff(gx) / 1e-3
    tr = trace_columns(r, sim.handles, sim.facts.cg_height, sim.facts.imu_height, sim.robot.g, model=sim.model)
    p = np.stack([tr["imu_x"], tr["imu_y"], tr["imu_z"]], axis=1)
    y_axis = np.stack([tr["imu_yx"], tr["imu_yy"], tr["imu_yz"]], axis=1)[1:-1]
    acc = (p[2:] - 2 * p[1:-1] + p[:-2]) / 1e-3**2 + np.array([0.0, 0.0, 9.81])
    expected = np.einsum("ij,ij->i", acc, y_axis)[:50]  # rows 1..50
    # sample 0 is before the step (u_{-1} = 0); from sample 1 on the step is held
    assert abs(ay[0]) < 1e-6
    assert np.all(np.abs(ay[1:51] - expected) <= 0.01 * np.abs(expected) + 2e-3)
    # and the step is really there from the first sample: the gyro's first difference sees it
    assert theta_dd[0] > 0.9 * 10.0 / sim.robot.roll_inertia


def test_naive_sampling_would_be_caught() -> None:
    """The check above is sharp: a one-step-late gyro difference misses the first sample."""
    sim, r = _step_run()
    ay = r.meas[:, MEAS_FIELDS.index("acc_y")]
    gx = r.meas[:, MEAS_FIELDS.index("gyro_x")]
    late = np.concatenate([[0.0], np.diff(gx)[:-1]]) / 1e-3  # what a lagging gyro difference gives
    assert abs(ay[1] + sim.facts.imu_height * late[0]) > 0.5 * abs(ay[1])


def test_noise_statistics_and_quantisation(run_scenario) -> None:
    run = run_scenario("stand-still", duration=2.0, seed=3)
    meas = run.result.meas
    ay = meas[500:, MEAS_FIELDS.index("acc_y")]
    true = run.trace["a_y_true"][500:]
    err = ay - true
    assert 0.006 < np.std(err) < 0.015  # default accelerometer noise 0.01 m/s^2
    lsb = 8 * 9.80665 / 65536  # +/-4 g in 16 bit, g = standard gravity (the data sheet's unit)
    assert np.allclose(np.round(ay / lsb) * lsb, ay, atol=1e-12)
    ws = meas[:, MEAS_FIELDS.index("wheel_speed_left")]
    step = 2 * math.pi / 122_880 / 1e-3
    assert np.allclose(np.round(ws / step) * step, ws, atol=1e-9)


def test_same_seed_same_trace_bit_for_bit(run_scenario) -> None:
    from pr_sim.experiment.runner import execute

    a = execute("straight", {"duration": 3.0, "seed": 7}, from_text=False)
    b = execute("straight", {"duration": 3.0, "seed": 7}, from_text=False)
    c = execute("straight", {"duration": 3.0, "seed": 8}, from_text=False)
    for k in a.trace:
        assert np.array_equal(a.trace[k], b.trace[k], equal_nan=True), k
    assert not np.array_equal(a.trace["a_y"], c.trace["a_y"])
