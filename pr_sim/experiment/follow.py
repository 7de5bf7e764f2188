"""The person and the range finder of a scenario: from its ``[person]`` table and parameters to a World."""
from __future__ import annotations

from typing import Any

import mujoco

from pr_sim.errors import InputError
from pr_sim.sim.ground_ranger import GroundRanger, GroundRangerParams
from pr_sim.sim.lidar import Lidar, LidarParams
from pr_sim.sim.loop import CONTROL_DT
from pr_sim.sim.model import Handles
from pr_sim.sim.person import Person, PersonPath, PersonSpec, build_path
from pr_sim.sim.world import World


def lidar_params(p: dict[str, Any]) -> LidarParams:
    """The range finder's settings from the run's parameters (refused if its timing does not fit the loop)."""
    steps = 1.0 / (p["lidar_rate"] * CONTROL_DT)
    if abs(steps - round(steps)) > 1e-9:
        raise InputError(f"parameter 'lidar_rate' = {p['lidar_rate']:g} Hz is not a whole number of 1 ms "
                         "control periods per scan (use 25, 40, 20, ...)")
    delay = round(p["lidar_delay"] / CONTROL_DT)
    if delay >= round(steps):
        raise InputError(f"parameter 'lidar_delay' = {p['lidar_delay']:g} s must be shorter than one scan "
                         f"interval ({round(steps) * CONTROL_DT:g} s)")
    return LidarParams(interval_steps=round(steps), delay_steps=delay, range_noise=p["lidar_noise"])


def build_world(p: dict[str, Any], person: PersonSpec | None, m: mujoco.MjModel, h: Handles,
                n_steps: int) -> tuple[PersonPath | None, World | None]:
    """(the person's path, the world) for a compiled model with the person's bodies (if any) in it."""
    path = build_path(person) if person is not None else None
    if path is None and not p["lidar"]:
        return None, None
    lidar = Lidar(lidar_params(p), m, h.upper, n_steps, p["seed"])
    d0 = round(p["lidar_dropout_start"] / CONTROL_DT)
    dropout = (d0, d0 + round(p["lidar_dropout_duration"] / CONTROL_DT)) if p["lidar_dropout_duration"] > 0 else (-1, -1)
    ground = GroundRanger(GroundRangerParams(), h.upper, p["seed"]) if p["ground_ranger"] else None
    return path, World(Person(path, m) if path is not None else None, lidar, CONTROL_DT, dropout=dropout, ground=ground)
