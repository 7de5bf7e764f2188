"""Loop events of the baggage: the ``[[payload]]`` events and the payload_mass/height/time shorthand."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

import mujoco
import numpy as np

from pr_sim.errors import InputError
from pr_sim.sim import plant
from pr_sim.sim.loop import CONTROL_DT, Event
from pr_sim.sim.model import Handles
from pr_sim.sim.payload import Payload, PayloadEvent, validate


def shorthand(p: Mapping[str, Any]) -> tuple[PayloadEvent, ...]:
    """payload_mass > 0: one load of a point mass (size 0, as before the ``[[payload]]`` tables) at payload_time."""
    if p["payload_mass"] <= 0:
        return ()
    return (PayloadEvent(float(p["payload_time"]), "load", float(p["payload_mass"]), float(p["payload_height"]),
                         0.0, (0.0, 0.0, 0.0)),)


def set_const_keeping_state(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """``mj_setConst`` after a mass edit, keeping the running state.

    mj_setConst computes its constants at qpos0 *in d*: it leaves d.qpos = qpos0 (the robot teleported to
    the origin, upright, mid-run). The full physics state is saved before and restored after.
    """
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    buf = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, buf, spec)
    warm = d.qacc_warmstart.copy()
    mujoco.mj_setConst(m, d)
    mujoco.mj_setState(m, d, buf, spec)
    d.qacc_warmstart[:] = warm
    mujoco.mj_forward(m, d)


def payload_events(events: Sequence[PayloadEvent], p: Mapping[str, Any], m: mujoco.MjModel, h: Handles) -> list[Event]:
    """Loop events that load and unload the carrier (the upper body); refuses an event past the run's end."""
    evs = tuple(shorthand(p)) + tuple(events)
    if not evs:
        return []
    if shorthand(p) and events:  # the shorthand's load counts when checking what an unload may take
        evs = validate([asdict(e) for e in evs], "scenario")
    if p["payload_mass"] > 0 and p["payload_time"] > p["duration"]:
        raise InputError(f"payload_time {p['payload_time']} s is past the end of the run ({p['duration']} s)")
    # The scenario's own events past its own end were refused by its loader; a shorter duration given at run
    # time (--set duration, PR_SIM_MAX_DURATION) ends the run before the later events, which are not applied.
    evs = tuple(e for e in evs if e.t <= float(p["duration"]) + 1e-12)
    state = Payload(m, h.upper)
    out: list[Event] = []
    for e in evs:
        def apply(m_: mujoco.MjModel, d_: mujoco.MjData, ctx: object, e: PayloadEvent = e) -> None:
            state.apply(m_, e)
            set_const_keeping_state(m_, d_)
            plant.finish_model(m_, h, p)  # the tyres keep their N/m with the new inverse masses
        out.append(Event(round(e.t / CONTROL_DT), apply, f"payload {e.action} {e.mass:g} kg"))
    return out
