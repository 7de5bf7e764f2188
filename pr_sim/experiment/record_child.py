"""A run's recording.rrd written by a forked child that imported Rerun while the run was prepared and simulated.

Importing Rerun costs about 0.35-0.4 s, as much as preparing and simulating
a short run. ``pr-sim run`` therefore forks a child as soon as its command
line is parsed and MuJoCo imported (:meth:`RecordingChild.start`), before it
checks its input and prepares the run; the child imports
:mod:`pr_sim.io.recording` at once, on the other core, and waits. When the
loop has ended, :meth:`RecordingChild.begin` hands the child what the
recording needs (the arrays of :func:`pr_sim.experiment.record.run_record`
and the staged temporary's path, pickled through a pipe); the parent writes
trace.parquet and metrics.json meanwhile and then waits for the child's
answer (:meth:`RecordingChild.finish`). The recording holds the same data as one written in-process (the
same :func:`~pr_sim.io.recording.write_recording` on the same arrays).

Whatever goes wrong with the child (it could not be forked, died, was
killed, or its write raised), the parent writes the recording itself, so a
failure is reported exactly as before and nothing is lost. The child
ignores SIGINT (the parent decides what a Ctrl-C means), never writes
anywhere but the path it is given, and leaves with ``os._exit``. A child
that is not needed after all (bad input, a long run, an error) is ended
with SIGKILL and reaped: it has only been importing; and when the parent
ends, however it ends, the child reads the end of its pipe and leaves.
Used by the command line only (POSIX ``fork``); the Python API writes
in-process.
"""
from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pr_sim.experiment.run import Run

_OK = b"ok"


def _read_all(fd: int) -> bytes:
    chunks = []
    while True:
        b = os.read(fd, 1 << 20)
        if not b:
            return b"".join(chunks)
        chunks.append(b)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _child(rfd: int, wfd: int) -> None:
    """The child's whole life: import Rerun, wait for one recording, write it, answer, leave."""
    status = 1
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        from pr_sim.io.recording import RunRecord, write_recording

        data = _read_all(rfd)
        if not data:  # the parent needs no recording (bad input, a long run, an error)
            status = 0
            return
        path, fields = pickle.loads(data)
        write_recording(Path(path), [RunRecord(**fields)], free_native=False)  # os._exit frees everything
        _write_all(wfd, _OK)
        status = 0
    except BaseException as exc:  # noqa: BLE001  (answered to the parent, which writes in-process)
        try:
            _write_all(wfd, f"{type(exc).__name__}: {exc}".encode("utf-8", "replace"))
        except OSError:
            pass
    finally:
        os._exit(status)


def record_fields(run: Run) -> dict[str, Any]:
    """The keyword arguments of :class:`pr_sim.io.recording.RunRecord` for ``run`` (no Rerun import)."""
    from pr_sim.experiment.record import layout_of

    r = run.result
    return dict(name=run.params["roll_controller"], model=run.sim.model, t=r.t, body_pos=r.body_pos,
                body_quat=r.body_quat, pose_stride=r.pose_stride, trace=run.trace, layout=layout_of(run),
                extras=r.extras)


def worth_a_child() -> bool:
    """Whether a recording child would shorten the run: only with a core to spare for it.

    ``PR_SIM_RECORDING_CHILD=1`` forces the child, ``0`` forbids it; by
    default (``auto``) a child is used when the tasks running now, this
    process included, leave at least one of this process's cores idle
    (:func:`running_now`; where the kernel does not say, the 1-minute load
    average). On a loaded machine the child would only take CPU time from the
    run itself (measured: slower than writing in-process), so the recording is
    then written in-process. The files are the same either way.

    Not the load average where the running count is known: it counts tasks
    waiting for the disk (at load 1.1 on 2 idle cores, after a few runs had
    written their outputs, it kept the recording in-process: 1.26-1.47 s for a
    16 s flat turn against 1.02-1.13 s with the child) and lags a minute.
    """
    mode = os.environ.get("PR_SIM_RECORDING_CHILD", "auto").strip().lower()
    if mode in ("1", "on", "yes", "true"):
        return True
    if mode in ("0", "off", "no", "false"):
        return False
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    if cores <= 1:
        return False
    running = running_now()
    if running is not None:
        return running <= cores
    try:
        return os.getloadavg()[0] <= cores - 1
    except (AttributeError, OSError):
        return True


def running_now(samples: int = 3, gap_s: float = 0.001, path: str = "/proc/loadavg") -> int | None:
    """The number of tasks running or runnable now (this one included), the least of ``samples`` reads of the
    kernel's count (``/proc/loadavg``'s fourth field, R/total) ``gap_s`` apart, so a task that runs for an
    instant is not counted; None where the file is missing or unreadable. Tasks waiting for the disk are not
    counted."""
    least: int | None = None
    for i in range(samples):
        if i:
            time.sleep(gap_s)
        try:
            with open(path, encoding="ascii") as f:
                r = int(f.read().split()[3].split("/")[0])
        except (OSError, ValueError, IndexError):
            return None
        least = r if least is None else min(least, r)
    return least


class RecordingChild:
    """A forked child that imports Rerun now and writes one recording later; a context manager that always reaps it."""

    def __init__(self) -> None:
        self.pid: int | None = None
        self._to_child: int | None = None
        self._from_child: int | None = None
        self._feeder: threading.Thread | None = None
        self.failure: str | None = None
        """Why the child did not write the recording (the parent then did), or None."""
        self._tmp: Path | None = None
        self._run: Run | None = None

    def start(self) -> RecordingChild:
        """Fork the child (nothing happens where ``fork`` is missing or fails: the parent writes in-process)."""
        if not hasattr(os, "fork") or self.pid is not None:
            return self
        r1, w1 = os.pipe()
        r2, w2 = os.pipe()
        for stream in (sys.stdout, sys.stderr):  # nothing buffered is copied into the child
            try:
                stream.flush()
            except (OSError, ValueError, AttributeError):
                pass
        try:
            pid = os.fork()
        except OSError:
            for fd in (r1, w1, r2, w2):
                os.close(fd)
            return self
        if pid == 0:  # the child
            os.close(w1)
            os.close(r2)
            _child(r1, w2)
        os.close(r1)
        os.close(w2)
        self.pid, self._to_child, self._from_child = pid, w1, r2
        return self

    def begin(self, run: Run, path: Path) -> bool:
        """Ask the child to write ``run``'s recording for ``path`` (into a hidden temporary beside it); go on at once.

        False when there is no child to ask (then the caller writes in-process).
        """
        if self.pid is None or self._to_child is None:
            return False
        import tempfile

        from pr_sim.io.atomic import TEMP_SUFFIX

        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        self.send(run, self._tmp)
        if self._feeder is None:  # could not be handed over
            self._tmp.unlink(missing_ok=True)
            self._tmp = None
            return False
        self._run = run
        return True

    def finish(self, path: Path) -> Path:
        """The staged recording for ``path`` (:func:`pr_sim.io.atomic.stage`): the child's file, or one written here."""
        from pr_sim.experiment.record import record_runs
        from pr_sim.io.atomic import stage

        tmp, run = self._tmp, self._run
        self._tmp = self._run = None

        def take(p: Path) -> None:
            try:
                if tmp is not None and self.wait():
                    os.replace(tmp, p)
                else:
                    record_runs([run], p)
            finally:
                if tmp is not None:
                    tmp.unlink(missing_ok=True)

        return stage(path, take)

    def send(self, run: Run, path: Path) -> None:
        """Ask the child to write ``run``'s recording into ``path`` (the parent goes on at once)."""
        if self.pid is None or self._to_child is None:
            return
        try:
            data = pickle.dumps((str(path), record_fields(run)), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001  (something unpicklable in a user's run: write in-process)
            self.failure = f"cannot hand the recording to the child: {type(exc).__name__}: {exc}"
            self.close()
            return
        fd, self._to_child = self._to_child, None

        def feed() -> None:  # the pipe holds 64 kB: the child reads it after its import
            try:
                _write_all(fd, data)
            except OSError:
                pass
            finally:
                os.close(fd)

        self._feeder = threading.Thread(target=feed, name="pr-sim recording feeder", daemon=True)
        self._feeder.start()

    def wait(self) -> bool:
        """Wait for the child's answer: True if it wrote the recording; else :attr:`failure` says why."""
        if self.pid is None:
            return False
        if self._feeder is not None:
            self._feeder.join()
            self._feeder = None
        answer = b""
        if self._from_child is not None:
            try:
                answer = _read_all(self._from_child)
            except OSError:
                pass
        self._reap()
        if answer == _OK:
            return True
        if self.failure is None:
            self.failure = answer.decode("utf-8", "replace") or "the recording child ended without writing"
        return False

    def _reap(self) -> None:
        for fd in (self._to_child, self._from_child):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._to_child = self._from_child = None
        if self.pid is not None:
            try:
                os.waitpid(self.pid, 0)
            except ChildProcessError:
                pass
            self.pid = None

    def close(self) -> None:
        """Reap the child: wait for it if it was asked to write, else end it at once (it holds nothing: it has
        only been importing); remove a file it left unclaimed."""
        if self._feeder is not None:
            self.wait()
        elif self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except OSError:
                pass
        self._reap()
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = self._run = None

    def __enter__(self) -> RecordingChild:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
