"""The built-in blocks, registered by name in :mod:`pr_sim.controllers.registry`.

Each factory reads its own settings from the run's resolved parameters
(``ctx.params``; ``nan`` means "the designed default") and the robot's data
sheet (``ctx.robot``).
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from pr_sim.controllers.fig4 import Fig4Controller
from pr_sim.controllers.follower import FollowerBlock, FollowerParams, kerb_params, planned_params
from pr_sim.controllers.registry import register
from pr_sim.controllers.roll_adaptive import AdaptiveLateralAccelController
from pr_sim.controllers.roll_angle import RollAngleController, RollAngleParams
from pr_sim.controllers.roll_lateral_accel import LateralAccelParams, LateralAccelRollController
from pr_sim.controllers.roll_none import NoRollTorque
from pr_sim.controllers.roll_preview import PreviewParams, PreviewRollController
from pr_sim.controllers.wip import WipController, WipParams
from pr_sim.controllers.wip_feedforward import WipFeedforward
from pr_sim.controllers.wip_robust import ScheduledWipController, wip_params
from pr_sim.controllers.yaw_grip import GripMixer, GripYawController
from pr_sim.controllers.yaw_heading import HeadingHoldController
from pr_sim.controllers.yaw_rate import YawParams, YawRateController
from pr_sim.errors import InputError
from pr_sim.interface import BuildContext


def _set(value: float) -> float | None:
    """A parameter's value, or None where it is nan (take the block's own default)."""
    return None if math.isnan(value) else value


def lateral_accel_params(p: Any, k: float | None = None) -> LateralAccelParams:
    """:class:`LateralAccelParams` from the run's parameters (``k`` overrides the parameter ``k``)."""
    kw: dict[str, Any] = dict(J=p["J_nominal"], zeta_ob=p["zeta_ob"],
                              omega_a=p["omega_a"], omega_b=p["omega_b"], zeta_b=p["zeta_b"],
                              k=_set(p["k"]) if k is None else k, torque_limit=_set(p["roll_torque_limit"]))
    for key in ("Kp", "Kd", "zeta_r", "omega_ob"):
        if _set(p[key]) is not None:
            kw[key] = p[key]
    if _set(p["omega_r"]) is not None:
        kw["omega_r"] = p["omega_r"] if p["omega_r"] > 0 else None
    if _set(p["lift_guard_rate"]) is not None:
        kw["lift_guard_rate"] = p["lift_guard_rate"] if p["lift_guard_rate"] > 0 else None
    return LateralAccelParams(**kw)


def lateral_accel(ctx: BuildContext) -> LateralAccelRollController:
    """The paper's C_roll (Fig. 6): lateral-acceleration feedback with k = the IMU's height (preview: opt-in)."""
    if ctx.params.get("preview", False):
        return lateral_accel_preview(ctx)
    return LateralAccelRollController(lateral_accel_params(ctx.params))


def lateral_accel_robust(ctx: BuildContext) -> Any:
    """Issue 14: balance angle observed from a_d, held by a roll-angle loop with an outside-torque observer; holds through contact loss, leaves the roll stop (controllers/roll_robust.py)."""
    from pr_sim.controllers.roll_robust import RobustLateralAccelController, RobustParams

    base = replace(lateral_accel_params(ctx.params), lift_guard_rate=None)
    return RobustLateralAccelController(RobustParams(base=base))


def lateral_accel_preview(ctx: BuildContext) -> PreviewRollController:
    """The paper's C_roll with a ZMP (cart-table) preview feed-forward from the references to come."""
    p = ctx.params
    return PreviewRollController(lateral_accel_params(p), PreviewParams(horizon=p.get("preview_horizon", 1.0)))


def lateral_accel_adaptive(ctx: BuildContext) -> AdaptiveLateralAccelController:
    """The paper's C_roll with Kp, Kd and J_nominal scaled by an online estimate of the upper body's J (baggage)."""
    return AdaptiveLateralAccelController(lateral_accel_params(ctx.params))


def lateral_accel_uncompensated(ctx: BuildContext) -> LateralAccelRollController:
    """The paper's C_roll with k = 0: no unstable-zero compensation (Fig. 7, red; unstable)."""
    return LateralAccelRollController(lateral_accel_params(ctx.params, k=0.0))


def roll_angle(ctx: BuildContext) -> RollAngleController:
    """The conventional roll-angle loop (PID on the IMU's roll, reference eq. 2): the baseline."""
    p = ctx.params
    return RollAngleController(RollAngleParams(omega_c=p["roll_angle_omega_c"],
                                               torque_limit=_set(p["roll_torque_limit"])))


def no_roll_torque(ctx: BuildContext) -> NoRollTorque:
    """No roll torque (with roll_lock = true: the robot without posture actuator)."""
    return NoRollTorque()


def fig4(ctx: BuildContext) -> Fig4Controller:
    """Fig. 4: R, C_WIP and C_omega (LQR on the nominal model), Q, and the scenario's roll_controller."""
    g, r = ctx.wheel_gains(), ctx.robot
    ff = WipFeedforward(*g.feedforward) if g.feedforward and ctx.params.get("wip_feedforward", False) else None
    nominal = WipParams(g.k_pitch, g.k_wheel_rate, g.k_pitch_rate, g.k_int, r.wheel_radius, r.dt, feedforward=ff)
    roll = ctx.build("roll_controller")
    design = ctx.params.get("wip_design", "nominal")
    if ctx.params.get("wip_coriolis", False):
        wip = _coriolis_wip(ctx, wip_params(nominal, design), design)
    elif design == "scheduled":
        wip = ScheduledWipController(nominal, roll)
    else:
        wip = WipController(wip_params(nominal, design))
    yp = YawParams(g.k_yaw_rate * ctx.params.get("yaw_rate_gain", 1.0), g.k_yaw_int, r.wheel_radius, r.tread, r.dt)
    choice = ctx.params.get("yaw_controller", "rate")
    follower = ctx.build("follower") if ctx.params.get("follower", "none") != "none" else None
    if choice == "grip":  # yaw damping through the wheel that grips: its own Q (controllers/yaw_grip.py)
        grip = GripYawController(yp)
        return Fig4Controller(wip, grip, roll, mixer=GripMixer(), follower=follower)  # type: ignore[arg-type]
    yaw = HeadingHoldController(yp) if choice == "heading" else YawRateController(yp)
    return Fig4Controller(wip, yaw, roll, follower=follower)


def _coriolis_wip(ctx: BuildContext, p: WipParams, design: str) -> WipController:
    """C_WIP with the turn compensation (``wip_coriolis``, controllers/wip_coriolis.py); nominal or envelope gains."""
    from pr_sim.controllers.wip_coriolis import CoriolisParams, CoriolisWipController

    if design == "scheduled":
        raise InputError("wip_coriolis = true needs wip_design = nominal or envelope (not scheduled)")
    g, r = ctx.wheel_gains(), ctx.robot
    ff = WipFeedforward(*g.feedforward)
    c = CoriolisParams(r.upper_mass, r.cg_height, r.roll_inertia, (ff.m11 + ff.m12) / ff.lean_per_alpha, r.g)
    return CoriolisWipController(p, ff, c)


def leg_tracker(ctx: BuildContext) -> FollowerBlock:
    """Follow a person: legs found in the laser scan, a Kalman track, driving on the person's footprints."""
    return FollowerBlock(FollowerParams(distance=ctx.params.get("follow_distance", 1.0)))


def _guarded(p: FollowerParams, ctx: BuildContext) -> FollowerParams:
    """``p`` with the scenario's ``follow_guard_decel`` if it sets one (> 0; the distance guard, docs/follow.md)."""
    a = float(ctx.params.get("follow_guard_decel", 0.0))
    return replace(p, guard_decel=a) if a > 0.0 else p


def leg_tracker_plan(ctx: BuildContext) -> FollowerBlock:
    """leg-tracker with its speed plan for C_WIP's feed-forward (controllers/speed_plan.py); needs wip_feedforward."""
    if not ctx.params.get("wip_feedforward", False):
        raise InputError("follower 'leg-tracker-plan' needs wip_feedforward = true (its speed plan is previewed for "
                         "C_WIP's feed-forward; without it the robot lags the plan)")
    return FollowerBlock(_guarded(planned_params(ctx.params.get("follow_distance", 1.0)), ctx))


def leg_tracker_kerb(ctx: BuildContext) -> FollowerBlock:
    """leg-tracker-plan that slows for kerb edges seen by the downward range finder (controllers/kerb.py; experimental,
    docs/follow.md); needs wip_feedforward and ground_ranger."""
    if not (ctx.params.get("wip_feedforward", False) and ctx.params.get("ground_ranger", False)):
        raise InputError("follower 'leg-tracker-kerb' needs wip_feedforward = true and ground_ranger = true")
    return FollowerBlock(_guarded(kerb_params(ctx.params.get("follow_distance", 1.0)), ctx))


register("lateral-accel", lateral_accel)
register("lateral-accel-preview", lateral_accel_preview)
register("lateral-accel-adaptive", lateral_accel_adaptive)
register("lateral-accel-robust", lateral_accel_robust)
register("lateral-accel-uncompensated", lateral_accel_uncompensated)
register("roll-angle", roll_angle)
register("none", no_roll_torque)
register("fig4", fig4, slot="controller")
register("leg-tracker", leg_tracker, slot="follower")
register("leg-tracker-plan", leg_tracker_plan, slot="follower")
register("leg-tracker-kerb", leg_tracker_kerb, slot="follower")
