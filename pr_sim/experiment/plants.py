"""The linearised MuJoCo roll plants the analysis and the gain design use (Fig. 7).

An operating point is reached by simulating a scenario (straight drive or turn 1)
with the sensors noise-free, and the plant is then linearised there by
:func:`pr_sim.design.linearize.closed_loop_roll_plant`. These are experiments, so they
live here, above :mod:`pr_sim.design`, which only does the mathematics.
"""
from __future__ import annotations

import functools
from typing import Any

import control as ct

from pr_sim.design.analysis import PlantCase, drop_hidden_modes, paper_cases
from pr_sim.design.linearize import OPERATING_POINTS, RollPlant, closed_loop_roll_plant
from pr_sim.experiment.assembly import build
from pr_sim.experiment.params import PARAMS, resolve
from pr_sim.interface import RobotInfo
from pr_sim.status import Status


def roll_operating_point(operating_point: str = "straight", t_op: float = 12.0,
                         roll_controller: str = "roll-angle", **overrides: Any) -> RollPlant:
    """The roll plant at ``operating_point`` after ``t_op`` seconds, with where it was linearised."""
    if operating_point not in OPERATING_POINTS:
        raise ValueError(f"operating_point must be one of {', '.join(OPERATING_POINTS)}")
    p = resolve({}, {**OPERATING_POINTS[operating_point], "duration": t_op, "noise": False,
                     "roll_controller": roll_controller, **overrides}, from_text=False)
    sim = build(p)
    res = sim.run()
    if res.status != Status.OK:
        raise RuntimeError(f"reaching the operating point failed: {res.status} {res.reason}")
    return closed_loop_roll_plant(sim, res, operating_point)


def roll_plant(operating_point: str = "straight", **overrides: Any) -> ct.StateSpace:
    """The roll loop's plant: discrete, tau_roll -> [a_y, gyro_x] (see :mod:`pr_sim.design.linearize`).

    It keeps one marginal mode near z = 1: the heading, which the world-frame
    velocity coordinates of the free joint couple weakly to the rest.
    """
    return roll_operating_point(operating_point, **overrides).sys


@functools.lru_cache(maxsize=8)
def mujoco_plant(operating_point: str = "straight",
                 roll_controller: str = "lateral-accel") -> ct.StateSpace:
    """The linearised MuJoCo roll plant tau -> [a_y, gyro_x] (pr_sim.design.linearize.roll_plant).

    The operating point (steady straight drive or turn 1) is reached by
    simulating with ``roll_controller``: the lateral-acceleration loop
    itself by default, so the turn is linearised at the lean this
    controller settles to. Cached: each call simulates 12 s.
    """
    plant = roll_plant(operating_point, roll_controller=roll_controller)
    return getattr(plant, "sys", plant)


def simulator_J_nominal() -> float:
    """The nominal J the simulator gives C_roll by default (parameter J_nominal, the paper's 2.85)."""
    return float(PARAMS["J_nominal"].default)


def mujoco_robot_info() -> RobotInfo:
    """Model-derived RobotInfo of the default scene (pr_sim.sim.model)."""
    from pr_sim.sim.model import compile_spec, load_spec, robot_info

    return robot_info(compile_spec(load_spec()))


def plant_cases(include_mujoco: bool = True) -> list[PlantCase]:
    """Paper model, paper model with HF feed-through and (if present) MuJoCo straight/turn."""
    return paper_cases() + (mujoco_cases() if include_mujoco else [])


def mujoco_cases(J_nominal: float | str | None = "simulator") -> list[PlantCase]:
    """Linearised MuJoCo plants (straight, turn) with the model's RobotInfo.

    J_nominal "simulator" (default): the simulator's default nominal J (the
    paper's 2.85, below the model's 3.21), as `pr-sim run` gives the
    controller; None: the model's roll inertia; a number: that value.
    """
    robot = mujoco_robot_info()
    j = simulator_J_nominal() if J_nominal == "simulator" else J_nominal
    cases = []
    for op in ("straight", "turn"):
        plant, dropped = drop_hidden_modes(mujoco_plant(op))
        cases.append(PlantCase(f"mujoco_{op}", plant, robot, j, tuple(dropped)))
    return cases


def design_cases() -> list[PlantCase]:
    """The plants the roll-gain design must hold on: MuJoCo straight drive and turn 1."""
    return mujoco_cases()
