"""The follower's corner cap (FollowerParams.corner_brake; docs/follow-envelope.md, "The corner cap").

The robot slows for a corner of the person's footprint path before it reaches it: at each point ahead the corner
speed v_c = sqrt(turn_accel / kappa), reached braking at ``corner_brake`` after ``corner_lag``. The curvature is the
heading change of 0.2 m chords over 0.3 m of arc, so the footprints' noise does not slow the robot on a straight and
a tight arc is not averaged away. Fed footprint paths (the block's own state, as its leg detections would make it),
the cap is checked against its formula; on the path where the first cap let a wheel lift, the robot keeps both
wheels down.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import pr_sim
from pr_sim.controllers.follower import ROUND2_TRACK, FollowerBlock, FollowerParams, planned_params
from pr_sim.experiment.runner import execute
from pr_sim.interface import RobotInfo

ROBOT = RobotInfo(dt=0.001, wheel_radius=0.1, tread=0.4, upper_mass=18.0, cg_height=0.4, roll_inertia=3.2,
                  imu_height=0.4, wheel_torque_limit=10.0, roll_torque_limit=35.0, g=9.81)


def _corner_path(radius: float, turn_deg: float = 90.0, lead_in: float = 3.0, lead_out: float = 1.5,
                 spacing: float = 0.05, noise: float = 0.0, seed: int = 0) -> tuple[np.ndarray, float]:
    """Footprints along +x for ``lead_in`` m, an arc of ``radius`` turning left by ``turn_deg``, then straight;
    returns (points (n, 2), arc length where the arc begins [m])."""
    rng = np.random.default_rng(seed)
    turn = math.radians(turn_deg)
    arc = radius * turn
    s = np.arange(0.0, lead_in + arc + lead_out, spacing)
    pts = np.empty((len(s), 2))
    for i, si in enumerate(s):
        if si <= lead_in:
            pts[i] = (si, 0.0)
        elif si <= lead_in + arc:
            a = (si - lead_in) / radius
            pts[i] = (lead_in + radius * math.sin(a), radius * (1.0 - math.cos(a)))
        else:
            e = (lead_in + radius * math.sin(turn), radius * (1.0 - math.cos(turn)))
            d = si - lead_in - arc
            pts[i] = (e[0] + d * math.cos(turn), e[1] + d * math.sin(turn))
    return pts + noise * rng.standard_normal(pts.shape), lead_in


def _block(pts: np.ndarray, p: FollowerParams) -> FollowerBlock:
    b = FollowerBlock(p)
    b.reset(ROBOT)
    b._crumbs[:len(pts)] = pts
    b._nc = len(pts)
    b._path = None
    return b


def _cap_at(b: FollowerBlock, s_robot: float) -> float:
    path = b._smoothed()
    return b._corner_cap(path[0], path[1], path[2], s_robot)


P = replace(planned_params(), corner_brake=1.5)


@pytest.mark.parametrize("radius", [0.3, 0.6, 1.0])
def test_on_the_arc_the_cap_is_the_corner_speed(radius: float) -> None:
    """Robot at the arc's start: v_c = sqrt(turn_accel R) within 5 % (2.5 m/s^2: 0.87 / 1.22 / 1.58 m/s)."""
    pts, s0 = _corner_path(radius)
    b = _block(pts, P)
    v = _cap_at(b, s0)
    v_c = math.sqrt(P.turn_accel * radius)
    assert abs(v - v_c) <= 0.05 * v_c, (v, v_c)


@pytest.mark.parametrize("ahead", [0.3, 0.6, 1.0])
def test_before_the_arc_the_cap_leaves_room_to_brake(ahead: float) -> None:
    """``ahead`` m before a 0.3 m arc: the speed from which v T + (v^2 - v_c^2) / (2 a) = ds reaches v_c at the arc,
    ds between ``ahead`` and ``ahead`` + 0.25 m (the curvature's estimate, over 0.3 m of arc and 0.2 m chords, rises
    to the arc's over its first 0.25 m); the first cap (the largest twice-smoothed curvature within 1 m) is blind to
    the 0.47 m arc's true curvature (it reads at most 75 % of it, a corner speed 15 % or more too fast)."""
    radius = 0.3
    pts, s0 = _corner_path(radius)
    b = _block(pts, P)
    v = _cap_at(b, s0 - ahead)
    a, lag = P.corner_brake, P.corner_lag
    v_c2 = P.turn_accel * radius

    def brake_from(ds: float) -> float:
        return max(math.sqrt(v_c2), -a * lag + math.sqrt(a * a * lag * lag + v_c2 + 2.0 * a * ds))

    half = 0.5 * P.corner_window + P.corner_chord
    assert 0.98 * brake_from(ahead) <= v <= 1.02 * brake_from(ahead + half) < 1.9, (v, brake_from(ahead))
    _, _, s, _, kap, _ = b._smoothed()
    first = float(np.max(np.abs(kap[(s >= s0 - 0.2) & (s <= s0 + 1.0)])))
    assert first <= 0.75 / radius, first


def test_footprint_noise_does_not_slow_the_robot_on_a_straight() -> None:
    """1 cm footprint noise (the leg pair's midpoint is the hip to about 1 cm), 20 straight paths: the cap stays
    above the person's fastest walk, 1.8 m/s, everywhere short of the path's last 0.25 m (beyond: not yet known)."""
    caps = []
    for seed in range(20):
        pts, _ = _corner_path(0.5, turn_deg=0.0, lead_in=4.0, lead_out=0.0, noise=0.01, seed=seed)
        b = _block(pts, P)
        caps += [_cap_at(b, s) for s in np.arange(0.0, 3.0, 0.25)]
    assert min(caps) >= 1.8, min(caps)


def test_footprint_noise_on_a_tight_arc() -> None:
    """1 cm footprint noise on a 0.3 m arc, 10 paths: the cap at the arc is within 10 % of v_c (measured: +1.4 to
    +8.6 %: the moving average of noisy footprints flattens the arc a little), the first cap's 15 % and more."""
    v_c = math.sqrt(P.turn_accel * 0.3)
    for seed in range(10):
        pts, s0 = _corner_path(0.3, noise=0.01, seed=seed)
        v = _cap_at(_block(pts, P), s0)
        assert 0.9 * v_c <= v <= 1.1 * v_c, (seed, v, v_c)


# A path of the follow envelope (studies/follow-envelope.toml, run-00001 of the 1000): a person at 0.95 m/s turning
# on 0.24 m arcs, the robot catching up into them; with the first cap a wheel lifted (support margin 0.44).
TIGHT = """description = "Envelope path: 0.95 m/s, four corners on 0.24 m arcs (follow-envelope run-00001)"
[params]
duration = 24.0
follower = "leg-tracker-plan"
wip_feedforward = true
preview = true
steady_start = 24.0
transient_start = 0.5
transient_end = 24.0
[person]
start = [1.0, 0.0]
waypoints = [[3.3392750120673145, 0.0], [2.5152555109771133, -2.384977365731191], [7.663173445156097, -1.321988741644603], [6.629658869485986, 1.992838221400654], [2.740030396238516, 3.1547426604534605]]
speed = 0.9549791181309871
corner_radius = 0.2372316784603723
"""


# --------------------------------------------------------------------------
# The preview of the path's end (FollowerParams.preview_tail, preview_omega_max)
# --------------------------------------------------------------------------

def _preview_of(b: FollowerBlock, s_robot: float, v: float) -> np.ndarray:
    """The preview's yaw rate [rad/s] the block fills for a robot at arc length ``s_robot`` planning ``v`` [m/s]."""
    path = b._smoothed()
    b.preview.v_ref[:] = v
    b._plan = None  # a constant-speed preview (the plan's own future is not what is checked here)
    b._fill_preview(0.0, path[2], path[4], s_robot, v)
    return b.preview.omega_ref.copy()


def test_a_standing_persons_jitter_does_not_reach_the_preview() -> None:
    """A straight footprint path ending where the person stands, their leg pairs jittering 3 cm across it (footprints
    6 cm apart, a zigzag): without the tail rule the preview carries the zigzag's curvature, tens of rad/s of yaw
    (measured in the follow envelope: 25-34 rad/s, and 13 falls); with it, the straight's, clipped to 3 rad/s."""
    pts, _ = _corner_path(0.5, turn_deg=0.0, lead_in=3.0, lead_out=0.0)
    jitter = np.array([[3.0 + 0.02 * k, 0.03 * (-1) ** k] for k in range(1, 7)])
    pts = np.vstack([pts, jitter])
    raw = _preview_of(_block(pts, replace(P, preview_tail=0.0, preview_omega_max=0.0)), 2.0, 1.0)
    held = _preview_of(_block(pts, P), 2.0, 1.0)
    assert np.max(np.abs(raw)) > 5.0, np.max(np.abs(raw))
    assert np.max(np.abs(held)) <= 0.5, np.max(np.abs(held))


STOP_AND_GO = """description = "Envelope path: 0.55 m/s, a 2.3 s stop, then five corners on 0.37 m arcs (follow-envelope run-00328)"
[params]
duration = 30.0
follower = "leg-tracker-plan"
wip_feedforward = true
wip_coriolis = true
preview = true
steady_start = 30.0
transient_start = 0.5
transient_end = 30.0
[person]
start = [1.0, 0.0]
waypoints = [[3.1419973543112842, 0.0], [5.2839947086225685, 0.0], [7.079007666353302, 1.5806181019647025], [10.07762576213343, 1.7842512889987128], [10.020810980070038, 2.620882272801138], [8.025406724422163, 2.4853763447302635]]
speed = 0.5472777817135797
corner_radius = 0.36655154128735523
pauses = [{ at = 0, duration = 2.335241788558717 }]
"""


def test_setting_off_after_a_stop_keeps_both_wheels_down(tmp_path: Path) -> None:
    """The slowest fall of the follow envelope with the corner cap and the turn compensation but no tail rule
    (run-00328, 0.55 m/s: as the person sets off after the stop, the previewed yaw of the path's jittering end leans
    the body and C_WIP, both wheels leave the ground at 7.6 s and the robot falls at 8.9 s): with the tail rule every
    bound of the issue holds."""
    f = tmp_path / "stop-and-go.toml"
    f.write_text(STOP_AND_GO)
    m = execute(str(f), {"seed": 1159259475}, from_text=False).metrics
    assert m["status"] == "ok" and not m["unstable"], m["reason"]
    assert m["min_support_margin"] >= 0.5 and m["min_person_distance"] >= 0.5
    assert m["follow_error_rms"] <= 0.15 and m["person_lost_time"] <= 1.0
    # the fall without the tail rule, with round 2's person track (round 3's holds there without it as well)
    loose = FollowerBlock(replace(planned_params(), preview_tail=0.0, preview_omega_max=0.0, **ROUND2_TRACK))
    m = pr_sim.run(str(f), seed=1159259475, follower=loose).metrics
    assert m["status"] == "fell", m["status"]
