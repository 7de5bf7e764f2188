"""The follower's distance guard (FollowerParams.guard_decel; docs/follow-envelope.md, "The distance guard").

A person who stops abruptly in front of the robot: with the guard the robot stays at least the issue's 0.5 m away
(the person, kinematic, collides with nothing: nothing else would stop the robot). The guard works from the
block's Measurements (the scan's leg returns, the track, the odometry): fed a synthetic scan, it reads the range of
the legs it is shown and nothing else.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pr_sim.controllers.follower import FollowerBlock, planned_params
from pr_sim.experiment.runner import execute
from pr_sim.interface import Measurements, References, RobotInfo, Scan

STOP = """description = "A person walks straight at {v} m/s and stops abruptly (3 m/s^2) for 3 s"
[params]
duration = 14.0
follower = "leg-tracker-plan"
wip_feedforward = true
preview = true
v_ramp_start = 0.0
v_ramp_end = 0.0
steady_start = 13.0
transient_start = 0.5
transient_end = 14.0
[person]
start = [1.0, 0.0]
waypoints = [[9.0, 0.0], [14.0, 0.0]]
speed = {v}
accel = 3.0
pauses = [{{ at = 0, duration = 3.0 }}]
"""


@pytest.mark.parametrize("speed", [1.2, 1.6])
def test_guard_keeps_half_a_metre_from_a_person_who_stops_abruptly(speed: float, tmp_path: Path) -> None:
    """Walking at 1.2 / 1.6 m/s, the person stops at 3 m/s^2 (the follower alone comes to 0.30 / 0.03 m)."""
    f = tmp_path / f"stop{speed}.toml"
    f.write_text(STOP.format(v=speed))
    m = execute(str(f), {"follow_guard_decel": 1.5}, from_text=False).metrics
    assert m["status"] == "ok" and not m["unstable"]
    assert m["min_person_distance"] >= 0.5, m["min_person_distance"]
    assert m["person_lost_time"] <= 1.0


ROBOT = RobotInfo(dt=0.001, wheel_radius=0.1, tread=0.4, upper_mass=18.0, cg_height=0.4, roll_inertia=3.2,
                  imu_height=0.4, wheel_torque_limit=10.0, roll_torque_limit=35.0, g=9.81)


def _scan_of_legs(legs: list[tuple[float, float]], radius: float = 0.06) -> np.ndarray:
    """Ranges of 721 beams over +-90 deg from the scanner (at the axle) to circular legs at ``legs`` [m]."""
    a = np.linspace(-math.pi / 2, math.pi / 2, 721)
    r = np.full(len(a), np.inf)
    ux, uy = np.cos(a), np.sin(a)
    for cx, cy in legs:
        b = ux * cx + uy * cy
        disc = b * b - (cx * cx + cy * cy - radius * radius)
        hit = (disc >= 0) & (b > 0)
        r = np.where(hit, np.minimum(r, b - np.sqrt(np.where(hit, disc, 0.0))), r)
    return r


def _drive(block: FollowerBlock, legs: list[tuple[float, float]], seconds: float = 0.5) -> None:
    """The robot standing still, a new scan of ``legs`` every 25 ms: Measurements are all the block gets."""
    block.reset(ROBOT)
    ranges = _scan_of_legs(legs)
    sc = Scan(angle_min=-math.pi / 2, angle_increment=math.pi / 720, range_max=10.0, height=0.32, forward=0.0,
              ranges=ranges)
    ref = References()
    for k in range(int(round(seconds / ROBOT.dt))):
        t = k * ROBOT.dt
        if k % 25 == 0:
            sc.seq += 1
            sc.stamp = t
        block.update(Measurements(t=t, acc_z=9.81, scan=sc), ref)


def test_guard_reads_the_range_of_the_legs_in_the_scan() -> None:
    """Legs 1.2 m ahead: d = 1.2 m (leg centres, the track between them), the cap is the formula's; legs out of the
    corridor ahead: no range, no cap; closer than d_min: 0. With the track alone (the default) it is the track's
    range."""
    p = replace(planned_params(), guard_decel=1.5, guard_legs=True)
    b = FollowerBlock(p)
    _drive(b, [(1.2, 0.1), (1.2, -0.1)])
    assert b.tracking
    d = b.guard_range(float(b.kf_x[0]), float(b.kf_x[1]))
    assert d == pytest.approx(1.2, abs=0.02)
    a, lag, room = 1.5, p.guard_lag, d - p.guard_distance
    assert b._guard_cap(float(b.kf_x[0]), float(b.kf_x[1])) == pytest.approx(
        a * (math.sqrt(lag * lag + 2 * room / a) - lag), rel=1e-12)
    # the same legs 0.5 m to the side of the robot's heading: outside the 0.4 m corridor, the guard sees nothing
    _drive(b, [(1.2, 0.6), (1.2, 0.8)])
    assert b.tracking
    assert math.isinf(b.guard_range(float(b.kf_x[0]), float(b.kf_x[1])))
    assert b._guard_cap(float(b.kf_x[0]), float(b.kf_x[1])) == p.v_max
    # closer than d_min: the cap is 0
    _drive(b, [(0.55, 0.1), (0.55, -0.1)])
    assert b._guard_cap(float(b.kf_x[0]), float(b.kf_x[1])) == 0.0
    # the track alone: one leg nearer in the corridor does not count, the track (the pair's midpoint) does
    bt = FollowerBlock(replace(p, guard_legs=False))
    _drive(bt, [(1.0, 0.1), (1.3, -0.1)])
    assert len(bt._guard_legs) == 0
    assert bt.guard_range(float(bt.kf_x[0]), float(bt.kf_x[1])) == pytest.approx(1.15, abs=0.02)
    _drive(b, [(1.0, 0.1), (1.3, -0.1)])
    assert b.guard_range(float(b.kf_x[0]), float(b.kf_x[1])) == pytest.approx(1.0, abs=0.02)


def test_guard_is_off_by_default_and_leaves_the_follower_unchanged() -> None:
    """planned_params() has no guard (it costs the follow scenarios their bounds: docs/follow-envelope.md); with
    guard_decel = 0 the block's references are the same bits as without the option."""
    assert planned_params().guard_decel == 0.0
    b0, b1 = FollowerBlock(planned_params()), FollowerBlock(replace(planned_params(), guard_width=0.2))
    _drive(b0, [(1.6, 0.1), (1.6, -0.1)])
    _drive(b1, [(1.6, 0.1), (1.6, -0.1)])
    assert (b0.ref.v_ref, b0.ref.omega_ref, b0.gap) == (b1.ref.v_ref, b1.ref.omega_ref, b1.gap)
