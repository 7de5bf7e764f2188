"""Issue 14: C_omega damping the yaw through the wheel that grips (controllers/yaw_grip.py, ``yaw_controller =
"grip"``, the course suite's ``robust`` configuration): it names the wheel that carries the robot, it takes the
3 cm kerbs at 1.5 m/s under the bar, and it keeps the lifted wheel in step under the 150 N mid-turn pushes."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from pr_sim.controllers.yaw_grip import GripMixer, GripYawController
from pr_sim.controllers.yaw_rate import YawParams
from pr_sim.experiment.courses import CONTROLLERS, expand, judge, summarize
from pr_sim.interface import Measurements, RobotInfo

COURSES = {c.name: c for c in expand()}
KERBS = ("kerb-3cm-1.5-left", "kerb-3cm-1.5-right")
PUSHES = ("push-turn-150N-1.11-inward", "push-turn-150N-1.11-outward")


@functools.lru_cache(maxsize=None)
def _run(name: str, controller: str):
    import pr_sim

    return pr_sim.run(COURSES[name].scenario, **CONTROLLERS[controller])


def _robot() -> RobotInfo:
    from pr_sim.experiment.plants import mujoco_robot_info

    return mujoco_robot_info()


def _one_wheel(tr) -> tuple[np.ndarray, np.ndarray]:
    """Rows where exactly one tyre carries load (truth: fz < 1 N on the other), and which one (-1 left, +1 right)."""
    fl, fr = np.asarray(tr["fz_left"]), np.asarray(tr["fz_right"])
    one = (np.minimum(fl, fr) < 1.0) & (np.maximum(fl, fr) > 1.0)
    return one, np.where(fl > fr, -1, 1)


def test_the_block_puts_the_damping_on_the_gripping_wheel_and_keeps_the_other_in_step() -> None:
    """Synthetic measurements: the robot drives at 1.5 m/s and yaws at -3 rad/s (the kerb's kick); the right
    wheel rolls (its speed is v/r + omega d / (2 r)), the left spins free at 29 rad/s. The block names the right
    wheel as the one that grips, gives it the damping of the real yaw (a torque against the -3 rad/s: yaw
    torque > 0) and gives the left C_omega's rule (it slows the free wheel back toward its rolling speed)."""
    robot = _robot()
    p = YawParams(78.0, 190.0, robot.wheel_radius, robot.tread, robot.dt)
    yaw, q = GripYawController(p), GripMixer()
    yaw.reset(robot)
    q.reset(robot)
    r, d, v, om = robot.wheel_radius, robot.tread, 1.5, -3.0
    rolling = Measurements(wheel_speed_left=v / r, wheel_speed_right=v / r, acc_z=9.81)
    yaw.update(rolling, 0.0)
    assert yaw.grip_side == 0 and yaw.v_hat == pytest.approx(v)
    kicked = Measurements(t=0.001, gyro_z=om, acc_z=9.81, wheel_speed_left=29.0,
                          wheel_speed_right=(v + 0.5 * om * d) / r)
    yl, yr = yaw.update(kicked, 0.0)
    assert yaw.slipping and yaw.grip_side == 1
    assert yr > 0.0  # the gripping (right) wheel damps the real yaw rate of -3 rad/s
    tau_l, tau_r = q.update(kicked, (0.0, [yl, yr]))
    assert tau_l < 0.0  # the free left wheel (29 rad/s, far above its rolling speed) is braked toward it
    assert tau_r > 0.0
    # mirrored: the left wheel rolls, the right spins free -> the left grips
    yaw.reset(robot)
    yaw.update(rolling, 0.0)
    yaw.update(Measurements(t=0.001, gyro_z=-om, acc_z=9.81, wheel_speed_right=29.0,
                            wheel_speed_left=(v + 0.5 * om * d) / r), 0.0)
    assert yaw.grip_side == -1


def test_it_names_the_wheel_that_grips_on_the_kerb_and_under_the_push() -> None:
    """Where the truth has exactly one tyre loaded and the block judges a wheel not rolling, it names the loaded
    one: on both 1.5 m/s 3 cm kerbs in at least 90 % of those steps (measured 98 / 100 %), under the 150 N
    outward mid-turn push in at least 90 % (measured 96 %). Sensors only: encoders, gyro, accelerometer."""
    for name in (*KERBS, PUSHES[1]):
        tr = _run(name, "robust").trace
        one, loaded = _one_wheel(tr)
        g = np.asarray(tr["grip_side"])
        judged = one & (g != 0)
        assert judged.sum() > 20, name  # the block did act on a one-wheel phase
        assert np.mean(g[judged] == loaded[judged]) >= 0.9, name


@pytest.mark.parametrize("name", KERBS)
def test_it_takes_the_3cm_kerb_at_1_5_m_s_under_the_bar(name: str) -> None:
    """The locked robot falls here, so the bar is 0.05 rad (measured 0.032 / 0.036; the heading hold alone
    0.234 / 0.229). The yaw after the kick is damped: the robot's yaw rate stays under 2.5 rad/s (measured
    1.85 / 1.93) where the heading hold alone spins it back to more than 3 (4.05 / 4.13)."""
    run = _run(name, "robust")
    row = summarize(COURSES[name], run)
    assert row["max_abs_roll"] < 0.05
    assert judge(COURSES[name], row, summarize(COURSES[name], _run(name, "locked"))) == []
    t, om = np.asarray(run.trace["t"]), np.asarray(run.trace["omega"])
    assert np.max(np.abs(om[t > 1.0])) < 2.5
    assert np.max(np.abs(np.asarray(_run(name, "robust-heading").trace["omega"])[t > 1.0])) > 3.0


@pytest.mark.parametrize("name", PUSHES)
def test_it_keeps_the_lifted_wheel_in_step_under_the_150n_mid_turn_push(name: str) -> None:
    """Under the 150 N mid-turn push one wheel is in the air for 0.17-0.32 s. Damping the gyro's yaw rate through
    both wheels spun it backwards (-22 rad/s) and the robot fell (tests/test_courses_kerb.py); here the lifted
    wheel keeps turning forwards (measured at least 12.8 / 5.1 rad/s) and the course meets the bar."""
    run = _run(name, "robust")
    row = summarize(COURSES[name], run)
    assert judge(COURSES[name], row, summarize(COURSES[name], _run(name, "locked"))) == []
    one, loaded = _one_wheel(run.trace)
    wl, wr = np.asarray(run.trace["wheel_speed_left"]), np.asarray(run.trace["wheel_speed_right"])
    lifted = np.where(loaded < 0, wr, wl)
    assert one.sum() > 100 and np.min(lifted[one]) > 0.0
