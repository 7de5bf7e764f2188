"""Baggage as a body of the plant: ``[[payload]]`` load and unload events.

Each table of a scenario's ``[[payload]]`` array is one event::

    [[payload]]
    t = 6.0            # when [s]
    action = "load"    # load | unload
    mass = 10.0        # [kg], > 0
    height = 0.6       # its cg above the roll axis [m] (load; unload: which item, default the newest)
    offset_y = 0.0     # its cg's lateral offset from the body's centre line [m]
    size = [0.35, 0.25, 0.25]   # box edges x, y, z [m] for its inertia (load only)

A load adds a box of uniform density, rigidly held by the carrier (the
upper body); an unload removes ``mass`` kg from the loaded items, newest
first (or from the item at the given height and offset). The upper body's
mass, cg and inertia are recomputed from the nominal body and the items
loaded at that instant, then ``mj_setConst``. The cg must lie in the
carrier: ``height`` in [:data:`CARRIER_HEIGHT`] and ``|offset_y|`` at most
:data:`CARRIER_HALF_WIDTH`.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pr_sim.sim.lazy import numpy as np  # numpy on first use: checking a scenario needs none

from pr_sim.errors import InputError, closest

CARRIER_HEIGHT = (0.06, 1.0)
"""Range of a load's cg height above the roll axis that lies in the carrier (column to above the basket) [m]."""
CARRIER_HALF_WIDTH = 0.16
"""Half width of the carrier (the basket is 0.32 m wide) [m]."""
DEFAULT_SIZE = (0.35, 0.25, 0.25)
"""Edges of the default baggage box, x (forward), y (lateral), z [m]."""
KEYS = ("t", "action", "mass", "height", "offset_y", "size")
ACTIONS = ("load", "unload")


@dataclass(frozen=True)
class PayloadEvent:
    """One checked ``[[payload]]`` entry (SI units)."""

    t: float
    action: str
    mass: float
    height: float | None = None
    offset_y: float | None = None
    size: tuple[float, float, float] = DEFAULT_SIZE


def _number(d: Mapping[str, Any], key: str, where: str) -> float | None:
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: '{key}' must be a finite number, got {v!r}")
    return float(v)


def _one(d: Mapping[str, Any], where: str) -> PayloadEvent:
    unknown = [k for k in d if k not in KEYS]
    if unknown:
        raise InputError(f"{where}: unknown key '{unknown[0]}'{closest(unknown[0], KEYS)}; accepted: {', '.join(KEYS)}")
    action = d.get("action", "load")
    if action not in ACTIONS:
        raise InputError(f"{where}: action must be load or unload, got {action!r}")
    t, mass = _number(d, "t", where), _number(d, "mass", where)
    if t is None or t < 0:
        raise InputError(f"{where}: needs a time t >= 0 [s]")
    if mass is None or mass <= 0:
        raise InputError(f"{where}: mass must be > 0 [kg], got {d.get('mass')!r}")
    height, off = _number(d, "height", where), _number(d, "offset_y", where)
    if action == "load":
        height = 0.55 if height is None else height
        off = 0.0 if off is None else off
    if height is not None and not CARRIER_HEIGHT[0] <= height <= CARRIER_HEIGHT[1]:
        raise InputError(f"{where}: cg outside the carrier: height {height} m not in "
                         f"[{CARRIER_HEIGHT[0]}, {CARRIER_HEIGHT[1]}] m above the roll axis")
    if off is not None and abs(off) > CARRIER_HALF_WIDTH:
        raise InputError(f"{where}: cg outside the carrier: |offset_y| {abs(off)} m > {CARRIER_HALF_WIDTH} m")
    size = d.get("size", DEFAULT_SIZE)
    if (not isinstance(size, Sequence) or isinstance(size, str) or len(size) != 3 or
            not all(isinstance(s, (int, float)) and not isinstance(s, bool) and 0 <= s <= 1.0 for s in size)):
        raise InputError(f"{where}: size must be three box edges in [0, 1] m, got {size!r}")
    return PayloadEvent(t, action, mass, height, off, (float(size[0]), float(size[1]), float(size[2])))


def validate(tables: Sequence[Mapping[str, Any]], where: str) -> tuple[PayloadEvent, ...]:
    """Check the ``[[payload]]`` tables: fields, the carrier, and that no unload takes more than is loaded."""
    if isinstance(tables, (str, bytes)) or not isinstance(tables, Sequence) or \
            not all(isinstance(t, Mapping) for t in tables):
        raise InputError(f"{where}: 'payload' must be an array of tables ([[payload]])")
    events = tuple(_one(d, f"{where}: payload {i + 1}") for i, d in enumerate(tables))
    order = sorted(range(len(events)), key=lambda i: events[i].t)  # stable: same-time events in file order
    items: list[list[float]] = []
    for i in order:
        try:
            _apply_to_items(items, events[i])
        except ValueError as exc:
            raise InputError(f"{where}: payload {i + 1}: {exc}") from None
    return tuple(events[i] for i in order)


def check_duration(events: Sequence[PayloadEvent], duration: float, where: str = "scenario") -> None:
    """Refuse an event after the end of the run."""
    for i, e in enumerate(events):
        if e.t > duration + 1e-12:
            raise InputError(f"{where}: payload event at t = {e.t} s is past the end of the run ({duration} s)")


def _apply_to_items(items: list[list[float]], e: PayloadEvent) -> None:
    """Update the loaded items [mass, height, offset_y, sx, sy, sz] with one event; ValueError if impossible."""
    if e.action == "load":
        items.append([e.mass, float(e.height), float(e.offset_y), *e.size])
        return
    loaded = sum(it[0] for it in items)
    pick = [it for it in items if (e.height is None or abs(it[1] - e.height) < 1e-9) and
            (e.offset_y is None or abs(it[2] - e.offset_y) < 1e-9)]
    avail = sum(it[0] for it in pick)
    if e.mass > avail + 1e-9:
        raise ValueError(f"unloads {e.mass} kg but only {avail if pick else loaded} kg "
                         f"{'is' if e.height is None and e.offset_y is None else 'matches'} loaded")
    left = e.mass
    for it in reversed(pick):
        take = min(it[0], left)
        it[0] -= take
        left -= take
        if left <= 1e-12:
            break
    items[:] = [it for it in items if it[0] > 1e-9]


def _box_inertia(mass: float, size: Sequence[float]) -> np.ndarray:
    x, y, z = size
    return mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])


def body_with_items(base: tuple[float, np.ndarray, np.ndarray], items: Sequence[Sequence[float]]
                    ) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, cg and diagonal inertia (about the cg, body axes) of the nominal body plus the items."""
    M0, c0, I0 = base
    masses = [M0] + [it[0] for it in items]
    cgs = [np.asarray(c0, float)] + [np.array([0.0, it[2], it[1]]) for it in items]
    inert = [np.asarray(I0, float)] + [_box_inertia(it[0], it[3:6]) for it in items]
    M = float(sum(masses))
    c = sum(m * p for m, p in zip(masses, cgs)) / M
    I = np.zeros(3)
    for m, p, i in zip(masses, cgs, inert):
        r = p - c
        I += i + m * np.array([r[1] ** 2 + r[2] ** 2, r[0] ** 2 + r[2] ** 2, r[0] ** 2 + r[1] ** 2])
    return M, c, I


class Payload:
    """The loaded items of one run; ``apply(model, event)`` edits the carrier body (call mj_setConst after)."""

    def __init__(self, model: Any, body: int) -> None:
        self.body = body
        self.base = (float(model.body_mass[body]), model.body_ipos[body].copy(), model.body_inertia[body].copy())
        self.items: list[list[float]] = []

    def apply(self, model: Any, e: PayloadEvent) -> None:
        """Load or unload; the lateral offset's product of inertia is neglected (diagonal body inertia)."""
        _apply_to_items(self.items, e)
        M, c, I = body_with_items(self.base, self.items)
        model.body_mass[self.body] = M
        model.body_ipos[self.body] = c
        model.body_inertia[self.body] = I

    @property
    def mass(self) -> float:
        """Baggage mass loaded now [kg]."""
        return float(sum(it[0] for it in self.items))
