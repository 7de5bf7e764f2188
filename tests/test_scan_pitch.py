"""The range finder pitches with the upper body: the follower places its returns with the IMU's pitch
(FollowerParams.scan_pitch; docs/follow.md, "The scan's pitch").

The scanner is 0.22 m over the axle (the pitch axis) and 0.14 m ahead of it. A synthetic scan is ray cast from a
pitched scanner to two vertical legs 1 m ahead; a robot standing still (odometry at the origin) reads them through
its Measurements only. Placed with the pitch, the person is where a level scan puts them; taken as level, a scan
pitched forward 0.2 rad (accelerating) puts the person about 2.5 cm too close and one pitched back (braking) about
6.2 cm too far (the geometry in scan_pitch's docstring).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pr_sim.controllers.follower import FollowerBlock, planned_params
from pr_sim.interface import Measurements, References, RobotInfo, Scan
from pr_sim.sim.lidar import LidarParams

ROBOT = RobotInfo(dt=0.001, wheel_radius=0.1, tread=0.4, upper_mass=18.0, cg_height=0.4, roll_inertia=3.2,
                  imu_height=0.4, wheel_torque_limit=10.0, roll_torque_limit=35.0, g=9.81)
LIDAR = LidarParams()
LEGS = ((1.0, 0.1), (1.0, -0.1))
"""Leg axes in the robot's heading frame, relative to the axle [m]."""


def _pitched_scan(pitch: float, radius: float = 0.065) -> tuple[np.ndarray, np.ndarray]:
    """(angles, ranges) of a scan from the scanner pitched by ``pitch`` (top forward > 0) to vertical cylinders."""
    a = np.arange(-math.radians(90), math.radians(90) + 1e-9, LIDAR.resolution)
    c, s = math.cos(pitch), math.sin(pitch)
    ox = LIDAR.forward * c + LIDAR.height * s  # the scanner's origin, horizontal, ahead of the axle
    dx, dy = np.cos(a) * c, np.sin(a)  # the beams' horizontal components (per metre of range)
    r = np.full(len(a), np.inf)
    for cx, cy in LEGS:
        qx = ox - cx
        A = dx * dx + dy * dy
        B = 2.0 * (qx * dx + (0.0 - cy) * dy)
        C = qx * qx + cy * cy - radius * radius
        disc = B * B - 4.0 * A * C
        hit = disc >= 0.0
        t = (-B - np.sqrt(np.where(hit, disc, 0.0))) / (2.0 * A)
        r = np.where(hit & (t > 0), np.minimum(r, t), r)
    return a, r


def _track(pitch: float, scan_pitch: bool) -> tuple[float, float]:
    """Where the standing robot's track puts the person after 0.5 s of scans taken at ``pitch``."""
    block = FollowerBlock(replace(planned_params(), scan_pitch=scan_pitch))
    block.reset(ROBOT)
    a, ranges = _pitched_scan(pitch)
    sc = Scan(angle_min=float(a[0]), angle_increment=LIDAR.resolution, range_max=LIDAR.range_max,
              height=LIDAR.height, forward=LIDAR.forward, ranges=ranges)
    ref = References()
    for k in range(500):
        t = k * ROBOT.dt
        if k % 25 == 0:
            sc.seq += 1
            sc.stamp = t
        block.update(Measurements(t=t, att_pitch=pitch, scan=sc), ref)
    assert block.tracking
    return float(block.kf_x[0]), float(block.kf_x[1])


@pytest.mark.parametrize("pitch", [0.2, 0.1, -0.1, -0.2])
def test_a_pitched_scan_puts_the_person_where_a_level_one_does(pitch: float) -> None:
    level_x, level_y = _track(0.0, True)
    assert _track(0.0, False) == (level_x, level_y)  # level: the same either way
    x, y = _track(pitch, True)
    assert abs(x - level_x) <= 0.003 and abs(y - level_y) <= 0.003, (pitch, x, level_x)
    raw_x, _ = _track(pitch, False)
    # taken as level: x error = h sin(theta) - (forward + r)(1 - cos(theta)), r ~ the person's range
    expect = LIDAR.height * math.sin(pitch) - (LIDAR.forward + level_x) * (1.0 - math.cos(pitch))
    assert abs((level_x - raw_x) - expect) <= 0.006, (pitch, level_x - raw_x, expect)
    assert abs(level_x - raw_x) >= 0.01
