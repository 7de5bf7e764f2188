"""C_roll for baggage: the paper's loop, gain-scheduled on an online estimate of the upper body's J.

Baggage changes the upper body's roll inertia J and its M h. With k = l the
roll plant is g / (J s^2 - M g h): its high-frequency gain falls as 1/J, and
the paper's loop, designed for the unloaded J, loses its downward gain margin
(15 kg at 0.55 m: J 2.4x, past the ~7 dB margin; a +-35 N m limit cycle).

Estimator (sensors only): :mod:`.load_estimator`. The block adds a small two-tone
torque dither (4 and 7 Hz, 0.6 N m each times the gain scale: 0.3 mrad of roll)
and demodulates the applied torque, the differenced gyro and a_d at those frequencies
(lock-in); J and M h follow by least squares on the plant relation. Unlike a least-squares
fit on the loop's own signals (the first version: band-passed RLS, which drifted to 60 %
of J in a steady turn), it needs no manoeuvre and is not biased by the closed loop.

Schedule. s = clip(J_hat / J_robot, s_min, s_max); the paper's Kp and its
nominal J (observer, eq. 16, and feed-forward, eq. 18) are multiplied by s, Kd by min(s, 3)
(:attr:`AdaptiveParams.kd_cap`: less lets a slow roll/pitch mode grow in turns, more destabilises the
tyre mode), and a roll-rate damping c = 3 J_hat on the washed-out gyro is added
(:attr:`AdaptiveParams.rate_damping`: without it 15-20 kg at 0.8 m oscillate in turn 1),
everything else is the paper's (whatever :class:`LateralAccelParams`' defaults
are: the scheduling is relative, so it follows a redesign of them). s moves
toward its target by at most :attr:`AdaptiveParams.max_step` per retune, one
retune every :attr:`AdaptiveParams.retune_period`; the controller's state is
kept across a retune (the same realisation, only gains change).

Balance trim (:mod:`.roll_trim`): the loop zeroes a_d, the specific force at the IMU's height in a steady
state; with baggage the cg is higher or aside, and a slow outer loop shifts a_d's set point in steady turns
until the static torque the block commands is the offset cg's own, which puts the lean on the loaded cg's
balance. The rate damping acts on the roll's Euler rate (gyro and AHRS attitude; 0 in a steady turn), the
dither's amplitude factor is capped (:attr:`AdaptiveParams.dither_cap`), and when the actuator saturates a
roll-angle fallback holds the posture (in a turn: the sensors' balance angle; straight: the upright).

Logged: ``J_hat``, ``Mh_hat``, ``gain_scale``, ``fallback``, ``trim_a_d``, ``trim_tau``. ``load_estimate`` (J_hat)
is read by the scheduled C_WIP (``wip_design = "scheduled"``, :mod:`.wip_robust`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from pr_sim.controllers.roll_lateral_accel import (SIGNALS as PAPER_SIGNALS, LateralAccelParams,
                                                   LateralAccelRollController, discrete_matrices)
from pr_sim.controllers.load_estimator import LoadEstimator, LockInParams
from pr_sim.controllers.roll_trim import BalanceTrim, TrimParams
from pr_sim.controllers.roll_angle import RollAngleController, RollAngleParams
from pr_sim.interface import Measurements, RobotInfo


SIGNALS = PAPER_SIGNALS + ("J_hat", "Mh_hat", "gain_scale", "fallback", "trim_a_d", "trim_tau")
"""The paper loop's signals, then the estimate of J [kg m^2], of M h [kg m], the gain scale s, 1 while the
roll-angle fallback holds the posture (0 otherwise), the balance trim's shift of a_d [m/s^2] and the static
torque it sees [N m] (:mod:`.roll_trim`)."""


@dataclass(frozen=True, slots=True)
class AdaptiveParams:
    """Estimator and schedule settings (SI units)."""

    lock_in: LockInParams = LockInParams()
    """The dither and its demodulation (:mod:`.load_estimator`)."""
    s_min: float = 0.8
    """Smallest gain scale (whatever the estimate says)."""
    s_max: float = 5.5
    """Largest gain scale (20 kg at 0.8 m: J 16.2 kg m^2 = 5.1 x the unloaded 3.2)."""
    retune_period: float = 0.01
    """Time between two retunes of the gains [s]."""
    max_step: float = 0.08
    """Largest relative change of the gain scale per retune."""
    deadband: float = 0.02
    """Relative change of the target scale below which no retune is made."""
    kp_exponent: float = 1.0
    """Kp is multiplied by s ** kp_exponent."""
    kd_exponent: float = 1.0
    """Kd is multiplied by min(s ** kd_exponent, kd_cap)."""
    kd_cap: float = 3.0
    """Largest factor on Kd. Measured in turn 1 (docs/baggage.md): Kd x s^0.5 lets a slow (0.5 Hz)
    roll/pitch/speed oscillation grow in the steady turn at 10 kg at 0.8 m (s = 3: it falls) and 15 kg
    at 0.55 m (roll std 0.019 rad); Kd x s holds those but lifts the loop gain at the tyre-compliance mode
    (24-25 rad/s) by s, and 15 and 20 kg at 0.8 m (s = 4-5) fall; Kd x min(s, 3) holds both ends."""
    j_exponent: float = 1.0
    """The nominal J of the observer and the feed-forward is multiplied by s ** j_exponent."""
    warmup: float = 0.3
    """No estimate is used before this time after reset [s] (the lock-in's low-passes settle)."""
    h_prior: float = 0.55
    """Height of the baggage's cg above the roll axis [m] assumed to get M h_hat from J_hat (M h is not
    identified apart from J: :meth:`.load_estimator.LoadEstimator.estimate`)."""
    rate_damping: float = 3.0
    """Extra roll-rate damping, c = rate_damping x J_hat [N m s/rad] on the washed-out gyro_x (not in the paper).
    The lateral-accel loop has no stiffness on the angle itself (it regulates a_d, which in a turn follows the
    speed through a = v omega); with heavy, high baggage (15-20 kg at 0.8 m, turn 1) a slow (0.5 Hz) roll /
    pitch / speed oscillation grew until the robot fell (measured: roll std 0.16 rad at 15 kg, a fall at 20 kg;
    with c = 3 J_hat: std 0.0006-0.0008). Raising Kd instead destabilises the tyre mode, which a_d sees
    (the pivot's acceleration) far more than the upper body's gyro does. 0: off."""
    dither_cap: float = 2.0
    """Largest factor on the dither's amplitude (it is the gain scale s below this). The dither shakes the cg:
    with s = 5 (20 kg at 0.8 m) its 4 and 7 Hz motion showed in the balance angle (smoothed over 0.2 s) as
    +-0.006 rad, which with the 0.004 rad between the torque-free lean and the cg's balance (docs/baggage.md)
    took the roll out of the 0.01 rad band for over 1.5 s after a load (turn-load, 10-20 kg at 0.8 m: recovery
    2.5-3.0 s); capped at 3: 10 kg at 0.8 m 2.2 s; at 2.5: 0.34-0.47 s, the ripple +-0.003 rad. The dither is
    then 1.5 N m per tone at s = 5 (five times the joint's 0.3 N m friction), and J_hat over the steady window
    stays within 7 % of J (docs/baggage.md). With the heading hold (the turn at its commanded 1.60 rad/s, not
    1.58) 2.5 left 10 kg at 0.8 m, offset -0.05 m, 0.01002 rad off after the unload at 1.95 s: the 4 Hz tone's
    cg acceleration showed through the balance angle's 0.2 s mean as +-0.0049 rad on the +0.004 rad of the
    torque-free lean. 2.0 (1.2 N m per tone, four times the friction) keeps the ripple to four fifths of that."""
    damping_rate: str = "euler"
    """The rate the damping acts on: "euler", the roll's Euler rate phi' = p + (q sin phi + r cos phi) tan(pitch)
    from the gyro's three rates and the AHRS roll and pitch (0 in a steady turn by kinematics, so nothing to wash
    out); "washout", gyro_x through the wash-out below (the first version). Measured (turn-load, 5 kg at 0.8 m):
    with the wash-out a_d settled 3 s after turn 1's entry (-0.12 m/s^2 at 7 s, -0.06 at 8.5 s: the wash-out's
    memory of the entry's lean rate pushing back), which kept the roll 0.011-0.017 rad off the balance before
    the load; without damping it settled by 7 s. The Euler rate through a wash-out of 2-3 s was worse in turns
    (20 kg at 0.8 m, offset +0.05 m: roll std 0.008-0.010 rad). The cost: on the bump with 20 kg at 0.3 m, offset
    -0.05 m, a_d settles more slowly after the fallback (steady a_y at the cg 0.051 m/s^2; 0.026 with the
    wash-out)."""
    damping_washout: float = 1.0
    """Time constant of the wash-out (first-order high-pass) on gyro_x before the damping [s]: no torque from a
    steady body rate (in a steady turn gyro_x is the yaw rate's projection, -omega sin(pitch)). Measured in
    turn 1: 2 s slowed the approach to the balance (unloaded: steady a_y -0.02 m/s^2 instead of -0.003);
    0.5 s no longer damped the 0.5 Hz mode at 20 kg / 0.8 m (roll std 0.010 rad); 1 s: std 0.0020."""
    fallback: bool = True
    """Safe degradation: when the command sits on the torque limit for :attr:`sat_time` or the wheel-lift guard
    fires, a roll-angle PID (gains from J_hat and M h_hat) holds the roll the loop had (low-passed over
    :attr:`ref_tau`) for at least :attr:`hold_time` after the last such event; the lateral-accel loop is
    stepped all along on the torque actually applied, then takes over again."""
    sat_time: float = 0.005
    """Time at the torque limit that starts the fallback [s]."""
    hold_time: float = 1.0
    """How long the fallback holds after the last saturation or guard event [s]."""
    ref_tau: float = 0.5
    """Time constant of the low-pass on the AHRS roll whose value the fallback holds [s]."""
    fallback_omega_c: float = 2 * math.pi * 1.5
    """Triple closed-loop pole of the fallback roll-angle PID [rad/s] (the baseline's)."""
    J_min: float = 1.0
    """Estimates of J below this are discarded [kg m^2] (a wrong estimate must not zero the gains)."""
    trim: TrimParams | None = TrimParams()
    """The balance trim (:mod:`.roll_trim`): in a steady turn, a_d is shifted until the static torque is the
    offset cg's own, so the roll is the loaded cg's balance angle, not the IMU's. None: off."""
    fallback_ref: str = "auto"
    """What the fallback holds: "balance", the low-passed (:attr:`ref_tau`) roll minus a_d / g, the sensors'
    balance angle (in a turn it keeps moving with the turn); "held", the low-passed roll at the fallback's start
    (the first version); "upright", 0 (the AHRS roll): on straight ground the cg has no lateral acceleration, so
    its balance angle is the upright whatever the baggage, and this needs no a_d (which on the bump's edges
    reads the axle's climb and drop); "auto": "balance" while the robot turns (:attr:`fallback_turn_rate`), else
    "upright"; "auto-held": "balance" while it turns, else "held" (the second version's "auto").
    Measured (bump, 20 kg, offsets +-0.05 m, docs/baggage.md section 4b): "held" took the loop's lean at the
    fallback's start, and with 20 kg on from t = 0 the loop had not settled when the wheel climbed (the schedule
    still the light robot's for 0.3-1 s; roll -0.024 rad where the balance is 0): at 0.8 m, offset +0.05 m, it
    held that lean at 15 N m instead of the offset's 10 N m, 10 N m less headroom for the drop, and fell; at
    0.3 m, offset -0.05 m, a_d settled from that lean into the 1 s steady window (a_y at the cg 0.051 m/s^2;
    "upright": 0.023). "upright" needs the heading hold on the bump (``yaw_controller = "heading"``, section 4b).
    Measured before: "held" in the entry
    of turn 1 with 20 kg at 0.8 m, offset -0.05 m: the command saturated, the fallback held a roll of -0.02 rad
    where the turn needed -0.2 (the centripetal torque at upright, 55 N m, is beyond the actuator): a fall at
    6.3 s (held roll plus the change of theta_ref since, eq. 2, keeps the loop's lag and also fell); "balance"
    holds it, but on the bump with 20 kg at 0.8 m (a_d reads the axle's climb) it falls, where "held" holds.
    ("held" taking the sensors' balance angle at the fallback's start instead of the roll: on the bump with
    offsets +-0.05 m 41/45 points held against 43/45: 15 kg at 0.8 m and 20 kg at 0.55 m, offset +0.05 m, fell.)"""
    fallback_turn_rate: float = 0.3
    """"auto" counts the robot as turning while the balance trim's slow low-pass of omega^2 is above this squared
    [rad/s]: on the bump's far edge the robot yaws at -0.35 rad/s for about 0.2 s (15 kg at 0.8 m), and the
    "balance" reference (a_d then reads the axle's drop) drove the fallback into a +-35 N m oscillation."""


class AdaptiveLateralAccelController(LateralAccelRollController):
    """The paper's C_roll with Kp, Kd and J_nominal scaled by J_hat / J_robot (see the module docstring)."""

    signals = SIGNALS

    def __init__(self, params: LateralAccelParams | None = None, adaptive: AdaptiveParams | None = None) -> None:
        super().__init__(params)
        self.adaptive = AdaptiveParams() if adaptive is None else adaptive
        self.load_estimate = math.nan
        """J_hat [kg m^2] (the scheduled C_WIP reads it); the robot's nominal J from reset on."""

    def reset(self, robot: RobotInfo) -> None:
        super().reset(robot)
        a = self.adaptive
        self._base = self._p
        self._J0 = robot.roll_inertia
        self.load_estimate = robot.roll_inertia
        self.Mh_estimate = robot.upper_mass * robot.cg_height
        """Mh_hat [kg m]."""
        self._est = LoadEstimator(a.lock_in, robot.dt)
        hp = a.h_prior  # M h = M0 h0 + m h_p, J = J0 + m h_p^2: M h = M0 h0 + (J - J0) / h_p
        self._mh_prior = (robot.upper_mass * robot.cg_height - robot.roll_inertia / hp, 1.0 / hp)
        self._gx_prev = math.nan
        self._t0 = math.nan
        self._next_retune = -math.inf
        self.scale = 1.0
        """Gain scale s in use."""
        self.retunes = 0
        """Number of retunes made."""
        self._guard_seen = 0
        self._retune(1.0)
        self._robot_info = robot
        self._angle: RollAngleController | None = None
        self._sat_steps = 0
        self._fb_until = -math.inf
        self._roll_lp = math.nan
        self._ref_alpha = robot.dt / (a.ref_tau + robot.dt)
        self._gx_lp = math.nan
        self._bal_lp = math.nan
        self._trim = None if a.trim is None else BalanceTrim(a.trim, robot.dt, robot.g)
        self._wash_alpha = robot.dt / (a.damping_washout + robot.dt)
        self.fallbacks = 0
        """Number of times the roll-angle fallback took over."""
        self.fallback_steps = 0
        """Number of control periods the fallback held the posture."""

    def _retune(self, s: float) -> None:
        """Rebuild the discrete matrices with Kp, Kd, J scaled by s; the state is kept."""
        b = self._base
        a = self.adaptive
        p = replace(b, Kp=b.Kp * s ** a.kp_exponent, Kd=b.Kd * min(s ** a.kd_exponent, a.kd_cap), J=b.J * s ** a.j_exponent)
        a, bm, c, d = discrete_matrices(p, self._robot.dt, self._robot.g, signals=True)
        self._M[:, :] = np.block([[a, bm], [c, d]])
        self._p = p
        self.scale = s
        self.retunes += 1

    def _schedule(self) -> None:
        """Read the estimate and move the gain scale toward J_hat / J_robot."""
        a = self.adaptive
        est = self._est.estimate(self._mh_prior)
        self._est.renormalise()
        if est is not None and est[0] >= a.J_min:
            self.load_estimate, self.Mh_estimate = est
        target = min(max(self.load_estimate / self._J0, a.s_min), a.s_max)
        s = self.scale
        if abs(target / s - 1.0) > a.deadband:
            self._retune(s * min(max(target / s, 1.0 - a.max_step), 1.0 + a.max_step))

    def update(self, meas: Measurements, theta_ref: float) -> float:
        """Estimate, retune when due, then the paper's step plus the dither; returns tau_roll [N m]."""
        gx, ay, t = meas.gyro_x, meas.acc_y, meas.t
        if math.isnan(self._t0):
            self._t0 = t
        est = self._est
        if math.isfinite(gx) and math.isfinite(ay):
            if math.isfinite(self._gx_prev) and self.guard_steps == self._guard_seen:
                thdd = (gx - self._gx_prev) / self._robot.dt
                est.update(self._tau, thdd, ay + self._base.k * thdd)
            self._gx_prev = gx
        self._guard_seen = self.guard_steps
        r = meas.att_roll
        if math.isfinite(r):
            self._roll_lp = r if math.isnan(self._roll_lp) else self._roll_lp + self._ref_alpha * (r - self._roll_lp)
        if t >= self._next_retune and t - self._t0 > self.adaptive.warmup:
            self._next_retune = t + self.adaptive.retune_period
            self._schedule()
        trim = self._trim
        delta = 0.0
        if trim is not None:  # frozen while the fallback or the guard holds, and before the estimate is used
            adapt = t > self._fb_until and self.guard_steps == self._guard_seen and t - self._t0 > self.adaptive.warmup
            delta = trim.update(self._tau, self.probe[0], r, meas.gyro_z, meas.acc_z, self.Mh_estimate, adapt)
        guard_before = self.guard_steps
        tau = super().update(meas, theta_ref)
        pr = self.probe
        pr[3] = self.load_estimate
        pr[4] = self.Mh_estimate
        pr[5] = self.scale
        if trim is not None:
            pr[7] = delta
            pr[8] = trim.tau_static
        if math.isfinite(r):
            b = r - pr[0] / self._robot.g  # the sensors' balance angle: a_d ~ g (roll - balance)
            self._bal_lp = b if math.isnan(self._bal_lp) else self._bal_lp + self._ref_alpha * (b - self._bal_lp)
        if self.adaptive.fallback and self._degrade(meas, t, tau, guard_before):
            tau = self._angle.update(meas, self._fallback_ref())
            self._tau = tau  # the paper loop (and its observer) is stepped on the torque actually applied
            est.advance()
            self.fallback_steps += 1
            pr[6] = 1.0
            return tau
        pr[6] = 0.0
        if self.guard_steps == self._guard_seen:  # no dither, no damping while the wheel-lift guard holds 0
            lim = self._lim
            a = self.adaptive
            tau += (est.dither(min(self.scale, a.dither_cap)) - a.rate_damping * self.load_estimate * self._rate(meas)
                    + self._p.Kp * delta)  # the trim: the observer makes Kp delta a steady shift of a_d by delta
            tau = lim if tau > lim else (-lim if tau < -lim else tau)
            self._tau = tau
        est.advance()
        return tau

    def _fallback_ref(self) -> float:
        """The roll the fallback holds [rad] (:attr:`AdaptiveParams.fallback_ref`)."""
        a, trim = self.adaptive, self._trim
        turning = trim is not None and trim.omega2_slow >= a.fallback_turn_rate ** 2
        if (a.fallback_ref == "balance" or (a.fallback_ref[:4] == "auto" and turning)) and math.isfinite(self._bal_lp):
            return self._bal_lp
        return 0.0 if a.fallback_ref in ("upright", "auto") else self._hold_ref  # upright: the straight balance

    def _degrade(self, meas: Measurements, t: float, tau: float, guard_before: int) -> bool:
        """True while the roll-angle fallback is to hold (see :attr:`AdaptiveParams.fallback`)."""
        a = self.adaptive
        self._sat_steps = self._sat_steps + 1 if abs(tau) >= self._lim - 1e-9 else 0
        event = self._sat_steps * self._robot.dt >= a.sat_time or self.guard_steps != guard_before
        if event:
            if t > self._fb_until:  # a new fallback: hold the roll the loop had, gains from the estimate
                self.fallbacks += 1
                self._hold_ref = self._roll_lp if math.isfinite(self._roll_lp) else 0.0
                robot = replace(self._robot_info, upper_mass=max(self.Mh_estimate, 0.1) / self._robot_info.cg_height)
                self._angle = RollAngleController(RollAngleParams(omega_c=a.fallback_omega_c, J=self.load_estimate,
                                                                  torque_limit=self._lim))
                self._angle.reset(robot)
            self._fb_until = t + a.hold_time
        return t <= self._fb_until

    def _rate(self, meas: Measurements) -> float:
        """The roll rate the damping acts on [rad/s] (:attr:`AdaptiveParams.damping_rate`; 0 if not finite)."""
        if self.adaptive.damping_rate == "washout":
            return self._washed(meas.gyro_x)
        phi, th = meas.att_roll, meas.att_pitch
        w = meas.gyro_x + (meas.gyro_y * math.sin(phi) + meas.gyro_z * math.cos(phi)) * math.tan(th)
        return w if math.isfinite(w) else 0.0

    def _washed(self, gx: float) -> float:
        """gyro_x minus its low-pass over :attr:`AdaptiveParams.damping_washout` [rad/s] (0 if not finite)."""
        if not math.isfinite(gx):
            return 0.0
        if math.isnan(self._gx_lp):
            self._gx_lp = gx
        self._gx_lp += self._wash_alpha * (gx - self._gx_lp)
        return gx - self._gx_lp
