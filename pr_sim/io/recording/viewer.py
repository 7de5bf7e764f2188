"""Starting a Rerun viewer, or finding one, before anything is streamed to it.

``rr.spawn`` needs ``rr.init`` (without it: "Rerun is disabled - spawn() call
ignored") and then retries a dead address for about 10 s. Here the viewer
binary shipped with rerun-sdk is started directly, bound to 127.0.0.1, and
we wait until its gRPC port answers, so every failure is one
:class:`ViewerUnavailable` with its reason, at once.
"""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

DEFAULT_PORT = 9876
"""Rerun's default gRPC port."""
START_TIMEOUT_S = 20.0
"""How long a spawned viewer may take to open its port [s] (software rendering is slow to start)."""


class ViewerUnavailable(RuntimeError):
    """No viewer could be started or reached; the message is the one-line reason."""


@dataclass(frozen=True)
class Viewer:
    """A viewer to stream to: its gRPC URL, and the process id when this process started it."""

    url: str
    pid: int | None = None



def proxy_url(port: int, host: str = "127.0.0.1") -> str:
    return f"rerun+http://{host}:{port}/proxy"


def listening(host: str, port: int, timeout_s: float = 0.5) -> bool:
    """True if something accepts TCP connections at host:port."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def viewer_binary() -> str:
    """The viewer binary itself (inside the rerun_cli package), else ``rerun`` on PATH.

    The ``rerun`` launcher script would run the binary as a child process
    that could be left behind; the binary can be ended directly.
    """
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).with_name("rerun")
        if binary.is_file() and os.access(binary, os.X_OK):
            return str(binary)
    except ImportError:
        pass
    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file():
        return str(beside)
    found = shutil.which("rerun")
    if not found:
        raise ViewerUnavailable("the Rerun viewer binary is not installed (pip install rerun-sdk)")
    return found


def _display_problem() -> str | None:
    """Why no window can open here, or None (only Linux and BSDs need an X or Wayland display)."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            return "no display (DISPLAY and WAYLAND_DISPLAY are not set; try xvfb-run or --connect)"
    return None


def _last_line(path: Path) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    errors = [ln for ln in lines if "ERROR" in ln or "rror" in ln]
    return " ".join((errors or lines or [""])[-1].split())[:300]


def spawn_viewer(port: int = DEFAULT_PORT, timeout_s: float = START_TIMEOUT_S) -> Viewer:
    """Start a viewer on 127.0.0.1:``port`` and wait until it listens (or reuse the one already there).

    The viewer runs in its own session and outlives this process (it is the
    user's window). Raises :class:`ViewerUnavailable` with the reason.
    """
    url = proxy_url(port)
    if listening("127.0.0.1", port):
        return Viewer(url)
    problem = _display_problem()
    if problem:
        raise ViewerUnavailable(problem)
    binary = viewer_binary()
    fd, log_name = tempfile.mkstemp(prefix="pr-sim-viewer-", suffix=".log")
    log = Path(log_name)
    env = {**os.environ, "RERUN_TELEMETRY_ENABLED": "false"}
    with os.fdopen(fd, "wb") as log_f:
        try:
            proc = subprocess.Popen([binary, "--port", str(port), "--bind", "127.0.0.1", "--expect-data-soon"],
                                    stdin=subprocess.DEVNULL, stdout=log_f, stderr=log_f, env=env,
                                    start_new_session=True)
        except OSError as exc:
            raise ViewerUnavailable(f"cannot start {binary}: {exc.strerror or exc}") from None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise ViewerUnavailable(f"the viewer exited with status {proc.returncode}: {_last_line(log)} "
                                    f"(log: {log})")
        if listening("127.0.0.1", port, 0.2):
            log.unlink(missing_ok=True)  # only needed to say why a start failed; the viewer keeps its handle
            return Viewer(url, proc.pid)
        time.sleep(0.1)
    stop(proc)
    raise ViewerUnavailable(f"the viewer did not open port {port} within {timeout_s:.0f} s (log: {log})")


def stop(proc: subprocess.Popen) -> None:
    """End a process this package started (SIGTERM, SIGKILL after 5 s), and reap it."""
    proc.terminate()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def check_reachable(url: str) -> None:
    """Raise :class:`ViewerUnavailable` if nothing listens at a ``rerun+http://HOST:PORT/proxy`` URL."""
    parsed = urlparse(url.replace("rerun+", "", 1).replace("rerun://", "http://", 1))
    host = parsed.hostname or "127.0.0.1"
    port = parsed.port or (443 if parsed.scheme == "https" else DEFAULT_PORT)
    if not listening(host, port, 2.0):
        raise ViewerUnavailable(f"no viewer listens at {url} (start one with `rerun`, or use --spawn)")
