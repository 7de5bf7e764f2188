"""Whether Fig. 4's blocks can run compiled, decided without importing numba.

:func:`precheck` looks only at the controller's structure and its blocks'
classes, so a run the compiled path cannot take (a user's controller, the
adaptive or robust C_roll) never pays numba's import and
memory (about 0.5 s and 80 MB: a 3600 s run with a user C_roll stays within
its memory bound). :mod:`pr_sim.sim.compiled.twins` then makes the full
check; it holds its registry to :data:`TWINNED` when imported.
"""
from __future__ import annotations

from typing import Any

from pr_sim.controllers.fig4 import Fig4Controller
from pr_sim.controllers.follower import FollowerBlock
from pr_sim.controllers.mixer import Mixer
from pr_sim.controllers.reference import ReferenceGenerator
from pr_sim.controllers.roll_angle import RollAngleController
from pr_sim.controllers.roll_lateral_accel import LateralAccelRollController
from pr_sim.controllers.roll_none import NoRollTorque
from pr_sim.controllers.roll_preview import PreviewRollController
from pr_sim.controllers.wip import WipController
from pr_sim.controllers.yaw_rate import YawRateController

TWINNED: dict[type, str] = {ReferenceGenerator: "R", WipController: "wip", YawRateController: "yaw", Mixer: "mixer",
                            LateralAccelRollController: "roll", RollAngleController: "roll", NoRollTorque: "roll",
                            PreviewRollController: "roll", FollowerBlock: "follower"}
"""The block classes with a compiled twin, and their slot in Fig. 4."""

SLOTS = ("R", "wip", "yaw", "mixer", "roll", "follower")


def precheck(c: Any) -> str:
    """Why the compiled path cannot run controller ``c`` ('' if its structure allows it)."""
    if type(c) is not Fig4Controller:
        return f"controller {type(c).__name__} has no compiled twin"
    blocks = (c.reference, c.wip, c.yaw, c.mixer, c.roll) + ((c.follower,) if c.follower is not None else ())
    for b, slot in zip(blocks, SLOTS):
        own = TWINNED.get(type(b))
        inner = getattr(b, "inner", None)
        opted_in = slot == "roll" and callable(getattr(inner, "fast_kernel", None))
        if own is None and not opted_in:
            return f"{slot} block {type(b).__name__} has no compiled twin"
        if own is not None and own != slot:
            return f"{type(b).__name__} is not a {slot} block"
    return ""
