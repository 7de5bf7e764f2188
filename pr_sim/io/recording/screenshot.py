"""Headless screenshot of the Rerun viewer showing a recording (``pr-sim screenshot RECORDING.rrd PNG``).

Starts a private X server (Xvfb) on a free display, opens the recording with
the ``rerun`` viewer binary shipped in rerun-sdk (software rendering: Mesa's
lavapipe Vulkan driver, or llvmpipe GL as a fallback), and lets the viewer
write the screenshot itself (``rerun --screenshot-to``). The viewer lays out
the recording with the blueprint stored in the file.

Needs Debian's ``xvfb`` and ``mesa-vulkan-drivers`` (``apt-get install -y xvfb
mesa-vulkan-drivers``). The viewer renders at 2 pixels per point under
Xvfb; the PNG is scaled back to the window size (with Pillow, if installed)
unless ``--full-res`` is given.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from pr_sim.io.recording.viewer import stop


def _free_display() -> int:
    """A display number with no X socket or lock file."""
    for n in range(90, 200):
        if not Path(f"/tmp/.X11-unix/X{n}").exists() and not Path(f"/tmp/.X{n}-lock").exists():
            return n
    raise RuntimeError("no free X display number in 90..199")


def _rerun_binary() -> str:
    """The viewer binary itself (not the launcher, whose child a timeout would leave behind)."""
    from pr_sim.io.recording.viewer import viewer_binary

    return viewer_binary()


def free_display() -> int:
    """A display number with no X socket or lock file."""
    return _free_display()


def start_xvfb(display: int, width: int = 1600, height: int = 1000) -> subprocess.Popen:
    """Start a private Xvfb on ``:display`` (no TCP) and wait until its socket exists."""
    return _start_xvfb(display, width, height)


def _start_xvfb(display: int, width: int, height: int) -> subprocess.Popen:
    """Start Xvfb and wait until its socket exists."""
    if shutil.which("Xvfb") is None:
        raise RuntimeError("Xvfb not found: apt-get install -y xvfb mesa-vulkan-drivers")
    proc = subprocess.Popen(["Xvfb", f":{display}", "-screen", "0", f"{width}x{height}x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(100):
        if Path(f"/tmp/.X11-unix/X{display}").exists():
            return proc
        if proc.poll() is not None:
            raise RuntimeError(f"Xvfb exited with {proc.returncode}")
        time.sleep(0.05)
    proc.terminate()
    raise RuntimeError("Xvfb did not start")


def _viewer_env(display: int, runtime_dir: str, backend: str) -> dict[str, str]:
    """Environment for the viewer: the private display, software rendering, no telemetry."""
    env = dict(os.environ)
    env.update(DISPLAY=f":{display}", XDG_RUNTIME_DIR=runtime_dir, WGPU_BACKEND=backend,
               RERUN_TELEMETRY_ENABLED="false", LIBGL_ALWAYS_SOFTWARE="1")
    env.pop("WAYLAND_DISPLAY", None)
    return env


def screenshot(rrd: Path, png: Path, width: int = 1600, height: int = 1000, timeout: float = 120.0) -> None:
    """Render ``rrd`` in the Rerun viewer under Xvfb and save the window as ``png``."""
    rrd, png = rrd.resolve(), png.resolve()
    if not rrd.is_file():
        raise FileNotFoundError(rrd)
    png.parent.mkdir(parents=True, exist_ok=True)
    display = _free_display()
    # The window (2 px per point) sits at the top-left corner of a screen twice
    # as tall, so the pointer, which starts at the screen's centre and cannot be
    # warped on this Xvfb, is below the window: no hover tooltip in the shot.
    xvfb = _start_xvfb(display, 2 * width, 4 * height + 200)
    try:
        with tempfile.TemporaryDirectory(prefix="rerun-shot-") as runtime_dir:
            os.chmod(runtime_dir, 0o700)
            last_error = ""
            for backend in ("vulkan", "gl"):
                env = _viewer_env(display, runtime_dir, backend)
                png.unlink(missing_ok=True)
                cmd = [_rerun_binary(), str(rrd), "--port", "0", "--window-size", f"{width}x{height}",
                       "--screenshot-to", str(png)]
                try:
                    result = subprocess.run(cmd, env=env, timeout=timeout, capture_output=True, text=True)
                    last_error = result.stderr[-2000:]
                except subprocess.TimeoutExpired:
                    last_error = f"viewer timed out after {timeout} s with WGPU_BACKEND={backend}"
                if png.is_file() and png.stat().st_size > 0:
                    return
            raise RuntimeError(f"no screenshot written; last viewer output:\n{last_error}")
    finally:
        stop(xvfb)


def downscale(png: Path, width: int, height: int) -> None:
    """Resize ``png`` in place to width x height pixels (no-op without Pillow)."""
    try:
        from PIL import Image
    except ImportError:
        return
    with Image.open(png) as im:
        if im.size == (width, height):
            return
        small = im.convert("RGB").resize((width, height), Image.Resampling.LANCZOS)
    small.save(png, optimize=True)
