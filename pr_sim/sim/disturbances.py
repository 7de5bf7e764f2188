"""Scenario disturbances: timed events on the plant (``[[disturbances]]`` in a scenario file).

Kinds:

* ``push``: a force [N] on the upper body's centre of gravity, world frame,
  from ``t`` for ``duration`` seconds: ``{kind = "push", t = 6.0, duration = 0.2, force = [0, 40, 0]}``.
* ``sensor``: a sensor fault on one channel (``acc_x`` ... ``att_pitch``,
  ``wheel_speed_left``, ``wheel_speed_right``): ``fault`` = ``dropout``
  (reads 0), ``freeze`` (holds its value) or ``spike`` (adds ``magnitude``),
  from ``t`` for ``duration``: ``{kind = "sensor", channel = "acc_y", fault = "spike",
  t = 6.0, duration = 0.002, magnitude = 50.0}``.
* ``actuator``: an actuator fault on ``left``, ``right`` or ``roll``:
  ``fault`` = ``stuck`` (holds the torque it had), ``saturated`` (pinned at
  ``magnitude`` N m, sign included) or ``limited`` (its limit cut to
  ``magnitude`` N m), from ``t`` for ``duration``.

Each table is checked when the scenario loads; an unknown kind or field is
refused with a one-line error.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from pr_sim.errors import InputError
from pr_sim.sim.channels import FAULT_CHANNELS, FAULT_KINDS

if TYPE_CHECKING:  # the events need MuJoCo; validating a scenario does not
    import mujoco

    from pr_sim.sim.loop import Event, LoopContext
    from pr_sim.sim.model import Handles


KINDS: dict[str, dict[str, type]] = {
    "push": {"t": float, "duration": float, "force": list},
    "sensor": {"channel": str, "fault": str, "t": float, "duration": float, "magnitude": float},
    "actuator": {"actuator": str, "fault": str, "t": float, "duration": float, "magnitude": float},
}
OPTIONAL = {"magnitude"}
CHOICES: dict[tuple[str, str], tuple[str, ...]] = {
    ("sensor", "channel"): FAULT_CHANNELS,
    ("sensor", "fault"): FAULT_KINDS,
    ("actuator", "actuator"): ("left", "right", "roll"),
    ("actuator", "fault"): ("stuck", "saturated", "limited"),
}


def validate(items: Sequence[dict[str, Any]], where: str) -> tuple[dict[str, Any], ...]:
    """Check each disturbance table's kind, fields and values."""
    out = []
    for i, it in enumerate(items):
        kind = it.get("kind")
        if not isinstance(kind, str) or kind not in KINDS:
            raise InputError(f"{where}: disturbance {i + 1} has unknown kind {kind!r}; accepted: {', '.join(KINDS)}")
        fields = KINDS[kind]
        for key in it:
            if key != "kind" and key not in fields:
                raise InputError(f"{where}: disturbance {i + 1} ({kind}) has unknown field '{key}'; "
                                 f"accepted: {', '.join(fields)}")
        for key, typ in fields.items():
            if key not in it:
                if key in OPTIONAL:
                    continue
                raise InputError(f"{where}: disturbance {i + 1} ({kind}) needs field '{key}'")
            v = it[key]
            if typ is str:
                ok = CHOICES.get((kind, key), ())
                if not isinstance(v, str) or v not in ok:
                    raise InputError(f"{where}: disturbance {i + 1} ({kind}) field '{key}' must be one of "
                                     f"{', '.join(ok)}, got {v!r}")
            elif key == "magnitude":
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise InputError(f"{where}: disturbance {i + 1} ({kind}) field 'magnitude' must be a finite "
                                     f"number, got {v!r}")
            elif typ is float:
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
    import numpy as np

    from pr_sim.sim.loop import CONTROL_DT, Event
    from pr_sim.sim.sensors import SensorFault

    events: list[Event] = []
    for it in items:
        if it["kind"] == "push":
            f = np.array(it["force"], dtype=float)
            body = h.upper

            def on(m_: mujoco.MjModel, d_: mujoco.MjData, ctx: object, f: np.ndarray = f, b: int = body) -> None:
                # xfrc_applied acts at the body's cg (xipos) in world coordinates.
                d_.xfrc_applied[b, :3] = f

            def off(m_: mujoco.MjModel, d_: mujoco.MjData, ctx: object, b: int = body) -> None:
                d_.xfrc_applied[b, :3] = 0.0

            k0 = round(it["t"] / CONTROL_DT)
            events.append(Event(k0, on, "push on"))
            events.append(Event(k0 + max(1, round(it["duration"] / CONTROL_DT)), off, "push off"))
        elif it["kind"] == "sensor":
            fault = SensorFault(it["channel"], it["fault"], it["t"], it["duration"], float(it.get("magnitude", 0.0)))

            def add(m_: mujoco.MjModel, d_: mujoco.MjData, ctx: LoopContext, f: SensorFault = fault) -> None:
                ctx.sensors.add_fault(f)

            events.append(Event(0, add, f"sensor {fault.kind} on {fault.channel}"))
        else:
            events += _actuator_events(it)
    return events


def _actuator_events(it: dict[str, Any]) -> list[Event]:
    from pr_sim.sim.loop import CONTROL_DT, ActuatorFault, Event

    idx = ("left", "right", "roll").index(it["actuator"])
    kind = it["fault"]
    mag = float(it.get("magnitude", 0.0))
    box: list[ActuatorFault] = []

    def on(m_: mujoco.MjModel, d_: mujoco.MjData, ctx: LoopContext) -> None:
        value = ctx.applied_torque(d_, idx) if kind == "stuck" else (abs(mag) if kind == "limited" else mag)
        f = ActuatorFault(idx, kind, value)
        box.append(f)
        ctx.actuator_faults.append(f)

    def off(m_: mujoco.MjModel, d_: mujoco.MjData, ctx: LoopContext) -> None:
        for f in box:
            if f in ctx.actuator_faults:
                ctx.actuator_faults.remove(f)

    k0 = round(it["t"] / CONTROL_DT)
    return [Event(k0, on, f"actuator {kind} on"),
            Event(k0 + max(1, round(it["duration"] / CONTROL_DT)), off, f"actuator {kind} off")]
