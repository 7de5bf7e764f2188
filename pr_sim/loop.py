"""The 1 kHz loop: sample sensors, run the controller, hold its command, step physics.

Timing, per control period k (t_k = k dt, dt = 1 ms, physics timestep dt / n_sub):

1. The model holds state x_k and the command u_{k-1} (zero-order hold).
   ``mj_step1`` has computed positions, velocities and the position/velocity
   sensors (gyro, attitude, encoders) of x_k; the acceleration stage
   (``mj_fwdActuation``, ``mj_fwdAcceleration``, ``mj_fwdConstraint``,
   ``mj_sensorAcc``) has computed the accelerometer and wheel loads of x_k
   under u_{k-1}. So every IMU channel describes the same instant t_k, under
   the command held during the last period, as a real IMU sampled just
   before the next command would see it.
2. The sensor models turn that into hardware readings; the controller
   computes u_k; actuator limits are applied.
3. ``mj_step2`` recomputes the acceleration stage under u_k and integrates
   to x_{k+1} (then ``mj_step`` for the remaining substeps), and step 1
   runs again for t_{k+1}.

The loop records raw arrays (qpos, qvel, sensordata, applied torques,
measurements, controller probes, body poses every ``pose_stride`` steps)
into preallocated buffers; derived ground-truth columns are computed after
the run, vectorised, in :mod:`pr_sim.truth`.

A run ends early, at the step where it happens, on a MuJoCo warning (a
diverging simulation: MuJoCo would silently reset the state), a non-finite
sensor value, a controller exception or non-finite output, a fall, or an
interrupt (SIGINT/SIGTERM). Everything up to that step is kept.
"""
from __future__ import annotations

import math
import signal
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from pr_sim.actuators import ActuatorLimits
from pr_sim.interface import Command, Controller, Measurements, References, RobotInfo
from pr_sim.model import Handles
from pr_sim.sensors import MEAS_FIELDS, SensorParams, SensorSuite

FATAL_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                  mujoco.mjtWarning.mjWARN_BADQPOS)


@dataclass(frozen=True)
class Event:
    """Something the scenario does to the plant at a given control step (push, payload, fault)."""

    step: int
    apply: Callable[[mujoco.MjModel, mujoco.MjData], None]
    label: str = ""


@dataclass(frozen=True)
class LoopConfig:
    """Loop settings."""

    n_steps: int
    """Control periods to run."""
    control_dt: float = 1e-3
    """Control period [s]."""
    pose_stride: int = 10
    """Body poses are recorded every this many control steps (for 3D playback)."""
    fall_angle: float = 0.7
    """The robot has fallen when the upper body or the axle housing tilts more than this from vertical [rad]."""
    seed: int = 0
    """Seed of the sensor noise."""


@dataclass
class RunResult:
    """Raw record of a run. Row k is the control instant t_k (state x_k, command u_k)."""

    status: str
    """ok, fell, diverged, controller-error or interrupted."""
    reason: str
    n: int
    """Rows recorded (control steps completed)."""
    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    sensordata: np.ndarray
    tau: np.ndarray
    """Applied torques after limits (tau_left, tau_right at the wheels; tau_roll at the joint) [N m]."""
    meas: np.ndarray
    """What the controller was given, columns :data:`pr_sim.sensors.MEAS_FIELDS`."""
    probe: np.ndarray
    probe_names: tuple[str, ...]
    refs: np.ndarray
    """v_ref, omega_ref."""
    body_pos: np.ndarray
    body_quat: np.ndarray
    pose_stride: int
    turn_on_bias: np.ndarray = field(default_factory=lambda: np.zeros(8))

    @property
    def t_end(self) -> float:
        return float(self.t[self.n - 1]) if self.n else 0.0


class _Interrupt:
    """SIGINT/SIGTERM set a flag the loop checks; the run then ends cleanly as 'interrupted'."""

    def __init__(self) -> None:
        self.hit = False
        self._old: dict[int, object] = {}

    def __enter__(self) -> _Interrupt:
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handler)
            except ValueError:  # not in the main thread
                pass
        return self

    def _handler(self, signum: int, frame: object) -> None:
        self.hit = True

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _acc_stage(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Accelerations, constraint forces and acceleration sensors under the current d.ctrl."""
    mujoco.mj_fwdActuation(m, d)
    mujoco.mj_fwdAcceleration(m, d)
    mujoco.mj_fwdConstraint(m, d)
    mujoco.mj_sensorAcc(m, d)


def simulate(m: mujoco.MjModel, d: mujoco.MjData, controller: Controller, robot: RobotInfo,
             refs: np.ndarray, cfg: LoopConfig, sensor_params: SensorParams = SensorParams(),
             limits: ActuatorLimits | None = None, events: Sequence[Event] = (),
             handles: Handles | None = None) -> RunResult:
    """Run the closed loop from the state in ``d`` for ``cfg.n_steps`` control periods.

    ``refs`` is (n_steps, 2): v_ref [m/s], omega_ref [rad/s] at each step.
    """
    h = handles or Handles.resolve(m)
    n = cfg.n_steps
    dt = cfg.control_dt
    n_sub = round(dt / m.opt.timestep)
    if n_sub < 1 or abs(n_sub * m.opt.timestep - dt) > 1e-12:
        raise ValueError(f"physics timestep {m.opt.timestep} s does not divide the control period {dt} s")
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        raise ValueError("the RK4 integrator cannot be split into mj_step1/mj_step2; use implicitfast")
    limits = limits or ActuatorLimits.from_model(m, h)
    sensors = SensorSuite(sensor_params, h.sadr, n, dt, cfg.seed)
    meas, ref, cmd = Measurements(), References(), Command()
    controller.reset(robot)
    probe = getattr(controller, "probe", None)
    probe_names = tuple(getattr(controller, "probe_names", ()))
    stride = max(1, cfg.pose_stride)

    # Preallocated record.
    T = np.arange(n) * dt
    Q = np.zeros((n, m.nq))
    V = np.zeros((n, m.nv))
    S = np.zeros((n, m.nsensordata))
    U = np.zeros((n, 3))
    MEAS = np.zeros((n, len(MEAS_FIELDS)))
    P = np.full((n, len(probe_names)), np.nan)
    XP = np.zeros(((n + stride - 1) // stride, m.nbody, 3))
    XQ = np.zeros(((n + stride - 1) // stride, m.nbody, 4))

    # Locals for the hot loop (names resolved once).
    ctrl = d.ctrl
    sd = d.sensordata
    xmat = d.xmat
    wl_w = [d.warning[w] for w in FATAL_WARNINGS]
    a_wl, a_wr, a_roll = h.act_wheel_left, h.act_wheel_right, h.act_roll
    g_wheel, g_roll = limits.wheel_gear, limits.roll_gear
    v_wl, v_wr = h.vadr_wheel_left, h.vadr_wheel_right
    qvel = d.qvel
    wheel_limit = limits.wheel_torque
    roll_lim = limits.roll_torque
    upper, base = h.upper, h.base
    cos_fall = math.cos(cfg.fall_angle)
    ev = sorted(events, key=lambda e: e.step)
    ev_i = 0
    next_ev = ev[0].step if ev else -1
    imu_vec, enc_vec = sensors.imu, sensors.enc
    step1, step2, mstep = mujoco.mj_step1, mujoco.mj_step2, mujoco.mj_step
    isfinite = math.isfinite
    update = controller.update

    status, reason = "ok", ""
    ctrl[:] = 0.0
    mujoco.mj_step1(m, d)
    _acc_stage(m, d)
    sensors.reset_counts(sd)
    k = 0
    with _Interrupt() as intr:
        for k in range(n):
            t = k * dt
            while k == next_ev:
                ev[ev_i].apply(m, d)
                ev_i += 1
                next_ev = ev[ev_i].step if ev_i < len(ev) else -1
                mujoco.mj_step1(m, d)  # an event may change the model: recompute this instant
                _acc_stage(m, d)
            # 1. sample all sensors at t_k (state x_k, command u_{k-1})
            sensors.sample(sd, meas, t)
            if not (isfinite(meas.acc_y) and isfinite(meas.gyro_x) and isfinite(meas.att_pitch)):
                status, reason = "diverged", f"non-finite sensor reading at t = {t:.3f} s"
                break
            ref.v_ref = refs[k, 0]
            ref.omega_ref = refs[k, 1]
            # 2. controller
            try:
                update(meas, ref, cmd)
            except Exception as exc:  # a user's controller failing must not crash the run
                status, reason = "controller-error", f"controller raised {type(exc).__name__}: {exc} at t = {t:.3f} s"
                break
            tl, tr, tq = cmd.tau_left, cmd.tau_right, cmd.tau_roll
            if not (isfinite(tl) and isfinite(tr) and isfinite(tq)):
                status, reason = "controller-error", f"controller output is not finite at t = {t:.3f} s"
                break
            tl = wheel_limit(tl, qvel[v_wl])
            tr = wheel_limit(tr, qvel[v_wr])
            tq = roll_lim if tq > roll_lim else (-roll_lim if tq < -roll_lim else tq)
            ctrl[a_wl] = tl / g_wheel
            ctrl[a_wr] = tr / g_wheel
            ctrl[a_roll] = tq / g_roll
            # record row k
            Q[k] = d.qpos
            V[k] = qvel
            S[k] = sd
            U[k, 0] = tl
            U[k, 1] = tr
            U[k, 2] = tq
            MEAS[k, :8] = imu_vec
            MEAS[k, 8:] = enc_vec
            if probe is not None:
                P[k] = probe
            if k % stride == 0:
                XP[k // stride] = d.xpos
                XQ[k // stride] = d.xquat
            # 3. hold u_k over the period and integrate
            step2(m, d)
            for _ in range(n_sub - 1):
                mstep(m, d)
            step1(m, d)
            _acc_stage(m, d)
            if wl_w[0].number or wl_w[1].number or wl_w[2].number:
                status, reason = "diverged", _warning_reason(d, t + dt)
                k += 1
                break
            if xmat[upper, 8] < cos_fall or xmat[base, 8] < cos_fall:
                status, reason = "fell", f"tilt beyond {cfg.fall_angle} rad at t = {t + dt:.3f} s"
                k += 1
                break
            if intr.hit:
                status, reason = "interrupted", f"interrupted by signal at t = {t + dt:.3f} s"
                k += 1
                break
        else:
            k = n
            if any(w.number for w in d.warning):
                status, reason = "diverged", _warning_reason(d, n * dt)
    nrec = k
    npose = (nrec + stride - 1) // stride
    return RunResult(status, reason, nrec, T[:nrec], Q[:nrec], V[:nrec], S[:nrec], U[:nrec], MEAS[:nrec],
                     P[:nrec], probe_names, refs[:nrec], XP[:npose], XQ[:npose], stride,
                     turn_on_bias=sensors.turn_on_bias)


def _warning_reason(d: mujoco.MjData, t: float) -> str:
    names = [mujoco.mjtWarning(i).name for i in range(len(d.warning)) if d.warning[i].number]
    return f"MuJoCo warning {', '.join(names)} at t = {t:.3f} s (simulation diverged)"
