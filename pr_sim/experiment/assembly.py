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
from pr_sim.sim.model import DEFAULT_SCENE, Handles, ModelFacts, compile_spec, load_spec
from pr_sim.sim.sensors import ChannelParams, EncoderParams, SensorParams
from pr_sim.sim import plant
from pr_sim.design.lqr import WheelGains, design_wheel_gains
from pr_sim.sim.person import PersonPath, add_person, validate as validate_person
from pr_sim.sim.world import World
from pr_sim.experiment.follow import build_world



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
    world: World | None = None
    """The walking person and the laser range finder (None: neither)."""
    person_path: PersonPath | None = None
    """The person's path (ground truth for metrics; never for control)."""
    inputs: tuple[Any, ...] = ()
    """What :func:`build` was given (for :meth:`reset`)."""
    loop: ClosedLoop | None = None
    """The loop being stepped (None before the first step)."""

    def _loop(self) -> ClosedLoop:
        if self.loop is None:
            self.loop = ClosedLoop(self.model, self.data, self.controller, self.robot, self.refs, self.config,
                                   self.sensors, self.limits, self.events, self.handles, self.world)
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
    # The same numbers as the formula over the whole of t (bit for bit), evaluated only on the ramp:
    # a 3600 s run does not spend 0.4 s on cosines of constants before its loop starts.
    ends = np.float64(v0) + (np.float64(v1) - v0) * 0.5 * (1.0 - np.cos(np.pi * np.array([0.0, 1.0])))
    out = np.where(t < t0, ends[0], ends[1])
    i0, i1 = np.searchsorted(t, [t0, t1], side="left")
    s = np.clip((t[i0:i1] - t0) / (t1 - t0), 0.0, 1.0)
    out[i0:i1] = v0 + (v1 - v0) * 0.5 * (1.0 - np.cos(np.pi * s))
    return out


def references(p: dict[str, Any], n: int, dt: float = CONTROL_DT, first: int = 0) -> np.ndarray:
    """(n, 2) v_ref, omega_ref profiles (of the steps ``first`` to ``first + n``)."""
    t = np.arange(first, first + n) * dt
    v = raised_cosine(t, p["v_ramp_start"], p["v_ramp_end"], p["initial_speed"], p["v_ref"])
    w = raised_cosine(t, p["omega_ramp_start"], p["omega_ramp_end"], 0.0, p["omega_ref"])
    return np.stack([v, w], axis=1)


LAZY_REFERENCES = 600_000
"""Runs of more steps get a :class:`ReferenceProfile` (rows computed when asked for) instead of an array."""


class ReferenceProfile:
    """The (n, 2) references of a long run, computed for the rows sliced (the same numbers as the array).

    A 3600 s run would otherwise build 3.6 million rows (58 MB, 0.3 s) before its loop starts.
    Supports what the loop and the API use: ``len``, ``shape``, ``prof[a:b]``, ``prof[i]``, ``prof[i, j]``.
    """

    def __init__(self, p: dict[str, Any], n: int, dt: float = CONTROL_DT) -> None:
        self.p, self.n, self.dt = p, n, dt
        self.shape = (n, 2)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, key: Any) -> Any:
        col = None
        if isinstance(key, tuple):
            key, col = key
        if isinstance(key, slice):
            a, b, step = key.indices(self.n)
            rows = references(self.p, max(0, b - a), self.dt, a)[::step] if step > 0 else np.asarray(self)[key]
        else:
            i = range(self.n)[key]
            rows = references(self.p, 1, self.dt, i)[0]
        return rows if col is None else rows[..., col]

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        a = references(self.p, self.n, self.dt)
        return a if dtype is None else a.astype(dtype)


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
    if p.get("isolate"):  # in a worker process that sees only measurements and references
        from pr_sim.experiment.isolation import isolated

        return isolated(p, blocks)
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


def _initial_state(m: mujoco.MjModel, h: Handles, p: dict[str, Any], radii: dict[str, float], facts: ModelFacts,
                   locked: bool) -> mujoco.MjData:
    """The state at t = 0: the keyframe, worn tyres' height and tilt, the initial speed, the robot placed."""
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
    return d


def build(p: dict[str, Any], disturbances: tuple[dict[str, Any], ...] = (),
          blocks: Mapping[str, Any] | None = None, person: Mapping[str, Any] | None = None,
          terrain: tuple[dict[str, Any], ...] = (), payload: tuple[Any, ...] = ()) -> Simulation:
    """Build the model, controller, references and events for resolved parameters ``p``.

    ``disturbances`` are the scenario's ``[[disturbances]]`` tables (see :mod:`pr_sim.sim.disturbances`),
    ``terrain`` its ``[[terrain]]`` tables (see :mod:`pr_sim.sim.terrain_library`), ``person`` its
    ``[person]`` table, ``payload`` its checked ``[[payload]]`` events (see :mod:`pr_sim.sim.payload`);
    ``blocks`` are controller objects given through the Python API, by slot.
    """
    model_path = Path(p["model"]) if p["model"] else DEFAULT_SCENE
    spec = load_spec(model_path)
    spec.option.timestep = p["timestep"]
    plant.configure_tyres(spec, p)
    from pr_sim.experiment.nominal import nominal as nominal_model

    nom = nominal_model(spec, model_path, p, CONTROL_DT)  # compiled once per study worker (its cache)
    facts, robot = nom.facts, nom.robot
    controller = build_controller(p, robot, nom.model, blocks, nom.gains)
    locked = bool(p["roll_lock"])

    # The plant: the nominal model plus what the scenario changes.
    radii = {"left": p["wheel_radius"] * p["wheel_radius_left_scale"],
             "right": p["wheel_radius"] * p["wheel_radius_right_scale"]}
    for side, r in radii.items():
        if abs(r - facts.wheel_radius) > 1e-12:
            _set_tyre_radius(spec, side, r)
    plant.add_terrain(spec, p, terrain, facts.tread)
    if p["bag"]:
        from pr_sim.sim.bag import add_bag

        add_bag(spec, p)
    person_spec = validate_person(person, "scenario")
    if person_spec is not None:
        add_person(spec)
    if locked:
        spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="roll", solref=[0.002, 1.0],
                          solimp=[0.99, 0.999, 0.001, 0.5, 2.0])
    m = compile_spec(spec)
    h = Handles.resolve(m)
    plant.finish_model(m, h, p)
    limits = replace(ActuatorLimits.from_model(m, h), wheel_peak=p["wheel_torque_limit"],
                     roll_torque=0.0 if locked else p["roll_actuator_limit"])
    d = _initial_state(m, h, p, radii, facts, locked)
    if p["bag"]:
        from pr_sim.sim.bag import place_bag

        place_bag(m, d, h.upper)
    events: list[Event] = []
    from pr_sim.sim.disturbances import scenario_events
    from pr_sim.sim.payload_events import payload_events

    events += payload_events(payload, p, m, h)
    events += scenario_events(disturbances, m, h)
    from pr_sim.experiment.params import control_steps

    n = max(1, control_steps(p["duration"], CONTROL_DT))
    cfg = LoopConfig(n_steps=n, control_dt=CONTROL_DT, pose_stride=p["pose_stride"], fall_angle=p["fall_angle"],
                     seed=p["seed"], engine=p.get("engine", "auto"))
    path, world = build_world(p, person_spec, m, h, n)
    refs = references(p, n) if n <= LAZY_REFERENCES else ReferenceProfile(p, n)
    return Simulation(p, m, d, h, robot, facts, controller, refs, cfg, sensor_params(p), limits, events,
                      world, path, (p, disturbances, blocks, person, terrain, payload))
