"""Whether Fig. 4's blocks can run compiled, decided without importing numba.

:func:`precheck` looks only at the controller's structure and its blocks'
classes, so a run the compiled path cannot take (a user's controller, a
block changed since its twin was checked) never pays numba's import and
memory (about 0.5 s and 80 MB: a 3600 s run with a user C_roll stays within
its memory bound). :mod:`pr_sim.sim.compiled.twins` then makes the full
check; it holds its registry to :data:`TWINNED` when imported.

Each twin was checked bit for bit against its block's code as it was then
(tests/test_compiled_twins.py); :data:`FINGERPRINTS` records that code's
fingerprint (:mod:`pr_sim.sim.compiled.fingerprint`). A block whose methods
have changed since runs the Python path, saying so, until its twin is
checked again and the fingerprint recorded anew (the twin test fails until
then, and tells which).
"""
from __future__ import annotations

from typing import Any

from pr_sim.controllers.attitude import vertical_in_body
from pr_sim.controllers.fig4 import Fig4Controller
from pr_sim.controllers.follower import FollowerBlock
from pr_sim.controllers.mixer import Mixer
from pr_sim.controllers.reference import ReferenceGenerator
from pr_sim.controllers.roll_angle import RollAngleController
from pr_sim.controllers.roll_lateral_accel import LateralAccelRollController
from pr_sim.controllers.roll_none import NoRollTorque
from pr_sim.controllers.roll_preview import PreviewRollController
from pr_sim.controllers.load_estimator import LoadEstimator
from pr_sim.controllers.roll_adaptive import AdaptiveLateralAccelController
from pr_sim.controllers.roll_balance import BalanceObserver, TorqueObserver
from pr_sim.controllers.roll_robust import RobustLateralAccelController
from pr_sim.controllers.roll_trim import BalanceTrim, _Means
from pr_sim.controllers.wheel_load import WheelLoadEstimator
from pr_sim.controllers.wip import WipController
from pr_sim.controllers.wip_coriolis import CoriolisWipController, TurnPlan, _CompensatedPlan
from pr_sim.controllers.speed_plan import SpeedPlan
from pr_sim.controllers.wip_feedforward import PitchPlan, anticausal
from pr_sim.controllers.wip_robust import ScheduledWipController, blend
from pr_sim.controllers.yaw_grip import GripMixer, GripYawController
from pr_sim.controllers.yaw_heading import HeadingHoldController
from pr_sim.controllers.yaw_rate import YawRateController
from pr_sim.sim.compiled.fingerprint import fingerprint

TWINNED: dict[type, str] = {ReferenceGenerator: "R", WipController: "wip", YawRateController: "yaw", Mixer: "mixer",
                            LateralAccelRollController: "roll", RollAngleController: "roll", NoRollTorque: "roll",
                            PreviewRollController: "roll", FollowerBlock: "follower", RobustLateralAccelController: "roll",
                            AdaptiveLateralAccelController: "roll", ScheduledWipController: "wip",
                            HeadingHoldController: "yaw", GripYawController: "yaw", GripMixer: "mixer",
                            CoriolisWipController: "wip"}
"""The block classes with a compiled twin, and their slot in Fig. 4."""

SLOTS = ("R", "wip", "yaw", "mixer", "roll", "follower")

HELPERS: dict[type, tuple[Any, ...]] = {WipController: (PitchPlan, anticausal), FollowerBlock: (SpeedPlan,),
                                         RobustLateralAccelController: (WheelLoadEstimator, BalanceObserver,
                                                                        TorqueObserver, RollAngleController,
                                                                        vertical_in_body),
                                         YawRateController: (vertical_in_body,),
                                         HeadingHoldController: (vertical_in_body,),
                                         GripYawController: (vertical_in_body,),
                                         AdaptiveLateralAccelController: (LoadEstimator, RollAngleController,
                                                                          BalanceTrim, _Means),
                                         ScheduledWipController: (PitchPlan, anticausal, blend),
                                         CoriolisWipController: (PitchPlan, anticausal, TurnPlan, _CompensatedPlan)}
"""Classes whose methods a block's twin also copies (in its fingerprint)."""

FINGERPRINTS: dict[type, str] = {
    Fig4Controller: "1335fca4ffb01a3b",
    ReferenceGenerator: "f66195e28b2f544b",
    WipController: "8ccb8cabcb69b9d0",
    YawRateController: "853b96e8c2040dab",
    Mixer: "7179accb2e11415a",
    LateralAccelRollController: "1dc9429084bc7129",
    RollAngleController: "5a6e564c9a1cc72e",
    NoRollTorque: "19025afc3fb264c3",
    PreviewRollController: "4a32aa94a32df20a",
    FollowerBlock: "d941a7b51e0e7f4f",
    RobustLateralAccelController: "c413efa185327c24",
    AdaptiveLateralAccelController: "144190ff841514ec",
    ScheduledWipController: "4480dccdc912899f",
    HeadingHoldController: "f69faedec618d8bb",
    GripYawController: "e24796f8dcc0dc99",
    GripMixer: "88c30aaf8638effb",
    CoriolisWipController: "3927a58343178599",
}
"""The fingerprint of each block's code (its MRO's methods, :data:`HELPERS`' too) when its twin was last checked
bit for bit; Fig4Controller's: the diagram's order of calls, which the kernel copies."""


def unsupported_config(b: Any) -> str:
    """Why a block whose class has a twin is configured beyond it ('' if it is not)."""
    if type(b) is RobustLateralAccelController and b.params.core != "balance":
        return f"lateral-accel-robust's core {b.params.core!r} has no compiled twin (core 'balance' has)"
    if type(b) is AdaptiveLateralAccelController and len(b.adaptive.lock_in.freqs) != 2:
        return "lateral-accel-adaptive with other than two dither tones has no compiled twin"
    return ""


def unsupported_diagram(c: Fig4Controller) -> str:
    """Why the diagram's wiring is beyond the kernel ('' if it is not): the scheduled C_WIP reads the adaptive
    C_roll's load estimate; the grip block's yaw torques go through its own Q."""
    if type(c.wip) is ScheduledWipController and (c.wip.source is not c.roll
                                                  or type(c.roll) is not AdaptiveLateralAccelController):
        return "the scheduled C_WIP reads a load estimate the kernel does not have (only the adaptive C_roll's)"
    if (type(c.yaw) is GripYawController) != (type(c.mixer) is GripMixer):
        return "the kernel runs GripYawController only with its own Q, GripMixer (and GripMixer only with it)"
    return ""


def current_fingerprint(cls: type) -> str:
    return fingerprint(cls, *HELPERS.get(cls, ()))


def stale(cls: type) -> str:
    """Why the twin of ``cls`` may not match it any more ('' if its code is the one the twin was checked against)."""
    want = FINGERPRINTS.get(cls)
    if want is None:
        return ""
    now = current_fingerprint(cls)
    if now == want:
        return ""
    return (f"{cls.__name__}'s code changed since its compiled twin was checked (fingerprint {now}, twin {want}; "
            "tests/test_compiled_twins.py)")


def precheck(c: Any) -> str:
    """Why the compiled path cannot run controller ``c`` ('' if its structure allows it)."""
    if type(c) is not Fig4Controller:
        return f"controller {type(c).__name__} has no compiled twin"
    why = stale(Fig4Controller) or unsupported_diagram(c)
    if why:
        return why
    blocks = (c.reference, c.wip, c.yaw, c.mixer, c.roll) + ((c.follower,) if c.follower is not None else ())
    for b, slot in zip(blocks, SLOTS):
        own = TWINNED.get(type(b))
        inner = getattr(b, "inner", None)
        opted_in = slot == "roll" and callable(getattr(inner, "fast_kernel", None))
        if own is None and not opted_in:
            return f"{slot} block {type(b).__name__} has no compiled twin"
        if own is not None and own != slot:
            return f"{type(b).__name__} is not a {slot} block"
        why = (stale(type(b)) or unsupported_config(b)) if own is not None else ""
        if why:
            return why
    return ""
