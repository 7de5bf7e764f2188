"""`pr-sim screenshot RECORDING.rrd PNG`: the Rerun viewer's picture of a recording, made headless."""
from __future__ import annotations

import argparse
from pathlib import Path

from pr_sim.errors import InputError, OutputError, one_line


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("screenshot", help="save the Rerun viewer's picture of a recording as a PNG (headless)",
                       description="Open RECORDING.rrd in the Rerun viewer on a private Xvfb display (software "
                                   "rendering: Mesa's Vulkan or GL) with the layout stored in the file, and let the "
                                   "viewer save its window as PNG. Needs Xvfb and mesa-vulkan-drivers "
                                   "(apt-get install -y xvfb mesa-vulkan-drivers).")
    p.add_argument("rrd", type=Path, metavar="RECORDING.rrd", help="recording to show")
    p.add_argument("png", type=Path, metavar="PNG", help="picture to write")
    p.add_argument("--size", default="1600x1000", metavar="WxH", help="window size in points (default 1600x1000)")
    p.add_argument("--timeout", type=float, default=120.0, metavar="S", help="seconds to wait for the viewer")
    p.add_argument("--full-res", action="store_true", help="keep the viewer's 2x pixels (no downscaling)")
    p.set_defaults(func=main)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size expects WxH in points, e.g. 1600x1000, got '{text}'") from None
    if not (200 <= w <= 8000 and 200 <= h <= 8000):
        raise InputError(f"--size {text}: width and height must be in [200, 8000]")
    return w, h


def main(args: argparse.Namespace) -> int:
    width, height = _size(args.size)
    if not args.rrd.is_file():
        raise InputError(f"recording not found: {args.rrd}")
    if args.png.suffix.lower() != ".png":
        raise InputError(f"the picture must be a .png file, got {args.png}")
    if not args.png.parent.resolve().is_dir():
        raise InputError(f"folder {args.png.parent} does not exist")
    if args.timeout <= 0:
        raise InputError(f"--timeout must be > 0, got {args.timeout}")
    from pr_sim.io.recording.screenshot import downscale, screenshot

    try:
        screenshot(args.rrd, args.png, width, height, args.timeout)
    except RuntimeError as exc:
        raise OutputError(f"no screenshot: {one_line(exc)}") from None
    if not args.full_res:
        downscale(args.png, width, height)
    print(f"wrote {args.png}")
    return 0
