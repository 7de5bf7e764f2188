"""C_roll ``lateral-accel-robust``: the new roll loop of issue 14 (uneven ground and pushes).

Default ``core="balance"``, one control period:

* **Balance angle from a_d** (:class:`~pr_sim.controllers.roll_balance.BalanceObserver`): the paper's
  virtual pivot accelerometer a_d = a_y + k theta'' (eq. 12) is g sin(theta - theta_bal) in a steady motion,
  so theta - asin(a_d / g), low-passed (``balance_tau``), is the balance angle; its offset from eq. (2)'s
  theta_ref (the nominal model's) is limited to ``balance_share`` x |theta_ref|.
* **Angle stiffness** (:class:`RollAngleController`, the conventional loop, gains from J_nominal): holds the
  AHRS roll at theta_ref + offset. The printed loop regulates a_d and has no stiffness on the angle; k enters
  only the slowly filtered balance estimate here, so the loop's stability does not depend on k.
* **External torque** (:class:`~pr_sim.controllers.roll_balance.TorqueObserver`): Q (J theta'' - tau_prev -
  M h a_d), at the printed loop's observer bandwidth (6 Hz), subtracted from the command: a push is met with
  the actuator's full torque at once instead of once the angle has grown.
* **HOLD** (contact lost; checks below): both observers freeze (a_d then measures the falling axle, not the
  balance; the torque balance misses the ground's reaction), the angle loop keeps the body's absolute roll.
  Measured over the suite: commanding 0 N m instead (as the first design did) passed 92 courses, against 100.
* **RECOVER** (the roll joint on its stop, ``|q| >= roll_stop - stop_margin``, until ``|q| < roll_stop - 3
  stop_margin``): the observers freeze (the stop's reaction is not a disturbance to cancel) and the angle loop
  brings the body off the stop: a body on its stop is a state the loop detects and leaves.

Contact loss, by two consistency checks of the dynamics (no threshold fitted to a course):

1. *Kinematics*: with both tyres on the ground the axle housing can only roll as fast as the ground's
   cross-level changes under it, |v| G / d for ground no steeper than the grade ``max_grade`` the robot is
   specified for (v from the wheel encoders, d the tread), plus one roll-encoder count per period filtered
   (``rate_floor``). A faster housing roll (gyro_x - roll-joint speed) means a wheel is leaving or striking
   the ground. The bound scales with speed.
2. *Load*: the wheel loads that Newton's law implies from a_y, a_z, theta'' and tau_roll
   (:mod:`pr_sim.controllers.wheel_load`): an estimated load at or below zero is a lifted wheel.

The hold ends ``hold_time`` after both checks pass again. ``core="paper"`` keeps the first design (the
printed loop in LOOP mode, 0 N m in HOLD, the roll-angle loop in RECOVER also when the posture error exceeds
``recover_angle``) for comparison. The counters ``stop_entries``, ``hold_steps`` and ``recover_steps`` report
how often each mode ran.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from pr_sim.controllers.attitude import vertical_in_body
from pr_sim.controllers.roll_angle import RollAngleController, RollAngleParams
from pr_sim.controllers.roll_balance import BalanceObserver, TorqueObserver
from pr_sim.controllers.roll_lateral_accel import LateralAccelParams, LateralAccelRollController
from pr_sim.controllers.wheel_load import WheelLoadEstimator, WheelLoadParams
from pr_sim.interface import Measurements, RobotInfo

LOOP, HOLD, RECOVER = 0, 1, 2
SIGNALS = ("a_d", "tau_dis_hat", "tau_ff", "robust_mode", "load_min_est", "housing_rate", "balance_offset")
CORES = ("balance", "paper")


@dataclass(frozen=True, slots=True)
class RobustParams:
    """Parameters of ``lateral-accel-robust`` beyond the paper's loop (SI units)."""

    base: LateralAccelParams = field(default_factory=LateralAccelParams)
    """The paper's loop; its defaults are the base (its own wheel-lift guard is always switched off). Its
    ``k`` and ``J`` (J_nominal) are the nominal model of both cores."""
    core: str = "balance"
    """``"balance"`` (default): the paper's a_d (eq. 12) estimates the balance angle and a roll-angle loop
    holds it (see :mod:`pr_sim.controllers.roll_balance`); ``"paper"``: the paper's loop in LOOP mode with
    the RECOVER hand-over below (the first design of issue 14, kept for comparison)."""
    balance_tau: float = 0.5
    """Time constant of the balance-angle observer [s] (``core="balance"``)."""
    balance_share: float = 0.5
    """|balance offset| <= this x |theta_ref| (``core="balance"``; see :class:`BalanceObserver`)."""
    balance_hold_zero: bool = False
    """``core="balance"``: command 0 in HOLD (True) or keep the roll-angle loop running (False)."""
    brake_share: float = 1.0
    """``core="balance"``: once the angle loop saturates, the body approaches its target no faster than this
    share of the torque limit (with gravity's help) can stop it: 1 = the nominal model's time-optimal
    switching curve; 0: off."""
    push_omega: float | None = None
    """``core="balance"``: bandwidth of the external-torque observer whose estimate is subtracted from the
    command [rad/s] (:class:`TorqueObserver`, damping ``base.zeta_ob``); None: the printed loop's observer
    bandwidth ``base.omega_ob`` (6 Hz); 0: off. Of 0, 3 and 6 Hz, 6 Hz passed the most courses (105 / 104 / 103
    of 121, docs/courses.md)."""
    turn_ff: bool = False
    """``core="balance"``: cancel the moment of the turn the robot makes beyond the one its references ask
    for, M h a_u with a_u = v omega_z + g tan theta_ref (v from the wheel encoders, omega_z the gyro's yaw rate
    about the vertical; eq. (2) gives v_ref omega_ref = -g tan theta_ref), added to the command at once: a
    kerb's yaw kick or the heading hold's correction is a turn eq. (2)'s theta_ref does not lean into. A study
    option, off by default (docs/courses.md "The 3 cm kerb at 1.5 m/s": with the heading hold's
    ``slip_damping="gyro"`` it takes both 1.5 m/s 3 cm kerbs to 0.015 / 0.012 rad, but the 150 N mid-turn
    pushes then fall)."""
    turn_ff_gate: str = "none"
    """``turn_ff`` while the encoders' yaw rate disagrees with the gyro's by more than C_omega's slip threshold
    (0.3 rad/s; a tyre slides, so v omega_z is no centripetal acceleration): ``"none"`` applies it anyway,
    ``"hold"`` keeps the last value from rolling tyres, ``"zero"`` drops it."""
    turn_ff_v: str = "mean"
    """v for ``turn_ff``: ``"mean"`` of the two wheels, or ``"min"``, the slower wheel's (a wheel in the air
    spins freely; the slower one is the likelier to be on the ground)."""
    max_grade: float = 0.05
    """Cross-level grade (rise / run along the path of one wheel relative to the other) the robot is
    specified to drive over without a contact event: bounds the housing's roll rate on the ground. Of
    0.05, 0.1 and 0.2 (hold_time 0.03 or 0.1 s), 0.05 with 0.03 s gave the smallest max |roll| over the
    bump family (1 cm at 0.6 m/s, 3 cm at 1.11 and 1.5 m/s, edge and ramp exits); a steeper one-sided
    ramp than 5 % therefore counts as a contact event (the loop freezes while the housing rolls faster)."""
    rate_floor: float = 0.15
    """Housing-rate allowance at standstill [rad/s]: one roll-encoder count per period (0.15 rad/s)."""
    rate_tau: float = 0.005
    """First-order filter on the housing's roll rate [s] (as the paper loop's guard)."""
    hold_time: float = 0.03
    """How long HOLD lasts after both contact checks pass again [s]."""
    hold_omega: float = 2 * math.pi * 4.0
    """Natural frequency of the joint hold (PD on the roll encoder, J-scaled) [rad/s]."""
    hold_zeta: float = 0.7
    """Damping of the joint hold."""
    roll_stop: float = 0.45
    """The roll joint's mechanical stop [rad] (data sheet)."""
    stop_margin: float = 0.02
    """The body is on the stop when |roll encoder| >= roll_stop - stop_margin [rad]."""
    recover_angle: float = 0.02
    """|AHRS roll - theta_ref| beyond which the body is far from its posture (a push, a kerb) and the
    roll-angle loop takes over as on the stop [rad]: 4 x the 0.005 rad steady bar. Of 0.1, 0.05 and 0.02,
    0.02 failed the fewest CI courses (9 of 15 against 13 and 12; docs/courses.md)."""
    offset_tau: float = 0.3
    """Time constant of the low-pass on (AHRS roll - theta_ref) in LOOP mode [s]: the loop leans to the
    true balance angle, which eq. (2)'s theta_ref (nominal model) misses by up to 0.05 rad in turn 1; the
    posture error is measured from theta_ref + this offset (frozen outside LOOP)."""
    release_angle: float = 0.01
    """RECOVER ends when |AHRS roll - theta_ref| < this [rad] ..."""
    release_rate: float = 0.05
    """... and |gyro_x| < this [rad/s]: the loop restarts near rest, from a cleared state."""
    load: WheelLoadParams = field(default_factory=WheelLoadParams)
    recover: RollAngleParams = field(default_factory=RollAngleParams)
    """The roll-angle loop that brings the body off the stop."""


def _freeze(inner: LateralAccelRollController, gyro_x: float, tau: float) -> None:
    """Hold the paper loop's state while another mode commands ``tau``: keep its gyro sample (theta'' does
    not jump on resumption) and tell its observer the torque actually applied (its tau_prev input).
    Done from outside so that controllers/roll_lateral_accel.py stays as printed."""
    inner._buf[inner._cur][0] = gyro_x
    inner._tau = tau


class RobustLateralAccelController:
    """``lateral-accel-robust``: see the module docstring. One mode switch and one inner step per call."""

    signals = SIGNALS

    def __init__(self, params: RobustParams | None = None) -> None:
        self.params = RobustParams() if params is None else params
        self.inner = LateralAccelRollController(replace(self.params.base, lift_guard_rate=None))
        self.recovery = RollAngleController(self.params.recover)
        if self.params.core not in CORES:
            raise ValueError(f"core must be one of {CORES}, not {self.params.core!r}")
        if self.params.turn_ff_gate not in ("none", "hold", "zero") or self.params.turn_ff_v not in ("mean", "min"):
            raise ValueError("turn_ff_gate must be none, hold or zero and turn_ff_v mean or min")
        self.probe = [0.0] * len(SIGNALS)

    def reset(self, robot: RobotInfo) -> None:
        p = self.params
        self._robot = robot
        self.inner.reset(robot)
        rp = self.inner.resolved_params
        if p.core == "balance":
            self.recovery = RollAngleController(replace(p.recover, J=float(rp.J)))
            self.balance = BalanceObserver(float(rp.k), robot.g, robot.dt, p.balance_tau, p.balance_share)
            self._brake = 2.0 * p.brake_share * float(rp.torque_limit) / float(rp.J)
            self._mgh_J = robot.upper_mass * robot.g * robot.cg_height / float(rp.J)
            w = float(rp.omega_ob) if p.push_omega is None else p.push_omega
            self.push = (TorqueObserver(float(rp.J), robot.upper_mass * robot.cg_height, robot.dt, w,
                                        float(rp.zeta_ob)) if w > 0 else None)
        self.recovery.reset(robot)
        self.load = WheelLoadEstimator(p.load, robot, float(rp.k))
        J = float(rp.J)
        self._kq, self._dq = J * p.hold_omega ** 2, 2.0 * p.hold_zeta * J * p.hold_omega
        self._lim = float(rp.torque_limit)
        self._alpha = robot.dt / (p.rate_tau + robot.dt)
        self._grade_per_d = p.max_grade / robot.tread
        self._r = robot.wheel_radius
        self._g = robot.g
        self._ff_mh = robot.upper_mass * robot.cg_height if p.turn_ff and p.core == "balance" else 0.0
        self._att = (math.nan, math.nan)
        self._wz = (0.0, 0.0, 1.0)
        self._r_d = robot.wheel_radius / robot.tread
        self._slip = 0.3  # C_omega's slip threshold (controllers/yaw_rate.py YawParams.slip_threshold)
        self._ff_hold = 0.0
        self._on_stop = p.roll_stop - p.stop_margin
        self._off_stop = p.roll_stop - 3.0 * p.stop_margin
        self.mode = LOOP
        self.offset = 0.0
        """Low-passed AHRS roll - theta_ref in LOOP mode [rad]."""
        self._beta = robot.dt / (p.offset_tau + robot.dt)
        self._tau = 0.0
        self._hold_q = 0.0
        self._hold_until = -math.inf
        self.housing_rate = 0.0
        self.hold_steps = 0
        self.recover_steps = 0
        self.stop_entries = 0
        self.probe = [0.0] * len(SIGNALS)

    def _contact_lost(self, meas: Measurements) -> bool:
        w = self.housing_rate
        w += self._alpha * (meas.gyro_x - meas.roll_joint_speed - w)
        self.housing_rate = w
        v = 0.5 * self._r * abs(meas.wheel_speed_left + meas.wheel_speed_right)
        fmin = self.load.update(meas.acc_y, meas.acc_z, meas.gyro_x, meas.att_roll, self._tau)
        self.probe[4] = fmin
        self.probe[5] = w
        return abs(w) > self.params.rate_floor + v * self._grade_per_d or fmin <= 0.0

    def update(self, meas: Measurements, theta_ref: float) -> float:
        """Return tau_roll [N m] for the next period."""
        if self.params.core == "balance":
            return self._update_balance(meas, theta_ref)
        q = meas.roll_joint_angle
        lost = self._contact_lost(meas)
        t = meas.t
        err = meas.att_roll - theta_ref - self.offset
        if self.mode != RECOVER and (abs(q) >= self._on_stop or abs(err) > self.params.recover_angle):
            self.mode = RECOVER
            self.stop_entries += 1
            self.recovery.reset(self._robot)
        if self.mode == RECOVER:
            # the loop keeps running on the torque actually applied (its tau_prev), so its observer
            # sees the true disturbance and its filters follow theta_ref: it resumes without a jump
            self.inner.update(meas, theta_ref)
            if abs(q) < self._off_stop and abs(err) < self.params.release_angle \
                    and abs(meas.gyro_x) < self.params.release_rate:
                self.mode = LOOP
                return self._out(self.inner._tau, LOOP)
            self.recover_steps += 1
            tau = self.recovery.update(meas, theta_ref + self.offset)
            self.inner._tau = tau
            return self._out(tau, RECOVER)
        if lost:
            if self.mode != HOLD:
                self._hold_q = q
            self.mode = HOLD
            self._hold_until = t + self.params.hold_time
        if self.mode == HOLD:
            if t <= self._hold_until:
                self.hold_steps += 1
                tau = 0.0
                _freeze(self.inner, meas.gyro_x, tau)
                return self._out(tau, HOLD)
            self.mode = LOOP
        tau = self.inner.update(meas, theta_ref)
        self.offset += self._beta * err
        pr, ip = self.probe, self.inner.probe
        pr[0], pr[1], pr[2] = ip[0], ip[1], ip[2]
        return self._out(tau, LOOP)

    def _update_balance(self, meas: Measurements, theta_ref: float) -> float:
        """``core="balance"``: the roll-angle loop on theta_ref + the observed balance offset; the observer
        freezes while a wheel is off the ground (HOLD) and while the body is on its stop (RECOVER)."""
        lost = self._contact_lost(meas)
        t = meas.t
        if lost:
            self._hold_until = t + self.params.hold_time
        on_stop = abs(meas.roll_joint_angle) >= (self._off_stop if self.mode == RECOVER else self._on_stop)
        mode = RECOVER if on_stop else (HOLD if t <= self._hold_until else LOOP)
        if mode == RECOVER and self.mode != RECOVER:
            self.stop_entries += 1
        self.mode = mode
        bo = self.balance
        bo.update(meas.acc_y, meas.gyro_x, meas.att_roll, theta_ref, frozen=mode != LOOP)
        pr = self.probe
        pr[0], pr[6] = bo.a_d, bo.offset
        if mode == HOLD:
            self.hold_steps += 1
            if self.params.balance_hold_zero:
                self.recovery.update(meas, theta_ref + bo.offset)  # keeps its state current
                return self._out(0.0, HOLD)
        elif mode == RECOVER:
            self.recover_steps += 1
        target = theta_ref + bo.offset
        tau = self.recovery.update(meas, target)
        if self._brake > 0.0 and (tau >= self._lim or tau <= -self._lim):
            # saturated: the linear loop's region is left; approach the target no faster than the actuator
            # can stop the body there: the nominal model's time-optimal switching curve, from
            # J w^2 / 2 = tau_b |x| + M g h x^2 / 2 (gravity helps to brake on the way back to the balance)
            x, w = meas.att_roll - target, meas.gyro_x
            if x * w < 0.0 and w * w > self._brake * abs(x) + self._mgh_J * x * x:
                tau = -self._lim if w > 0.0 else self._lim
        if self.push is not None:
            d = self.push.update(meas.gyro_x, bo.a_d, self._tau, frozen=mode != LOOP)
            pr[1] = d
            if mode == LOOP:
                lim = self._lim
                tau -= d
                tau = lim if tau > lim else (-lim if tau < -lim else tau)
        if self._ff_mh > 0.0:
            tau = self._turn_ff(meas, theta_ref, tau)
        return self._out(tau, mode)

    def _turn_ff(self, meas: Measurements, theta_ref: float, tau: float) -> float:
        """``tau`` minus M h a_u, clamped: a_u = v omega_z - v_ref omega_ref [m/s^2] is the lateral acceleration
        of the turn the robot makes beyond the one its references ask for (``RobustParams.turn_ff``)."""
        if (meas.att_roll, meas.att_pitch) != self._att:  # 100 Hz attitude: recompute only then
            self._att = (meas.att_roll, meas.att_pitch)
            self._wz = vertical_in_body(meas.att_roll, meas.att_pitch)  # world z in the body frame
        wx, wy, wz = self._wz
        omega_z = wx * meas.gyro_x + wy * meas.gyro_y + wz * meas.gyro_z
        wl, wr = meas.wheel_speed_left, meas.wheel_speed_right
        p = self.params
        if p.turn_ff_gate != "none" and abs(self._r_d * (wr - wl) - omega_z) > self._slip:
            ff = self._ff_hold if p.turn_ff_gate == "hold" else 0.0  # a tyre slides: v omega_z is no turn
        else:
            v = self._r * (wl if abs(wl) < abs(wr) else wr) if p.turn_ff_v == "min" else 0.5 * self._r * (wl + wr)
            ff = self._ff_mh * (v * omega_z + self._g * math.tan(theta_ref))
        self._ff_hold = ff
        self.probe[2] = -ff
        tau -= ff
        lim = self._lim
        return lim if tau > lim else (-lim if tau < -lim else tau)

    def _out(self, tau: float, mode: int) -> float:
        self._tau = tau
        self.probe[3] = float(mode)
        return tau
