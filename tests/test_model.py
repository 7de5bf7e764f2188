"""The compiled model matches its documented parameters, and its open-loop modes are right."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from pr_sim.design.linearize import open_loop, transition_fd
from pr_sim.sim.model import DEFAULT_SCENE, Handles, model_facts, robot_info
from pr_sim.design.lqr import reduced_models, sagittal_system


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(DEFAULT_SCENE))


def test_documented_parameters(model: mujoco.MjModel) -> None:
    f = model_facts(model)
    assert f.upper_mass == pytest.approx(18.0, abs=1e-9)
    assert f.cg_height == pytest.approx(0.40, abs=1e-9)
    assert f.roll_inertia_axis == pytest.approx(3.20, abs=1e-6)
    assert f.roll_inertia_cg > 0.0  # a real rigid body: J_axis > M h^2 (the paper's 2.85 is not)
    assert f.roll_inertia_axis > f.upper_mass * f.cg_height**2
    assert f.wheel_radius == pytest.approx(0.10, abs=1e-9)
    assert f.tread == pytest.approx(0.40, abs=1e-9)
    assert f.imu_height == pytest.approx(0.40, abs=1e-9)
    assert f.total_mass == pytest.approx(36.0, abs=1e-9)
    # No roll torque within the actuator's limit can lift a wheel: tau_lift = (weight) d / 2.
    assert f.roll_torque_limit < 0.6 * f.total_mass * 9.81 * f.tread / 2


def test_robot_info_is_derived_from_the_model(model: mujoco.MjModel) -> None:
    info = robot_info(model)
    f = model_facts(model)
    assert info.roll_inertia == pytest.approx(f.roll_inertia_axis + f.roll_armature)
    assert info.g == pytest.approx(9.81)


def test_home_keyframe_rests_on_the_tyres(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    mujoco.mj_forward(model, d)
    h = Handles.resolve(model)
    fz = d.sensordata[h.sadr["fz_left"]], d.sensordata[h.sadr["fz_right"]]
    weight = model_facts(model).total_mass * 9.81
    assert sum(fz) == pytest.approx(weight, rel=0.02)
    assert fz[0] == pytest.approx(fz[1], rel=1e-6)


def _mode(model: mujoco.MjModel, dof: int, other: int) -> float:
    """Largest real positive continuous eigenvalue whose eigenvector moves ``dof`` and not ``other``."""
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    mujoco.mj_forward(model, d)
    A, *_ = transition_fd(model, d)
    z, V = np.linalg.eig(A)
    s = np.log(z.astype(complex)) / model.opt.timestep
    best = -math.inf
    for i in range(len(z)):
        if abs(s[i].imag) < 1e-6 and s[i].real > 0.5:
            v = np.abs(V[: model.nv, i])
            if v[dof] > 0.2 * v.max() and v[other] < 1e-3 * v.max():
                best = max(best, s[i].real)
    return best


def test_unstable_roll_mode_near_sqrt_mgh_over_j(model: mujoco.MjModel) -> None:
    f = model_facts(model)
    h = Handles.resolve(model)
    expected = math.sqrt(f.upper_mass * 9.81 * f.cg_height / (f.roll_inertia_axis + f.roll_armature))
    assert expected == pytest.approx(4.69, abs=0.01)
    lam = _mode(model, h.vadr_roll, h.vadr_root + 4)
    assert lam == pytest.approx(expected, rel=0.05)


def test_unstable_pitch_mode_without_wheel_control(model: mujoco.MjModel) -> None:
    h = Handles.resolve(model)
    lam = _mode(model, h.vadr_root + 4, h.vadr_roll)  # rotation about the housing's y axis = pitch
    sag, _ = reduced_models(model)
    A, _ = sagittal_system(sag, model_facts(model).wheel_radius)
    expected = max(np.linalg.eigvals(A).real)
    assert expected > 3.0
    assert lam == pytest.approx(expected, rel=0.05)


def test_open_loop_is_unstable(model: mujoco.MjModel) -> None:
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    mujoco.mj_forward(model, d)
    s = open_loop(model, d)
    assert np.sum(s.real > 1.0) >= 2  # roll and pitch


def test_lqr_numerics_match_scipy(model) -> None:
    """The numpy expm and Riccati solver of the wheel-loop design agree with SciPy's on the design's own systems."""
    import scipy.linalg

    from pr_sim.design.lqr import WipWeights, _zoh, expm, reduced_models, sagittal_system, solve_dare

    sag, _ = reduced_models(model)
    A, B = sagittal_system(sag, 0.10)
    M = np.block([[A, B], [np.zeros((1, 5))]]) * 1e-3
    assert np.allclose(expm(M), scipy.linalg.expm(M), rtol=1e-12, atol=1e-15)
    assert np.allclose(expm(M * 3000), scipy.linalg.expm(M * 3000), rtol=1e-9)  # scaling and squaring
    Ad, Bd = _zoh(A, B, 1e-3)
    w = WipWeights()
    Q = np.diag([1 / w.pitch_max**2, 1 / w.wheel_rate_max**2, 1 / w.pitch_rate_max**2, 1 / w.int_max**2])
    R = np.array([[1 / w.tau_max**2]])
    P = solve_dare(Ad, Bd, Q, R)
    P_ref = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    assert np.allclose(P, P_ref, rtol=1e-8)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K))) < 1.0
