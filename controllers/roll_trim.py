"""Balance trim for C_roll with baggage: lean until the upper body needs no static roll torque (sensors only).

The principle. The true balance angle of the loaded upper body is where gravity and the centripetal
(inertial) force at its centre of gravity have no torque about the roll axis that the actuator must hold,
apart from the torque an off-axis cg needs to keep the body upright against that same specific force:
at the balance (the specific force f at the cg along the body's z' axis, "the baggage feels no sideways
force") the actuator supplies tau = M y_c |f| exactly, with y_c the cg's lateral offset from the body's
axis; without an offset, zero.

The lateral-accel loop zeroes a_d, the specific force at the roll axis (at the IMU in a steady state):
the balance of a point at the IMU's height (0.40 m), on the body's axis. In a steady turn the specific
force differs with the point by omega^2 times its horizontal displacement, so with the cg raised by
baggage (0.58-0.61 m at 20 kg / 0.8 m) or moved sideways (0.026 m at 20 kg, offset 0.05 m) the loop's
lean is off the cg's balance by 0.01-0.02 rad, while the actuator holds a static torque (measured 3.6 N m
at 20 kg / 0.8 m in turn 1; 0.09 N m unloaded; docs/baggage.md, section 2b).

The trim (a slow outer loop on the torque the controller itself commands; it needs neither M nor h):

* tau_f: the applied command through two cascaded moving means, 0.25 s and 1/7 s, which remove the
  estimator's 4 and 7 Hz dither (and the loop's reply to it) exactly: the static torque.
* tau_0: while the robot does not turn (|omega| < :attr:`TrimParams.straight_rate`), the lean the loop
  holds (a_d = 0) is the cg's balance whatever the cg (no centripetal term): tau_0 = tau_f g / |f| is the
  offset's torque M y_c g.
* While it turns steadily (|omega| > :attr:`TrimParams.turn_rate`) the target is tau_0 |f| / g, |f| the
  accelerometer's z' reading. The a_d the loop regulates is moved by delta = omega^2 lambda, one lever
  lambda [m] per turn direction, adapted as lambda' = (tau_f - target) / (M h_hat omega^2 T): a torque
  error e moves the lean by e / (M h |f|), i.e. a_d by e / (M h); M h_hat (the estimator's) only scales
  the rate. delta enters as an extra torque Kp delta, which the loop's disturbance observer turns into a
  steady shift of a_d by delta (tau_fb = Kp (a_ref - a_d) is what the observer zeroes). (Measured: delta
  subtracted from the a_y the loop reads instead, a reference through C_fb, recovered more slowly after loads:
  2.2-2.5 s against 0.9 and 0.5 s at 5 kg / 0.8 m and 20 kg / 0.3 m, before the dither's cap.)

The joint's Coulomb friction (0.3 N m) is a dead band on the torque: 0.3 / (M h |f|) rad, 0.004 rad
unloaded (M h 7.2 kg m) and 0.0013 rad at 20 kg / 0.8 m (23 kg m); the dither keeps the joint moving, so
the mean friction is far smaller (measured: docs/baggage.md). And a body spread along its axis needs, turning,
the gyroscopic torque omega^2 (I_yy - I_zz) sin(phi) cos(phi) about its cg: with 20 kg at 0.8 m the torque-free
lean is 0.0036 rad from the cg's balance (measured 0.003-0.004), which no sensor here can separate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class TrimParams:
    """Balance-trim settings (SI units)."""

    time_constant: float = 1.0
    """Time constant T of the lever's adaptation [s] (the moving means add about 0.2 s of delay). Measured
    (turn 1, turn-load): 0.5 s oscillates with the loop's slow roll mode (unloaded: roll std 0.047 rad);
    2 s has not converged in the steady window with 20 kg at 0.8 m, offset +0.05 m (steady roll -0.006 rad off,
    std 0.007; both measured with the first version's washed-out rate damping, docs/baggage.md)."""
    windows: tuple[float, float] = (0.25, 1.0 / 7.0)
    """Lengths of the two cascaded moving means on the torque [s]: one period of each dither tone."""
    turn_rate: float = 0.5
    """|omega| above which the lever adapts [rad/s]."""
    straight_rate: float = 0.1
    """|omega| below which the offset's torque tau_0 is learned [rad/s]."""
    rate_tau: float = 0.3
    """Time constant of the low-pass on omega = gyro_z / cos(roll) [s]."""
    steady_tau: float = 0.5
    """Time constant of a second, slower low-pass of omega^2 [s]: the turn is steady while the two differ by
    less than :attr:`steady_tol` of omega^2 (in turn 1's ramp, 1.7 (rad/s)^2/s, they differ by 13 %)."""
    settle_tol: float = 0.05
    """The lever adapts only while a_d through the same moving means is within this of delta [m/s^2]: the loop
    has reached its set point (after turn 1's entry the unloaded loop takes about 2 s to settle from a_y
    -0.15 m/s^2; adapting on that tail's torque set a lever that the trim took 4 s to undo; 0.02 rarely let
    the lever adapt with 20 kg at 0.8 m, whose slow roll mode keeps a_d moving)."""
    steady_tol: float = 0.05
    """Relative difference of the two low-passes of omega^2 below which the turn is steady."""
    offset_tau: float = 0.5
    """Time constant of the learning of tau_0 [s]."""
    offset_hold: float = 0.5
    """tau_0 in use is what was learnt up to one to two of these periods of straight driving ago [s]: what was
    learnt in the period in which a turn began (its torque already in the moving means before the low-passed
    gyro shows it) is discarded."""
    max_lever: float = 0.3
    """Largest |lambda| [m] (the cg 0.6 m above the IMU and 0.16 m aside: far beyond the carrier)."""
    min_mh: float = 2.0
    """Smallest M h_hat used to scale the adaptation [kg m]."""


class _Means:
    """Two cascaded running means, of n1 then n2 samples, on two channels at once (rings of floats; no
    allocation per step)."""

    def __init__(self, n1: int, n2: int) -> None:
        self.n1, self.n2 = max(1, n1), max(1, n2)
        self.rings = ([0.0] * self.n1, [0.0] * self.n1, [0.0] * self.n2, [0.0] * self.n2)
        self.sums = [0.0, 0.0, 0.0, 0.0]
        self.i1 = self.i2 = 0
        self.count = 0
        """Samples pushed, up to n1 + n2 (both means full)."""
        self.full = False

    def push(self, x: float, y: float) -> tuple[float, float]:
        """Push one sample of each channel; their two-stage means."""
        r0, r1, r2, r3 = self.rings
        sm = self.sums
        n1, n2 = self.n1, self.n2
        c = self.count
        i = self.i1
        sm[0] += x - r0[i]
        r0[i] = x
        sm[1] += y - r1[i]
        r1[i] = y
        self.i1 = i + 1 if i + 1 < n1 else 0
        k1 = c + 1 if c < n1 else n1
        x = sm[0] / k1
        y = sm[1] / k1
        i = self.i2
        sm[2] += x - r2[i]
        r2[i] = x
        sm[3] += y - r3[i]
        r3[i] = y
        self.i2 = i + 1 if i + 1 < n2 else 0
        k2 = c + 1 if c < n2 else n2
        if c < n1 + n2:
            self.count = c + 1
            self.full = c + 1 >= max(n1, n2)
        return sm[2] / k2, sm[3] / k2


class BalanceTrim:
    """The outer loop of the module docstring: :meth:`update` once per step, returns delta [m/s^2]."""

    def __init__(self, p: TrimParams, dt: float, g: float) -> None:
        self.p = p
        self.dt = dt
        self.g = g
        self._means = _Means(int(round(p.windows[0] / dt)), int(round(p.windows[1] / dt)))
        self._straight2 = p.straight_rate ** 2
        self._turn2 = p.turn_rate ** 2
        self.a_d_static = 0.0
        """a_d through the moving means [m/s^2]."""
        self._a_rate = dt / (p.rate_tau + dt)
        self._a_off = dt / (p.offset_tau + dt)
        self._a_steady = dt / (p.steady_tau + dt)
        self.omega2_slow = 0.0
        self.gz = 0.0
        """omega, low-passed [rad/s]."""
        self.tau_static = 0.0
        """The torque through the moving means [N m]."""
        self.tau_offset = 0.0
        """tau_0, the offset cg's torque at g [N m]."""
        self._off_live = 0.0
        self._off_mark = 0.0
        self._straight_t = 0.0
        self.lever = [0.0, 0.0]
        """lambda for left (omega > 0) and right turns [m]."""
        self.delta = 0.0
        """The shift of a_d in use [m/s^2]."""
        self.omega2 = 0.0

    def update(self, tau: float, a_d: float, roll: float, gyro_z: float, acc_z: float, mh_hat: float,
               adapt: bool) -> float:
        """One step: ``tau`` the command applied over the last period [N m], ``a_d`` the loop's virtual
        accelerometer at its last step [m/s^2], ``roll`` the AHRS roll [rad] (omega = gyro_z / cos(roll): the gyro's
        y' axis would add the pitch rate, which on the bump is large); ``adapt`` False freezes tau_0 and lambda
        (the fallback or the wheel-lift guard holds, or the estimate is not yet in use)."""
        p = self.p
        x, y = self._means.push(tau, a_d if math.isfinite(a_d) else self.a_d_static)
        self.tau_static = x
        self.a_d_static = y
        if math.isfinite(gyro_z):
            c = math.cos(roll) if math.isfinite(roll) and abs(roll) < 1.0 else 1.0
            self.gz += self._a_rate * (gyro_z / c - self.gz)
        w2 = self.gz * self.gz
        if w2 >= self._straight2 and self._straight_t > 0.0:  # a turn begins: drop this period's learning
            self._off_live, self._straight_t = self._off_mark, 0.0
        self.omega2 = w2
        self.omega2_slow += self._a_steady * (w2 - self.omega2_slow)
        side = 0 if self.gz >= 0.0 else 1
        f = acc_z if math.isfinite(acc_z) and acc_z > 0.5 * self.g else self.g
        if adapt and self._means.full:
            if w2 < self._straight2:
                self._off_live += self._a_off * (x * self.g / f - self._off_live)
                self._straight_t += self.dt
                if self._straight_t >= p.offset_hold:
                    self.tau_offset, self._off_mark, self._straight_t = self._off_mark, self._off_live, 0.0
            elif (w2 > self._turn2 and abs(w2 - self.omega2_slow) < p.steady_tol * w2
                  and abs(y - self.delta) < p.settle_tol):
                e = x - self.tau_offset * f / self.g
                lam = self.lever[side] + self.dt * e / (max(mh_hat, p.min_mh) * w2 * p.time_constant)
                lim = p.max_lever
                self.lever[side] = lim if lam > lim else (-lim if lam < -lim else lam)
        self.delta = w2 * self.lever[side]
        return self.delta
