"""The follower block: find a person's legs in the laser scan, track them, and follow on their footprints.

A block of Fig. 4 in front of R, C_WIP and C_omega: measurements in
(the IMU, the wheel encoders and :class:`~pr_sim.interface.Scan`), references
out (v_ref, omega_ref, and a :class:`~pr_sim.interface.Preview` of the path
ahead for C_roll). It sees no ground truth.

1. **Odometry** (every control period): forward speed from the wheel
   encoders plus the pitch rate (the encoders turn with the pitching
   housing), yaw rate from the gyro (its y' and z' rates and the IMU roll:
   the upper body leans in a turn). The pose (x, y, psi) is in the frame
   the robot started in.
2. **Legs** (each new scan): beams grouped into clusters where neighbouring
   returns are within ``cluster_gap``; a cluster ``leg_min``..``leg_max``
   wide is a leg (its centre pushed back by the leg radius). Two legs
   closer than ``pair_max`` are a person (their midpoint); a lone leg
   counts too, with a larger measurement noise.
3. **Track**: a constant-velocity Kalman filter on the person's position,
   gated at ``gate``; ``track_age`` is the time since the last detection.
   A track lost for longer than ``lost_after`` stops the robot.
4. **Footprints**: each detection of a leg pair (the hip's projection)
   is a footprint; the path is the footprints smoothed by a centred moving
   average (the robot is a metre behind, so it can smooth without lag).
5. **Path following** (100 Hz): the robot's projection on the path gives
   the along-path gap to the person, the lateral and heading errors;
   v_ref = person speed + ``k_gap`` (gap - ``distance``), rate-limited;
   omega_ref = v (kappa - ``k_lat`` e_y - ``k_head`` e_psi) with kappa the
   path's curvature: it drives on the person's own path, corners included.
6. **Preview**: the path ahead of the robot (known up to the person) is
   turned into future (v_ref, omega_ref) samples for C_roll's preview.
7. **Speed plan** (``speed_plan``; the ``leg-tracker-plan`` settings are
   :data:`PLANNED`): the speed demand of 5. drives a committed reference
   model (:mod:`.speed_plan`) whose speed is v_ref and whose future is the
   preview's v_ref, for C_WIP's reference feed-forward
   (``wip_feedforward = true``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pr_sim.controllers.kerb import KerbParams, KerbWatch
from pr_sim.controllers.speed_plan import SpeedPlan, SpeedPlanParams
from pr_sim.interface import Measurements, Preview, References, RobotInfo

SIGNALS = ("track_x", "track_y", "track_age", "gap_est", "follow_v_ref", "follow_omega_ref",
           "odom_x", "odom_y", "odom_yaw", "e_lat")
"""Exposed signals: the track estimate (odometry frame) [m], the time since the person was last seen [s],
the estimated along-path gap [m], the references given to Fig. 4 [m/s, rad/s], the odometry pose [m, rad]
and the lateral error to the footprint path [m]."""


@dataclass(frozen=True)
class FollowerParams:
    """Settings of the follower (SI units)."""

    distance: float = 1.0
    """Following distance along the person's path [m]."""
    min_distance: float = 0.6
    """Closer than this (straight line) the robot brakes to a stop [m]."""
    v_max: float = 1.9
    """Largest speed reference [m/s]."""
    accel: float = 1.5
    """Largest acceleration of v_ref [m/s^2]."""
    gap_tau: float = 0.0
    """The gap estimate is a complementary filter: the person's speed minus the robot's integrated, pulled toward
    the along-path gap with this time constant [s] (the path's ends move in steps as footprints are added: up to
    0.19 m at start-up); 0: the along-path gap as it is."""
    speed_plan: bool = False
    """v_ref is the speed of a reference model driven by the speed demand (:mod:`.speed_plan`), and the preview
    carries its future; False: the demand rate-limited to ``accel`` (the first design), preview at constant speed."""
    predict_accel: float = 0.0
    """The speed plan's preview extrapolates the demand at this fraction of the person's acceleration estimate (the
    person goes on accelerating or braking as they are now; 0: the demand is held)."""
    omega_from_plan: bool = False
    """omega_ref = min(odometry speed, planned speed) x the curvature terms (the robot's speed can overshoot the plan
    in a tight turn; the yaw rate then does not follow it)."""
    k_v: float = 2.5
    tau_a: float = 0.15
    jerk: float = 8.0
    """The reference model's speed gain [1/s], acceleration lag [s] and jerk limit [m/s^3]."""
    commit: float = 0.0
    """The speed plan is fixed this far ahead: a new demand takes effect that much later [s]."""
    k_gap: float = 0.5
    """Gap feedback [1/s]."""
    stop_decel: float = 0.0
    """Plan the stop at the person's predicted stopping point: the person is assumed able to stop at this
    deceleration (or the estimated one if harder), s_stop = s_p + v_p^2 / (2 stop_decel), and the speed demand is
    capped at sqrt(2 ``brake`` (s_stop - ``distance`` - s_robot)) [m/s^2]; 0: off (react to the gap only)."""
    brake: float = 1.2
    """The robot's planned braking for that cap [m/s^2]."""
    guard_decel: float = 0.0
    """Distance guard (from measurements only): the speed demand is capped so that the robot, braking at this
    deceleration after ``guard_lag``, stops ``guard_distance`` short of the tracked person (and, with ``guard_legs``,
    of the leg returns of the latest scan) in a corridor ahead, d measured along the robot's heading:
    v <= a (sqrt(T^2 + 2 (d - d_min) / a) - T) [m/s^2] (at most the plan's ``accel``, which limits its braking);
    0: off."""
    guard_distance: float = 0.6
    """The guard's d_min: how far short of the person it plans to stop [m]."""
    guard_lag: float = 0.35
    """The guard's T: from a new speed demand to the robot's deceleration (the plan's commit, its jerk limit, C_WIP's
    lean back) [s]."""
    guard_width: float = 0.4
    """Half-width of the corridor ahead of the robot in which the person (and leg returns) count for the guard [m]."""
    guard_person_decel: float = 0.0
    """The guard credits the tracked person's own stopping distance, v_p^2 / (2 a_p), with v_p the track's speed along
    the robot's heading and a_p this deceleration: the person is assumed to stop no harder than this [m/s^2]; 0: no
    credit (the person may stop dead, and the guard then holds the robot back whenever it walks behind someone)."""
    guard_corridor: bool = True
    """The guard's d is the track's range along the robot's heading within ``guard_width`` of it; False: the straight
    distance to the track in any direction (the robot in a corner while the person is on the next leg is outside a
    corridor along the robot's heading), and ``guard_person_decel`` credits the track's speed away from the robot."""
    guard_plan: bool = False
    """The guard takes the speed plan's own overshoot off its cap: accelerating at a > 0, the plan gains
    a (``commit`` + a / (2 ``jerk``)) more before it can brake (0.35 m/s at 1.5 m/s^2)."""
    guard_legs: bool = False
    """The guard's d is also the nearest leg centre of the latest scan in the corridor (the back leg swings up to
    0.2 m nearer than the hip at the gait's rhythm: the cap then chatters, measured: follow-zigzag support margin
    0.30 against 0.46 with the track alone); False: the track alone."""
    k_speed: float = 0.0
    """Feedback of the speed error around C_WIP (v_ref = plan + k_speed (plan - v_measured)); 0.7 tipped the
    robot over forward at start-up, so it is off."""
    k_lat: float = 3.0
    """Lateral-error feedback [1/m^2] (per metre driven)."""
    k_head: float = 3.2
    """Heading-error feedback [1/m]."""
    cluster_gap: float = 0.06
    """Neighbouring returns closer than this belong to one object [m]."""
    leg_min: float = 0.02
    leg_max: float = 0.30
    """Width of a cluster that can be a leg [m]."""
    leg_radius: float = 0.06
    """Assumed leg radius: a leg's centre is this far behind its visible surface [m]."""
    pair_max: float = 0.55
    """Two legs closer than this are one person [m]."""
    gate: float = 0.6
    """A detection farther than this from the track's prediction is ignored [m]."""
    acquire_range: float = 3.0
    """The first person is acquired ahead within this range [m]."""
    lost_after: float = 1.5
    """Time without a detection after which the person counts as lost and the robot stops [s]."""
    sigma_acc: float = 2.0
    """Kalman process noise: the person's acceleration, 1 sigma [m/s^2]."""
    sigma_pair: float = 0.05
    sigma_single: float = 0.15
    """Measurement noise of a leg pair's midpoint and of a lone leg [m]."""
    single_along: float = 0.0
    """A lone leg's noise along the track's direction of motion [m] (``sigma_single`` across it): a leg is up to
    half a stride ahead of or behind the hip (0.21 m at the scan's height at full swing), so it tells where the
    person is across their path, hardly where along it; 0: isotropic ``sigma_single``. When the robot leans
    forward 0.2 rad accelerating, the scan plane (0.32 m over the floor) reaches the floor 1.5 m ahead and passes
    under the swinging front foot: for 0.1-0.25 s only the back (standing) leg is seen, and an isotropic lone leg
    pulled the track back (0.27 against 0.80 m/s, follow-street seed 0 at 1.0 s)."""
    scan_pitch: bool = False
    """Place the scan's returns with the upper body's pitch (the IMU's attitude) as well as its roll. The scanner is
    0.22 m over the pitch axis (the axle) and 0.14 m ahead of it: pitched forward 0.2 rad, accelerating, it is 0.044 m
    further forward and its beams reach 2 % less far horizontally than a level scan says, so a person 1 m ahead is
    placed 0.025 m too close; pitched back 0.2 rad, braking, 0.062 m too far. False: the scan is taken as level in
    pitch (the first design). With it, the roll and the pitch are taken back to the scan's stamp by the gyro's rates
    over its delay (0.02 s; the pitch moves at up to 1.3-1.6 rad/s as the plan's acceleration changes sign). The gyro's
    y' rate is taken as the pitch rate: in a turn it also carries yaw rate x sin(roll), up to 0.4 rad/s at 2 rad/s and
    0.2 rad, 8 mrad over the delay, which moves a return 1 m ahead about 2 mm."""
    crumb_spacing: float = 0.05
    """Footprints are kept this far apart [m]."""
    crumb_gate: float = 0.0
    """A leg pair farther than this from the track's prediction updates the track but is no footprint [m]; 0: every
    pair is one. A mis-paired detection (follow-street seed 1: a pair 0.13 m to the side of the person's path as
    they set off from the shop window) put a kink in the footprint path that the robot later drove through at
    1.5 m/s: omega_ref -0.4 -> +1.1 rad/s within 0.3 s on the straight, roll torque on its 35 N m limit, support
    margin 0.35."""
    smooth_half: int = 3
    """Half-width of the footprints' moving average, in footprints."""
    turn_accel: float = 2.0
    """The robot's own corner speed cap: v <= sqrt(turn_accel / |kappa|) over the path ahead [m/s^2]."""
    corner_lookahead: float = 1.0
    """How far ahead along the path the corner cap looks [m] (``corner_brake`` 0)."""
    corner_brake: float = 0.0
    """The corner cap over the whole known path ahead with room to brake: at each point the corner speed
    v_c = sqrt(``turn_accel`` / kappa_w), reached braking at this deceleration after ``corner_lag``,
    v <= max(v_c, -a T + sqrt(a^2 T^2 + v_c^2 + 2 a ds)) [m/s^2] (at most the plan's ``accel``), kappa_w the heading change
    over ``corner_window`` of arc; 0: the first cap (the largest twice-smoothed curvature within
    ``corner_lookahead``, no braking room)."""
    corner_window: float = 0.3
    """Arc length over which the corner cap's curvature is the heading change [m]."""
    corner_chord: float = 0.1
    """The corner cap's headings are those of chords over +- this arc length [m]: one 5 cm footprint segment's heading
    has about 0.1 rad of noise (0.5 1/m over a 0.3 m window, a cap at 1.25 m/s in its 3-sigma spikes), a 0.2 m
    chord's 0.03 rad."""
    corner_lag: float = 0.35
    """The corner cap's T: from a new speed demand to the robot's deceleration [s] (as ``guard_lag``)."""
    plan_lead_max: float = 0.0
    """The speed plan may run at most this far ahead of the measured speed [m/s]: where the robot has fallen further
    behind it (rolling out of a tight turn pushes it back), the plan's speed is brought down to the measured speed
    plus this and its acceleration to at most zero, so C_WIP catches up on a plan it can follow instead of leaning
    0.3 rad toward the old one (the housing then meets the ground); 0: never."""
    corner_holds_rate: bool = False
    """A demand the corner cap lowered goes to the speed plan without the person's acceleration as its rate (as the
    stopping and distance guards' and the kerb cap's): the plan's preview, from which C_WIP leans, then does not
    accelerate past the cap toward the corner. False: the rate is kept (C_WIP leaned for 1.5-2 m/s while the cap held
    1 m/s, and ran to 1.9 m/s into a tight corner; docs/follow-envelope.md, "Round 4")."""
    lead: float = 0.4
    """How far ahead the person's speed is extrapolated for v_ref [s] (C_WIP's lag)."""
    accel_tau: float = 0.15
    """Low-pass time constant of the person's acceleration estimate [s]."""
    output_tau: float = 0.05
    """Time constant of the low-pass on the references given to Fig. 4 [s]."""
    update_steps: int = 10
    """Path following runs every this many control periods (10 = 100 Hz)."""
    kerb_up_speed: float = 0.0
    kerb_down_speed: float = 0.0
    """With a downward range finder (``Measurements.ground``): cross a kerb edge up / down at this speed
    (:mod:`.kerb`) [m/s]; 0: kerbs are not looked for."""
    preview_tail: float = 0.0
    """The preview's curvature beyond the footprint path's last ``preview_tail`` metres is the curvature there [m]: the
    twice-smoothed curvature of the path's end is not known yet (its smoothing window is cut) and, where a standing
    person's leg pairs jitter by a few centimetres, is noise (up to 25-34 rad/s of previewed yaw rate measured in the
    follow envelope, which C_roll's preview and C_WIP's turn compensation then lean for); 0: the end's curvature."""
    preview_omega_max: float = 0.0
    """The preview's yaw rate is clipped to +- this [rad/s], as omega_ref is (3 rad/s); 0: not clipped."""
    preview_dt: float = 0.02
    preview_horizon: float = 1.5
    """Spacing and length of the preview given to C_roll [s]."""


PLANNED = {"speed_plan": True, "gap_tau": 0.3, "commit": 0.1, "k_v": 6.0, "tau_a": 0.05, "jerk": 12.0,
           "predict_accel": 1.0, "accel_tau": 0.05, "lead": 0.3, "sigma_pair": 0.03, "omega_from_plan": True,
           "single_along": 0.4, "sigma_single": 0.1, "crumb_gate": 0.1, "sigma_acc": 4.0, "k_head": 2.5,
           "turn_accel": 2.5, "corner_brake": 1.5, "preview_tail": 0.3, "preview_omega_max": 3.0,
           "scan_pitch": True, "corner_holds_rate": True, "plan_lead_max": 0.4}
"""The settings of ``leg-tracker-plan`` (with ``wip_feedforward = true``; measured in docs/follow.md): the speed plan
committed 0.1 s ahead and previewed for C_WIP's feed-forward, the person's acceleration extrapolated in the preview,
the gap filtered, a tighter leg-pair noise (the pair's midpoint is the hip to about 1 cm), omega_ref from the plan;
a lone leg tells little of where along their path the person is (``single_along``), and a pair far from the track's
prediction is no footprint (``crumb_gate``); with those the faster track (sigma_acc 4) and plan (k_v 6, tau_a 0.05)
keep the support margin, and a softer heading gain and a corner cap of 2.5 m/s^2 (the person turns at up to 2.0)
take the U-turn closer; the corner cap brakes for the corners ahead on their true curvature (``corner_brake``) and
the plan's jerk limit is 12 m/s^3 (5 made the robot start 0.15 s late), and the preview holds the curvature before
the path's last 0.3 m and clips its yaw rate to 3 rad/s (docs/follow-envelope.md, "Round 2"); the scan's returns are
placed with the upper body's pitch (``scan_pitch``), and with the track that leaves, the person's acceleration is
low-passed at 0.05 s (was 0.3) and leads the speed demand by 0.3 s (was 0.4) (docs/follow-envelope.md, "Round 3"); a
demand the corner cap lowered carries no extrapolated rate (``corner_holds_rate``), and the plan runs at most 0.4 m/s
ahead of the measured speed (``plan_lead_max``) (docs/follow-envelope.md, "Round 4")."""


ROUND3_PLAN = {"corner_holds_rate": False, "plan_lead_max": 0.0}
"""The speed plan's settings of ``leg-tracker-plan`` before round 4: ``replace(planned_params(), **ROUND3_PLAN)`` is
round 3's follower, bit for bit (the corner cap's demand kept the person's acceleration as its rate, and the plan was
not held near the measured speed)."""


ROUND2_TRACK = {"scan_pitch": False, "accel_tau": 0.3, "lead": 0.4, **ROUND3_PLAN}
"""The person-track settings of ``leg-tracker-plan`` before round 3 (the scan taken as level in pitch, the person's
acceleration low-passed at 0.3 s, a 0.4 s lead), and the speed plan as it was before round 4 (:data:`ROUND3_PLAN`):
``replace(planned_params(), **ROUND2_TRACK)`` is round 2's follower,
bit for bit (the ablations of tests/test_follow.py, test_follow_corner.py and test_wip_coriolis.py were measured
with it)."""


def planned_params(distance: float = 1.0) -> FollowerParams:
    """:data:`PLANNED` as follower settings."""
    return FollowerParams(distance=distance, **PLANNED)


KERB = {"kerb_up_speed": 0.55, "kerb_down_speed": 0.25}
"""``leg-tracker-kerb``: :data:`PLANNED` and kerb edges crossed at these speeds (measured open-loop on a 2 cm kerb:
up, 0.5-0.6 m/s keeps both wheels down, 0.7 m/s and faster bounces them off it, 0.4 m/s and slower stalls at the face;
down, 0.3 m/s or slower; docs/follow.md)."""


def kerb_params(distance: float = 1.0) -> FollowerParams:
    """:data:`PLANNED` with :data:`KERB`."""
    return FollowerParams(distance=distance, **PLANNED, **KERB)


class FollowerBlock:
    """Block of Fig. 4: (meas, references from the scenario) -> References for the rest of the diagram."""

    signals = SIGNALS

    def __init__(self, p: FollowerParams | None = None) -> None:
        self.p = p or FollowerParams()
        self.probe = [0.0] * len(SIGNALS)
        self.ref = References()
        n = max(2, round(self.p.preview_horizon / self.p.preview_dt) + 1)
        self.preview = Preview(dt=self.p.preview_dt, v_ref=np.zeros(n), omega_ref=np.zeros(n), n=n, version=0)
        self.ref.preview = self.preview
        self._plan: SpeedPlan | None = None
        self._guard_legs = np.zeros((0, 2))

    # ---------------------------------------------------------------- state
    def reset(self, robot: RobotInfo) -> None:
        self.robot = robot
        self.x = self.y = self.psi = 0.0
        self.v_odo = 0.0
        self.v_odo_f = 0.0
        self._v_plan = 0.0
        self._vp_prev = 0.0
        self._a_person = 0.0
        self._k = 0
        self._hist = np.zeros((512, 3))
        self._seq = 0
        self._angles: np.ndarray | None = None
        self.kf_x = np.zeros(4)
        self.kf_P = np.eye(4)
        self.kf_t = -1.0
        self.tracking = False
        self.last_seen = -math.inf
        self._crumbs = np.zeros((20000, 2))
        self._nc = 0
        self._path: tuple[np.ndarray, ...] | None = None
        self._proj = 0
        self.v_ref = self.omega_ref = 0.0
        self.gap = 0.0
        self._gap_f: float | None = None
        self._guard_legs = np.zeros((0, 2))
        self.e_lat = 0.0
        self.preview.version = 0
        self.preview.v_ref[:] = 0.0
        self.preview.omega_ref[:] = 0.0
        self.probe = [0.0] * len(SIGNALS)
        self.ref.v_ref = self.ref.omega_ref = 0.0
        self._out_alpha = robot.dt / (self.p.output_tau + robot.dt)
        p = self.p
        self._plan = SpeedPlan(SpeedPlanParams(k_v=p.k_v, tau_a=p.tau_a, accel=p.accel, jerk=p.jerk, v_max=p.v_max,
                                               commit=p.commit),
                               robot.dt) if p.speed_plan else None
        self._kerb = KerbWatch(KerbParams(up_speed=p.kerb_up_speed, down_speed=p.kerb_down_speed)) \
            if p.kerb_up_speed > 0.0 else None

    # ------------------------------------------------------------ odometry
    def _odometry(self, s: Measurements) -> None:
        r, dt = self.robot.wheel_radius, self.robot.dt
        cphi, sphi = math.cos(s.att_roll), math.sin(s.att_roll)
        pitch_rate = s.gyro_y * cphi - s.gyro_z * sphi
        v = r * (0.5 * (s.wheel_speed_left + s.wheel_speed_right) + pitch_rate)
        yaw_rate = (s.gyro_y * sphi + s.gyro_z * cphi) / max(0.5, math.cos(s.att_pitch))
        psi_mid = self.psi + 0.5 * yaw_rate * dt
        self.x += v * math.cos(psi_mid) * dt
        self.y += v * math.sin(psi_mid) * dt
        self.psi += yaw_rate * dt
        self.v_odo = v
        self.v_odo_f += 0.05 * (v - self.v_odo_f)  # 20 ms low-pass: the encoders' quantisation
        h = self._hist[self._k % len(self._hist)]
        h[0], h[1], h[2] = self.x, self.y, self.psi
        self._k += 1

    def _pose_at(self, t: float) -> tuple[float, float, float]:
        k = int(round(t / self.robot.dt))
        if k < self._k - len(self._hist) + 1 or k < 0:
            k = max(0, self._k - len(self._hist) + 1)
        k = min(k, self._k - 1)
        h = self._hist[k % len(self._hist)]
        return float(h[0]), float(h[1]), float(h[2])

    # ---------------------------------------------------------------- legs
    def _legs(self, s: Measurements) -> np.ndarray:
        """Leg centres in the odometry frame, (n, 2), from the latest scan."""
        sc = s.scan
        p = self.p
        if self._angles is None or len(self._angles) != len(sc.ranges):
            self._angles = sc.angle_min + sc.angle_increment * np.arange(len(sc.ranges))
        rng = sc.ranges
        idx = np.flatnonzero(np.isfinite(rng))
        if len(idx) == 0:
            return np.zeros((0, 2))
        r, a = rng[idx], self._angles[idx]
        roll = s.att_roll
        if p.scan_pitch:  # the attitude when the scan was taken: back by the gyro over its delay
            lag = max(0.0, s.t - sc.stamp)
            roll -= s.gyro_x * lag
            pitch = s.att_pitch - s.gyro_y * lag
        else:
            pitch = s.att_pitch
        cphi, sphi = math.cos(roll), math.sin(roll)
        px = sc.forward + r * np.cos(a)
        ys = r * np.sin(a)  # y' of each return in the scan's plane
        py = ys * cphi - sc.height * sphi
        if p.scan_pitch:  # the scan plane pitched with the upper body: x = x' cos(theta) + z sin(theta)
            cth, sth = math.cos(pitch), math.sin(pitch)
            px = px * cth + (ys * sphi + sc.height * cphi) * sth
        jump = np.hypot(np.diff(px), np.diff(py)) > p.cluster_gap
        cuts = np.flatnonzero(jump | (np.diff(idx) > 2)) + 1
        starts = np.concatenate([[0], cuts])
        ends = np.concatenate([cuts, [len(idx)]])
        x0, y0, psi = self._pose_at(sc.stamp)
        c, sn = math.cos(psi), math.sin(psi)
        legs = []
        for i0, i1 in zip(starts.tolist(), ends.tolist()):
            if i1 - i0 < 2:
                continue
            w = math.hypot(px[i1 - 1] - px[i0], py[i1 - 1] - py[i0])
            if not p.leg_min <= w <= p.leg_max:
                continue
            cx, cy = float(px[i0:i1].mean()), float(py[i0:i1].mean())
            dx, dy = cx - sc.forward, cy
            dn = math.hypot(dx, dy) or 1.0
            cx += p.leg_radius * dx / dn
            cy += p.leg_radius * dy / dn
            legs.append((x0 + c * cx - sn * cy, y0 + sn * cx + c * cy))
        return np.array(legs).reshape(-1, 2)

    def _candidates(self, legs: np.ndarray) -> list[tuple[float, float, bool]]:
        """(x, y, is_pair) person candidates: leg pairs (midpoints) first, then lone legs."""
        out, used = [], set()
        n = len(legs)
        pairs = sorted(((float(np.hypot(*(legs[i] - legs[j]))), i, j) for i in range(n) for j in range(i + 1, n)))
        for dd, i, j in pairs:
            if dd <= self.p.pair_max and i not in used and j not in used:
                used.update((i, j))
                m = 0.5 * (legs[i] + legs[j])
                out.append((float(m[0]), float(m[1]), True))
        out += [(float(legs[i, 0]), float(legs[i, 1]), False) for i in range(n) if i not in used]
        return out

    # --------------------------------------------------------------- track
    def _kf_predict(self, t: float) -> None:
        dt = t - self.kf_t
        if dt <= 0:
            return
        F = np.eye(4); F[0, 2] = F[1, 3] = dt
        q = self.p.sigma_acc ** 2
        G = np.array([[0.5 * dt * dt, 0], [0, 0.5 * dt * dt], [dt, 0], [0, dt]])
        self.kf_x = F @ self.kf_x
        self.kf_P = F @ self.kf_P @ F.T + q * G @ G.T
        self.kf_t = t

    def _kf_update(self, z: tuple[float, float], sigma: float, along: float = 0.0) -> None:
        H = np.zeros((2, 4)); H[0, 0] = H[1, 1] = 1.0
        R = sigma ** 2 * np.eye(2)
        vx, vy = float(self.kf_x[2]), float(self.kf_x[3])
        vn = math.hypot(vx, vy)
        if along > 0.0 and vn > 0.05:  # anisotropic: along the direction of motion, across it
            u = np.array([vx / vn, vy / vn])
            R = R + (along ** 2 - sigma ** 2) * np.outer(u, u)
        elif along > 0.0:
            R = max(along, sigma) ** 2 * np.eye(2)
        S = H @ self.kf_P @ H.T + R
        K = self.kf_P @ H.T @ np.linalg.inv(S)
        self.kf_x = self.kf_x + K @ (np.asarray(z) - H @ self.kf_x)
        self.kf_P = (np.eye(4) - K @ H) @ self.kf_P

    def _on_scan(self, s: Measurements) -> None:
        t = s.scan.stamp
        legs = self._legs(s)
        if self.p.guard_decel > 0.0 and self.p.guard_legs:
            self._guard_legs = legs
        cands = self._candidates(legs)
        p = self.p
        if not self.tracking:
            x0, y0, psi = self._pose_at(t)
            ahead = [(math.hypot(cx - x0, cy - y0), cx, cy) for cx, cy, pair in cands if pair
                     and math.hypot(cx - x0, cy - y0) < p.acquire_range
                     and abs(_wrap(math.atan2(cy - y0, cx - x0) - psi)) < math.radians(45)]
            if not ahead:
                return
            _, cx, cy = min(ahead)
            self.kf_x = np.array([cx, cy, 0.0, 0.0])
            self.kf_P = np.diag([0.05, 0.05, 1.0, 1.0])
            self.kf_t, self.tracking, self.last_seen = t, True, t
            self._crumb(x0, y0, force=True)
            self._crumb(cx, cy, force=True)
            return
        self._kf_predict(t)
        px, py = self.kf_x[0], self.kf_x[1]
        best = None
        for cx, cy, pair in cands:
            dd = math.hypot(cx - px, cy - py)
            lim = p.gate if pair else 0.8 * p.gate
            if dd <= lim and (best is None or (pair, -dd) > (best[2], -best[3])):
                best = (cx, cy, pair, dd)
        if best is None:
            return
        cx, cy, pair, dd = best
        if pair or p.single_along <= 0.0:
            self._kf_update((cx, cy), p.sigma_pair if pair else p.sigma_single)
        else:
            self._kf_update((cx, cy), p.sigma_single, along=p.single_along)
        self.last_seen = t
        if pair and (p.crumb_gate <= 0.0 or dd <= p.crumb_gate):
            self._crumb(cx, cy)

    def _crumb(self, x: float, y: float, force: bool = False) -> None:
        n = self._nc
        if n and not force and math.hypot(x - self._crumbs[n - 1, 0], y - self._crumbs[n - 1, 1]) \
                < self.p.crumb_spacing:
            return
        if n == len(self._crumbs):  # keep the newest half
            self._crumbs[:n // 2] = self._crumbs[n - n // 2:n]
            n = n // 2
            self._proj = max(0, self._proj - (self._nc - n))
        self._crumbs[n] = (x, y)
        self._nc = n + 1
        self._path = None

    # ---------------------------------------------------------------- path
    def _smoothed(self) -> tuple[np.ndarray, ...]:
        """(x, y, s, heading, curvature) of the smoothed footprint path, from a little behind the robot."""
        if self._path is not None:
            return self._path
        lo = max(0, self._proj - 40)
        c = self._crumbs[lo:self._nc]
        k = self.p.smooth_half
        n = len(c)
        if n > 2 * k + 1:
            cs = np.cumsum(np.vstack([np.zeros((1, 2)), c]), axis=0)
            i = np.arange(n)
            a, b = np.maximum(0, i - k), np.minimum(n, i + k + 1)
            c = (cs[b] - cs[a]) / (b - a)[:, None]
        seg = np.hypot(np.diff(c[:, 0]), np.diff(c[:, 1]))
        s = np.concatenate([[0.0], np.cumsum(seg)])
        if n >= 2:
            hd = np.unwrap(np.arctan2(np.diff(c[:, 1]), np.diff(c[:, 0])))
            heading = np.concatenate([hd, hd[-1:]])
            kap = np.zeros(n)
            if n >= 3:
                kap[1:-1] = np.diff(hd) / np.maximum(0.5 * (seg[1:] + seg[:-1]), 1e-3)
                kap[0], kap[-1] = kap[1], kap[-2]
                m = 2 * k + 1
                if n > m:
                    cs = np.cumsum(np.concatenate([[0.0], kap]))
                    i = np.arange(n)
                    k2 = 2 * k  # the curvature, a derivative, is smoothed twice as wide
                    a, b = np.maximum(0, i - k2), np.minimum(n, i + k2 + 1)
                    kap = (cs[b] - cs[a]) / (b - a)
        else:
            heading, kap = np.zeros(n), np.zeros(n)
        self._path = (c[:, 0].copy(), c[:, 1].copy(), s, heading, kap, lo)
        return self._path

    def _follow(self, t: float) -> None:
        p = self.p
        dtu = p.update_steps * self.robot.dt
        v_cmd, w_cmd = 0.0, 0.0
        age = t - self.last_seen
        if self.tracking and self._nc >= 2 and age <= p.lost_after:
            px_, py_, s, hd, kap, lo = self._smoothed()
            n = len(px_)
            j0 = max(0, self._proj - lo)
            j1 = min(n, j0 + 60)
            d2 = (px_[j0:j1] - self.x) ** 2 + (py_[j0:j1] - self.y) ** 2
            j = j0 + int(np.argmin(d2))
            self._proj = lo + j
            c, sn = math.cos(hd[j]), math.sin(hd[j])
            ex, ey = self.x - px_[j], self.y - py_[j]
            along = ex * c + ey * sn
            e_y = -ex * sn + ey * c
            s_r = s[j] + along
            dt_p = t - self.kf_t
            tx, ty = self.kf_x[0] + self.kf_x[2] * dt_p, self.kf_x[1] + self.kf_x[3] * dt_p
            s_p = s[-1] + math.hypot(tx - px_[-1], ty - py_[-1])
            gap = s_p - s_r
            v_person = math.hypot(self.kf_x[2], self.kf_x[3])
            # the person's acceleration (the track's speed differenced, low-passed): C_WIP lags its
            # reference by a few tenths of a second, so the speed to come is commanded that much early
            a_raw = (v_person - self._vp_prev) / dtu
            self._vp_prev = v_person
            self._a_person += (dtu / (p.accel_tau + dtu)) * (a_raw - self._a_person)
            gap = self._filter_gap(gap, v_person, dtu)
            v_lead = v_person + p.lead * self._a_person
            v_cmd = max(0.0, min(p.v_max, v_lead + p.k_gap * (gap - p.distance)))
            capped = False
            if p.stop_decel > 0.0:
                a_stop = max(p.stop_decel, -self._a_person)
                room = gap + v_person * v_person / (2.0 * a_stop) - p.distance
                v_cap = math.sqrt(2.0 * p.brake * max(0.0, room))
                if v_cmd > v_cap:
                    v_cmd, capped = v_cap, True
            if p.guard_decel > 0.0:
                v_guard = self._guard_cap(tx, ty)
                if v_cmd > v_guard:
                    v_cmd, capped = v_guard, True
            dist = math.hypot(tx - self.x, ty - self.y)
            if dist < p.min_distance:
                v_cmd = 0.0
            v_corner = self._corner_speed(px_, py_, s, kap, s_r)
            if v_corner < v_cmd:
                v_cmd = v_corner
                capped = capped or p.corner_holds_rate
            if self._kerb is not None:
                v_kerb = self._kerb.cap(self.x, self.y, self.psi)
                if v_kerb < v_cmd:
                    v_cmd, capped = v_kerb, True
            e_psi = _wrap(self.psi - hd[j])
            kj = float(np.interp(s_r + 0.05, s, kap))
            v_use = max(self.v_odo_f, 0.0)
            if self._plan is not None and p.omega_from_plan:
                v_use = min(v_use, self._plan.v)
            w_cmd = v_use * (kj - p.k_lat * e_y - p.k_head * e_psi)
            self.gap, self.e_lat = gap, e_y
            if self._plan is not None:
                rate = p.predict_accel * self._a_person if v_cmd > 0.0 else 0.0
                if capped:
                    rate = 0.0
                if p.plan_lead_max > 0.0:
                    self._govern(self._plan, max(self.v_odo_f, 0.0))
                self._plan.set_demand(max(0.0, min(p.v_max, v_cmd)), rate)
            self._fill_preview(t, s, kap, s_r, v_use)
        if self._plan is not None:
            if not (self.tracking and self._nc >= 2 and age <= p.lost_after):
                self._plan.set_demand(0.0)
            self.omega_ref = max(-3.0, min(3.0, w_cmd))
            return
        dv = max(-p.accel * dtu, min(p.accel * dtu, v_cmd - self._v_plan))
        self._v_plan += dv
        # C_WIP lags and overshoots a speed ramp: feed back the measured speed's error around it
        self.v_ref = max(0.0, min(p.v_max, self._v_plan + p.k_speed * (self._v_plan - self.v_odo_f)))
        self.omega_ref = max(-3.0, min(3.0, w_cmd))

    def _corner_speed(self, px_: np.ndarray, py_: np.ndarray, s: np.ndarray, kap: np.ndarray, s_r: float) -> float:
        """The corner cap on the speed demand [m/s]: ``corner_brake``'s (:meth:`_corner_cap`), or the first one, the
        path's largest twice-smoothed curvature ``kap`` within ``corner_lookahead`` of the robot's arc length ``s_r``."""
        p = self.p
        if p.corner_brake > 0.0:
            return self._corner_cap(px_, py_, s, s_r)
        ahead = (s >= s_r) & (s <= s_r + p.corner_lookahead)
        k_max = float(np.max(np.abs(kap[ahead]))) if ahead.any() else 0.0
        return math.sqrt(p.turn_accel / max(k_max, 1e-6))

    def _govern(self, plan: SpeedPlan, v_meas: float) -> None:
        """``plan_lead_max``: a plan more than that ahead of the measured speed ``v_meas`` [m/s] is brought back."""
        top = v_meas + self.p.plan_lead_max
        if plan.v > top:
            plan.v = top
            plan.a = min(plan.a, 0.0)

    def _corner_cap(self, px_: np.ndarray, py_: np.ndarray, s: np.ndarray, s_r: float) -> float:
        """``corner_brake``'s cap on the speed demand [m/s] over the smoothed footprint path (points ``px_``, ``py_``
        and arc length ``s`` [m]) ahead of the robot's arc length ``s_r`` [m]."""
        p = self.p
        h, w = 0.5 * p.corner_window, p.corner_chord
        ahead = (s >= max(s_r, s[0] + h + w)) & (s <= s[-1] - h - w)  # chords within the path (beyond: not yet known)
        if not ahead.any():
            return p.v_max
        sa = s[ahead]

        def chord(at: np.ndarray) -> np.ndarray:  # the direction of the chord over at +- w [rad]
            return np.arctan2(np.interp(at + w, s, py_) - np.interp(at - w, s, py_),
                              np.interp(at + w, s, px_) - np.interp(at - w, s, px_))

        turn = chord(sa + h) - chord(sa - h)
        kw = np.abs((turn + math.pi) % (2.0 * math.pi) - math.pi) / p.corner_window
        vc2 = p.turn_accel / np.maximum(kw, 1e-6)
        v = np.maximum(np.sqrt(vc2), braking_speed(sa - s_r, min(p.corner_brake, p.accel), p.corner_lag, vc2))
        return float(np.min(v))

    def guard_range(self, tx: float, ty: float) -> float:
        """The guard's d [m]: the tracked person (``tx``, ``ty``, odometry frame [m]; with ``guard_legs`` the nearest of
        it and the leg centres of the latest scan) within ``guard_width`` of the robot's heading line, along that
        heading, ahead of the axle (inf if none)."""
        c, sn = math.cos(self.psi), math.sin(self.psi)
        d = math.inf
        ax, ay = tx - self.x, ty - self.y
        along = ax * c + ay * sn
        if along > 0.0 and abs(-ax * sn + ay * c) <= self.p.guard_width:
            d = along
        lg = self._guard_legs
        if len(lg):
            lx, ly = lg[:, 0] - self.x, lg[:, 1] - self.y
            al = lx * c + ly * sn
            inside = (al > 0.0) & (np.abs(-lx * sn + ly * c) <= self.p.guard_width)
            if inside.any():
                d = min(d, float(np.min(al[inside])))
        return d

    def _guard_cap(self, tx: float, ty: float) -> float:
        """The guard's cap on the speed demand [m/s]: stop ``guard_distance`` short of :meth:`guard_range` braking at
        ``guard_decel`` after ``guard_lag``."""
        p = self.p
        if p.guard_corridor:
            d = self.guard_range(tx, ty)
            ux, uy = math.cos(self.psi), math.sin(self.psi)
        else:
            d = math.hypot(tx - self.x, ty - self.y)
            ux, uy = (tx - self.x) / max(d, 1e-6), (ty - self.y) / max(d, 1e-6)
        room = d - p.guard_distance
        if math.isinf(room):
            return p.v_max
        if p.guard_person_decel > 0.0:
            vp = max(0.0, float(self.kf_x[2]) * ux + float(self.kf_x[3]) * uy)
            room += vp * vp / (2.0 * p.guard_person_decel)
        if room <= 0.0:
            return 0.0
        cap = float(braking_speed(room, min(p.guard_decel, p.accel), p.guard_lag))
        if p.guard_plan and self._plan is not None and self._plan.a > 0.0:
            cap = max(0.0, cap - self._plan.a * (p.commit + self._plan.a / (2.0 * p.jerk)))
        return cap

    def _filter_gap(self, gap: float, v_person: float, dtu: float) -> float:
        """The complementary filter of ``gap_tau`` (the along-path gap as it is if 0)."""
        tau = self.p.gap_tau
        if tau <= 0.0:
            return gap
        if self._gap_f is None:
            self._gap_f = gap
        self._gap_f += dtu * (v_person - self.v_odo_f) + (dtu / (tau + dtu)) * (gap - self._gap_f)
        return self._gap_f

    def _fill_preview(self, t: float, s: np.ndarray, kap: np.ndarray, s_r: float, v: float) -> None:
        pv = self.preview
        steps = np.arange(pv.n) * pv.dt
        if self._plan is not None:
            self._plan.predict(pv.v_ref, pv.dt)
            ahead = s_r + np.concatenate([[0.0], np.cumsum(0.5 * (pv.v_ref[1:] + pv.v_ref[:-1]) * pv.dt)])
        else:
            pv.v_ref[:] = v
            ahead = s_r + v * steps
        if self.p.preview_tail > 0.0:  # the path's last stretch is not known yet: hold the curvature before it
            ahead = np.minimum(ahead, max(s_r, s[-1] - self.p.preview_tail))
        kap_ahead = np.interp(ahead, s, kap)
        np.multiply(kap_ahead, pv.v_ref, out=pv.omega_ref)
        if self.p.preview_omega_max > 0.0:
            np.clip(pv.omega_ref, -self.p.preview_omega_max, self.p.preview_omega_max, out=pv.omega_ref)
        pv.t0 = t
        pv.version += 1

    # -------------------------------------------------------------- update
    def update(self, s: Measurements, u: References) -> References:
        """References for Fig. 4 (``u``, the scenario's own, is ignored: the person leads)."""
        self._odometry(s)
        if self._plan is not None:
            self.v_ref = self._plan.step()
        g = s.ground
        if self._kerb is not None and g is not None and g.seq:
            self._kerb.on_cast(g, s.att_pitch, self._pose_at(g.stamp))
        sc = s.scan
        if sc is not None and sc.seq != self._seq:
            self._seq = sc.seq
            self._on_scan(s)
        if (self._k - 1) % self.p.update_steps == 0:
            self._follow(s.t)
        # first-order low-pass at 1 kHz of the 100 Hz references: R passes theta_ref's steps straight into
        # a_ref, and C_fb (biproper) into the roll torque
        ref = self.ref
        al = self._out_alpha
        if self._plan is not None:
            ref.v_ref = self.v_ref  # smooth already (bounded jerk), and what the preview says it is
        else:
            ref.v_ref += al * (self.v_ref - ref.v_ref)
        ref.omega_ref += al * (self.omega_ref - ref.omega_ref)
        pr = self.probe
        pr[0], pr[1] = float(self.kf_x[0]), float(self.kf_x[1])
        pr[2] = min(60.0, s.t - self.last_seen) if self.tracking else 0.0
        pr[3], pr[4], pr[5] = self.gap, ref.v_ref, ref.omega_ref
        pr[6], pr[7], pr[8], pr[9] = self.x, self.y, self.psi, self.e_lat
        return ref


def braking_speed(ds: float | np.ndarray, a: float, lag: float,
                  v_end2: float | np.ndarray = 0.0) -> float | np.ndarray:
    """The fastest speed [m/s] from which the robot, braking at ``a`` [m/s^2] after ``lag`` [s], is down to
    sqrt(``v_end2``) within ``ds`` [m]: v T + (v^2 - v_end^2) / (2 a) = ds (scalars or arrays)."""
    return np.sqrt(v_end2 + 2.0 * a * ds + (a * lag) ** 2) - a * lag


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
