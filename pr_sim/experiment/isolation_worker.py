"""The worker process of ``isolate = true`` (see :mod:`pr_sim.experiment.isolation`).

``python -m pr_sim.experiment.isolation_worker SHM_FD REQ_FD RESP_FD``; the
parameters arrive pickled on stdin. Requests are one byte: ``R`` reset,
``U`` update (inputs in shared memory), ``L`` + length + pickled layout
(what ``Measurements.scan`` / ``ground`` and ``References.preview`` are now;
their arrays in the shared block, grown past ``DATA_OFFSET``); answers ``k``
(+ payload), ``u``, or ``e`` + a message. End of file on the request pipe
ends the worker.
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


def _read_exact(fd: int, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = os.read(fd, n - len(buf))
        if not chunk:
            raise EOFError("request pipe closed")
        buf += chunk
    return buf


def _refresh(sc: object, vals: tuple[float, ...]) -> None:
    """A scan's fields (``isolation.SCAN_FIELDS``) as the parent wrote them, in place."""
    (sc.angle_min, sc.angle_increment, sc.range_max, sc.height, sc.forward, sc.stamp, seq) = vals  # type: ignore[attr-defined]
    sc.seq = int(seq)  # type: ignore[attr-defined]


def _apply_layout(plan: dict, shm_fd: int, meas: object, ref: object) -> object:
    """Set ``meas.scan``, ``meas.ground`` and ``ref.preview`` as the parent's are; returns the mapping they view."""
    import numpy as np

    from pr_sim.experiment.isolation import SCAN_FIELDS, SCAN_FMT, SCAN_HEADER
    from pr_sim.interface import Preview, Scan

    data = mmap.mmap(shm_fd, plan["size"])
    for key in ("scan", "ground"):
        e = plan[key]
        if e is None:
            setattr(meas, key, None)
            continue
        vals = SCAN_FMT.unpack_from(data, e["at"])
        sc = Scan(**dict(zip(SCAN_FIELDS, vals)))
        sc.seq = int(sc.seq)
        sc.ranges = None if e["none"] else np.frombuffer(data, np.float64, e["n"], e["at"] + SCAN_HEADER)
        setattr(meas, key, sc)
    e = plan["preview"]
    if e is None:
        ref.preview = None
    else:
        at, nv, nw = e["at"], e["nv"], e["nw"]
        ref.preview = Preview(e["t0"], e["dt"],
                              None if e["v_none"] else np.frombuffer(data, np.float64, nv, at),
                              None if e["w_none"] else np.frombuffer(data, np.float64, nw, at + 8 * nv),
                              e["n"], e["version"])
    return data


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
    from pr_sim.experiment.isolation import (IN_FMT, MEAS_NAMES, NEWS_OFFSET, OUT_FMT, OUT_OFFSET, PROBE_OFFSET,
                                             SCAN_FMT, SHM_SIZE)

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
    data = None  # the mapping the layout's arrays live in (scan, ground, preview)
    scan_at = ground_at = 0
    unpack_scan = SCAN_FMT.unpack_from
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
                news = mm[NEWS_OFFSET]
                if news:  # a scan / ground cast delivered since the last step: changed in place, as in-process
                    if news & 1:
                        _refresh(meas.scan, unpack_scan(data, scan_at))
                    if news & 2:
                        _refresh(meas.ground, unpack_scan(data, ground_at))
                ctrl.update(meas, ref, out)
                pack(mm, OUT_OFFSET, float(out.tau_left), float(out.tau_right), float(out.tau_roll))
                if probe is not None:
                    struct.pack_into(f"<{n_sig}d", mm, PROBE_OFFSET, *[float(x) for x in probe[:n_sig]])
                os.write(resp, b"u")
            elif code == b"L":
                plan = pickle.loads(_read_exact(req, struct.unpack("<I", _read_exact(req, 4))[0]))
                data = _apply_layout(plan, shm_fd, meas, ref)
                scan_at = plan["scan"]["at"] if plan["scan"] else 0
                ground_at = plan["ground"]["at"] if plan["ground"] else 0
                _send(resp, b"k", b"")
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
