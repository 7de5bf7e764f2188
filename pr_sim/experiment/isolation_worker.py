"""The worker process of ``isolate = true`` (see :mod:`pr_sim.experiment.isolation`).

``python -m pr_sim.experiment.isolation_worker SHM_FD REQ_FD RESP_FD``; the
parameters arrive pickled on stdin. Requests are one byte: ``R`` reset,
``U`` update (inputs in shared memory); answers ``k`` (+ payload), ``u``, or
``e`` + a message. End of file on the request pipe ends the worker.
"""
from __future__ import annotations

import ctypes
import mmap
import os
import pickle
import signal
import struct
import sys


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() == 1:
        os._exit(0)


def _send(fd: int, head: bytes, payload: bytes = b"") -> None:
    data = head + (struct.pack("<I", len(payload)) + payload if head in (b"k", b"e") else b"")
    while data:
        data = data[os.write(fd, data):]


def _build(cfg: dict) -> object:
    from pr_sim.experiment.assembly import build_controller
    from pr_sim.sim.model import DEFAULT_SCENE, Handles, compile_spec, load_spec, robot_info
    from pr_sim.sim.loop import CONTROL_DT

    p = cfg["params"]
    spec = load_spec(p["model"] or DEFAULT_SCENE)
    spec.option.timestep = p["timestep"]
    nominal = compile_spec(spec)
    robot = robot_info(nominal, CONTROL_DT, Handles.resolve(nominal))
    return build_controller(p, robot, nominal), robot


def serve(shm_fd: int, req: int, resp: int) -> None:
    from pr_sim.errors import one_line
    from pr_sim.interface import Command, Measurements, References, signals_of
    from pr_sim.experiment.isolation import IN_FMT, MEAS_NAMES, OUT_FMT, OUT_OFFSET, PROBE_OFFSET, SHM_SIZE

    mm = mmap.mmap(shm_fd, SHM_SIZE)
    try:
        ctrl, robot = _build(pickle.loads(sys.stdin.buffer.read()))
        names = signals_of(ctrl)
    except BaseException as exc:  # an InputError (bad file, bad class) or anything the user's code raised
        _send(resp, b"e", one_line(exc).encode())
        return
    _send(resp, b"k", pickle.dumps(tuple(names)))
    meas, ref, out = Measurements(), References(), Command()
    probe = getattr(ctrl, "probe", None) if names else None
    n_sig = len(names)
    unpack, pack = IN_FMT.unpack_from, OUT_FMT.pack_into
    setm = [(n,) for n in MEAS_NAMES]
    while True:
        code = os.read(req, 1)
        if not code:
            return
        try:
            if code == b"U":
                vals = unpack(mm, 0)
                for (name,), v in zip(setm, vals):
                    setattr(meas, name, v)
                ref.v_ref, ref.omega_ref = vals[-2], vals[-1]
                ctrl.update(meas, ref, out)
                pack(mm, OUT_OFFSET, float(out.tau_left), float(out.tau_right), float(out.tau_roll))
                if probe is not None:
                    struct.pack_into(f"<{n_sig}d", mm, PROBE_OFFSET, *[float(x) for x in probe[:n_sig]])
                os.write(resp, b"u")
            elif code == b"R":
                ctrl.reset(robot)
                probe = getattr(ctrl, "probe", None) if names else None
                _send(resp, b"k", b"")
        except BaseException as exc:  # reported to the parent; the run ends as controller-error
            _send(resp, b"e", f"{type(exc).__name__}: {one_line(exc)}".encode())


def main() -> None:
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the run; it kills this process
    shm_fd, req, resp = (int(a) for a in sys.argv[1:4])
    try:
        serve(shm_fd, req, resp)
    finally:
        sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
