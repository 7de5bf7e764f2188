"""C_omega that damps the yaw through the wheel that grips (``yaw_controller = "grip"``; issue 14).

The heading hold (:mod:`pr_sim.controllers.yaw_heading`) keeps C_omega's rule while a wheel slips: it drives the
encoders' yaw rate to the gyro's, which keeps the unloaded wheel in step but leaves the robot's real yaw
undamped (the 3 cm kerb at 1.5 m/s spins it to 4 rad/s, docs/courses.md). Damping the gyro's yaw rate through
the differential torque instead stops that spin but puts the same torque, reversed, on the lifted wheel, which
has nothing to push on: under a 150 N mid-turn push it spins backwards and the robot falls when it lands.

This block tells the two wheels apart from its own measurements and acts on each with what it can do:

* *Which wheel grips.* While both roll, r (w_R - w_L) / d is the gyro's yaw rate about the vertical (C_omega's
  slip check). When they disagree by more than ``slip_threshold``, one wheel is not rolling. The axle's
  forward speed is carried through the slip by the IMU alone: v_hat (m/s) starts at the wheels' mean ground
  speed r (w_L + w_R) / 2 (encoder + pitch rate: the encoders are relative to the body), the IMU's speed
  integrates the forward specific force less gravity's share, a_x - g (z_world . x_body), and the pitch
  rate's share at the IMU (gyro_y x its height above the axle) is taken off. A rolling wheel's ground speed
  is v_hat -/+ omega_gyro d / 2 (left / right); the wheel further from its own rolling speed is the one that
  does not grip. That is the kinematics of rolling, not a threshold on one course.
* *The gripping wheel* takes the heading hold's yaw torque with the rate term on the gyro's yaw rate,
  -(k_rate (omega_gyro - omega_ref) + k_int psi_err), times ``grip_gain`` = 2 (one wheel gives half the
  yaw moment of a differential torque): it damps the real yaw.
* *The other wheel* takes C_omega's rule, -k_rate (omega_enc - omega_gyro): it is kept in step with the
  gripping wheel and the robot's yaw, so it lands without a kick.

The output is therefore a pair of yaw torques, one per wheel (left, right) [N m], which the matching Q
(:class:`GripMixer`) applies as eq. (1) does per wheel: tau_L = tau_v / 2 - (r / d) tau_yaw_L, tau_R =
tau_v / 2 + (r / d) tau_yaw_R. While both wheels roll the two are equal and the block is the heading hold.
Sensors only; no signal from another block.
"""
from __future__ import annotations

from pr_sim.controllers.yaw_heading import HeadingHoldController
from pr_sim.controllers.yaw_rate import YawParams
from pr_sim.interface import Measurements, RobotInfo


class GripYawController(HeadingHoldController):
    """C_omega with a heading hold whose yaw damping, while a wheel slips, acts through the wheel that grips.

    ``update`` returns (tau_yaw_left, tau_yaw_right) [N m] for :class:`GripMixer`.
    Signals: ``omega_est``, ``heading_error`` (as the heading hold), ``grip_side`` (0 both roll, -1 only the
    left grips, +1 only the right), ``v_hat`` (the IMU-carried forward speed [m/s]).
    """

    signals = ("omega_est", "heading_error", "grip_side", "v_hat")

    def __init__(self, p: YawParams, grip_gain: float = 2.0) -> None:
        self._h_imu = 0.0
        self._g = 0.0  # gravity [m/s^2] and the IMU's height [m]: from the data sheet at reset
        super().__init__(p)  # its _clear (below) widens the probe to four signals
        self.grip_gain = grip_gain
        """Factor on the gripping wheel's yaw torque (rate and heading terms) while a wheel slips [-]: 2 because one
        wheel's force at d / 2 gives half the yaw moment the differential torque gives through both wheels."""
        self._clear()

    def reset(self, robot: RobotInfo) -> None:
        self._h_imu = robot.imu_height  # the roll axis is on the axle line: the IMU's height above the axle [m]
        self._g = robot.g
        self._clear()

    def _clear(self) -> None:
        if len(self.probe) != 4:
            self.probe = [0.0] * 4
        super()._clear()
        self.probe[2] = self.probe[3] = 0.0
        self.v_hat = 0.0
        """The axle's forward speed [m/s]: the wheels' while both roll, carried by the IMU while one does not."""
        self._v_imu = 0.0
        self.grip_side = 0
        self.out = [0.0, 0.0]

    def update(self, s: Measurements, omega_ref: float) -> list[float]:  # type: ignore[override]
        p = self.p
        r = p.wheel_radius
        wl = s.wheel_speed_left + s.gyro_y  # ground-relative wheel rates: the encoders are relative to the body
        wr = s.wheel_speed_right + s.gyro_y
        omega = self._k * (wr - wl)
        omega_gyro = self._observe(s, omega, omega_ref)
        psi, held = self.heading_error, self._held
        wx = self._w[0]
        out = self.out
        pr = self.probe
        pr[1] = psi
        if not self.slipping:
            self.v_hat = 0.5 * r * (wl + wr)
            self._v_imu = self.v_hat + s.gyro_y * self._h_imu
            self.grip_side = 0
            self.omega = omega
            pr[0], pr[2], pr[3] = omega, 0.0, self.v_hat
            out[0] = out[1] = -(p.k_rate * (omega - omega_ref) + p.k_int * held)
            return out
        self._v_imu += (s.acc_x - self._g * wx) * p.dt  # forward specific force less gravity's share: the IMU's accel.
        self.v_hat = self._v_imu - s.gyro_y * self._h_imu  # the axle's speed: the IMU's less the pitch rate's share
        half = 0.5 * omega_gyro * p.tread
        err_l = abs(r * wl - (self.v_hat - half))
        err_r = abs(r * wr - (self.v_hat + half))
        side = -1 if err_l < err_r else 1
        self.grip_side = side
        self.omega = omega_gyro
        pr[0], pr[2], pr[3] = omega_gyro, float(side), self.v_hat
        damp = -self.grip_gain * (p.k_rate * (omega_gyro - omega_ref) + p.k_int * held)
        sync = -p.k_rate * (omega - omega_gyro)
        if side < 0:
            out[0], out[1] = damp, sync
        else:
            out[0], out[1] = sync, damp
        return out


class GripMixer:
    """Block Q for :class:`GripYawController`: (tau_v, (tau_yaw_L, tau_yaw_R)) -> (tau_L, tau_R), eq. (1) per
    wheel."""

    signals: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.probe: list[float] = []
        self._k = 0.25

    def reset(self, robot: RobotInfo) -> None:
        self._k = robot.wheel_radius / robot.tread

    def update(self, meas: Measurements, u: tuple[float, list[float]]) -> tuple[float, float]:
        tau_v, (yl, yr) = u
        k = self._k
        return 0.5 * tau_v - k * yl, 0.5 * tau_v + k * yr
