"""Assemble a runnable simulation from resolved scenario parameters.

The controller's data sheet (:class:`RobotInfo`) is derived from the
*nominal* model; mismatches a scenario asks for (a worn tyre, a payload)
change only the simulated plant, as on a real robot.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import mujoco
import numpy as np

from pr_sim.sim.actuators import ActuatorLimits
from pr_sim.interface import BuildContext, Controller, Measurements, RobotInfo
from pr_sim.sim.loop import CONTROL_DT, ClosedLoop, Event, LoopConfig, RunResult
from pr_sim.sim.truth import trace_columns
from pr_sim.status import Status
from pr_sim.sim.model import DEFAULT_SCENE, Handles, ModelFacts, compile_spec, load_spec, model_facts, robot_info
from pr_sim.sim.sensors import ChannelParams, EncoderParams, SensorParams
from pr_sim.sim.terrain import add_bump
from pr_sim.design.lqr import WheelGains, design_wheel_gains



@dataclass
class Simulation:
    """One run, built: the plant, the controller, the references and the events.

    ``run()`` simulates to the end. To step it yourself (the Python API's
    ``pr_sim.load``): ``step(n)`` advances n control periods (1 ms each),
    ``measurements`` is what the controller was given at the latest step,
    ``truth`` the ground truth there (never given to the controller),
    ``reset()`` starts over (same seed, same run).
    """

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
    inputs: tuple[Any, ...] = ()
    """What :func:`build` was given (for :meth:`reset`)."""
    loop: ClosedLoop | None = None
    """The loop being stepped (None before the first step)."""

    def _loop(self) -> ClosedLoop:
        if self.loop is None:
            self.loop = ClosedLoop(self.model, self.data, self.controller, self.robot, self.refs, self.config,
                                   self.sensors, self.limits, self.events, self.handles)
            self.loop.start()
        return self.loop

    def run(self) -> RunResult:
        """Simulate every remaining step; the record of the whole run."""
        loop = self._loop()
        loop.advance()
        return loop.result()

    def step(self, n: int = 1) -> int:
        """Advance ``n`` control periods (fewer if the run ends first); the number run."""
        return self._loop().advance(n)

    def reset(self) -> None:
        """Back to t = 0: the model, data and controller rebuilt from the same inputs (same seed)."""
        fresh = build(*self.inputs)
        for f in fields(self):
            setattr(self, f.name, getattr(fresh, f.name))

    @property
    def t(self) -> float:
        """Time of the latest sampling instant [s]."""
        return (self.loop.k if self.loop else 0) * self.config.control_dt

    @property
    def done(self) -> bool:
        return bool(self.loop and self.loop.done)

    @property
    def status(self) -> Status:
        return self.loop.status if self.loop else Status.OK

    @property
    def measurements(self) -> Measurements:
        """A copy of the controller's inputs at the latest step (sensors only)."""
        return replace(self._loop().meas)

    @property
    def truth(self) -> dict[str, float]:
        """Ground truth at the latest completed step (the trace's columns; for metrics, never for control)."""
        res = self._loop().result()
        if res.n == 0:
            return {}
        last = _last_row(res)
        cols = trace_columns(last, self.handles, self.facts.cg_height, self.facts.imu_height, self.robot.g)
        return {k: float(v[-1]) for k, v in cols.items()}


def _last_row(res: RunResult) -> RunResult:
    """The record reduced to its last row (poses excluded)."""
    sl = slice(res.n - 1, res.n)
    return replace(res, n=1, t=res.t[sl], qpos=res.qpos[sl], qvel=res.qvel[sl], sensordata=res.sensordata[sl],
                   tau=res.tau[sl], meas=res.meas[sl], probe=res.probe[sl], refs=res.refs[sl])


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
        return SensorParams(accel=replace(clean, bias=p["accel_bias"]), gyro=clean, attitude=clean,
                            wheel_encoder=EncoderParams(counts_per_rev=2**40),
                            roll_encoder=EncoderParams(counts_per_rev=2**40))
    d = p["imu_delay_steps"]
    return replace(
        base,
        accel=replace(base.accel, noise=p["accel_noise"], bias=p["accel_bias"], bias_sigma=p["accel_bias_sigma"],
                      delay_steps=d,
                      bandwidth=p["imu_bandwidth"]),
        gyro=replace(base.gyro, noise=p["gyro_noise"], bias_sigma=p["gyro_bias_sigma"], delay_steps=d,
                     bandwidth=p["imu_bandwidth"]),
        attitude=replace(base.attitude, noise=p["attitude_noise"], update_steps=p["attitude_update_steps"],
                         delay_steps=d),
        wheel_encoder=replace(base.wheel_encoder, counts_per_rev=p["encoder_counts"]),
    )


def build_controller(p: Mapping[str, Any], robot: RobotInfo, nominal: mujoco.MjModel,
                     blocks: Mapping[str, Any] | None = None, gains: list[WheelGains] | None = None) -> Controller:
    """The controller for slot ``controller`` (Fig. 4 with the chosen C_roll by default), from the registry.

    ``blocks`` maps a slot to a Python object (an instance, class or factory)
    given through the API; otherwise each slot's parameter names the block.
    """
    from pr_sim.controllers import registry

    given = dict(blocks or {})
    gains = [] if gains is None else gains  # holds the designed gains once wheel_gains() ran

    def wheel_gains() -> WheelGains:
        if not gains:
            gains.append(design_wheel_gains(nominal, robot.dt))
        return gains[0]

    def build_slot(slot: str) -> Any:
        return registry.build(slot, given.get(slot, p[slot]), ctx)

    ctx = BuildContext(robot=robot, params=MappingProxyType(dict(p)), build=build_slot, wheel_gains=wheel_gains)
    return build_slot("controller")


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


CACHE_NOMINAL = False
"""Keep the nominal model, its facts and wheel gains between builds (study workers set it: one design per
worker, not per run). Off by default: a long-lived process would not see a model file edited meanwhile."""
_NOMINAL: dict[tuple, tuple] = {}


def _nominal(spec: mujoco.MjSpec, path: Path, timestep: float) -> tuple:
    """(nominal model, handles, facts, robot info, wheel-gains holder), from the cache when it is on."""
    key = None
    if CACHE_NOMINAL:
        st = path.stat()
        key = (str(path.resolve()), st.st_mtime_ns, st.st_size, timestep)
        if key in _NOMINAL:
            return _NOMINAL[key]
    nominal = compile_spec(spec)
    h = Handles.resolve(nominal)
    out = (nominal, h, model_facts(nominal, h), robot_info(nominal, CONTROL_DT, h), [])
    if key is not None:
        _NOMINAL.clear()
        _NOMINAL[key] = out
    return out


def build(p: dict[str, Any], disturbances: tuple[dict[str, Any], ...] = (),
          blocks: Mapping[str, Any] | None = None) -> Simulation:
    """Build the model, controller, references and events for resolved parameters ``p``.

    ``disturbances`` are the scenario's ``[[disturbances]]`` tables (see :mod:`pr_sim.sim.disturbances`);
    ``blocks`` are controller objects given through the Python API, by slot.
    """
    model_path = Path(p["model"]) if p["model"] else DEFAULT_SCENE
    spec = load_spec(model_path)
    spec.option.timestep = p["timestep"]
    nominal, h_nom, facts, robot, gains = _nominal(spec, model_path, p["timestep"])
    controller = build_controller(p, robot, nominal, blocks, gains)
    locked = bool(p["roll_lock"])

    # The plant: the nominal model plus what the scenario changes.
    radii = {"left": p["wheel_radius"] * p["wheel_radius_left_scale"],
             "right": p["wheel_radius"] * p["wheel_radius_right_scale"]}
    for side, r in radii.items():
        if abs(r - facts.wheel_radius) > 1e-12:
            _set_tyre_radius(spec, side, r)
    if p["terrain"] == "bump":
        add_bump(spec, side=p["side"], height=p["height"], start=p["bump_start"], slope_length=p["slope_length"],
                 plateau_length=p["plateau_length"], width=p["strip_width"], tread=facts.tread)
    if locked:
        spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="roll", solref=[0.002, 1.0],
                          solimp=[0.99, 0.999, 0.001, 0.5, 2.0])
    m = compile_spec(spec)
    h = Handles.resolve(m)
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
    events: list[Event] = []
    if p["payload_mass"] > 0:
        def load(m_: mujoco.MjModel, d_: mujoco.MjData, ctx: object, body: int = h.upper) -> None:
            _add_payload(m_, body, p["payload_mass"], p["payload_height"])
            mujoco.mj_setConst(m_, d_)
        events.append(Event(round(p["payload_time"] / CONTROL_DT), load, "payload"))
    from pr_sim.sim.disturbances import scenario_events

    events += scenario_events(disturbances, m, h)
    n = max(1, round(p["duration"] / CONTROL_DT))
    cfg = LoopConfig(n_steps=n, control_dt=CONTROL_DT, pose_stride=p["pose_stride"], fall_angle=p["fall_angle"],
                     seed=p["seed"])
    return Simulation(p, m, d, h, robot, facts, controller, references(p, n), cfg, sensor_params(p), limits, events,
                      (p, disturbances, blocks))
