"""Hardware-like sensors: an IMU on the upper body, wheel and roll encoders.

MuJoCo's sensors give the exact physical quantity at the sampling instant
(specific force and angular rate at the ``imu`` site, the site's attitude,
joint angles). This module turns them into what the hardware reports:

* IMU (Crossbow VG440-like): 3-axis accelerometer [m/s^2], 3-axis gyro
  [rad/s], and an attitude output (roll, pitch) [rad], each channel with
  white noise, a fixed bias plus a seeded turn-on bias, quantisation, an
  update interval (sample-and-hold) and a delay in control periods, after
  dm_control's observables (update interval, delay, corruptor).
* Encoders: counts per revolution; the angle is counts times resolution and
  the speed is the count difference over one control period, so speed is
  quantised to 2 pi / (cpr dt).

All channels are sampled together by :meth:`SensorSuite.sample` at the
instant the loop calls it; the loop guarantees that this instant is t_k with
the command of the last period still applied (see ``loop.py``).

Noise is drawn up front for the whole run from ``numpy.random.default_rng(seed)``,
so a seed fixes every sample bit for bit and the loop does no per-step
random-number work.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pr_sim.interface import Measurements

# IMU channel order in the internal vectors.
IMU_CHANNELS = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "att_roll", "att_pitch")
ENCODER_CHANNELS = ("wheel_left", "wheel_right", "roll")
MEAS_FIELDS = IMU_CHANNELS + ("wheel_angle_left", "wheel_angle_right", "roll_joint_angle",
                              "wheel_speed_left", "wheel_speed_right", "roll_joint_speed")
"""Columns of the recorded measurement array: :attr:`SensorSuite.imu` then :attr:`SensorSuite.enc`."""


@dataclass(frozen=True)
class ChannelParams:
    """Error model of one group of IMU channels (same for each axis of the group)."""

    noise: float = 0.0
    """White-noise standard deviation per sample [unit of the channel]."""
    bias: float = 0.0
    """Fixed bias, added to every axis [unit]."""
    bias_sigma: float = 0.0
    """Standard deviation of a turn-on bias drawn once per run from the seed [unit]."""
    resolution: float = 0.0
    """Quantisation step [unit]; 0 = none."""
    delay_steps: int = 0
    """Transport delay in control periods (0 = sample of this instant)."""
    update_steps: int = 1
    """Output refresh interval in control periods (sample-and-hold in between)."""


@dataclass(frozen=True)
class EncoderParams:
    """Incremental encoder on a joint, referred to the joint (after the gear)."""

    counts_per_rev: int = 122_880
    """Counts per joint revolution (2048-line quadrature x4 on the motor x gear 15)."""
    delay_steps: int = 0
    """Transport delay in control periods."""


@dataclass(frozen=True)
class SensorParams:
    """Every sensor's error model. Defaults are plausible for the named parts.

    VG440 (Crossbow) data sheet class: accelerometer +/-4 g, 16 bit
    (1.2e-3 m/s^2 per LSB), noise about 1 mg rms; gyro +/-200 deg/s, 16 bit
    (1.07e-4 rad/s), noise about 0.1 deg/s rms; attitude noise about 0.05 deg,
    output at 100 Hz. The large raw bias of a MEMS part is assumed removed by
    a calibration at rest before each run; what remains is a small turn-on
    bias (``bias_sigma``).
    """

    accel: ChannelParams = ChannelParams(noise=0.01, bias_sigma=0.005, resolution=8 * 9.81 / 65536)
    gyro: ChannelParams = ChannelParams(noise=0.0017, bias_sigma=2e-4, resolution=math.radians(400) / 65536)
    attitude: ChannelParams = ChannelParams(noise=0.001, bias_sigma=0.001, resolution=math.radians(360) / 65536,
                                            update_steps=10)
    wheel_encoder: EncoderParams = EncoderParams()
    roll_encoder: EncoderParams = EncoderParams(counts_per_rev=40_960)
    faults: tuple = field(default=())
    """Injected faults (see :mod:`pr_sim.faults`); empty by default."""


def quat_roll_pitch(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """Roll and pitch [rad] of a world-frame quaternion, Z-Y-X (yaw-pitch-roll) Euler angles.

    Roll phi = atan2(R21, R22), pitch theta = asin(-R20), as an AHRS reports them.
    """
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    return math.atan2(r21, r22), math.asin(max(-1.0, min(1.0, -r20)))


class SensorSuite:
    """Samples every sensor at one instant and fills a :class:`Measurements`.

    Parameters
    ----------
    params: the error models.
    sadr: sensordata addresses of ``imu_acc``, ``imu_gyro``, ``imu_quat``,
        ``enc_wheel_left``, ``enc_wheel_right``, ``enc_roll``.
    n_steps: number of samples the run will take (noise is drawn for all).
    dt: control period [s].
    seed: seed of the noise generator.
    """

    def __init__(self, params: SensorParams, sadr: dict[str, int], n_steps: int, dt: float, seed: int) -> None:
        self.params = params
        self.dt = dt
        rng = np.random.default_rng(seed)
        groups = (params.accel, params.gyro, params.attitude)
        sizes = (3, 3, 2)
        std = np.concatenate([np.full(n, g.noise) for g, n in zip(groups, sizes)])
        bias = np.concatenate([g.bias + g.bias_sigma * rng.standard_normal(n) for g, n in zip(groups, sizes)])
        res = np.concatenate([np.full(n, g.resolution) for g, n in zip(groups, sizes)])
        self.turn_on_bias = bias
        # One row of noise per sample; the bias is folded in once here.
        self._noise = rng.standard_normal((n_steps + 1, 8)) * std + bias
        # An unquantised channel gets a 1e-12 step: far below double precision's
        # relevance for these magnitudes, and it keeps the loop branch-free.
        self._res = np.where(res > 0, res, 1e-12)
        self._inv_res = 1.0 / self._res
        self._a_acc, self._a_gyro, self._a_quat = sadr["imu_acc"], sadr["imu_gyro"], sadr["imu_quat"]
        self._a_enc = (sadr["enc_wheel_left"], sadr["enc_wheel_right"], sadr["enc_roll"])
        self._enc_res = (2 * math.pi / params.wheel_encoder.counts_per_rev,) * 2 + (
            2 * math.pi / params.roll_encoder.counts_per_rev,)
        self._enc_delay = (params.wheel_encoder.delay_steps,) * 2 + (params.roll_encoder.delay_steps,)
        # Group bookkeeping: (slice, delay, update interval).
        self._groups = ((slice(0, 3), groups[0]), (slice(3, 6), groups[1]), (slice(6, 8), groups[2]))
        depth = 1 + max(max(g.delay_steps for g in groups), max(self._enc_delay))
        self._depth = depth
        self._hist = np.zeros((depth, 8))
        self._raw = np.zeros(8)
        self.imu = np.zeros(8)
        """Latest IMU output vector, order :data:`IMU_CHANNELS`."""
        self._counts = [[0] * depth for _ in range(3)]
        self._prev_counts = [0, 0, 0]
        self.enc = np.zeros(6)
        """Latest encoder outputs: angles L, R, roll [rad]; speeds L, R, roll [rad/s]."""
        self.k = 0

    def reset_counts(self, sensordata: np.ndarray) -> None:
        """Zero the encoders' previous counts at the initial pose (no speed spike at t = 0)."""
        for i in range(3):
            c = math.floor(sensordata[self._a_enc[i]] / self._enc_res[i])
            self._prev_counts[i] = c
            self._counts[i] = [c] * self._depth

    def sample(self, sensordata: np.ndarray, meas: Measurements, t: float) -> None:
        """Read MuJoCo's sensordata at this instant and write the hardware readings into ``meas``."""
        k = self.k
        raw = self._raw
        a, g, q = self._a_acc, self._a_gyro, self._a_quat
        raw[0:3] = sensordata[a:a + 3]
        raw[3:6] = sensordata[g:g + 3]
        roll, pitch = quat_roll_pitch(sensordata[q], sensordata[q + 1], sensordata[q + 2], sensordata[q + 3])
        raw[6] = roll
        raw[7] = pitch
        raw += self._noise[k]
        np.multiply(raw, self._inv_res, out=raw)
        np.rint(raw, out=raw)
        raw *= self._res
        hist = self._hist
        slot = k % self._depth
        hist[slot] = raw
        imu = self.imu
        for sl, gp in self._groups:
            if k % gp.update_steps == 0:
                imu[sl] = hist[(k - gp.delay_steps) % self._depth, sl]
        enc = self.enc
        for i in range(3):
            res = self._enc_res[i]
            ring = self._counts[i]
            ring[slot] = math.floor(sensordata[self._a_enc[i]] / res)
            c = ring[(k - self._enc_delay[i]) % self._depth]
            enc[i] = c * res
            enc[3 + i] = (c - self._prev_counts[i]) * res / self.dt
            self._prev_counts[i] = c
        self.k = k + 1
        v = imu.tolist()
        meas.t = t
        meas.acc_x, meas.acc_y, meas.acc_z, meas.gyro_x, meas.gyro_y, meas.gyro_z, meas.att_roll, meas.att_pitch = v
        e = enc.tolist()
        meas.wheel_angle_left, meas.wheel_angle_right, meas.roll_joint_angle = e[0], e[1], e[2]
        meas.wheel_speed_left, meas.wheel_speed_right, meas.roll_joint_speed = e[3], e[4], e[5]
