"""``isolate = true`` / ``--isolate``: the controller runs in a separate process.

For controllers you did not write (students', contributors'), e.g. to gate
them in CI. The worker process (:mod:`pr_sim.experiment.isolation_worker`)
is a fresh interpreter (not a fork: it holds no copy of the simulator). It
builds the controller from the parameters and the *nominal* model file, as
the run would, and then per control step receives only the
:class:`~pr_sim.interface.Measurements` (every field: the floats, and the
range finders' :class:`~pr_sim.interface.Scan` records ``scan`` and
``ground``) and the :class:`~pr_sim.interface.References` (with their
:class:`~pr_sim.interface.Preview`) and returns a
:class:`~pr_sim.interface.Command` (and the controller's probe signals).
The worker's records behave as the loop's do in-process: the same objects
every step, a scan's fields and ranges changed in place when (and only when)
a new scan is delivered (its ``seq`` changes), the preview replaced or
refreshed when its object or ``version`` changes. So an isolated run is the
same run, bit for bit (``tests/test_isolation.py``: flat-turn, and a follow
scenario whose follower reads the laser scan and fills its own preview).

So the controller cannot see or change the simulator's state
(``sys._getframe`` finds only the worker's frames), cannot switch off the
simulator's checks (patching ``math.isfinite`` changes the worker's
module), and cannot stop the run from ending cleanly: if the worker is
killed, crashes, calls ``os._exit`` or does not answer within
``isolate_timeout`` seconds, the run ends as ``controller-error`` with its
steps so far written, and the worker is killed. The worker is in its own
session (a Ctrl-C at the terminal reaches only pr-sim, which stops the run
as usual), dies with its parent (``PR_SET_PDEATHSIG``, and end-of-file on
its request pipe) and is killed when the controller object is released or
the process exits: it never outlives the command.

Transport: one shared-memory block (``memfd``) holds the doubles of a step;
a one-byte message on a pipe each way says "go" and "done". The first step
that has a scan, a ground cast or a preview (and any step where one of
those objects is replaced, or the preview's ``version`` changes) first sends
a layout (``L``: the records' scalars and where their arrays sit): the block
grows past :data:`DATA_OFFSET` to hold the arrays, which the worker reads in
place. A new scan then costs one copy of its ranges into the block and a
flag byte (:data:`NEWS_OFFSET`); a step without one, a few comparisons. The
cost per step is measured by ``tests/test_isolation.py`` (printed) and
reported in docs/errors.md.
"""
from __future__ import annotations

import atexit
import mmap
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import weakref
from collections.abc import Mapping
from operator import attrgetter
from typing import Any

from pr_sim.errors import InputError
from pr_sim.interface import Command, Measurements, Preview, References, RobotInfo, Scan

MEAS_NAMES = ("t", "acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "att_roll", "att_pitch",
              "wheel_angle_left", "wheel_angle_right", "wheel_speed_left", "wheel_speed_right",
              "roll_joint_angle", "roll_joint_speed")
IN_FMT = struct.Struct(f"<{len(MEAS_NAMES) + 2}d")
"""Measurements then v_ref, omega_ref."""
OUT_OFFSET = 256
MAX_SIGNALS = 64
OUT_FMT = struct.Struct("<3d")
PROBE_OFFSET = OUT_OFFSET + OUT_FMT.size
NEWS_OFFSET = PROBE_OFFSET + 8 * MAX_SIGNALS
"""One byte per step: bit 0 a new ``scan``, bit 1 a new ``ground`` cast since the last step."""
SHM_SIZE = NEWS_OFFSET + 8
DATA_OFFSET = 1024
"""Where the layout's arrays start (scan and ground: a :data:`SCAN_FMT` header, then the ranges; the preview)."""
SCAN_FIELDS = ("angle_min", "angle_increment", "range_max", "height", "forward", "stamp", "seq")
SCAN_FMT = struct.Struct(f"<{len(SCAN_FIELDS)}d")
SCAN_HEADER = 64
"""Bytes before a scan's ranges (its :data:`SCAN_FMT` fields)."""
START_TIMEOUT_S = 120.0
"""How long the worker may take to import and build the controller [s]."""


class IsolatedControllerError(RuntimeError):
    """The isolated controller failed, crashed, was killed or did not answer."""


_LIVE: weakref.WeakSet[IsolatedController] = weakref.WeakSet()


def _close_all() -> None:
    for c in list(_LIVE):
        c.close()


atexit.register(_close_all)


def _describe_exit(proc: subprocess.Popen) -> str:
    try:
        rc = proc.wait(timeout=1.0)
    except subprocess.TimeoutExpired:
        return "stopped answering"
    if rc < 0:
        return f"was killed by {signal.Signals(-rc).name}"
    return f"exited with status {rc}"


class IsolatedController:
    """A :class:`~pr_sim.interface.Controller` whose ``update`` runs in a worker process."""

    def __init__(self, params: Mapping[str, Any], timeout: float) -> None:
        self.timeout = float(timeout)
        # the records sent by the last layout (None: none yet / not present) and what the worker holds of them
        self._scan: Scan | None = None
        self._ground: Scan | None = None
        self._preview: Preview | None = None
        self._pv_version = 0
        self._scan_seq = self._ground_seq = 0
        self._scan_at = self._ground_at = 0
        self._scan_buf: Any = None
        self._ground_buf: Any = None
        self._data: mmap.mmap | None = None
        self._size = SHM_SIZE
        self._fd = os.memfd_create("pr-sim-isolate", os.MFD_CLOEXEC)
        os.ftruncate(self._fd, SHM_SIZE)
        self._mm = mmap.mmap(self._fd, SHM_SIZE)
        req_r, self._req_w = os.pipe()
        self._resp_r, resp_w = os.pipe()
        fds = (self._fd, req_r, resp_w)
        for fd in fds:
            os.set_inheritable(fd, True)
        cmd = [sys.executable, "-m", "pr_sim.experiment.isolation_worker", *map(str, fds)]
        # The worker's prints go to our stderr (fd 2, whatever sys.stderr is now), never into our stdout.
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=2, pass_fds=fds,
                                      start_new_session=True, close_fds=True)
        for fd in (req_r, resp_w):
            os.close(fd)
        _LIVE.add(self)
        self._finalizer = weakref.finalize(self, _kill, self._proc, self._mm, self._fd, self._req_w, self._resp_r)
        try:
            self._proc.stdin.write(pickle.dumps({"params": dict(params), "cwd": os.getcwd()}))
            self._proc.stdin.close()
        except OSError:
            pass
        ok, payload = self._wait(START_TIMEOUT_S, "start")
        if not ok:
            self.close()
            raise InputError(f"isolated controller: {payload}")
        self.signals: tuple[str, ...] = tuple(pickle.loads(payload))[:MAX_SIGNALS]
        self.probe = (memoryview(self._mm)[PROBE_OFFSET:PROBE_OFFSET + 8 * len(self.signals)].cast("d")
                      if self.signals else None)
        self._get_meas = attrgetter(*MEAS_NAMES)
        self._get_scan = attrgetter(*SCAN_FIELDS)
        self._pack, self._unpack = IN_FMT.pack_into, OUT_FMT.unpack_from

    def _wait(self, timeout: float, what: str) -> tuple[bool, bytes | str]:
        """The worker's answer: (True, payload) or (False, reason)."""
        r, _, _ = select.select([self._resp_r], [], [], timeout)
        if not r:
            self.close()
            return False, f"did not answer within {timeout:g} s ({what})"
        head = os.read(self._resp_r, 1)
        if not head:
            return False, f"isolated controller's worker process {_describe_exit(self._proc)} ({what})"
        if head in (b"k", b"u"):
            return True, self._read_payload() if head == b"k" else b""
        if head == b"e":
            return False, self._read_payload().decode("utf-8", "replace")
        return False, f"worker sent {head!r} ({what})"

    def _read_payload(self) -> bytes:
        n = struct.unpack("<I", self._read_exact(4))[0]
        return self._read_exact(n)

    def _read_exact(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = os.read(self._resp_r, n - len(buf))
            if not chunk:
                raise IsolatedControllerError(f"worker process {_describe_exit(self._proc)}")
            buf += chunk
        return buf

    def _request(self, code: bytes, what: str) -> bytes | str:
        try:
            os.write(self._req_w, code)
        except OSError:
            raise IsolatedControllerError(f"worker process {_describe_exit(self._proc)} ({what})") from None
        ok, payload = self._wait(self.timeout, what)
        if not ok:
            raise IsolatedControllerError(str(payload))
        return payload

    def reset(self, robot: RobotInfo) -> None:
        self._request(b"R", "reset")

    def _layout(self, meas: Measurements, ref: References) -> None:
        """Tell the worker what ``scan``, ``ground`` and ``preview`` are now (their scalars; arrays in the block)."""
        import numpy as np

        at = DATA_OFFSET
        plan: dict[str, Any] = {}
        for key, sc in (("scan", meas.scan), ("ground", meas.ground)):
            if sc is None:
                plan[key] = None
                continue
            n = 0 if sc.ranges is None else len(sc.ranges)
            plan[key] = {"at": at, "n": n, "none": sc.ranges is None}
            at += SCAN_HEADER + (8 * n + 63) // 64 * 64
        pv = ref.preview
        if pv is not None:
            nv = 0 if pv.v_ref is None else len(pv.v_ref)
            nw = 0 if pv.omega_ref is None else len(pv.omega_ref)
            plan["preview"] = {"t0": pv.t0, "dt": pv.dt, "n": pv.n, "version": pv.version, "at": at,
                               "nv": nv, "nw": nw, "v_none": pv.v_ref is None, "w_none": pv.omega_ref is None}
            at += 8 * (nv + nw)
        else:
            plan["preview"] = None
        size = max(self._size, at)
        if size > self._size:
            os.ftruncate(self._fd, size)
            self._size = size
        data = mmap.mmap(self._fd, self._size) if at > DATA_OFFSET else None
        plan["size"] = self._size
        bufs = []
        for key, sc in (("scan", meas.scan), ("ground", meas.ground)):
            e = plan[key]
            if e is None:
                bufs.append(None)
                continue
            SCAN_FMT.pack_into(data, e["at"], *self._get_scan(sc))
            buf = np.frombuffer(data, np.float64, e["n"], e["at"] + SCAN_HEADER)
            if e["n"]:
                buf[:] = sc.ranges
            bufs.append(buf)
        if pv is not None:
            e = plan["preview"]
            if e["nv"]:
                np.frombuffer(data, np.float64, e["nv"], e["at"])[:] = pv.v_ref
            if e["nw"]:
                np.frombuffer(data, np.float64, e["nw"], e["at"] + 8 * e["nv"])[:] = pv.omega_ref
        payload = pickle.dumps(plan)
        self._request(b"L" + struct.pack("<I", len(payload)) + payload, "layout")
        self._scan, self._ground, self._preview = meas.scan, meas.ground, pv
        self._pv_version = pv.version if pv is not None else 0
        self._scan_buf, self._ground_buf = bufs
        self._scan_seq = meas.scan.seq if meas.scan is not None else 0
        self._ground_seq = meas.ground.seq if meas.ground is not None else 0
        self._scan_at = plan["scan"]["at"] if plan["scan"] else 0
        self._ground_at = plan["ground"]["at"] if plan["ground"] else 0
        self._data = data  # an earlier mapping goes with its last view

    def _put_scan(self, sc: Scan, buf: Any, at: int) -> bool:
        """Copy a newly delivered scan into the block; False if its shape changed (a new layout is needed)."""
        if sc.ranges is None or buf is None or len(sc.ranges) != len(buf):
            return False
        SCAN_FMT.pack_into(self._data, at, *self._get_scan(sc))
        buf[:] = sc.ranges
        return True

    def update(self, meas: Measurements, ref: References, out: Command) -> None:
        sc, gr, pv = meas.scan, meas.ground, ref.preview
        if (sc is not self._scan or gr is not self._ground or pv is not self._preview
                or (pv is not None and pv.version != self._pv_version)):
            self._layout(meas, ref)
        news = 0
        if sc is not None and sc.seq != self._scan_seq:
            if not self._put_scan(sc, self._scan_buf, self._scan_at):
                self._layout(meas, ref)
            self._scan_seq = sc.seq
            news = 1
        if gr is not None and gr.seq != self._ground_seq:
            if not self._put_scan(gr, self._ground_buf, self._ground_at):
                self._layout(meas, ref)
            self._ground_seq = gr.seq
            news |= 2
        mm = self._mm
        mm[NEWS_OFFSET] = news
        self._pack(mm, 0, *self._get_meas(meas), ref.v_ref, ref.omega_ref)
        try:
            os.write(self._req_w, b"U")
        except OSError:  # the worker is gone (killed, crashed, os._exit)
            raise IsolatedControllerError(f"isolated controller's worker process {_describe_exit(self._proc)}") \
                from None
        r, _, _ = select.select([self._resp_r], [], [], self.timeout)
        if not r or os.read(self._resp_r, 1) != b"u":
            self._failed(bool(r))
        out.tau_left, out.tau_right, out.tau_roll = self._unpack(self._mm, OUT_OFFSET)

    def _failed(self, answered: bool) -> None:
        if not answered:
            self.close()
            raise IsolatedControllerError(f"isolated controller did not answer within {self.timeout:g} s")
        try:
            msg = self._read_payload().decode("utf-8", "replace")
        except (IsolatedControllerError, OSError, struct.error):
            msg = f"isolated controller's worker process {_describe_exit(self._proc)}"
        raise IsolatedControllerError(msg)

    def close(self) -> None:
        """Kill the worker and free the shared memory (idempotent)."""
        self.probe = None
        self._scan_buf = self._ground_buf = None
        self._finalizer()
        if self._data is not None:
            try:
                self._data.close()
            except BufferError:  # a view still exported: the mapping goes with it
                pass


def _kill(proc: subprocess.Popen, mm: mmap.mmap, *fds: int) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except OSError:
            proc.kill()
    try:
        proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        pass
    try:
        mm.close()
    except BufferError:  # a probe view still exported: the mapping goes with the process
        pass
    for fd in fds:
        try:
            os.close(fd)
        except OSError:
            pass


def isolated(params: Mapping[str, Any], blocks: Mapping[str, Any] | None) -> IsolatedController:
    """The controller of ``params`` built and run in a worker process."""
    if blocks:
        raise InputError("isolate = true runs controllers named by text (a registered name or FILE.py:NAME), "
                         f"not Python objects (given: {', '.join(blocks)})")
    child = {**params, "isolate": False}
    return IsolatedController(child, params["isolate_timeout"])

