"""Assemble a runnable simulation from resolved scenario parameters.

The controller's data sheet (:class:`RobotInfo`) is derived from the
*nominal* model; mismatches a scenario asks for (a worn tyre, a payload)
change only the simulated plant, as on a real robot.
"""
from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from pr_sim.sim.actuators import ActuatorLimits
from pr_sim.errors import InputError
from pr_sim.interface import Controller, RobotInfo, RollController
from pr_sim.sim.loop import CONTROL_DT, Event, LoopConfig, RunResult, simulate
from pr_sim.sim.model import DEFAULT_SCENE, Handles, ModelFacts, compile_spec, load_spec, model_facts, robot_info
from pr_sim.experiment.params import ROLL_CONTROLLERS
from pr_sim.sim.sensors import ChannelParams, EncoderParams, SensorParams
from pr_sim.sim import plant
from pr_sim.design.lqr import WheelGains, design_wheel_gains



@dataclass
class Simulation:
    """Everything one run needs, built but not yet run."""

    params: dict[str, Any]
    model: mujoco.MjModel
    data: mujoco.MjData
    handles: Handles
    robot: RobotInfo
    facts: ModelFacts
    """Facts of the nominal model."""
    controller: Controller
    refs: np.ndarray
    config: LoopConfig
    sensors: SensorParams
    limits: ActuatorLimits
    events: list[Event]

    def run(self) -> RunResult:
        return simulate(self.model, self.data, self.controller, self.robot, self.refs, self.config,
                        self.sensors, self.limits, self.events, self.handles)


def raised_cosine(t: np.ndarray, t0: float, t1: float, v0: float, v1: float) -> np.ndarray:
    """v0 before t0, v1 after t1, a raised-cosine (C1-smooth) ramp between."""
    if t1 <= t0:
        return np.where(t < t0, v0, v1)
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return v0 + (v1 - v0) * 0.5 * (1.0 - np.cos(np.pi * s))


def references(p: dict[str, Any], n: int, dt: float = CONTROL_DT) -> np.ndarray:
    """(n, 2) v_ref, omega_ref profiles."""
    t = np.arange(n) * dt
    v = raised_cosine(t, p["v_ramp_start"], p["v_ramp_end"], p["initial_speed"], p["v_ref"])
    w = raised_cosine(t, p["omega_ramp_start"], p["omega_ramp_end"], 0.0, p["omega_ref"])
    return np.stack([v, w], axis=1)


def sensor_params(p: dict[str, Any]) -> SensorParams:
    base = SensorParams()
    if not p["noise"]:
        clean = ChannelParams()
        return SensorParams(accel=clean, gyro=clean, attitude=clean,
                            wheel_encoder=EncoderParams(counts_per_rev=2**40),
                            roll_encoder=EncoderParams(counts_per_rev=2**40))
    d = p["imu_delay_steps"]
    return replace(
        base,
        accel=replace(base.accel, noise=p["accel_noise"], bias_sigma=p["accel_bias_sigma"], delay_steps=d,
                      bandwidth=p["imu_bandwidth"]),
        gyro=replace(base.gyro, noise=p["gyro_noise"], bias_sigma=p["gyro_bias_sigma"], delay_steps=d,
                     bandwidth=p["imu_bandwidth"]),
        attitude=replace(base.attitude, noise=p["attitude_noise"], update_steps=p["attitude_update_steps"],
                         delay_steps=d),
        wheel_encoder=replace(base.wheel_encoder, counts_per_rev=p["encoder_counts"]),
    )


def _load_user_class(ref: str, what: str) -> Any:
    """Instantiate CLASS from 'FILE.py:CLASS' (the user's own file, no edit of pr_sim needed)."""
    path, _, cls = ref.rpartition(":")
    file = Path(path)
    if not file.is_file():
        raise InputError(f"{what} file not found: {file}")
    spec = importlib.util.spec_from_file_location(f"user_{file.stem}", file)
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
    except Exception as exc:
        raise InputError(f"{what} file {file} failed to import: {type(exc).__name__}: {exc}") from None
    if not hasattr(mod, cls):
        raise InputError(f"{what} file {file} has no class '{cls}'")
    try:
        return getattr(mod, cls)()
    except Exception as exc:
        raise InputError(f"{what} class {cls} failed to construct: {type(exc).__name__}: {exc}") from None


def _nan_none(x: float) -> float | None:
    return None if math.isnan(x) else x


def make_roll_controller(p: dict[str, Any]) -> RollController:
    """C_roll by name (``roll_controller``) or from a user's file."""
    name = p["roll_controller"]
    if name in ("lateral-accel", "lateral-accel-uncompensated"):
        from pr_sim.controllers.roll_lateral_accel import LateralAccelParams, LateralAccelRollController

        kw: dict[str, Any] = dict(J=p["J_nominal"], omega_ob=p["omega_ob"], zeta_ob=p["zeta_ob"],
                                  omega_a=p["omega_a"], omega_b=p["omega_b"], zeta_b=p["zeta_b"],
                                  k=0.0 if name.endswith("uncompensated") else _nan_none(p["k"]),
                                  torque_limit=_nan_none(p["roll_torque_limit"]))
        for g in ("Kp", "Kd"):
            if not math.isnan(p[g]):
                kw[g] = p[g]
        if not math.isnan(p["omega_r"]):
            kw["omega_r"] = p["omega_r"] if p["omega_r"] > 0 else None
        if not math.isnan(p["zeta_r"]):
            kw["zeta_r"] = p["zeta_r"]
        if not math.isnan(p["lift_guard_rate"]):
            kw["lift_guard_rate"] = p["lift_guard_rate"] if p["lift_guard_rate"] > 0 else None
        return LateralAccelRollController(LateralAccelParams(**kw))
    if name == "roll-angle":
        from pr_sim.controllers.roll_angle import RollAngleController, RollAngleParams

        return RollAngleController(RollAngleParams(omega_c=p["roll_angle_omega_c"],
                                                    torque_limit=_nan_none(p["roll_torque_limit"])))
    if name == "locked":
        from pr_sim.controllers.roll_locked import LockedRoll

        return LockedRoll()
    if ":" in name and name.rpartition(":")[0].endswith(".py"):
        obj = _load_user_class(name, "roll controller")
        if not isinstance(obj, RollController):
            raise InputError(f"roll controller {name} lacks reset(robot) / update(meas, theta_ref)")
        return obj
    from pr_sim.experiment.params import closest

    raise InputError(f"unknown roll_controller '{name}'{closest(name, ROLL_CONTROLLERS)}; "
                     f"accepted: {', '.join(ROLL_CONTROLLERS)}, or FILE.py:CLASS")


def make_controller(p: dict[str, Any], gains: WheelGains, robot: RobotInfo) -> Controller:
    """The whole controller: Fig. 4 with the chosen C_roll, or a user's own."""
    name = p["controller"]
    if name == "fig4":
        from pr_sim.controllers.fig4 import Fig4Controller
        from pr_sim.controllers.wip import WipController, WipParams
        from pr_sim.controllers.yaw_rate import YawParams, YawRateController

        wip = WipController(WipParams(gains.k_pitch, gains.k_wheel_rate, gains.k_pitch_rate, gains.k_int,
                                      robot.wheel_radius, robot.dt))
        yaw = YawRateController(YawParams(gains.k_yaw_rate, gains.k_yaw_int, robot.wheel_radius, robot.tread,
                                          robot.dt))
        return Fig4Controller(wip, yaw, make_roll_controller(p))
    if ":" in name and name.rpartition(":")[0].endswith(".py"):
        obj = _load_user_class(name, "controller")
        if not isinstance(obj, Controller):
            raise InputError(f"controller {name} lacks reset(robot) / update(meas, ref, out)")
        return obj
    raise InputError(f"unknown controller '{name}'; accepted: fig4, or FILE.py:CLASS")


def _set_tyre_radius(spec: mujoco.MjSpec, side: str, radius: float) -> None:
    for gname in (f"wheel_{side}_tyre", f"wheel_{side}_visual"):
        g = spec.geom(gname)
        if g is None:
            continue
        size = list(g.size)
        if g.type == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            size[0] = size[1] = radius
        else:
            size[0] = radius
        g.size = size


def _add_payload(m: mujoco.MjModel, body: int, mass: float, height: float) -> None:
    """Add a point mass ``mass`` at ``height`` above the roll axis on the body's z axis; keep inertia consistent."""
    M0, c0 = float(m.body_mass[body]), m.body_ipos[body].copy()
    I0 = m.body_inertia[body].copy()  # about the old cg, principal axes = body axes (diagonal model)
    M1 = M0 + mass
    pp = np.array([0.0, 0.0, height])
    c1 = (M0 * c0 + mass * pp) / M1
    d0, d1 = c0 - c1, pp - c1
    shift = lambda m_, r: m_ * np.array([r[1] ** 2 + r[2] ** 2, r[0] ** 2 + r[2] ** 2, r[0] ** 2 + r[1] ** 2])
    m.body_mass[body] = M1
    m.body_ipos[body] = c1
    m.body_inertia[body] = I0 + shift(M0, d0) + shift(mass, d1)


def build(p: dict[str, Any], disturbances: tuple[dict[str, Any], ...] = (),
          terrain: tuple[dict[str, Any], ...] = ()) -> Simulation:
    """Build the model, controller, references and events for resolved parameters ``p``.

    ``disturbances`` are the scenario's ``[[disturbances]]`` tables (see :mod:`pr_sim.sim.disturbances`),
    ``terrain`` its ``[[terrain]]`` tables (see :mod:`pr_sim.sim.terrain_library`).
    """
    model_path = Path(p["model"]) if p["model"] else DEFAULT_SCENE
    spec = load_spec(model_path)
    spec.option.timestep = p["timestep"]
    plant.configure_tyres(spec, p)
    nominal = compile_spec(spec)
    h_nom = Handles.resolve(nominal)
    plant.finish_model(nominal, h_nom, p)
    facts = model_facts(nominal, h_nom)
    robot = robot_info(nominal, CONTROL_DT, h_nom)
    gains = design_wheel_gains(nominal, CONTROL_DT)
    controller = make_controller(p, gains, robot)
    roll_block = getattr(controller, "roll", None)
    locked = bool(getattr(roll_block, "locks_roll_joint", False))

    # The plant: the nominal model plus what the scenario changes.
    radii = {"left": p["wheel_radius"] * p["wheel_radius_left_scale"],
             "right": p["wheel_radius"] * p["wheel_radius_right_scale"]}
    for side, r in radii.items():
        if abs(r - facts.wheel_radius) > 1e-12:
            _set_tyre_radius(spec, side, r)
    plant.add_terrain(spec, p, terrain, facts.tread)
    if locked:
        spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="roll", solref=[0.002, 1.0],
                          solimp=[0.99, 0.999, 0.001, 0.5, 2.0])
    m = compile_spec(spec)
    h = Handles.resolve(m)
    plant.finish_model(m, h, p)
    limits = replace(ActuatorLimits.from_model(m, h), wheel_peak=p["wheel_torque_limit"],
                     roll_torque=0.0 if locked else p["roll_actuator_limit"])
    d = mujoco.MjData(m)
    if m.nkey:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    qa, va = h.qadr_root, h.vadr_root
    r_mean = 0.5 * (radii["left"] + radii["right"])
    d.qpos[qa + 2] += r_mean - facts.wheel_radius
    if abs(radii["left"] - radii["right"]) > 1e-12:  # a smaller tyre tilts the axle
        tilt = math.asin((radii["left"] - radii["right"]) / facts.tread)
        d.qpos[qa + 3:qa + 7] = [math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0]
        d.qpos[h.qadr_roll] = -tilt if not locked else 0.0
    v0 = p["initial_speed"]
    d.qvel[va] = v0
    d.qvel[h.vadr_wheel_left] = v0 / radii["left"]
    d.qvel[h.vadr_wheel_right] = v0 / radii["right"]
    plant.place_robot(m, d, h, p, radii, facts.tread, locked)
    events: list[Event] = []
    if p["payload_mass"] > 0:
        def load(m_: mujoco.MjModel, d_: mujoco.MjData, ctx: object, body: int = h.upper) -> None:
            _add_payload(m_, body, p["payload_mass"], p["payload_height"])
            mujoco.mj_setConst(m_, d_)
            plant.finish_model(m_, h, p)  # the tyres keep their N/m with the new inverse masses
        events.append(Event(round(p["payload_time"] / CONTROL_DT), load, "payload"))
    from pr_sim.sim.disturbances import scenario_events

    events += scenario_events(disturbances, m, h)
    n = max(1, round(p["duration"] / CONTROL_DT))
    cfg = LoopConfig(n_steps=n, control_dt=CONTROL_DT, pose_stride=p["pose_stride"], fall_angle=p["fall_angle"],
                     seed=p["seed"])
    return Simulation(p, m, d, h, robot, facts, controller, references(p, n), cfg, sensor_params(p), limits, events)
