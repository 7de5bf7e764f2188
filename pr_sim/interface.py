"""The typed boundary between the simulator and a controller.

A controller sees only what the robot's hardware gives it: the IMU on the
upper body, the two wheel encoders and the roll-joint encoder, packed into a
:class:`Measurements` record. Ground truth (true roll, forward speed, centre
of gravity, wheel loads) never crosses this boundary; it goes to metrics and
recordings only.

Frames follow the paper (section II-B): x forward, y toward the left wheel,
z up. Positive roll rotates the upper body about +x, which tips its top
toward -y; a left turn has omega > 0 and leans to negative roll. Positive
pitch tips the top forward (+x). A wheel's positive rotation rolls the robot
forward.

The records are mutable and slotted on purpose: the loop fills the same
instance in place at every control step (no per-step allocation). A
controller must not keep a reference to a field's value across steps
expecting it to change; read the floats each step.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np


@dataclass(slots=True)
class Scan:
    """A planar laser scan (the robot's range finder), updated in place when a new scan arrives.

    Beam i points at ``angle_min + i * angle_increment`` [rad] in the scanner's
    own frame (x' forward, y' left, in the upper body's x'y' plane: it rolls
    with the upper body). ``ranges[i]`` is the measured distance [m], or
    ``inf`` where the beam hit nothing within ``range_max``. ``stamp`` is the
    time the scan was taken [s]; it reaches the controller ``delay`` later.
    ``seq`` counts the scans delivered (0: none yet), so a controller sees a
    new scan when ``seq`` changes. The arrays are preallocated and reused:
    copy what must outlive the step.
    """

    angle_min: float = 0.0
    """Angle of beam 0 [rad]."""
    angle_increment: float = 0.0
    """Angle between beams [rad]."""
    range_max: float = 0.0
    """Largest range reported [m]."""
    height: float = 0.0
    """Mounting height of the scanner above the roll axis, along z' [m] (data sheet)."""
    forward: float = 0.0
    """Mounting offset of the scanner ahead of the roll axis, along x' [m] (data sheet)."""
    ranges: "np.ndarray | None" = None
    """Measured ranges [m], one per beam (``inf``: no return)."""
    stamp: float = -1.0
    """When the scan was taken [s] (controller clock)."""
    seq: int = 0
    """Number of scans delivered so far."""


@dataclass(slots=True)
class Measurements:
    """Sensor readings at one control instant t_k (SI units).

    All IMU channels are sampled at the same instant t_k under the command
    that was held during the last control period [t_{k-1}, t_k).
    """

    t: float = 0.0
    """Controller clock [s]."""
    acc_x: float = 0.0
    """Accelerometer, specific force along the upper body's x' axis [m/s^2]."""
    acc_y: float = 0.0
    """Accelerometer along y' (the paper's lateral acceleration a_y) [m/s^2]."""
    acc_z: float = 0.0
    """Accelerometer along z' (+9.81 at rest, upright) [m/s^2]."""
    gyro_x: float = 0.0
    """Gyro rate about the upper body's x' axis (the paper's theta_dot_x) [rad/s]."""
    gyro_y: float = 0.0
    """Gyro rate about y' (pitch rate) [rad/s]."""
    gyro_z: float = 0.0
    """Gyro rate about z' [rad/s]."""
    att_roll: float = 0.0
    """IMU attitude output, roll (VG440-like AHRS) [rad]."""
    att_pitch: float = 0.0
    """IMU attitude output, pitch [rad]."""
    wheel_angle_left: float = 0.0
    """Left wheel angle relative to the axle housing, from encoder counts [rad]."""
    wheel_angle_right: float = 0.0
    """Right wheel angle relative to the axle housing, from encoder counts [rad]."""
    wheel_speed_left: float = 0.0
    """Left wheel speed relative to the housing, counts differenced over one period [rad/s]."""
    wheel_speed_right: float = 0.0
    """Right wheel speed relative to the housing [rad/s]."""
    roll_joint_angle: float = 0.0
    """Roll-joint encoder: upper body relative to the axle housing [rad]."""
    roll_joint_speed: float = 0.0
    """Roll-joint encoder counts differenced over one period [rad/s]."""
    scan: Scan | None = None
    """The laser range finder's latest scan (None on a robot without one); see :class:`Scan`."""
    ground: Scan | None = None
    """The downward range finder's latest cast (None if not fitted): beam i points ``angle_min + i * angle_increment``
    below x' in the upper body's x'z' plane (``pr_sim.sim.ground_ranger``)."""


@dataclass(slots=True)
class Preview:
    """References to come, for preview control: sample i is the reference at ``t0 + i * dt``.

    In an open-loop scenario the loop gives the whole reference timeline
    (``t0 = 0``, ``dt`` = the control period, ``version`` 1, never changed).
    A block that plans online (the follower) fills its own and bumps
    ``version`` whenever the samples change. Only the first ``n`` samples
    are valid; past the last one, hold it.
    """

    t0: float = 0.0
    """Time of sample 0 [s] (controller clock)."""
    dt: float = 1e-3
    """Spacing of the samples [s]."""
    v_ref: "np.ndarray | None" = None
    """Forward-speed references to come [m/s]."""
    omega_ref: "np.ndarray | None" = None
    """Yaw-rate references to come [rad/s]."""
    n: int = 0
    """Number of valid samples."""
    version: int = 0
    """Bumped whenever the samples change (0: no preview)."""


@dataclass(slots=True)
class References:
    """Operator commands at one control instant."""

    v_ref: float = 0.0
    """Forward-speed reference [m/s]."""
    omega_ref: float = 0.0
    """Yaw-rate reference [rad/s], positive = left turn."""
    preview: Preview | None = None
    """The references to come (None: no preview); see :class:`Preview`."""


@dataclass(slots=True)
class Command:
    """Actuator commands for the next control period (held by a zero-order hold)."""

    tau_left: float = 0.0
    """Left wheel torque at the wheel [N m]."""
    tau_right: float = 0.0
    """Right wheel torque at the wheel [N m]."""
    tau_roll: float = 0.0
    """Roll-actuator torque on the upper body about the roll axis [N m]."""


@dataclass(frozen=True, slots=True)
class RobotInfo:
    """What a controller may know about the robot: nominal design values.

    These come from the robot's data sheet (derived from the model file once,
    before the run), not from the simulated state. A real controller knows its
    own geometry and rough inertias; it does not know the true state.
    """

    dt: float
    """Control period [s] (1 ms by default)."""
    wheel_radius: float
    """Nominal wheel radius r [m] (equation 1)."""
    tread: float
    """Nominal tread d [m] (equation 1)."""
    upper_mass: float
    """Nominal upper-body mass M [kg]."""
    cg_height: float
    """Nominal distance h from the roll axis to the upper body's centre of gravity [m]."""
    roll_inertia: float
    """Nominal upper-body inertia about the roll axis J [kg m^2]."""
    imu_height: float
    """Distance from the roll axis to the accelerometer along z' [m]."""
    wheel_torque_limit: float
    """Wheel motor torque limit at the wheel [N m]."""
    roll_torque_limit: float
    """Roll actuator torque limit [N m]."""
    g: float
    """Gravitational acceleration [m/s^2], read from the model's ``opt.gravity``."""


@runtime_checkable
class Block(Protocol):
    """One block of Fig. 4 or Fig. 6 (R, C_WIP, C_omega, Q, C_roll, or a user's own).

    Every block has the same shape: ``reset(robot)`` clears its discrete
    state before the first step, and ``update(meas, u)`` maps the
    measurements and the block's input ``u`` (a reference, or the signals of
    the blocks before it) to its output, once per control period.

    ``signals`` names the internal signals the block exposes (for example
    ``a_d`` and ``tau_dis_hat`` of C_roll); after each ``update``, ``probe``
    holds their values in the same order. The trace and the recording pick
    them up by these names. A block that exposes nothing may omit both.
    """

    def reset(self, robot: RobotInfo) -> None:
        """Clear the discrete state; called once before the first step."""

    def update(self, meas: Measurements, u: Any) -> Any:
        """The block's output for the next control period."""


@runtime_checkable
class PreviewUser(Protocol):
    """A block that reads the references to come: the diagram sets ``preview`` before each update."""

    preview: Preview | None


@runtime_checkable
class RollController(Protocol):
    """The C_roll block of Fig. 4: measurements and theta_ref [rad] in, tau_roll [N m] out."""

    def reset(self, robot: RobotInfo) -> None:
        """Clear the discrete state; called once before the first step."""

    def update(self, meas: Measurements, theta_ref: float) -> float:
        """Return tau_roll [N m] for the next period, given theta_roll^ref [rad]."""


@runtime_checkable
class Controller(Protocol):
    """A whole robot controller (Fig. 4, or a user's own): measurements and references in, torques out.

    ``update`` writes its result into ``out`` (reused every step). The
    simulator applies actuator limits after the controller, so a controller
    that asks for too much is saturated, as on hardware. Like a
    :class:`Block`, it may expose ``signals`` and ``probe``.
    """

    def reset(self, robot: RobotInfo) -> None:
        """Clear the discrete state; called once before the first step."""

    def update(self, meas: Measurements, ref: References, out: Command) -> None:
        """Compute the commands for the next control period into ``out``."""


def signals_of(block: object) -> tuple[str, ...]:
    """The names of the internal signals ``block`` exposes (none if it declares none)."""
    return tuple(getattr(block, "signals", ()))


@dataclass(frozen=True)
class BuildContext:
    """What a controller factory gets when the simulator builds a block (see :mod:`pr_sim.controllers`).

    ``params`` are the run's resolved scenario parameters (the block's own
    settings: gains, filter corners; never the plant's state). ``build(slot)``
    builds the block another slot names (Fig. 4 asks for its
    ``roll_controller``). ``wheel_gains()`` returns the LQR gains of C_WIP and
    C_omega designed on the nominal model (computed on first use).
    """

    robot: RobotInfo
    params: Mapping[str, Any]
    build: Callable[[str], Any]
    wheel_gains: Callable[[], Any]
