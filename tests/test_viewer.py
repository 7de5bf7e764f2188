"""The live viewer: `--spawn` starts a real Rerun viewer (under Xvfb) and the run's data arrives in it.

The spawned viewer binds 127.0.0.1 only. Its arrival is checked from the
outside: a second Rerun process connects to the viewer's own gRPC server
(which replays what it received to late clients) and saves the stream to a
file, which is read back with ``rr.chunk.RrdReader``. Every process started
here (Xvfb, the viewer, the saver) is ended before the test returns. Without
Xvfb the test is skipped with the reason (``.ci/run`` installs it).
"""
from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

PR_SIM = [sys.executable, "-m", "pr_sim.cli.main"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return True
    return "\nState:\tZ" in state


def _end(pid: int) -> None:
    """End a process by its id (SIGTERM, then SIGKILL) and wait until it is gone."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            if _gone(pid):
                return
            time.sleep(0.1)


def _entities(path: Path) -> dict[str, int]:
    import rerun as rr

    counts: dict[str, int] = {}
    store = rr.chunk.RrdReader(str(path)).stream().collect()
    for chunk in store.stream():
        counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + chunk.to_record_batch().num_rows
    return counts


@pytest.fixture()
def display():
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed here (apt-get install -y xvfb mesa-vulkan-drivers; .ci/run does it)")
    from pr_sim.io.recording.screenshot import free_display, start_xvfb, stop

    n = free_display()
    xvfb = start_xvfb(n, 1280, 800)
    try:
        yield f":{n}"
    finally:
        stop(xvfb)


def test_spawn_streams_the_run_into_a_viewer(display: str, tmp_path: Path) -> None:
    from pr_sim.io.recording.viewer import viewer_binary

    port = _free_port()
    env = {**os.environ, "DISPLAY": display, "XDG_RUNTIME_DIR": str(tmp_path), "RERUN_TELEMETRY_ENABLED": "false"}
    env.pop("WAYLAND_DISPLAY", None)
    viewer_pid = None
    try:
        p = subprocess.run([*PR_SIM, "run", "stand-still", "--set", "duration=1", "--spawn", "--viewer-port",
                            str(port), "--out", str(tmp_path / "run")], env=env, capture_output=True, text=True,
                           timeout=180)
        line = [ln for ln in p.stderr.splitlines() if "streamed to the viewer" in ln]
        assert line, p.stderr
        viewer_pid = int(line[0].split("viewer pid ")[1].split(",")[0])
        assert p.returncode == 0 and p.stdout.splitlines()[-1] == "PASS", p.stdout + p.stderr
        assert "Rerun is disabled" not in p.stderr and "unable to connect" not in p.stderr
        assert (tmp_path / "run" / "recording.rrd").is_file()
        # the viewer listens on 127.0.0.1 only
        ss = subprocess.run(["ss", "-ltnH", f"sport = :{port}"], capture_output=True, text=True)
        if ss.returncode == 0 and ss.stdout.strip():
            assert all("127.0.0.1:" in ln for ln in ss.stdout.splitlines()), ss.stdout
        counts = _received(port, env, tmp_path / "got.rrd")
        roll = [e for e in counts if e.startswith("/plots/roll/")]
        assert roll, sorted(counts)[:20]
        assert max(counts[e] for e in roll) >= 1000, counts  # 1 s at 1 kHz: every sample of the run arrived
        assert any(e.startswith("/lateral-accel/world/bodies/") for e in counts)
    finally:
        if viewer_pid is not None:
            _end(viewer_pid)
            assert _gone(viewer_pid)


def _default_sigint() -> None:
    """In the saver before exec: SIGINT back to its default. A suite started in the background by a shell without job
    control has SIGINT ignored, the saver inherits that, and it would never finish its file on the SIGINT below."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _received(port: int, env: dict, got: Path) -> dict[str, int]:
    """What the viewer at ``port`` received: a second Rerun process saves its replayed stream to ``got``."""
    from pr_sim.io.recording.viewer import viewer_binary

    saver = subprocess.Popen([viewer_binary(), "--connect", f"rerun+http://127.0.0.1:{port}/proxy", "--port",
                              str(_free_port()), "--bind", "127.0.0.1", "--save", str(got)], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                             preexec_fn=_default_sigint)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (not got.exists() or got.stat().st_size < 200_000):
            time.sleep(0.5)
        time.sleep(1.0)
        saver.send_signal(signal.SIGINT)
        saver.wait(timeout=20)
    finally:
        if saver.poll() is None:
            _end(saver.pid)
            saver.wait()
    return _entities(got)


def test_connect_streams_to_a_running_viewer(display: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from pr_sim.io.recording.viewer import spawn_viewer

    monkeypatch.setenv("DISPLAY", display)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    port = _free_port()
    viewer = spawn_viewer(port)
    assert viewer.pid is not None
    try:
        p = subprocess.run([*PR_SIM, "run", "bump", "--set", "duration=1.5", "--no-bounds", "--connect", str(port),
                            "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=180)
        assert p.returncode == 0 and p.stdout.splitlines()[-1] == "OK (bounds not judged)", p.stdout + p.stderr
        assert f"streamed to the viewer at rerun+http://127.0.0.1:{port}/proxy" in p.stderr, p.stderr
        counts = _received(port, {**os.environ}, tmp_path / "got.rrd")
        assert max(n for e, n in counts.items() if e.startswith("/plots/roll/")) >= 1500
        assert any(e.startswith("/plots/roll/marks") for e in counts)  # the bump's layout arrived too
    finally:
        _end(viewer.pid)
        assert _gone(viewer.pid)


def test_no_display_says_why_in_one_line_and_still_writes(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    p = subprocess.run([*PR_SIM, "run", "stand-still", "--set", "duration=0.5", "--spawn", "--viewer-port",
                        str(_free_port()), "--out", str(tmp_path / "run")], env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0 and p.stdout.splitlines()[-1] == "PASS", p.stdout + p.stderr
    warn = [ln for ln in p.stderr.splitlines() if "no viewer" in ln]
    assert len(warn) == 1 and "no display" in warn[0], p.stderr
    assert len(p.stderr.strip().splitlines()) <= 2, p.stderr  # the steady_start warning, and this line
    for f in ("metrics.json", "trace.parquet", "recording.rrd"):
        assert (tmp_path / "run" / f).stat().st_size > 0


def test_connect_to_nothing_says_so_at_once(tmp_path: Path) -> None:
    p = subprocess.run([*PR_SIM, "run", "stand-still", "--set", "duration=0.5", "--connect",
                        str(_free_port()), "--out", str(tmp_path / "run")], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0 and p.stdout.splitlines()[-1] == "PASS"
    warn = [ln for ln in p.stderr.splitlines() if "no viewer" in ln]
    assert len(warn) == 1 and "no viewer listens at" in warn[0], p.stderr
    assert "unable to connect" not in p.stderr  # no retries of a dead address
    assert (tmp_path / "run" / "metrics.json").is_file()


def test_screenshot_of_a_recording(tmp_path: Path) -> None:
    """`pr-sim screenshot` draws the recording headless: a PNG of the window size with the plots on it."""
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed here (apt-get install -y xvfb mesa-vulkan-drivers; .ci/run does it)")
    run = subprocess.run([*PR_SIM, "run", "stand-still", "--set", "duration=1", "--out", str(tmp_path / "r")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    png = tmp_path / "shot.png"
    p = subprocess.run([*PR_SIM, "screenshot", str(tmp_path / "r" / "recording.rrd"), str(png), "--size", "800x500"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    from PIL import Image

    with Image.open(png) as im:
        assert im.size == (800, 500)
        grey = im.convert("L")
        hist = grey.histogram()
    assert sum(1 for h in hist if h > 0) > 20  # not a blank window: panels, lines and text
