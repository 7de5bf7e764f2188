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
the run, vectorised, in :mod:`pr_sim.sim.truth`.

A run ends early, at the step where it happens, on a MuJoCo warning (a
diverging simulation: MuJoCo would silently reset the state), a non-finite
sensor value, a controller exception or non-finite output, a fall, or an
interrupt (SIGINT/SIGTERM). Everything up to that step is kept.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from pr_sim.sim.actuators import ActuatorLimits
from pr_sim.errors import describe, one_line
from pr_sim.interface import Command, Controller, Measurements, Preview, References, RobotInfo, signals_of
from pr_sim.sim.model import Handles
from pr_sim.sim.sensors import MEAS_FIELDS, SensorParams, SensorSuite
from pr_sim.status import Status
from pr_sim.sim.world import World
from pr_sim.sim.watchdog import ControllerExit, ControllerHung, Watchdog

_isfinite = math.isfinite
"""Bound at import: a controller that replaces ``math.isfinite`` in its reset cannot switch off the checks."""

CONTROL_DT = 1e-3
"""The control period [s]: the loop runs at 1 kHz."""

REF_BLOCK = 4096
"""Rows of the reference profile turned into Python floats at a time (not the whole run up front)."""

FATAL_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                  mujoco.mjtWarning.mjWARN_BADQPOS)


class ActuatorFault:
    """An actuator fault in force: ``stuck`` holds a torque, ``saturated`` pins it, ``limited`` caps it.

    ``index``: 0 left wheel, 1 right wheel, 2 roll. ``value``: the held or
    pinned torque [N m] (stuck/saturated) or the reduced limit (limited).
    """

    __slots__ = ("index", "kind", "value")

    def __init__(self, index: int, kind: str, value: float) -> None:
        self.index, self.kind, self.value = index, kind, value

    def apply(self, tau: list[float]) -> None:
        i, v = self.index, self.value
        if self.kind == "limited":
            tau[i] = max(-v, min(v, tau[i]))
        else:
            tau[i] = v


@dataclass
class LoopContext:
    """What an event may act on besides the model and data."""

    sensors: SensorSuite
    actuator_faults: list[ActuatorFault]
    actuators: tuple[int, int, int]
    """Actuator indices of the left wheel, right wheel and roll motors."""
    gears: tuple[float, float, float]

    def applied_torque(self, d: mujoco.MjData, i: int) -> float:
        """Torque at the joint held during the last period [N m] (0 left, 1 right, 2 roll): d.ctrl x gear."""
        return float(d.ctrl[self.actuators[i]] * self.gears[i])


@dataclass(frozen=True)
class Event:
    """Something the scenario does to the plant at a given control step (push, payload, fault)."""

    step: int
    apply: Callable[[mujoco.MjModel, mujoco.MjData, LoopContext], None]
    label: str = ""


@dataclass(frozen=True)
class LoopConfig:
    """Loop settings."""

    n_steps: int
    """Control periods to run."""
    control_dt: float = CONTROL_DT
    """Control period [s]."""
    pose_stride: int = 10
    """Body poses are recorded every this many control steps (for 3D playback)."""
    fall_angle: float = 0.7
    """The robot has fallen when the upper body or the axle housing tilts more than this from vertical [rad],
    or when an upper-body geom touches the floor or terrain (checked every 10 ms). The axle housing touching
    the ground is a scrape (recorded in :attr:`RunResult.scrape`), not a fall."""
    seed: int = 0
    """Seed of the sensor noise."""
    engine: str = "auto"
    """Which loop runs the steps: ``auto`` (the compiled path when it supports the run), ``python``, or
    ``compiled`` (say so on stderr when it cannot); see :mod:`pr_sim.sim.compiled`. The result is the same, bit for bit."""


@dataclass
class RunResult:
    """Raw record of a run. Row k is the control instant t_k (state x_k, command u_k)."""

    status: Status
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
    """What the controller was given, columns :data:`pr_sim.sim.sensors.MEAS_FIELDS`."""
    probe: np.ndarray
    """The controller's exposed internal signals, one column per name in ``probe_names``."""
    probe_names: tuple[str, ...]
    refs: np.ndarray
    """v_ref, omega_ref."""
    body_pos: np.ndarray
    body_quat: np.ndarray
    pose_stride: int
    turn_on_bias: np.ndarray = field(default_factory=lambda: np.zeros(8))
    start: int = 0
    """Index of row 0 in the whole run (> 0 for a later chunk of a run recorded in chunks)."""
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    """What the world recorded (the range finder's scans, see :mod:`pr_sim.sim.world`)."""
    cg: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    """Upper body's centre of gravity (xipos, world) [m] and its linear acceleration (mj_objectAcceleration,
    world, the state and command of the sensordata row) [m/s^2], one row per step: the loaded body as built."""
    scrape: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    """Per 10 ms contact check: the axle housing touched the ground (a scrape, not a fall)."""

    @property
    def t_end(self) -> float:
        return float(self.t[self.n - 1]) if self.n else 0.0


_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


def _acc_stage(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Accelerations, constraint forces and acceleration sensors under the current d.ctrl.

    ``mj_forwardSkip`` from the velocity stage: mj_fwdActuation, mj_fwdAcceleration,
    mj_fwdConstraint and mj_sensorAcc in one call (positions and velocities are
    those mj_step1 just computed).
    """
    mujoco.mj_forwardSkip(m, d, _STAGE_VEL, 0)


class ClosedLoop:
    """The closed loop of one run, steppable: :meth:`start`, then :meth:`advance` until :attr:`done`.

    ``refs`` is (n_steps, 2): v_ref [m/s], omega_ref [rad/s] at each step.
    The record is preallocated for ``cfg.n_steps`` rows; :meth:`result`
    returns the rows recorded so far.
    """

    def __init__(self, m: mujoco.MjModel, d: mujoco.MjData, controller: Controller, robot: RobotInfo,
                 refs: np.ndarray, cfg: LoopConfig, sensor_params: SensorParams = SensorParams(),
                 limits: ActuatorLimits | None = None, events: Sequence[Event] = (),
                 handles: Handles | None = None, world: World | None = None,
                 sink: Callable[[RunResult], None] | None = None, chunk_rows: int = 65_536) -> None:
        self.m, self.d, self.controller, self.robot, self.cfg = m, d, controller, robot, cfg
        stride = max(1, cfg.pose_stride)
        self.sink = sink
        """Called with each full chunk of ``chunk_rows`` rows when given (a long run: memory that does not
        grow with its length); :meth:`result` then returns the rows since the last chunk."""
        self.cap = cfg.n_steps if sink is None else max(stride, -(-chunk_rows // stride) * stride)
        self.base = 0
        """Index in the run of the first row held in the buffers."""
        self.h = handles or Handles.resolve(m)
        n, dt = cfg.n_steps, cfg.control_dt
        self.n_sub = round(dt / m.opt.timestep)
        if self.n_sub < 1 or abs(self.n_sub * m.opt.timestep - dt) > 1e-12:
            raise ValueError(f"physics timestep {m.opt.timestep} s does not divide the control period {dt} s")
        if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
            raise ValueError("the RK4 integrator cannot be split into mj_step1/mj_step2; use implicitfast")
        self.refs = refs
        self.limits = limits or ActuatorLimits.from_model(m, self.h)
        self.sensors = SensorSuite(sensor_params, self.h.sadr, n, dt, cfg.seed)
        self.meas, self.ref, self.cmd = Measurements(), References(), Command()
        if isinstance(refs, np.ndarray):
            # the whole reference timeline is known in advance: it is the preview (pr_sim.interface.Preview)
            self.ref.preview = Preview(0.0, dt, refs[:, 0], refs[:, 1], len(refs), 1)
        self.events = sorted(events, key=lambda e: e.step)
        self.ctx = LoopContext(self.sensors, [], (self.h.act_wheel_left, self.h.act_wheel_right, self.h.act_roll),
                               (self.limits.wheel_gear, self.limits.wheel_gear, self.limits.roll_gear))
        self.status, self.reason = Status.OK, ""
        self.k = 0
        """Control steps completed."""
        self.done = False
        self._ev_i = 0
        self._body_geoms, self._housing_geoms = _body_geoms(m, self.h)
        bag = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "bag")  # a free bag on the tray (pr_sim.sim.bag)
        self._carried = frozenset([bag] if bag >= 0 else [])
        self.world = world
        """The person and the range finder (None: nothing else moves), see :mod:`pr_sim.sim.world`."""
        self._w_next = 0 if world is not None else -1
        if world is not None and world.lidar is not None:
            self.meas.scan = world.lidar.scan
        if world is not None and getattr(world, "ground", None) is not None:
            self.meas.ground = world.ground.scan
        self.signal_names: tuple[str, ...] = ()
        self._started = False
        self._fast = None
        self.engine, self.engine_note = "python", "not started"
        """Which engine runs the steps (``python`` or ``compiled``) and why (see :mod:`pr_sim.sim.compiled`)."""

    def _allocate(self) -> None:
        m, n = self.m, self.cap
        stride = max(1, self.cfg.pose_stride)
        self.T = np.round(np.arange(n) * self.cfg.control_dt, 9) if self.sink is None else None
        self.Q, self.V, self.S = np.zeros((n, m.nq)), np.zeros((n, m.nv)), np.zeros((n, m.nsensordata))
        self.UM = np.zeros((n, len(MEAS_FIELDS) + 3))  # measurements, then applied torques (one row write)
        # Every row is written when the controller has a probe; only otherwise must the rows start as NaN.
        has_probe = getattr(self.controller, "probe", None) is not None
        shape = (n, len(self.signal_names))
        self.P = np.empty(shape) if has_probe else np.full(shape, np.nan)
        self.XP = np.zeros(((n + stride - 1) // stride, m.nbody, 3))
        self.XQ = np.zeros(((n + stride - 1) // stride, m.nbody, 4))
        self.CG = np.zeros((n, 6))  # upper body's cg position and acceleration (ground truth under payload)
        self.SCR = np.zeros(n // 10 + 1, dtype=bool)  # per 10 ms contact check: the housing touched the ground
        self._acc6 = np.zeros(6)

    def start(self) -> None:
        """Reset the controller and compute the first sampling instant (t = 0) under zero command."""
        self._started = True
        try:
            self.controller.reset(self.robot)
            self.signal_names = signals_of(self.controller)
        except BaseException as exc:  # a user's controller failing must not crash the run
            self.signal_names = ()
            self._allocate()
            self._end(Status.CONTROLLER_ERROR, f"controller reset raised {describe(exc)}")
            return
        self._allocate()
        m, d = self.m, self.d
        d.ctrl[:] = 0.0
        if self.world is not None:
            self.world.start(m, d)
        mujoco.mj_step1(m, d)
        _acc_stage(m, d)
        self.sensors.reset_counts(d.sensordata)
        if self.cfg.n_steps <= 0:
            self.done = True
        self._select_engine()

    def _select_engine(self) -> None:
        """The compiled path when it supports this run (:func:`pr_sim.sim.compiled.select`), else this Python loop."""
        if self.cfg.engine == "python":
            self.engine, self.engine_note = "python", "engine = python"
            return
        try:
            from pr_sim.sim.compiled import select
        except ImportError as exc:
            self.engine, self.engine_note = "python", f"compiled path unavailable ({exc})"
            return
        self._fast, self.engine, self.engine_note = select(self)

    def _end(self, status: Status, reason: str) -> None:
        self.status, self.reason, self.done = status, reason, True

    def advance(self, n_steps: int | None = None) -> int:
        """Run up to ``n_steps`` more control periods (all that remain by default); return how many ran.

        The hot loop: every name it uses is bound to a local before it starts
        (no attribute look-up, no allocation per step beyond the record row).
        It is one function on purpose (over the usual 80 lines): splitting
        it into calls would add their cost to every step.
        """
        if not self._started:
            self.start()
        if self.done:
            return 0
        if self._fast is not None:
            return self._fast.advance(n_steps)
        m, d, h, cfg, lim = self.m, self.d, self.h, self.cfg, self.limits
        n = cfg.n_steps
        k = self.k
        k_stop = n if n_steps is None else min(n, k + max(0, n_steps))
        dt, n_sub = cfg.control_dt, self.n_sub
        stride = max(1, cfg.pose_stride)
        Q, V, S, UM, P, XP, XQ = self.Q, self.V, self.S, self.UM, self.P, self.XP, self.XQ
        sensors, meas, ref, cmd = self.sensors, self.meas, self.ref, self.cmd
        ctrl, sd, qpos, qvel = d.ctrl, d.sensordata, d.qpos, d.qvel
        xmat, xpos, xquat = d.xmat, d.xpos, d.xquat
        w0, w1, w2 = (d.warning[w] for w in FATAL_WARNINGS)
        a_wl, a_wr, a_roll = h.act_wheel_left, h.act_wheel_right, h.act_roll
        inv_gw, inv_gr = 1.0 / lim.wheel_gear, 1.0 / lim.roll_gear
        v_wl, v_wr = h.vadr_wheel_left, h.vadr_wheel_right
        wheel_limit, roll_lim = lim.wheel_torque, lim.roll_torque
        peak, knee_speed = lim.wheel_peak, lim.knee * lim.wheel_no_load_speed
        upper, base = h.upper, h.base
        cos_fall = math.cos(cfg.fall_angle)
        body_geoms, housing_geoms = self._body_geoms, self._housing_geoms
        CG, SCR, acc6 = self.CG, self.SCR, self._acc6
        acc_lin = acc6[3:]  # views made once: no per-step allocation
        cg_pos = d.xipos[upper]  # a view: the upper body's cg as MuJoCo updates it
        obj_acc, OBJ_BODY = mujoco.mj_objectAcceleration, int(mujoco.mjtObj.mjOBJ_BODY)
        world_tick = self.world.tick if self.world is not None else None
        w_next = self._w_next
        ev, ev_i = self.events, self._ev_i
        next_ev = ev[ev_i].step if ev_i < len(ev) else -1
        ctx = self.ctx
        act_faults = ctx.actuator_faults
        sample = sensors.sample
        step1, step2, mstep, fwd_skip = mujoco.mj_step1, mujoco.mj_step2, mujoco.mj_step, mujoco.mj_forwardSkip
        isfinite = _isfinite
        update = self.controller.update
        probe = getattr(self.controller, "probe", None) if self.signal_names else None
        refs = self.refs
        r0, r1, refs_l = k, k, []  # references as Python floats, REF_BLOCK rows at a time
        row0, cap = self.base, self.cap
        k0 = k
        status, reason = Status.OK, ""
        _WARNINGS.clear()
        old_warning = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(_capture_warning)
        with Watchdog() as intr:  # a ControllerHung outside the controller call ends the block (intr.stopped)
            while k < k_stop:
                t = k * dt
                while k == next_ev:
                    ev[ev_i].apply(m, d, ctx)
                    ev_i += 1
                    next_ev = ev[ev_i].step if ev_i < len(ev) else -1
                    step1(m, d)  # an event may change the model: recompute this instant
                    fwd_skip(m, d, _STAGE_VEL, 0)
                if k == w_next:  # the person moves, the range finder scans (at their own rates)
                    w_next = world_tick(m, d, k)
                # 1. sample all sensors at t_k (state x_k, command u_{k-1})
                sample(sd, meas, t)
                if not isfinite(meas.acc_y + meas.gyro_x + meas.att_pitch):  # a sum is finite iff all are
                    status, reason = Status.DIVERGED, f"non-finite sensor reading at t = {t:.3f} s"
                    break
                if k >= r1:
                    r0, r1 = k, k + REF_BLOCK
                    refs_l = refs[r0:r1].tolist()
                ref.v_ref, ref.omega_ref = refs_l[k - r0]
                # 2. controller
                try:
                    update(meas, ref, cmd)
                    tl, tr, tq = cmd.tau_left, cmd.tau_right, cmd.tau_roll
                    finite = isfinite(tl + tr + tq)
                except BaseException as exc:  # a user's controller failing must not crash the run
                    status, reason = _controller_failure(exc, t)
                    break
                if not finite:
                    status, reason = Status.CONTROLLER_ERROR, f"controller output is not finite at t = {t:.3f} s"
                    break
                # wheel torque-speed envelope (ActuatorLimits.wheel_torque, inlined for the common case)
                sl, sr = qvel[v_wl], qvel[v_wr]
                if -knee_speed < sl < knee_speed:
                    tl = peak if tl > peak else (-peak if tl < -peak else tl)
                else:
                    tl = wheel_limit(tl, sl)
                if -knee_speed < sr < knee_speed:
                    tr = peak if tr > peak else (-peak if tr < -peak else tr)
                else:
                    tr = wheel_limit(tr, sr)
                tq = roll_lim if tq > roll_lim else (-roll_lim if tq < -roll_lim else tq)
                if act_faults:
                    tau = [tl, tr, tq]
                    for f in act_faults:
                        f.apply(tau)
                    tl, tr, tq = tau
                ctrl[a_wl] = tl * inv_gw
                ctrl[a_wr] = tr * inv_gw
                ctrl[a_roll] = tq * inv_gr
                # record row k (row j of the buffers: j = k unless the run is recorded in chunks)
                j = k - row0
                if j == cap:
                    self.k, self._ev_i, self._w_next = k, ev_i, w_next
                    self._spill()
                    row0, j = k, 0
                Q[j] = qpos
                V[j] = qvel
                S[j] = sd
                UM[j] = sensors.values + [tl, tr, tq]
                if probe is not None:
                    P[j] = probe
                obj_acc(m, d, OBJ_BODY, upper, acc6, 0)
                CG[j, :3] = cg_pos
                CG[j, 3:] = acc_lin
                if k % stride == 0:
                    XP[j // stride] = xpos
                    XQ[j // stride] = xquat
                # 3. hold u_k over the period and integrate
                step2(m, d)
                for _ in range(n_sub - 1):
                    mstep(m, d)
                step1(m, d)
                fwd_skip(m, d, _STAGE_VEL, 0)
                k += 1
                if w0.number or w1.number or w2.number:
                    status, reason = Status.DIVERGED, _warning_reason(d, t + dt)
                    break
                if xmat[upper, 8] < cos_fall or xmat[base, 8] < cos_fall:
                    status, reason = Status.FELL, f"tilt beyond {cfg.fall_angle} rad at t = {t + dt:.3f} s"
                    break
                if k % 10 == 0 and d.ncon:
                    contact_geom = _touching(d, body_geoms, self._carried)
                    if housing_geoms:
                        SCR[(k - 1 - row0) // 10] = _touching(d, housing_geoms) is not None
                    if contact_geom is not None:
                        status, reason = Status.FELL, f"'{contact_geom}' touched the ground at t = {t + dt:.3f} s"
                        break
                if intr.hit:
                    status, reason = Status.INTERRUPTED, f"interrupted by signal at t = {t + dt:.3f} s"
                    break
            else:
                if k >= n and any(w.number for w in d.warning):
                    status, reason = Status.DIVERGED, _warning_reason(d, n * dt)
        if intr.stopped is not None:
            status, reason = Status.INTERRUPTED, f"interrupted by signal at t = {k * dt:.3f} s ({intr.stopped})"
        mujoco.set_mju_user_warning(old_warning)
        self.k, self._ev_i, self._w_next = k, ev_i, w_next
        if status is not Status.OK:
            self._end(status, reason)
        elif k >= n:
            self.done = True
        return k - k0

    def _spill(self) -> None:
        """Hand the full buffers to the sink; they then hold the rows from ``self.k`` on."""
        self.sink(self.result())
        self.base = self.k

    def result(self) -> RunResult:
        """The raw record of the steps run so far (recorded in chunks: of the steps since the last chunk)."""
        if not self._started:
            self.start()
        b, stride = self.base, max(1, self.cfg.pose_stride)
        nrec = self.k - b
        npose = (nrec + stride - 1) // stride
        nm = len(MEAS_FIELDS)
        t = self.T[:nrec] if self.T is not None else np.round(np.arange(b, b + nrec) * self.cfg.control_dt, 9)
        return RunResult(self.status, self.reason, nrec, t, self.Q[:nrec], self.V[:nrec],
                         self.S[:nrec], self.UM[:nrec, nm:], self.UM[:nrec, :nm], self.P[:nrec],
                         self.signal_names, self.refs[b:b + nrec], self.XP[:npose], self.XQ[:npose], stride,
                         turn_on_bias=self.sensors.turn_on_bias, start=b, cg=self.CG[:nrec],
                         scrape=self.SCR[:(nrec + 9) // 10],
                         extras=self.world.record() if self.world is not None else {})


def simulate(m: mujoco.MjModel, d: mujoco.MjData, controller: Controller, robot: RobotInfo,
             refs: np.ndarray, cfg: LoopConfig, sensor_params: SensorParams = SensorParams(),
             limits: ActuatorLimits | None = None, events: Sequence[Event] = (),
             handles: Handles | None = None, world: World | None = None) -> RunResult:
    """Run the closed loop from the state in ``d`` for ``cfg.n_steps`` control periods."""
    loop = ClosedLoop(m, d, controller, robot, refs, cfg, sensor_params, limits, events, handles, world)
    loop.start()
    loop.advance()
    return loop.result()


def _controller_failure(exc: BaseException, t: float) -> tuple[Status, str]:
    """The status and reason of a controller call that raised ``exc`` at ``t``."""
    if isinstance(exc, ControllerHung):
        return Status.INTERRUPTED, f"interrupted by signal at t = {t:.3f} s ({exc})"
    if isinstance(exc, ControllerExit) or isinstance(exc.__cause__, ControllerExit):
        return Status.CONTROLLER_ERROR, f"controller called os._exit at t = {t:.3f} s: {one_line(exc)}"
    return Status.CONTROLLER_ERROR, f"controller raised {describe(exc)} at t = {t:.3f} s"


def _warning_reason(d: mujoco.MjData, t: float) -> str:
    names = [mujoco.mjtWarning(i).name for i in range(len(d.warning)) if d.warning[i].number]
    text = f" ({_WARNINGS[-1]})" if _WARNINGS else ""
    return f"MuJoCo warning {', '.join(names)}{text} at t = {t:.3f} s (simulation diverged)"


_WARNINGS: list[str] = []


def _capture_warning(msg: str) -> None:
    """MuJoCo's warning text goes into the run's reason, not to stderr and MUJOCO_LOG.TXT."""
    _WARNINGS.append(one_line(msg))


def _body_geoms(m: mujoco.MjModel, h: Handles) -> tuple[dict[int, str], dict[int, str]]:
    """The robot's collision geoms other than the tyres: (upper body: touching the ground is a fall,
    axle housing: touching it is a scrape)."""
    robot_bodies = {i for i in range(m.nbody) if m.body_rootid[i] == m.body_rootid[h.base]}
    geoms = {g: (m.geom(g).name or f"geom {g}") for g in range(m.ngeom)
             if m.geom_bodyid[g] in robot_bodies and g not in (h.tyre_left, h.tyre_right)
             and (m.geom_contype[g] or m.geom_conaffinity[g])}
    housing = {g: n for g, n in geoms.items() if m.geom_bodyid[g] in (h.base, h.wheel_left_body, h.wheel_right_body)}
    return {g: n for g, n in geoms.items() if g not in housing}, housing


def _touching(d: mujoco.MjData, body_geoms: dict[int, str], carried: frozenset[int] = frozenset()) -> str | None:
    """Name of a robot geom in contact with anything but what it carries (``carried``: geom ids), or None."""
    for i in range(d.ncon):
        g1, g2 = d.contact.geom1[i], d.contact.geom2[i]
        if carried and (g1 in carried or g2 in carried):
            continue
        if g1 in body_geoms:
            return body_geoms[g1]
        if g2 in body_geoms:
            return body_geoms[g2]
    return None
