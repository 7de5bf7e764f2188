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

Noise comes from ``numpy.random.default_rng(seed)`` in blocks of
:data:`NOISE_BLOCK` rows (the same numbers as one draw for the whole run),
so a seed fixes every sample bit for bit, the loop does no per-step
random-number work, and a 3600 s run starts as fast as a 1 s one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pr_sim.interface import Measurements

G0 = 9.80665
"""The unit g of a data sheet's range (standard gravity, m/s^2), not the simulated gravity."""
NOISE_BLOCK = 4096
"""Rows of sensor noise drawn at a time."""

from pr_sim.sim.channels import FAULT_CHANNELS, FAULT_KINDS, IMU_CHANNELS, MEAS_FIELDS  # noqa: F401 (re-exported)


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
    bandwidth: float = 0.0
    """Corner of the sensor's internal first-order low-pass [Hz] (anti-aliasing /
    output filter, applied before quantisation); 0 = none."""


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

    accel: ChannelParams = ChannelParams(noise=0.01, bias_sigma=0.005, resolution=8 * G0 / 65536)
    gyro: ChannelParams = ChannelParams(noise=0.0017, bias_sigma=2e-4, resolution=math.radians(400) / 65536)
    attitude: ChannelParams = ChannelParams(noise=0.001, bias_sigma=0.001, resolution=math.radians(360) / 65536,
                                            update_steps=10)
    wheel_encoder: EncoderParams = EncoderParams()
    roll_encoder: EncoderParams = EncoderParams(counts_per_rev=40_960)
    faults: tuple = field(default=())
    """Injected :class:`SensorFault` s; empty by default."""


def quat_roll_pitch(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """Roll and pitch [rad] of a world-frame quaternion, Z-Y-X (yaw-pitch-roll) Euler angles.

    Roll phi = atan2(R21, R22), pitch theta = asin(-R20), as an AHRS reports them.
    """
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    return math.atan2(r21, r22), math.asin(max(-1.0, min(1.0, -r20)))




@dataclass(frozen=True)
class SensorFault:
    """A fault on one channel over [t, t + duration) (robustness studies).

    ``dropout``: the channel reads 0 (data lost, the driver fills zeros);
    ``freeze``: it holds the value it had when the fault began;
    ``spike``: ``magnitude`` is added to its output at every step of the window,
    once (a channel held between updates keeps its fault-free value underneath).
    """

    channel: str
    kind: str
    t: float
    duration: float
    magnitude: float = 0.0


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

    The common case (no delay, every channel refreshed every period, no
    fault) runs a plain-float fast path of a few microseconds; delays,
    update intervals and faults take a general path.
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
        # One row of noise per sample, bias folded in, as Python floats (the loop reads rows), drawn in
        # blocks of NOISE_BLOCK rows as the run goes: the same numbers as one draw for the whole run
        # (the generator's stream does not depend on how it is cut), in memory and time that do not
        # grow with the run's length.
        self._rng, self._std, self._bias = rng, std, bias
        self._b0, self._bn = 0, 0
        self._noise: list[list[float]] = []
        self._refill(0)
        # An unquantised channel gets a 1e-12 step: far below double precision's
        # relevance for these magnitudes, and it keeps the loop branch-free.
        res = np.where(res > 0, res, 1e-12)
        self._res = res.tolist()
        self._inv = (1.0 / res).tolist()
        self._a_acc, self._a_gyro, self._a_quat = sadr["imu_acc"], sadr["imu_gyro"], sadr["imu_quat"]
        self._a_enc = (sadr["enc_wheel_left"], sadr["enc_wheel_right"], sadr["enc_roll"])
        self._enc_res = (2 * math.pi / params.wheel_encoder.counts_per_rev,) * 2 + (
            2 * math.pi / params.roll_encoder.counts_per_rev,)
        self._enc_delay = (params.wheel_encoder.delay_steps,) * 2 + (params.roll_encoder.delay_steps,)
        self._imu_delay = [g.delay_steps for g, n in zip(groups, sizes) for _ in range(n)]
        self._imu_update = [g.update_steps for g, n in zip(groups, sizes) for _ in range(n)]
        self._depth = 1 + max(max(self._imu_delay), max(self._enc_delay))
        self._hist = [[0.0] * 8 for _ in range(self._depth)]
        self._counts = [[0] * self._depth for _ in range(3)]
        self._prev = [0, 0, 0]
        self.values = [0.0] * 14
        """Latest outputs in :data:`MEAS_FIELDS` order (the loop records them)."""
        self._clean: list[float] | None = None
        """Latest outputs before faults (what sample-and-hold holds)."""
        self.faults: list[tuple[int, str, int, int, float]] = []
        for f in params.faults:
            self.add_fault(f)
        self._alpha = [1.0 - math.exp(-2.0 * math.pi * g.bandwidth * dt) if g.bandwidth > 0 else 1.0
                       for g, n in zip(groups, sizes) for _ in range(n)]
        self._lp = [0.0] * 8
        self._lp_init = False
        self._filtered = any(a < 1.0 for a in self._alpha)
        self._general = self._depth > 1 or bool(self.faults)
        upd = {(g.update_steps) for g in groups[:2]}
        self._general |= upd != {1}  # accelerometer and gyro refreshed every period on the fast path
        self._att_update = params.attitude.update_steps
        """The fast path holds only the attitude output between its updates (VG440: 100 Hz)."""
        self.k = 0

    def _refill(self, k: int) -> None:
        """Draw the block of noise rows that starts at sample ``k``."""
        self._noise = (self._rng.standard_normal((NOISE_BLOCK, 8)) * self._std + self._bias).tolist()
        self._b0, self._bn = k, k + NOISE_BLOCK

    def add_fault(self, f: SensorFault) -> None:
        """Schedule a fault (validated: channel and kind must be known)."""
        if f.channel not in FAULT_CHANNELS:
            raise ValueError(f"unknown sensor channel '{f.channel}'; accepted: {', '.join(FAULT_CHANNELS)}")
        if f.kind not in FAULT_KINDS:
            raise ValueError(f"unknown sensor fault '{f.kind}'; accepted: {', '.join(FAULT_KINDS)}")
        ch = MEAS_FIELDS.index(f.channel)
        k0 = round(f.t / self.dt)
        self.faults.append((ch, f.kind, k0, k0 + max(1, round(f.duration / self.dt)), f.magnitude))
        self._general = True

    def reset_counts(self, sensordata: np.ndarray) -> None:
        """Zero the encoders' previous counts at the initial pose (no speed spike at t = 0)."""
        for i in range(3):
            c = math.floor(sensordata[self._a_enc[i]] / self._enc_res[i])
            self._prev[i] = c
            self._counts[i] = [c] * self._depth

    def sample(self, sensordata: np.ndarray, meas: Measurements, t: float) -> None:
        """Read MuJoCo's sensordata at this instant and write the hardware readings into ``meas``."""
        k = self.k
        s = sensordata.tolist()
        if k >= self._bn:
            self._refill(k)
        nz = self._noise[k - self._b0]
        rs, iv = self._res, self._inv
        a, g, q = self._a_acc, self._a_gyro, self._a_quat
        if self._general or self._filtered or k % self._att_update == 0:
            w, x, y, z = s[q], s[q + 1], s[q + 2], s[q + 3]
            # attitude: Z-Y-X Euler roll and pitch of the site (quat_roll_pitch, inlined)
            r20 = 2.0 * (x * z - w * y)
            roll = math.atan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
            pitch = math.asin(-r20 if -1.0 < r20 < 1.0 else (-1.0 if r20 > 0 else 1.0))
        else:  # the fast path holds the attitude output between its updates: not computed
            roll = pitch = 0.0
        if self._filtered:
            x = [s[a] + nz[0], s[a + 1] + nz[1], s[a + 2] + nz[2], s[g] + nz[3], s[g + 1] + nz[4],
                 s[g + 2] + nz[5], roll + nz[6], pitch + nz[7]]
            lp, al = self._lp, self._alpha
            if not self._lp_init:
                lp[:] = x
                self._lp_init = True
            for i in range(8):
                lp[i] += al[i] * (x[i] - lp[i])
            v = [round(lp[i] * iv[i]) * rs[i] for i in range(8)]
        else:
            v = [round((s[a] + nz[0]) * iv[0]) * rs[0], round((s[a + 1] + nz[1]) * iv[1]) * rs[1],
                 round((s[a + 2] + nz[2]) * iv[2]) * rs[2], round((s[g] + nz[3]) * iv[3]) * rs[3],
                 round((s[g + 1] + nz[4]) * iv[4]) * rs[4], round((s[g + 2] + nz[5]) * iv[5]) * rs[5],
                 round((roll + nz[6]) * iv[6]) * rs[6], round((pitch + nz[7]) * iv[7]) * rs[7]]
        e0, e1, e2 = self._enc_res
        ea = self._a_enc
        c0, c1, c2 = math.floor(s[ea[0]] / e0), math.floor(s[ea[1]] / e1), math.floor(s[ea[2]] / e2)
        if self._general:
            self._general_path(k, v, [c0, c1, c2])
        else:
            p = self._prev
            inv_dt = 1.0 / self.dt
            if k % self._att_update:  # sample-and-hold of the attitude output between updates
                old = self.values
                v[6] = old[6]
                v[7] = old[7]
            v += [c0 * e0, c1 * e1, c2 * e2, (c0 - p[0]) * e0 * inv_dt, (c1 - p[1]) * e1 * inv_dt,
                  (c2 - p[2]) * e2 * inv_dt]
            p[0], p[1], p[2] = c0, c1, c2
            self.values = v
        self.k = k + 1
        v = self.values
        meas.t = t
        (meas.acc_x, meas.acc_y, meas.acc_z, meas.gyro_x, meas.gyro_y, meas.gyro_z, meas.att_roll, meas.att_pitch,
         meas.wheel_angle_left, meas.wheel_angle_right, meas.roll_joint_angle, meas.wheel_speed_left,
         meas.wheel_speed_right, meas.roll_joint_speed) = v

    def _general_path(self, k: int, v: list[float], counts: list[int]) -> None:
        """Delays, update intervals (sample-and-hold) and faults."""
        depth = self._depth
        slot = k % depth
        self._hist[slot] = v
        old = self.values
        # Sample-and-hold acts on the fault-free readings: a spike is added to this step's output only,
        # so it is added once whatever the channel's update interval (it used to accumulate on a held channel).
        out = list(self._clean) if self._clean is not None else list(old)
        for i in range(8):
            if k % self._imu_update[i] == 0:
                out[i] = self._hist[(k - self._imu_delay[i]) % depth][i]
        for i in range(3):
            ring = self._counts[i]
            ring[slot] = counts[i]
            c = ring[(k - self._enc_delay[i]) % depth]
            res = self._enc_res[i]
            out[8 + i] = c * res
            out[11 + i] = (c - self._prev[i]) * res / self.dt
            self._prev[i] = c
        self._clean = list(out)
        for ch, kind, k0, k1, mag in self.faults:
            if k0 <= k < k1:
                if kind == "dropout":
                    out[ch] = 0.0
                elif kind == "freeze":
                    out[ch] = old[ch]
                else:
                    out[ch] += mag
        self.values = out
