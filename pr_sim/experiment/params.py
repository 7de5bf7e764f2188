"""Every scenario parameter: its type, accepted range, default and meaning.

A scenario file sets some of these under ``[params]``; ``--set KEY=VALUE``
overrides any of them. Anything not listed here is refused before the run
starts with a one-line error naming the key (and the closest known keys).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

from pr_sim.errors import InputError, closest


@dataclass(frozen=True)
class Param:
    """A typed, range-checked scenario parameter."""

    type: type
    default: Any
    help: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    open_lo: bool = False
    """True if ``lo`` itself is not allowed (a strictly positive value)."""

    def describe_range(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.type is bool:
            return "true or false"
        fmt = _fmt_int if self.type is int else (lambda x: f"{x:g}")
        lo = "-inf" if self.lo is None else fmt(self.lo)
        hi = "inf" if self.hi is None else fmt(self.hi)
        return f"{'(' if self.open_lo else '['}{lo}, {hi}]"


def _fmt_int(x: float) -> str:
    """An integer bound as text: 2^63 - 1 rather than 9223372036854775807."""
    n = int(x)
    if n >= 2**20 and (n + 1) & n == 0:
        return f"2^{(n + 1).bit_length() - 1} - 1"
    return str(n)


P = Param
PARAMS: dict[str, Param] = {
    # run
    "duration": P(float, 10.0, "simulated time [s] (a whole number of 1 ms control periods, rounded half up)",
                  0.001, 3600.0),
    "seed": P(int, 0, "seed of the sensor noise (same seed, same run, bit for bit)", 0, 2**63 - 1),
    "model": P(str, "", "MJCF scene file; empty = models/scene.xml"),
    "timestep": P(float, 0.001, "physics timestep [s]; must divide the 1 ms control period (at most 1000 "
                  "substeps)", 1e-6, 0.001),
    "pose_stride": P(int, 10, "record body poses every N control steps (3D playback)", 1, 1000),
    "engine": P(str, "auto", "loop engine: auto (compiled when every block has a compiled twin), python, compiled; "
                "the same result bit for bit (docs/performance.md)", choices=("auto", "python", "compiled")),
    "fall_angle": P(float, 0.7, "tilt from vertical that counts as a fall [rad]", 0.05, 1.5),
    # references (Fig. 4 inputs)
    "v_ref": P(float, 0.0, "forward-speed reference after the ramp [m/s]", -2.5, 2.5),
    "v_ramp_start": P(float, 0.5, "start of the raised-cosine ramp of v_ref [s]", 0.0, 3600.0),
    "v_ramp_end": P(float, 3.0, "end of the v_ref ramp [s]", 0.0, 3600.0),
    "omega_ref": P(float, 0.0, "yaw-rate reference after its ramp [rad/s]; positive = left turn", -3.0, 3.0),
    "omega_ramp_start": P(float, 4.0, "start of the omega_ref ramp [s]", 0.0, 3600.0),
    "omega_ramp_end": P(float, 7.0, "end of the omega_ref ramp [s]", 0.0, 3600.0),
    "initial_speed": P(float, 0.0, "forward speed at t = 0 [m/s] (v_ref is held there until its ramp)", -2.5, 2.5),
    # controllers
    "controller": P(str, "fig4", "whole controller: a registered name (fig4), or FILE.py:NAME of your own "
                    "(Controller protocol); `pr-sim list --controllers` lists them"),
    "roll_controller": P(str, "lateral-accel", "C_roll: a registered name (lateral-accel, "
                         "lateral-accel-robust, lateral-accel-adaptive, lateral-accel-preview, lateral-accel-uncompensated, "
                         "roll-angle, none; `pr-sim list --controllers`), or FILE.py:NAME of your own "
                         "(RollController protocol)"),
    "preview": P(bool, False, "ZMP preview control in C_roll's feed-forward (lateral-accel; see "
                  "controllers/roll_preview.py): lean before the turn from the references to come"),
    "wip_feedforward": P(bool, False, "C_WIP's reference feed-forward: the lean and torque of the speed trajectory, "
                         "planned from the references to come (controllers/wip_feedforward.py)"),
    "wip_coriolis": P(bool, False, "C_WIP's turn compensation: the lean and torque that answer the Coriolis and "
                      "Euler forces on the upper body as it rolls under yaw, planned from the references to come "
                      "(controllers/wip_coriolis.py)"),
    "wip_design": P(str, "nominal", "C_WIP's gains: nominal (LQR on the unloaded robot), envelope (the same LQR "
                    "on 20 kg at 0.8 m: stable over the baggage envelope) or scheduled (blend of the two on the "
                    "roll loop's load estimate; with lateral-accel-adaptive); controllers/wip_robust.py",
                    choices=("nominal", "envelope", "scheduled")),
    "yaw_rate_gain": P(float, 1.0, "factor on C_omega's LQR rate gain (baggage configuration: 0.5; with >= 10 kg the "
                       "nominal gain lets the wheels' antiphase mode limit-cycle, docs/baggage.md)", 0.0, 2.0, open_lo=True),
    "yaw_controller": P(str, "rate", "C_omega: rate (Fig. 4's yaw-rate PI on the encoders) or heading (the same gains "
                        "holding the gyro-integrated heading the references imply; controllers/yaw_heading.py) or grip (the "
                        "heading hold damping the yaw through the wheel that grips; controllers/yaw_grip.py)",
                        choices=("rate", "heading", "grip")),
    "preview_horizon": P(float, 1.0, "how far ahead the preview reaches [s]", 0.0, 10.0, open_lo=True),
    "follower": P(str, "none", "block that makes v_ref, omega_ref from the laser scan when a person leads: none, "
                  "leg-tracker, leg-tracker-plan (with wip_feedforward), leg-tracker-kerb (with ground_ranger too), "
                  "or FILE.py:NAME "
                  "(see controllers/follower.py)"),
    "follow_distance": P(float, 1.0, "following distance along the person's path [m]", 0.3, 5.0),
    "follow_guard_decel": P(float, 0.0, "the follower's distance guard: the deceleration it plans to stop with, short "
                            "of the person seen ahead (FollowerParams.guard_decel) [m/s^2]; 0: off", 0.0, 3.0),
    "lidar": P(bool, False, "fit the laser range finder (always fitted when the scenario has a [person])"),
    "lidar_rate": P(float, 25.0, "laser scans per second [Hz] (must divide 1 kHz into whole periods)", 1.0, 100.0),
    "lidar_delay": P(float, 0.02, "laser scan transport delay [s] (less than one scan interval)", 0.0, 1.0),
    "lidar_noise": P(float, 0.01, "laser range noise, 1 sigma [m]", 0.0, 1.0),
    "ground_ranger": P(bool, False, "fit the downward range finder that sees the ground (a kerb) ahead, with the laser "
                       "range finder (pr_sim.sim.ground_ranger)"),
    "lidar_dropout_start": P(float, 0.0, "a laser dropout fault: no scan reaches the controller from this time [s]",
                             0.0, 3600.0),
    "lidar_dropout_duration": P(float, 0.0, "... for this long [s] (0 = no dropout)", 0.0, 3600.0),
    "k": P(float, math.nan, "unstable-zero compensation gain k of eq. 12 [m]; nan = IMU height from the model",
           0.0, 2.0),
    "J_nominal": P(float, 2.85, "nominal roll inertia J in the observer and feed-forward [kg m^2] (paper: 2.85)",
                   0.0, 100.0, open_lo=True),
    "Kp": P(float, math.nan, "C_fb proportional gain [N m / (m/s^2)]; nan = designed default", 0.0, 1000.0),
    "Kd": P(float, math.nan, "C_fb derivative gain [N m s / (m/s^2)]; nan = designed default", 0.0, 1000.0),
    "omega_r": P(float, math.nan, "C_fb extra second-order roll-off [rad/s] (not in the paper); nan = designed "
                  "default, 0 = none", 0.0, 3000.0),
    "zeta_r": P(float, math.nan, "damping of that roll-off; nan = designed default", 0.0, 10.0, open_lo=True),
    "lift_guard_rate": P(float, math.nan, "wheel-lift guard threshold on the housing's roll rate [rad/s] (not in "
                         "the paper); nan = designed default 0.25, 0 = off", 0.0, 100.0),
    "omega_ob": P(float, math.nan, "disturbance-observer bandwidth [rad/s] (eq. 16; paper: 2 pi 2); nan = "
                  "designed default 2 pi 6", 0.0, 1000.0, open_lo=True),
    "zeta_ob": P(float, 0.95, "disturbance-observer damping (eq. 16)", 0.0, 10.0, open_lo=True),
    "omega_a": P(float, 2 * math.pi * 10.0, "C_a low-pass [rad/s] (eq. 17)", 0.0, 3000.0, open_lo=True),
    "omega_b": P(float, 2 * math.pi * 2.0, "C_b bandwidth [rad/s] (eq. 20)", 0.0, 1000.0, open_lo=True),
    "zeta_b": P(float, 0.95, "C_b damping (eq. 20)", 0.0, 10.0, open_lo=True),
    "roll_torque_limit": P(float, math.nan, "roll command limit in the controller [N m]; nan = actuator limit",
                           0.0, 1000.0),
    "roll_angle_omega_c": P(float, 2 * math.pi * 1.5, "roll-angle baseline: triple closed-loop pole [rad/s]",
                            0.0, 1000.0, open_lo=True),
    # plant
    "wheel_torque_limit": P(float, 20.0, "peak wheel torque [N m]", 0.0, 200.0),
    "roll_actuator_limit": P(float, 35.0, "peak roll-actuator torque [N m]", 0.0, 500.0),
    "roll_lock": P(bool, False, "hold the roll joint rigid (a robot without posture actuator; the roll "
                   "actuator's limit is then 0)"),
    "wheel_radius": P(float, 0.10, "TRUE tyre radius of both wheels [m] (controllers keep the nominal 0.10)",
                      0.0, 0.5, open_lo=True),
    "wheel_radius_left_scale": P(float, 1.0, "true left tyre radius / nominal (a worn or soft tyre)", 0.5, 1.5),
    "wheel_radius_right_scale": P(float, 1.0, "true right tyre radius / nominal", 0.5, 1.5),
    "payload_mass": P(float, 0.0, "baggage added to the upper body at payload_time [kg]", 0.0, 50.0),
    "payload_height": P(float, 0.55, "height of the baggage above the roll axis [m]", 0.0, 1.5),
    "payload_time": P(float, 0.0, "when the baggage is loaded [s]", 0.0, 3600.0),
    "bag": P(bool, False, "a free bag on the carrier's tray, held only by friction (pr_sim/sim/bag.py)"),
    "bag_friction": P(float, 0.4, "friction coefficient between the free bag and the tray", 0.0, 5.0),
    "bag_mass": P(float, 5.0, "mass of the free bag [kg]", 0.0, 50.0, open_lo=True),
    "initial_yaw": P(float, 0.0, "the robot's heading at t = 0, from world x toward world y [rad]",
                     -2 * math.pi, 2 * math.pi),
    # tyres and ground contact (pr_sim/sim/tyre.py)
    "tyre_stiffness": P(float, 1.75e5, "radial stiffness of each tyre [N/m] (175 kN/m: 1.0 mm static deflection; "
                        "see pr_sim/sim/tyre.py)", 1.0e4, 1.0e7),
    "tyre_damping": P(float, 1000.0, "radial damping of each tyre [N s/m] (loss factor 0.56 at the 15.7 Hz "
                      "bounce; see pr_sim/sim/tyre.py)", 0.0, 4000.0),
    "tyre_shape": P(str, "ellipsoid", "collision shape of the tyres: ellipsoid (crowned, 0.05 m wide), cylinder "
                    "(flat tread, 0.05 m wide) or sphere (radius r, 0.2 m wide: the old tyre)",
                    choices=("ellipsoid", "cylinder", "sphere")),
    "friction": P(float, 1.0, "tyre-ground friction coefficient mu (isotropic: elliptic cone)", 0.0, 3.0,
                  open_lo=True),
    # terrain (built in code with MjSpec)
    "terrain": P(str, "flat", "floor: flat, or bump (slope up, plateau, edge down)", choices=("flat", "bump")),
    "side": P(str, "left", "which wheel runs over the bump", choices=("left", "right")),
    "bump_exit": P(str, "edge", "how the bump ends: edge (straight down) or ramp (down over slope_length)",
                   choices=("edge", "ramp")),
    "height": P(float, 0.03, "bump height [m]", 0.0, 0.08, open_lo=True),
    "bump_start": P(float, 1.11, "x where the slope starts [m]", 0.0, 1000.0),
    "slope_length": P(float, 0.5, "length of the slope up [m]", 0.0, 20.0, open_lo=True),
    "plateau_length": P(float, 2.275, "length of the plateau [m]", 0.0, 100.0, open_lo=True),
    "strip_width": P(float, 0.08, "width of the uneven strip [m] (centred on the wheel's track; at most 0.10 so "
                     "the axle housing, +/-0.15 m wide, never overhangs it)", 0.06, 0.10),
    # sensors
    "accel_noise": P(float, 0.01, "accelerometer noise per sample, 1 sigma [m/s^2]", 0.0, 10.0),
    "accel_bias": P(float, 0.0, "accelerometer fixed bias, added to every axis [m/s^2] (kept with noise = false)", -10.0, 10.0),
    "accel_bias_sigma": P(float, 0.005, "accelerometer turn-on bias, 1 sigma [m/s^2]", 0.0, 10.0),
    "gyro_noise": P(float, 0.0017, "gyro noise per sample, 1 sigma [rad/s]", 0.0, 10.0),
    "gyro_bias_sigma": P(float, 2e-4, "gyro turn-on bias, 1 sigma [rad/s]", 0.0, 10.0),
    "imu_bandwidth": P(float, 0.0, "accelerometer and gyro internal low-pass corner [Hz]; 0 = none", 0.0, 500.0),
    "attitude_noise": P(float, 0.001, "attitude noise per sample, 1 sigma [rad]", 0.0, 1.0),
    "attitude_update_steps": P(int, 10, "attitude output interval in control periods (10 = 100 Hz)", 1, 1000),
    "imu_delay_steps": P(int, 0, "IMU transport delay in control periods", 0, 100),
    "encoder_counts": P(int, 122_880, "wheel encoder counts per wheel revolution", 1, 10**9),
    "noise": P(bool, True, "false = every sensor noise-free and unquantised (for analysis)"),
    # metrics
    "steady_start": P(float, 10.0, "start of the steady window for steady_* metrics [s]; = duration: no steady window (nan)", 0.0, 3600.0),
    "window_start": P(float, math.nan, "start of the window for window_* metrics [s]; nan = none", 0.0, 3600.0),
    "window_end": P(float, math.nan, "end of that window [s]", 0.0, 3600.0),
    "transient_start": P(float, math.nan, "start of the window of max_transient_a_y [s]; nan = omega_ramp_start",
                         0.0, 3600.0),
    "transient_end": P(float, math.nan, "end of that window [s]; nan = steady_start", 0.0, 3600.0),
    "isolate": P(bool, False, "run the controller in a separate process that sees only Measurements and "
                 "references (for controllers you did not write; see docs/errors.md)"),
    "isolate_timeout": P(float, 2.0, "with isolate: longest wait for the controller's answer [s]; longer ends "
                         "the run as controller-error", 0.0, 60.0, open_lo=True),
    "expect_fall": P(bool, False, "the scenario is expected to be unstable: fall or roll to the stop (e.g. k = 0)"),
}


def coerce(key: str, value: Any, from_text: bool = False) -> Any:
    """Check and convert one value; raise :class:`InputError` naming the key and the accepted range."""
    if key not in PARAMS:
        raise InputError(f"unknown parameter '{key}'{closest(key, list(PARAMS))}")
    p = PARAMS[key]
    try:
        if p.type is bool:
            if isinstance(value, bool):
                v = value
            elif from_text and str(value).lower() in ("true", "1", "yes", "false", "0", "no"):
                v = str(value).lower() in ("true", "1", "yes")
            else:
                raise ValueError
        elif p.type is int:
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise ValueError
            v = int(value) if not isinstance(value, str) else int(value.strip())
        elif p.type is float:
            if isinstance(value, bool):
                raise ValueError
            v = float(value)
        else:
            if not isinstance(value, str):
                raise ValueError
            v = value
    except (TypeError, ValueError):
        what = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}[p.type]
        rng = "" if p.type in (bool, str) else f" in {p.describe_range()}"
        raise InputError(f"parameter '{key}' must be {what}{rng}, got {value!r}") from None
    if p.type is float:
        allow_nan = math.isnan(p.default)
        if math.isnan(v) and not allow_nan or math.isinf(v):
            raise InputError(f"parameter '{key}' must be a finite number in {p.describe_range()}, got {value!r}")
    if p.type in (int, float) and not (isinstance(v, float) and math.isnan(v)):
        if (p.lo is not None and (v < p.lo or (p.open_lo and v == p.lo))) or (p.hi is not None and v > p.hi):
            raise InputError(f"parameter '{key}' = {v!r} is out of range {p.describe_range()}")
    if p.choices and v not in p.choices:
        raise InputError(f"parameter '{key}' = {v!r} is not {p.describe_range()}")
    return v


def parse_set(item: str) -> tuple[str, str]:
    """Split a ``KEY=VALUE`` command-line override."""
    if "=" not in item:
        raise InputError(f"--set expects KEY=VALUE, got '{item}'")
    k, v = item.split("=", 1)
    return k.strip(), v.strip()


def resolve(base: dict[str, Any], overrides: dict[str, Any], from_text: bool = True) -> dict[str, Any]:
    """Defaults, then the scenario's values, then the overrides; every value checked."""
    out = {k: p.default for k, p in PARAMS.items()}
    for k, v in base.items():
        out[k] = coerce(k, v)
    for k, v in overrides.items():
        out[k] = coerce(k, v, from_text=from_text)
    _cap_duration(out)
    _cross_checks(out)
    return out


MAX_DURATION_ENV = "PR_SIM_MAX_DURATION"
"""Environment variable: an upper limit on every run's duration [s] (the README test shortens long examples)."""


def _cap_duration(p: dict[str, Any]) -> None:
    text = os.environ.get(MAX_DURATION_ENV, "").strip()
    if not text:
        return
    try:
        cap = float(text)
    except ValueError:
        cap = math.nan
    if not math.isfinite(cap) or cap <= 0:
        raise InputError(f"{MAX_DURATION_ENV} must be a positive number of seconds, got {text!r}")
    p["duration"] = min(p["duration"], cap)
def control_steps(seconds: float, dt: float = 1e-3) -> int:
    """``seconds`` as a whole number of control periods, rounded half up (0.0025 s -> 3, not banker's 2)."""
    return int(math.floor(seconds / dt + 0.5 + 1e-9))


def _cross_checks(p: dict[str, Any]) -> None:
    w0, w1 = p["window_start"], p["window_end"]
    if math.isnan(w0) != math.isnan(w1):
        raise InputError("parameters 'window_start' and 'window_end' must be set together "
                         f"(got window_start = {w0}, window_end = {w1})")
    if w1 < w0:
        raise InputError(f"parameter 'window_end' = {w1} must be >= window_start = {w0}")
    if p["v_ramp_end"] < p["v_ramp_start"]:
        raise InputError(f"parameter 'v_ramp_end' = {p['v_ramp_end']} must be >= v_ramp_start = {p['v_ramp_start']}")
    if p["omega_ramp_end"] < p["omega_ramp_start"]:
        raise InputError(f"parameter 'omega_ramp_end' = {p['omega_ramp_end']} must be >= omega_ramp_start = "
                         f"{p['omega_ramp_start']}")
    n_sub = round(1e-3 / p["timestep"])
    if abs(n_sub * p["timestep"] - 1e-3) > 1e-12:
        raise InputError(f"parameter 'timestep' = {p['timestep']} does not divide the 1 ms control period "
                         "(use 0.001, 0.0005, 0.00025, ...)")
