"""The plant as built for one run: tyres, friction, terrain and the robot's initial pose.

:func:`pr_sim.experiment.assembly.build` calls these at fixed points so the
assembly code stays a list of steps:

* :func:`configure_tyres` before compiling (tyre shape and impedance, elliptic
  cone), :func:`add_terrain` before compiling the plant (the scenario's terrain);
* :func:`finish_model` after compiling (tyre solref from the compiled inverse
  masses, in N/m and N s/m; again after a payload's ``mj_setConst``);
* :func:`place_robot` on the initial state (heading ``initial_yaw``, resting
  on its deflected tyres on whatever ground lies under each wheel).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from pr_sim.sim.model import TYRE_LEFT, TYRE_RIGHT, Handles
from pr_sim.sim.tyre import TyreParams, configure_spec as configure_tyres_spec, set_contact_params, static_deflection


def tyre_params(p: dict[str, Any]) -> TyreParams:
    """The tyre model of resolved scenario parameters ``p``."""
    return TyreParams(stiffness=p["tyre_stiffness"], damping=p["tyre_damping"], friction=p["friction"],
                      shape=p["tyre_shape"])


def configure_tyres(spec: mujoco.MjSpec, p: dict[str, Any]) -> None:
    """Tyre shape, impedance and friction, elliptic cone (before compiling; nominal model and plant)."""
    configure_tyres_spec(spec, tyre_params(p), (TYRE_LEFT, TYRE_RIGHT))


def add_terrain(spec: mujoco.MjSpec, p: dict[str, Any], terrain: Sequence[dict[str, Any]] = (),
                tread: float = 0.4) -> None:
    """The terrain of the shorthand parameters and of the validated ``[[terrain]]`` tables (plant only)."""
    from pr_sim.sim.terrain_library import add_features, features_from_params

    feats = list(features_from_params(p)) + list(terrain)
    if feats:
        from pr_sim.sim.terrain_library import validate

        validate(feats, "terrain")  # the shorthand bump and the tables together: no overlap
        add_features(spec, feats, tread=tread, friction=p["friction"])


def finish_model(m: mujoco.MjModel, h: Handles, p: dict[str, Any]) -> None:
    """After compiling (and after any mj_setConst): tyre solref in N/m, N s/m; terrain contacts that carry it."""
    tyre = tyre_params(p)
    set_contact_params(m, h, tyre)
    from pr_sim.sim.terrain_library import set_terrain_contact_params

    set_terrain_contact_params(m, h, tyre)


def place_robot(m: mujoco.MjModel, d: mujoco.MjData, h: Handles, p: dict[str, Any],
                radii: dict[str, float], tread: float, locked: bool) -> None:
    """Initial pose: heading ``initial_yaw``, axle at the height of its deflected tyres on the ground below.

    Overrides the height and tilt set before; the forward speed keeps its
    magnitude along the new heading.
    """
    from pr_sim.sim.terrain_library import ground_height

    qa, va = h.qadr_root, h.vadr_root
    total = float(np.sum(m.body_mass))
    defl = static_deflection(total, tyre_params(p), float(-m.opt.gravity[2]))
    yaw = p["initial_yaw"]
    c, s = math.cos(yaw), math.sin(yaw)
    half = tread / 2
    zl = ground_height(m, -s * half, c * half) + radii["left"] - defl
    zr = ground_height(m, s * half, -c * half) + radii["right"] - defl
    tilt = math.asin(max(-1.0, min(1.0, (zl - zr) / tread)))
    d.qpos[qa + 2] = 0.5 * (zl + zr)
    q_tilt = np.array([math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0])
    q_yaw = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, q_yaw, q_tilt)
    d.qpos[qa + 3:qa + 7] = q
    d.qpos[h.qadr_roll] = -tilt if not locked else 0.0
    v0 = float(d.qvel[va])
    d.qvel[va:va + 2] = (v0 * c, v0 * s)
