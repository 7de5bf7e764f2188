"""Frequency-domain analysis of the roll loop and the C_roll implementation (paper, III-B)."""
from __future__ import annotations

import functools
import math
from dataclasses import replace

import control as ct
import numpy as np
import pytest

from pr_sim.controllers.roll_lateral_accel import (SIGNALS, LateralAccelParams, LateralAccelRollController,
                                                   uncompensated)
from pr_sim.design import analysis as an
from pr_sim.interface import Measurements
from pr_sim.design.roll_design import DesignSpec
from pr_sim.experiment import plants

SPEC = DesignSpec()
PAPER_CASES = an.paper_cases()
CASE_NAMES = ("paper", "paper_hf", "mujoco_straight", "mujoco_turn")


@functools.lru_cache(maxsize=None)
def _cases() -> dict[str, an.PlantCase]:
    """Every plant by name; the MuJoCo ones are linearised once per session (about 1 s each)."""
    return {c.name: c for c in plants.plant_cases(include_mujoco=True)}


def _case(name: str) -> an.PlantCase:
    return _cases()[name]


# ------------------------------------------------------------ eqs. (9)-(14)

def test_unstable_zero_of_eq11_is_4_95() -> None:
    """Eq. (11) with h = 0.40: right-half-plane zero +sqrt(g/h) = +4.95 rad/s (paper, III-B-2)."""
    zeros = np.real(an.tf_lateral_accel().zeros())
    assert max(zeros) == pytest.approx(4.95, rel=0.005)
    assert min(zeros) == pytest.approx(-4.95, rel=0.005)


@pytest.mark.parametrize("k", [0.1, 0.2, 0.3, 0.35])
def test_compensation_moves_zero_to_sqrt_g_over_h_minus_k(k: float) -> None:
    """Eq. (13): the zeros of a_d/tau are +/-sqrt(g/(h-k)), above sqrt(g/h)."""
    zeros = np.real(an.tf_compensated(k).zeros())
    expected = math.sqrt(an.PAPER.g / (0.40 - k))
    assert max(zeros) == pytest.approx(expected, rel=1e-6)
    assert max(zeros) > math.sqrt(an.PAPER.g / 0.40)


def test_ideal_compensation_has_no_zero_and_steady_gain_g() -> None:
    """Eq. (14): k = h leaves g/(J s^2 - M g h), i.e. (9) times g."""
    tf = an.tf_compensated(0.40)
    assert tf.zeros().size == 0
    assert ct.dcgain(tf) == pytest.approx(an.PAPER.g * ct.dcgain(an.tf_roll_angle()))


def test_discrete_paper_plant_matches_eq11_at_low_frequency() -> None:
    """The ZOH plant with sensor timing reproduces (11) and (9)'s s*theta well below Nyquist."""
    P = an.paper_plant()
    for w in (0.5, 2.0, 10.0):
        z = np.exp(1j * w * P.dt)
        resp = np.asarray(P(z)).reshape(2)
        s = 1j * w
        assert resp[0] == pytest.approx(complex(an.tf_lateral_accel()(s)), rel=0.02)
        assert resp[1] == pytest.approx(complex(s * an.tf_roll_angle()(s)), rel=0.02)


# ------------------------------------------------------------ Nyquist / margins

@pytest.mark.parametrize("name", CASE_NAMES)
def test_uncompensated_k0_is_unstable_by_nyquist(name: str) -> None:
    """k = 0 (a_d = a_y): the loop is unstable, Z = N + P > 0, as the closed-loop poles agree (Fig. 7 red)."""
    case = _case(name)
    L = an.open_loop(case.params(replace(LateralAccelParams(), k=0.0)), case.robot, case.plant)
    v = an.nyquist_verdict(L)
    assert v["Z"] > 0
    assert v["closed_loop_unstable"] > 0
    assert not v["stable"]


@pytest.mark.parametrize("name", CASE_NAMES)
def test_compensated_loop_is_stable_with_margins(name: str) -> None:
    """Derived k (= IMU height) with the default gains: Z = 0 and GM >= 6 dB both ways, PM >= 35 deg."""
    case = _case(name)
    L = an.open_loop(case.params(LateralAccelParams()), case.robot, case.plant)
    r = an.analyse_loop(L)
    assert r["Z"] == 0 and r["closed_loop_unstable"] == 0 and r["stable"]
    assert r["gm_up_db"] >= SPEC.gm_db
    assert r["gm_down_db"] >= SPEC.gm_db
    assert r["pm_deg"] >= SPEC.pm_deg
    assert r["stable_at_gain_x0.5_and_x2"]
    assert min(r["crossovers"]) >= SPEC.min_crossover


def test_margin_reader_matches_closed_loop_gain_limits() -> None:
    """The downward/upward gain margins are the gains where a closed-loop pole crosses the unit circle."""
    case = PAPER_CASES[0]
    L = an.open_loop(LateralAccelParams(), case.robot, case.plant)
    m = an.margins(L)
    lo, hi = 10 ** (-m["gm_down_db"] / 20), 10 ** (m["gm_up_db"] / 20)
    assert np.max(np.abs(an.closed_loop_poles(L, lo * 1.03))) < 1.0
    assert np.max(np.abs(an.closed_loop_poles(L, lo * 0.97))) > 1.0
    assert np.max(np.abs(an.closed_loop_poles(L, hi * 0.97))) < 1.0
    assert np.max(np.abs(an.closed_loop_poles(L, hi * 1.03))) > 1.0


def test_write_report(tmp_path) -> None:
    """`pr-sim analyze` output: a PNG and a JSON with both k's on every plant."""
    import json
    result = an.write_report(tmp_path, cases=PAPER_CASES)
    assert (tmp_path / "nyquist.png").stat().st_size > 10_000
    data = json.loads((tmp_path / "analysis.json").read_text())
    assert set(data["loops"]) == {"paper/derived", "paper/k0", "paper_hf/derived", "paper_hf/k0"}
    assert data["loops"]["paper/derived"]["stable"] and not data["loops"]["paper/k0"]["stable"]
    assert result["transfer_functions"]["unstable_zero_k0"] == pytest.approx(4.952, abs=1e-3)


# ------------------------------------------------------------ the controller

def _run(ctrl: LateralAccelRollController, u: np.ndarray) -> np.ndarray:
    m = Measurements()
    out = np.empty(u.shape[1])
    for i in range(u.shape[1]):
        m.acc_y, m.gyro_x = u[0, i], u[1, i]
        out[i] = ctrl.update(m, u[2, i])
    return out


def _inputs(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    a_y = 0.5 * np.sin(2 * math.pi * 1.3 * t) + 0.05 * rng.standard_normal(n)
    gyro = 0.02 * np.sin(2 * math.pi * 0.7 * t) + 1e-4 * rng.standard_normal(n)
    theta_ref = -0.2 * (t > 0.1)
    return np.vstack([a_y, gyro, theta_ref])


def test_update_matches_state_space_sample_for_sample() -> None:
    """update() is the discrete LTI of state_space() when the torque limit is not reached."""
    robot = replace(PAPER_CASES[0].robot, roll_torque_limit=1e9)
    c = LateralAccelRollController()
    c.reset(robot)
    u = _inputs(3000)
    y = _run(c, u)
    sim = ct.forced_response(c.state_space(), np.arange(u.shape[1]) * robot.dt, u).outputs
    assert np.max(np.abs(y - sim)) <= 1e-9 * max(1.0, np.max(np.abs(y)))
    assert np.max(np.abs(y)) > 1.0  # the comparison exercised a non-trivial output


def test_saturated_update_matches_open_form_fed_with_applied_torque() -> None:
    """With saturation the observer sees the applied command: the 4-input form fed tau_{k-1} reproduces update()."""
    robot = replace(PAPER_CASES[0].robot, roll_torque_limit=2.0)
    c = LateralAccelRollController()
    c.reset(robot)
    u = _inputs(2000)
    y = _run(c, u)
    assert np.sum(np.abs(y) >= 2.0) > 100  # saturation is active
    K = c.state_space(tau_input=True)
    x = np.zeros(K.nstates)
    prev = 0.0
    for i in range(u.shape[1]):
        v = np.array([u[0, i], u[1, i], u[2, i], prev])
        tau = float((K.C @ x + K.D @ v)[0])
        x = K.A @ x + K.B @ v
        prev = min(2.0, max(-2.0, tau))
        assert prev == pytest.approx(y[i], abs=1e-9)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_no_nan_out_for_non_finite_inputs(bad: float) -> None:
    """Non-finite a_y, gyro_x or theta_ref: hold the last good output, never emit NaN."""
    c = LateralAccelRollController(LateralAccelParams(lift_guard_rate=None))
    c.reset(PAPER_CASES[0].robot)
    m = Measurements(acc_y=0.3, gyro_x=0.01)
    good = [c.update(m, -0.1) for _ in range(50)][-1]
    for field in ("acc_y", "gyro_x", "theta_ref"):
        m2 = Measurements(acc_y=0.3, gyro_x=0.01)
        ref = -0.1
        if field == "theta_ref":
            ref = bad
        else:
            setattr(m2, field, bad)
        out = c.update(m2, ref)
        assert math.isfinite(out) and out == good
    assert c.rejected == 3
    resumed = c.update(m, -0.1)
    assert math.isfinite(resumed)
    with np.errstate(over="ignore", invalid="ignore"):
        huge = [c.update(Measurements(acc_y=1e308, gyro_x=-1e308), 1e308) for _ in range(3)]
    assert all(math.isfinite(h) and abs(h) <= c.resolved_params.torque_limit for h in huge)
    after = [c.update(m, -0.1) for _ in range(200)]
    assert all(math.isfinite(v) for v in after)
    assert len(set(after)) > 100  # the controller runs again, it does not hold forever


def test_closed_loop_on_paper_plant_follows_cb_and_zeroes_ad() -> None:
    """Closed on the paper's plant in a turn (a = -g theta_ref): theta -> theta_ref as C_b (eq. 21), a_d -> 0."""
    robot = PAPER_CASES[0].robot
    m = an.PAPER
    P = an.paper_plant_ct(m)
    Pd = ct.c2d(ct.ss(P.A, P.B, np.eye(2), np.zeros((2, 1))), robot.dt)
    c = LateralAccelRollController(LateralAccelParams(lift_guard_rate=None))  # 1-DOF plant: no housing
    c.reset(robot)
    theta_ref = -0.2
    a = -m.g * theta_ref  # centripetal acceleration that balances theta_ref in the linear model
    x = np.zeros(2)
    tau = 0.0
    meas = Measurements()
    log = []
    for _ in range(4000):
        # eq. (7) with the turn term's sign as in shared/notes/roll-physics.md (+M h a)
        thdd = (tau + m.M * m.g * m.h * x[0] + m.M * m.h * a) / m.J
        meas.acc_y = m.g * x[0] + a - m.h * thdd                      # eq. (10)
        meas.gyro_x = x[1]
        tau = c.update(meas, theta_ref)
        # exact ZOH step with the turn term as a constant torque
        x = Pd.A @ x + Pd.B[:, 0] * (tau + m.M * m.h * a)
        log.append((x[0], c.probe[SIGNALS.index("a_d")]))
    theta, a_d = np.array(log).T
    assert theta[-1] == pytest.approx(theta_ref, abs=1e-3)
    assert abs(a_d[-1]) < 0.01
    assert np.min(theta) > theta_ref - 0.05  # no large overshoot


def test_uncompensated_factory_sets_k_zero() -> None:
    c = uncompensated()
    c.reset(PAPER_CASES[0].robot)
    assert c.resolved_params.k == 0.0
    d = LateralAccelRollController()
    d.reset(PAPER_CASES[0].robot)
    assert d.resolved_params.k == PAPER_CASES[0].robot.imu_height


@pytest.mark.parametrize("name", CASE_NAMES)
def test_no_pd_gains_stabilise_k0(name: str) -> None:
    """k = 0: the zero at +sqrt(g/h) nearly cancels the unstable pole; no positive Kp, Kd on a wide grid stabilises."""
    case = _case(name)
    for kd in np.geomspace(0.1, 30.0, 8):
        for kp in np.geomspace(0.1, 300.0, 8):
            p = case.params(LateralAccelParams(k=0.0, Kp=kp, Kd=kd))
            a = an.closed_loop_matrix(an.feedback_controller(p, case.robot), case.plant)
            assert np.max(np.abs(np.linalg.eigvals(a))) > 1.0, (kp, kd)


def test_design_reproduces_default_gains() -> None:
    """roll_design.design_gains on a slice of its own grid around the defaults picks the defaults."""
    from pr_sim.design import roll_design as rd
    full = rd.DesignSpec()
    spec = replace(full, kp_grid=full.kp_grid[1:4], kd_grid=full.kd_grid[3:6],
                   rolloff_hz=(5.0, 6.0, 8.0), rolloff_zeta=(0.5, 0.7), observer_hz=(5.0, 6.0))
    cases = [_case("mujoco_straight"), _case("mujoco_turn")]
    best, _ = rd.design_gains(cases, spec)
    d = LateralAccelParams()
    assert best.params.Kp == pytest.approx(d.Kp, rel=2e-3)
    assert best.params.Kd == pytest.approx(d.Kd, rel=2e-3)
    assert best.params.omega_r == pytest.approx(d.omega_r)
    assert best.params.zeta_r == d.zeta_r
    assert best.params.omega_ob == pytest.approx(d.omega_ob)
    assert all(v["torque_noise_rms"] <= spec.noise_budget for v in best.loops.values())


def test_wheel_lift_guard_zeroes_torque_while_the_housing_rolls_fast() -> None:
    """The guard (not in the paper) acts only on the housing's roll rate, gyro_x - roll-joint speed."""
    c = LateralAccelRollController()
    c.reset(PAPER_CASES[0].robot)
    m = Measurements(acc_y=0.5, gyro_x=0.0, roll_joint_speed=0.0)
    quiet = [c.update(m, 0.0) for _ in range(100)]
    assert c.guard_steps == 0 and any(abs(v) > 0.1 for v in quiet)
    m.roll_joint_speed = -1.0  # the housing rolls at +1 rad/s under a still upper body
    for k in range(50):
        m.t = (100 + k) * 1e-3
        out = c.update(m, 0.0)
    assert out == 0.0 and c.guard_steps > 30
    m.roll_joint_speed = 0.0
    for k in range(100):
        m.t = (150 + k) * 1e-3
        out = c.update(m, 0.0)
    assert out != 0.0  # resumes after the hold time
