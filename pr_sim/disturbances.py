"""Scenario disturbances: timed events on the plant (``[[disturbances]]`` in a scenario file).

Kinds:

* ``push``: a force [N] on the upper body's centre of gravity, world frame,
  from ``t`` for ``duration`` seconds: ``{kind = "push", t = 6.0, duration = 0.2, force = [0, 40, 0]}``.

Each table is checked when the scenario loads; an unknown kind or field is
refused with a one-line error.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from pr_sim.errors import InputError
from pr_sim.loop import Event
from pr_sim.model import Handles

CONTROL_DT = 1e-3

KINDS: dict[str, dict[str, type]] = {
    "push": {"t": float, "duration": float, "force": list},
}


def validate(items: Sequence[dict[str, Any]], where: str) -> tuple[dict[str, Any], ...]:
    """Check each disturbance table's kind, fields and values."""
    out = []
    for i, it in enumerate(items):
        kind = it.get("kind")
        if kind not in KINDS:
            raise InputError(f"{where}: disturbance {i + 1} has unknown kind {kind!r}; accepted: {', '.join(KINDS)}")
        fields = KINDS[kind]
        for key in it:
            if key != "kind" and key not in fields:
                raise InputError(f"{where}: disturbance {i + 1} ({kind}) has unknown field '{key}'; "
                                 f"accepted: {', '.join(fields)}")
        for key, typ in fields.items():
            if key not in it:
                raise InputError(f"{where}: disturbance {i + 1} ({kind}) needs field '{key}'")
            v = it[key]
            if typ is float:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                    raise InputError(f"{where}: disturbance {i + 1} ({kind}) field '{key}' must be a finite "
                                     f"number >= 0, got {v!r}")
            elif typ is list:
                if (not isinstance(v, list) or len(v) != 3
                        or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v)):
                    raise InputError(f"{where}: disturbance {i + 1} ({kind}) field '{key}' must be 3 finite "
                                     f"numbers, got {v!r}")
        out.append(dict(it))
    return tuple(out)


def scenario_events(items: Sequence[dict[str, Any]], m: mujoco.MjModel, h: Handles) -> list[Event]:
    """Turn validated disturbance tables into loop events."""
    events: list[Event] = []
    for it in items:
        if it["kind"] == "push":
            f = np.array(it["force"], dtype=float)
            body = h.upper

            def on(m_: mujoco.MjModel, d_: mujoco.MjData, f: np.ndarray = f, b: int = body) -> None:
                # xfrc_applied acts at the body's cg (xipos) in world coordinates.
                d_.xfrc_applied[b, :3] = f

            def off(m_: mujoco.MjModel, d_: mujoco.MjData, b: int = body) -> None:
                d_.xfrc_applied[b, :3] = 0.0

            k0 = round(it["t"] / CONTROL_DT)
            events.append(Event(k0, on, "push on"))
            events.append(Event(k0 + max(1, round(it["duration"] / CONTROL_DT)), off, "push off"))
    return events
