"""Loading the MJCF, resolving names once, and the robot's data sheet.

Everything a controller may know about the robot (:class:`RobotInfo`) is
derived here from the compiled model's geometry and inertias, so the
numbers in the controllers always match the model file they run on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from pr_sim.errors import InputError, one_line
from pr_sim.interface import RobotInfo

from pr_sim.models import DEFAULT_SCENE

# Names the simulator relies on: a user's own MJCF must provide them.
BODY_BASE, BODY_UPPER = "base", "upper"
BODY_WHEEL_LEFT, BODY_WHEEL_RIGHT = "wheel_left", "wheel_right"
JOINT_ROOT, JOINT_ROLL = "root", "roll"
JOINT_WHEEL_LEFT, JOINT_WHEEL_RIGHT = "wheel_left", "wheel_right"
ACT_WHEEL_LEFT, ACT_WHEEL_RIGHT, ACT_ROLL = "wheel_left", "wheel_right", "roll"
SITE_IMU = "imu"
TYRE_LEFT, TYRE_RIGHT = "wheel_left_tyre", "wheel_right_tyre"
SENSORS = ("imu_acc", "imu_gyro", "imu_quat", "enc_wheel_left", "enc_wheel_right", "enc_roll",
           "fz_left", "fz_right")


def load_spec(path: str | Path = DEFAULT_SCENE) -> mujoco.MjSpec:
    """Parse an MJCF file into an editable :class:`mujoco.MjSpec`.

    Raises :class:`InputError` (one line, MuJoCo's own message) if the file
    is missing or invalid.
    """
    from pr_sim.paths import existing_file

    p = existing_file(path, "model")
    try:
        return mujoco.MjSpec.from_file(str(p))
    except Exception as exc:  # mujoco raises ValueError with its parser message
        raise InputError(f"invalid model file {p}: {one_line(exc)}") from None


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Compile a spec, turning MuJoCo's compiler errors into :class:`InputError`."""
    try:
        return spec.compile()
    except Exception as exc:
        raise InputError(f"model does not compile: {one_line(exc)}") from None


def check_simulable(m: mujoco.MjModel) -> None:
    """Refuse a compiled model the 1 kHz loop cannot run (:class:`InputError`, before the run)."""
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        raise InputError("model uses the RK4 integrator, which the loop cannot split into mj_step1/mj_step2; "
                         "use integrator=\"implicitfast\" (or Euler, implicit)")



def _id(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(m, kind, name)
    if i < 0:
        raise InputError(f"model has no {kind.name.removeprefix('mjOBJ_').lower()} named '{name}'")
    return i


@dataclass(frozen=True)
class Handles:
    """Indices into MjModel/MjData arrays, resolved once before the loop."""

    base: int
    upper: int
    wheel_left_body: int
    wheel_right_body: int
    qadr_root: int
    """qpos address of the free joint (x, y, z, qw, qx, qy, qz)."""
    vadr_root: int
    """qvel address of the free joint (linear world velocity, angular local)."""
    qadr_wheel_left: int
    qadr_wheel_right: int
    qadr_roll: int
    vadr_wheel_left: int
    vadr_wheel_right: int
    vadr_roll: int
    act_wheel_left: int
    act_wheel_right: int
    act_roll: int
    imu_site: int
    tyre_left: int
    tyre_right: int
    sadr: dict[str, int]
    """sensordata address of each named sensor in :data:`SENSORS`."""

    @classmethod
    def resolve(cls, m: mujoco.MjModel) -> Handles:
        J, B, A = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_ACTUATOR
        jr, jl, jw, jroll = (_id(m, J, n) for n in (JOINT_ROOT, JOINT_WHEEL_LEFT, JOINT_WHEEL_RIGHT, JOINT_ROLL))
        if m.jnt_type[jr] != mujoco.mjtJoint.mjJNT_FREE:
            raise InputError(f"joint '{JOINT_ROOT}' must be a free joint")
        sadr = {n: int(m.sensor_adr[_id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)]) for n in SENSORS}
        return cls(
            base=_id(m, B, BODY_BASE), upper=_id(m, B, BODY_UPPER),
            wheel_left_body=_id(m, B, BODY_WHEEL_LEFT), wheel_right_body=_id(m, B, BODY_WHEEL_RIGHT),
            qadr_root=int(m.jnt_qposadr[jr]), vadr_root=int(m.jnt_dofadr[jr]),
            qadr_wheel_left=int(m.jnt_qposadr[jl]), qadr_wheel_right=int(m.jnt_qposadr[jw]),
            qadr_roll=int(m.jnt_qposadr[jroll]),
            vadr_wheel_left=int(m.jnt_dofadr[jl]), vadr_wheel_right=int(m.jnt_dofadr[jw]),
            vadr_roll=int(m.jnt_dofadr[jroll]),
            act_wheel_left=_id(m, A, ACT_WHEEL_LEFT), act_wheel_right=_id(m, A, ACT_WHEEL_RIGHT),
            act_roll=_id(m, A, ACT_ROLL),
            imu_site=_id(m, mujoco.mjtObj.mjOBJ_SITE, SITE_IMU),
            tyre_left=_id(m, mujoco.mjtObj.mjOBJ_GEOM, TYRE_LEFT),
            tyre_right=_id(m, mujoco.mjtObj.mjOBJ_GEOM, TYRE_RIGHT),
            sadr=sadr,
        )


@dataclass(frozen=True)
class ModelFacts:
    """Physical parameters read back from a compiled model (SI units)."""

    wheel_radius: float
    """Tyre radius in the wheel plane [m]."""
    tread: float
    """Distance between the wheel centres [m]."""
    upper_mass: float
    """Upper-body mass M [kg]."""
    cg_height: float
    """Roll axis to upper-body centre of gravity, h [m]."""
    roll_inertia_cg: float
    """Upper-body inertia about the axis through its cg parallel to the roll axis [kg m^2]."""
    roll_inertia_axis: float
    """Upper-body inertia about the roll axis, J = I_cg + M h^2 [kg m^2] (rotor armature excluded)."""
    roll_armature: float
    """Reflected roll-motor rotor inertia [kg m^2]."""
    imu_height: float
    """Roll axis to IMU along the upper body's z' [m]."""
    total_mass: float
    """Robot mass [kg]."""
    wheel_gear: float
    roll_gear: float
    wheel_torque_limit: float
    """At the wheel [N m]."""
    roll_torque_limit: float
    """At the roll joint [N m]."""
    roll_stop: float
    """The roll joint's mechanical limit |q| [rad] (inf if the joint is unlimited)."""


def model_facts(m: mujoco.MjModel, h: Handles | None = None) -> ModelFacts:
    """Derive the data-sheet numbers from the compiled model's geometry and inertias."""
    h = h or Handles.resolve(m)
    # Roll axis: the roll joint's anchor and axis, in the upper body's frame.
    jroll = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, JOINT_ROLL)
    anchor = m.jnt_pos[jroll]
    axis = m.jnt_axis[jroll] / np.linalg.norm(m.jnt_axis[jroll])
    ipos = m.body_ipos[h.upper]
    r_cg = ipos - anchor
    r_perp = r_cg - axis * (r_cg @ axis)
    cg_height = float(np.linalg.norm(r_perp))
    # Body inertia is diagonal in the inertial frame (body_iquat); rotate to the body frame.
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[h.upper])
    R = R.reshape(3, 3)
    I_body = R @ np.diag(m.body_inertia[h.upper]) @ R.T
    M = float(m.body_mass[h.upper])
    I_cg = float(axis @ I_body @ axis)
    imu_rel = m.site_pos[h.imu_site] - anchor
    wl, wr = m.body_pos[h.wheel_left_body], m.body_pos[h.wheel_right_body]
    ga_w, ga_r = m.actuator_gear[h.act_wheel_left, 0], m.actuator_gear[h.act_roll, 0]
    return ModelFacts(
        wheel_radius=float(m.geom_size[h.tyre_left, 0]),
        tread=float(np.linalg.norm(wl - wr)),
        upper_mass=M,
        cg_height=cg_height,
        roll_inertia_cg=I_cg,
        roll_inertia_axis=I_cg + M * cg_height**2,
        roll_armature=float(m.dof_armature[h.vadr_roll]),
        imu_height=float(np.linalg.norm(imu_rel - axis * (imu_rel @ axis))),
        total_mass=float(np.sum(m.body_mass)),
        wheel_gear=float(ga_w),
        roll_gear=float(ga_r),
        wheel_torque_limit=float(m.actuator_ctrlrange[h.act_wheel_left, 1] * ga_w),
        roll_torque_limit=float(m.actuator_ctrlrange[h.act_roll, 1] * ga_r),
        roll_stop=float(np.max(np.abs(m.jnt_range[jroll]))) if m.jnt_limited[jroll] else math.inf,
    )


def robot_info(m: mujoco.MjModel, dt: float = 1e-3, h: Handles | None = None) -> RobotInfo:
    """The nominal numbers a controller may use, derived from the model.

    ``roll_inertia`` is the upper body's inertia about the roll axis plus the
    roll motor's reflected rotor inertia (what the actuator accelerates).
    """
    f = model_facts(m, h)
    return RobotInfo(
        dt=dt,
        wheel_radius=f.wheel_radius,
        tread=f.tread,
        upper_mass=f.upper_mass,
        cg_height=f.cg_height,
        roll_inertia=f.roll_inertia_axis + f.roll_armature,
        imu_height=f.imu_height,
        wheel_torque_limit=f.wheel_torque_limit,
        roll_torque_limit=f.roll_torque_limit,
        g=float(-m.opt.gravity[2]),
    )
