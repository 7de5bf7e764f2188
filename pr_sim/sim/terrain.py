"""Terrain built in code from scenario parameters (MjSpec), never hand-copied XML.

The paper's uneven strip (Fig. 11): under one wheel only, a slope rising to
``height``, a plateau, and an edge of ``height`` straight back down to the
floor. The strip is centred on that wheel's track (y = +d/2 for the left
wheel) and ``strip_width`` wide, so the other wheel stays on the flat floor.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np


def add_bump(spec: mujoco.MjSpec, *, side: str, height: float, start: float, slope_length: float,
             plateau_length: float, width: float, tread: float) -> None:
    """Add the slope (a tilted box) and the plateau (a box) to the world body.

    The slope box is rotated about y by atan(height / slope_length); its top
    face runs from the floor at x = start to ``height`` at x = start +
    slope_length. Both are static world geoms in the floor's collision class
    (contype 0, conaffinity 1) with the floor's friction.
    """
    y = (tread / 2) * (1 if side == "left" else -1)
    world = spec.worldbody
    ang = math.atan2(height, slope_length)
    hyp = math.hypot(height, slope_length)
    th = 0.02  # box half-thickness [m]
    # Centre of the slope box: middle of its top face, moved down by th along the face normal.
    cx = start + slope_length / 2 + th * math.sin(ang)
    cz = height / 2 - th * math.cos(ang)
    common = dict(contype=0, conaffinity=1, condim=3, friction=[1.0, 0.005, 0.0001], rgba=[0.55, 0.45, 0.35, 1])
    world.add_geom(name="bump_slope", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hyp / 2, width / 2, th],
                   pos=[cx, y, cz], quat=[math.cos(-ang / 2), 0, math.sin(-ang / 2), 0], **common)
    x0 = start + slope_length
    world.add_geom(name="bump_plateau", type=mujoco.mjtGeom.mjGEOM_BOX,
                   size=[plateau_length / 2, width / 2, height / 2],
                   pos=[x0 + plateau_length / 2, y, height / 2], **common)


def bump_profile(x: np.ndarray, *, height: float, start: float, slope_length: float, plateau_length: float) -> np.ndarray:
    """Height of the strip's surface at x [m] (for plots and checks)."""
    up = np.clip((x - start) / slope_length, 0.0, 1.0) * height
    return np.where(x > start + slope_length + plateau_length, 0.0, up)
