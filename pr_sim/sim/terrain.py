"""Terrain built in code from scenario parameters (MjSpec), never hand-copied XML.

The builder is :mod:`pr_sim.sim.terrain_library`; this module keeps the
paper's strip as a one-call API.

The paper's uneven strip (Fig. 11): under one wheel only, a slope rising to
``height``, a plateau, and an edge of ``height`` straight back down to the
floor. The strip is centred on that wheel's track (y = +d/2 for the left
wheel) and ``strip_width`` wide, so the other wheel stays on the flat floor.
"""
from __future__ import annotations

import mujoco


def add_bump(spec: mujoco.MjSpec, *, side: str, height: float, start: float, slope_length: float,
             plateau_length: float, width: float, tread: float, exit: str = "edge") -> None:
    """Add the paper's strip as one ``bump`` feature of :mod:`pr_sim.sim.terrain_library` (which builds it).

    Kept for callers of the old API; scenarios use ``[[terrain]]`` tables or the ``terrain = "bump"``
    shorthand parameters.
    """
    from pr_sim.sim.terrain_library import add_features, validate

    feats = validate([{"kind": "bump", "side": side, "start": start, "height": height, "length": plateau_length,
                       "slope_length": slope_length, "exit": exit, "width": width}], "add_bump")
    add_features(spec, feats, tread=tread, friction=1.0)
