"""``isolate = true`` / ``--isolate``: the controller runs in a separate process.

For controllers you did not write (students', contributors'), e.g. to gate
them in CI. The worker process (:mod:`pr_sim.experiment.isolation_worker`)
is a fresh interpreter (not a fork: it holds no copy of the simulator). It
builds the controller from the parameters and the *nominal* model file, as
the run would, and then per control step receives only the
:class:`~pr_sim.interface.Measurements` and
:class:`~pr_sim.interface.References` and returns a
:class:`~pr_sim.interface.Command` (and the controller's probe signals).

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
a one-byte message on a pipe each way says "go" and "done". The cost per
step is measured by ``tests/test_isolation.py`` (printed) and reported in
docs/errors.md.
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
from pr_sim.interface import Command, Measurements, References, RobotInfo

MEAS_NAMES = ("t", "acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "att_roll", "att_pitch",
              "wheel_angle_left", "wheel_angle_right", "wheel_speed_left", "wheel_speed_right",
              "roll_joint_angle", "roll_joint_speed")
IN_FMT = struct.Struct(f"<{len(MEAS_NAMES) + 2}d")
"""Measurements then v_ref, omega_ref."""
OUT_OFFSET = 256
MAX_SIGNALS = 64
OUT_FMT = struct.Struct("<3d")
PROBE_OFFSET = OUT_OFFSET + OUT_FMT.size
SHM_SIZE = PROBE_OFFSET + 8 * MAX_SIGNALS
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

    def update(self, meas: Measurements, ref: References, out: Command) -> None:
        self._pack(self._mm, 0, *self._get_meas(meas), ref.v_ref, ref.omega_ref)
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
        self._finalizer()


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

