"""The compiled path's driver: :meth:`ClosedLoop.advance` with the steps between two Python instants compiled.

Python keeps what happens at known steps, exactly where the reference loop
does it: the scenario's events (pushes, payload changes, actuator faults),
the world tick (person and range finder), a new block of sensor noise (drawn
from the same generator, the same numbers), handing a full record buffer to
the sink, and the signal check. Between those instants one kernel call
(:mod:`pr_sim.sim.compiled.kernel`) runs the steps. The result is bit for bit the
Python path's (tests/test_compiled.py).
"""
from __future__ import annotations

import contextlib
import math
from collections.abc import Generator
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from pr_sim.sim.compiled import capi, kernel as K, many, twins
from pr_sim.sim.sensors import NOISE_BLOCK
from pr_sim.status import Status

if TYPE_CHECKING:
    from pr_sim.sim.loop import ClosedLoop

_FAULT_KIND = {"limited": 0, "stuck": 1, "saturated": 1}


class CompiledDriver:
    """Runs a :class:`~pr_sim.sim.loop.ClosedLoop` through the compiled kernel (built after its ``start``)."""

    def __init__(self, loop: ClosedLoop, blocks: list[Any], segment: Any) -> None:
        self.loop, self.blocks, self.segment = loop, blocks, segment
        m, d, h, lim, cfg = loop.m, loop.d, loop.h, loop.limits, loop.cfg
        lay = capi.layout()
        capi.check_layout(d, lay)
        self.ncon, self.C = capi.data_views(m, d, lay)
        self.pk = twins.pack(loop.controller, blocks, loop.ref)
        self.follower = blocks[5] if len(blocks) > 5 else None
        """The follower, whose scan and path following run in Python at the steps the kernel pauses in."""
        fatal = [int(w) for w in loop_fatal()]
        self.li = np.array([h.act_wheel_left, h.act_wheel_right, h.act_roll, h.vadr_wheel_left, h.vadr_wheel_right,
                            h.upper, h.base, loop.n_sub, max(1, cfg.pose_stride), int(bool(loop._housing_geoms)),
                            *fatal, lay.contact_size, lay.geom1, lay.geom2], dtype=np.int64)
        self.lf = np.array([cfg.control_dt, lim.wheel_peak, lim.knee * lim.wheel_no_load_speed,
                            lim.wheel_no_load_speed, lim.knee, lim.roll_torque, 1.0 / lim.wheel_gear,
                            1.0 / lim.roll_gear, math.cos(cfg.fall_angle)])

        def mask(ids: Any) -> np.ndarray:
            a = np.zeros(m.ngeom, dtype=np.bool_)
            a[list(ids)] = True
            return a

        self.body_mask, self.housing_mask = mask(loop._body_geoms), mask(loop._housing_geoms)
        self.carried, self.no_carried = mask(loop._carried), mask(())
        s = loop.sensors
        self.si = np.array([s._a_acc, s._a_gyro, s._a_quat, *s._a_enc, s._att_update, int(s._filtered)],
                           dtype=np.int64)
        self.res, self.inv, self.alpha = (np.array(x, dtype=float) for x in (s._res, s._inv, s._alpha))
        self.enc_res = np.array(s._enc_res, dtype=float)
        self.inv_dt = 1.0 / s.dt
        self.values = np.array(s.values, dtype=float)
        self.prev = np.array(s._prev, dtype=float)
        self.lp = np.array(s._lp, dtype=float)
        self.ss = np.array([float(s._lp_init)])
        self.noise = np.array(s._noise, dtype=float)
        self.mv, self.x = np.zeros(15), np.zeros(8)
        self.warning_numbers = d.warning.number

    def _refill(self, k: int) -> None:
        """SensorSuite._refill as an array: the same draw from the same generator."""
        s = self.loop.sensors
        self.noise = s._rng.standard_normal((NOISE_BLOCK, 8)) * s._std + s._bias
        s._noise, s._b0, s._bn = self.noise, k, k + NOISE_BLOCK

    def _faults(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        fs = self.loop.ctx.actuator_faults
        return (np.array([f.index for f in fs], dtype=np.int64), np.array([_FAULT_KIND[f.kind] for f in fs],
                                                                          dtype=np.int64),
                np.array([f.value for f in fs], dtype=float))

    def advance(self, n_steps: int | None) -> int:
        """:meth:`ClosedLoop.advance`, compiled between the instants Python acts at (with a gang's other robots
        while one is running: :mod:`pr_sim.sim.compiled.many`)."""
        gang = many.CURRENT
        if gang is not None and self.segment is K.segment:
            return gang.drive(self.plan(n_steps, watch=gang.watch))
        return drive(self.plan(n_steps), self.segment)

    def plan(self, n_steps: int | None, watch: Any = None) -> Generator[tuple, tuple[int, int, int], int]:
        """:meth:`advance` as a generator: yields each kernel call's arguments, is sent ``(k, code, aux)``, returns
        the steps run. ``watch``: the caller's entered Watchdog; it then owns MuJoCo's warning hook too (many.py)."""
        from pr_sim.sim import loop as L

        lp = self.loop
        m, d, cfg = lp.m, lp.d, lp.cfg
        n, k = cfg.n_steps, lp.k
        k_stop = n if n_steps is None else min(n, k + max(0, n_steps))
        dt = cfg.control_dt
        ev, ev_i, w_next = lp.events, lp._ev_i, lp._w_next
        next_ev = ev[ev_i].step if ev_i < len(ev) else -1
        world_tick = lp.world.tick if lp.world is not None else None
        s, pk = lp.sensors, self.pk
        row0, k0, resume = lp.base, k, 0
        status, reason = Status.OK, ""
        fidx, fkind, fval = self._faults()
        alone = watch is None
        if alone:
            L._WARNINGS.clear()
            old_warning = mujoco.get_mju_user_warning()
            mujoco.set_mju_user_warning(L._capture_warning)
        args_d = (d.qpos, d.qvel, d.sensordata, d.ctrl, d.xmat, d.xpos, d.xquat, d.xipos, self.warning_numbers,
                  self.ncon, self.C, self.body_mask, self.housing_mask, self.carried, self.no_carried)
        try:
            with (L.Watchdog() if alone else contextlib.nullcontext(watch)) as intr:
                while k < k_stop:
                    if k == next_ev:
                        ev_i, next_ev = self._events_at(k, ev_i)
                        fidx, fkind, fval = self._faults()
                    if k == w_next:
                        w_next = world_tick(m, d, k)
                    if k >= s._bn:
                        self._refill(k)
                    if k - row0 == lp.cap:
                        lp.k, lp._ev_i, lp._w_next = k, ev_i, w_next
                        self._sync()
                        lp._spill()
                        row0 = k
                    k1 = min(k_stop, s._bn, row0 + lp.cap, k + K.SEGMENT)
                    if next_ev > k:
                        k1 = min(k1, next_ev)
                    if w_next > k:
                        k1 = min(k1, w_next)
                    fscan = self.follower is not None and not resume and self._scan_due()
                    k, code, aux = yield (
                        m._address, d._address, k, k1, row0, k, self.li, self.lf, *args_d,
                        np.ascontiguousarray(lp.refs[k:k1], dtype=float), self.noise, s._b0, *self._args(),
                        fidx, fkind, fval, lp.Q, lp.V, lp.S, lp.UM, lp.P, lp.XP, lp.XQ, lp.CG, lp.SCR, lp._acc6,
                        *pk.plans(), resume, fscan)
                    resume, status, reason = self._python_instant(code, k)
                    if resume:  # in step k: the follower's Python part or C_roll's own update, then on with step k
                        if status is not Status.OK:
                            break
                        continue
                    if code != K.DONE:
                        status, reason = self._ending(code, aux, k)
                        break
                    if intr.hit:
                        status, reason = Status.INTERRUPTED, f"interrupted by signal at t = {(k - 1) * dt + dt:.3f} s"
                        break
                else:
                    if k >= n and any(w.number for w in d.warning):
                        status, reason = Status.DIVERGED, L._warning_reason(d, n * dt)
            if intr.stopped is not None:
                status, reason = Status.INTERRUPTED, f"interrupted by signal at t = {k * dt:.3f} s ({intr.stopped})"
        finally:
            if alone:
                mujoco.set_mju_user_warning(old_warning)
            s.k = k
            lp.k, lp._ev_i, lp._w_next = k, ev_i, w_next
            self._sync()
        if status is not Status.OK:
            lp._end(status, reason)
        elif k >= n:
            lp.done = True
        return k - k0

    def _events_at(self, k: int, ev_i: int) -> tuple[int, int]:
        """Apply the events due at step k (from ``ev_i`` on) as the Python loop does; (next index, its step or -1)."""
        from pr_sim.sim import loop as L

        lp = self.loop
        m, d, ev = lp.m, lp.d, lp.events
        next_ev = k
        while k == next_ev:
            ev[ev_i].apply(m, d, lp.ctx)
            ev_i += 1
            next_ev = ev[ev_i].step if ev_i < len(ev) else -1
            mujoco.mj_step1(m, d)
            mujoco.mj_forwardSkip(m, d, L._STAGE_VEL, 0)
            if lp.sensors._general:
                raise RuntimeError("an event switched the sensors to their general path mid-run")
        return ev_i, next_ev

    def _python_instant(self, code: int, k: int) -> tuple[int, Status, str]:
        """(how the kernel resumes step k, status, reason) after a pause: the blocks' Python part done."""
        if code == K.PAUSE:
            return (1, *self._follower_step(k))
        if code == K.PAUSE_ROLL:
            return (2, *self._roll_step(k))
        return 0, Status.OK, ""

    def _args(self) -> tuple[Any, ...]:
        """The sensors' and blocks' arrays, in the kernel's order."""
        pk = self.pk
        return (self.si, self.res, self.inv, self.alpha, self.enc_res, self.inv_dt, self.values, self.prev, self.lp,
                self.ss, self.mv, self.x, pk.cp, pk.cs, pk.M, pk.buf, pk.us, pk.pr)

    def _scan_due(self) -> bool:
        from pr_sim.sim.compiled import follow

        return follow.scan_due(self.follower, self.loop.meas)

    def _meas_now(self, k: int) -> Any:
        """The loop's Measurements as sampled at step k (the kernel's values)."""
        meas = self.loop.meas
        meas.t = k * self.loop.cfg.control_dt
        (meas.acc_x, meas.acc_y, meas.acc_z, meas.gyro_x, meas.gyro_y, meas.gyro_z, meas.att_roll,
         meas.att_pitch, meas.wheel_angle_left, meas.wheel_angle_right, meas.roll_joint_angle,
         meas.wheel_speed_left, meas.wheel_speed_right, meas.roll_joint_speed) = self.values.tolist()
        return meas

    def _roll_step(self, k: int) -> tuple[Status, str]:
        """C_roll's own Python update at step k (a step its twin leaves to it: a retune, a fallback's start)."""
        from pr_sim.sim import loop as L
        from pr_sim.sim.compiled import blocks as B, twins_adaptive

        pk = self.pk
        meas = self._meas_now(k)
        try:
            pk.cs[B.K_TQ] = twins_adaptive.python_step(self.blocks[4], meas, float(pk.cs[B.K_TH]), pk.cp, pk.cs,
                                                       pk.arr, pk.roll_probe)
        except BaseException as exc:  # as a controller that raises on the Python path
            return L._controller_failure(exc, meas.t)
        return Status.OK, ""

    def _follower_step(self, k: int) -> tuple[Status, str]:
        """The follower's Python part at step k (FollowerBlock._on_scan, _follow), as its update runs it."""
        from pr_sim.sim import loop as L
        from pr_sim.sim.compiled import follow

        lp, pk = self.loop, self.pk
        meas = self._meas_now(k)
        t = meas.t
        try:
            pk.arr["FQ"] = follow.at_pause(self.follower, meas, pk.cs, pk.arr["FQ"])
            twins.sync_previews(lp.controller, self.blocks, pk, self.follower.ref.preview)
        except BaseException as exc:  # as a controller that raises on the Python path
            return L._controller_failure(exc, t)
        return Status.OK, ""

    def _ending(self, code: int, aux: int, k: int) -> tuple[Status, str]:
        """The status and reason of a kernel that stopped at step ``k`` with ``code``."""
        from pr_sim.sim import loop as L

        lp = self.loop
        dt = lp.cfg.control_dt
        if code == K.NONFINITE_SENSOR:
            return Status.DIVERGED, f"non-finite sensor reading at t = {k * dt:.3f} s"
        if code == K.NONFINITE_COMMAND:
            return Status.CONTROLLER_ERROR, f"controller output is not finite at t = {k * dt:.3f} s"
        t_dt = (k - 1) * dt + dt
        if code == K.WARNING:
            return Status.DIVERGED, L._warning_reason(lp.d, t_dt)
        if code == K.TILT:
            return Status.FELL, f"tilt beyond {lp.cfg.fall_angle} rad at t = {t_dt:.3f} s"
        return Status.FELL, f"'{lp._body_geoms[aux]}' touched the ground at t = {t_dt:.3f} s"

    def _sync(self) -> None:
        """The Python objects (sensors, measurements, blocks) as the Python path would have left them."""
        lp, s = self.loop, self.loop.sensors
        s.values = self.values.tolist()
        s._prev = [int(c) for c in self.prev]
        s._lp, s._lp_init = self.lp.tolist(), bool(self.ss[0])
        meas = lp.meas
        if lp.k > 0:
            meas.t = (lp.k - 1) * lp.cfg.control_dt
            (meas.acc_x, meas.acc_y, meas.acc_z, meas.gyro_x, meas.gyro_y, meas.gyro_z, meas.att_roll,
             meas.att_pitch, meas.wheel_angle_left, meas.wheel_angle_right, meas.roll_joint_angle,
             meas.wheel_speed_left, meas.wheel_speed_right, meas.roll_joint_speed) = s.values
        twins.unpack(lp.controller, self.blocks, self.pk)
        if self.pk.user is not None:
            sync = getattr(self.pk.user, "fast_sync", None)
            if callable(sync):
                sync()


def drive(plan: Generator[tuple, tuple[int, int, int], int], segment: Any) -> int:
    """Run a :meth:`CompiledDriver.plan` to its end, one ``segment`` call per yield; the steps run."""
    try:
        args = next(plan)
        while True:
            args = plan.send(segment(*args))
    except StopIteration as end:
        return int(end.value)


def loop_fatal() -> tuple[int, ...]:
    from pr_sim.sim.loop import FATAL_WARNINGS

    return tuple(int(w) for w in FATAL_WARNINGS)
