"""The whole control system of Fig. 4: R, C_WIP, C_omega, Q and a pluggable C_roll."""
from __future__ import annotations

import math

import numpy as np

from pr_sim.controllers.mixer import mix
from pr_sim.controllers.reference import roll_reference
from pr_sim.controllers.wip import WipController
from pr_sim.controllers.yaw_rate import YawRateController
from pr_sim.interface import Command, Measurements, References, RobotInfo, RollController


class Fig4Controller:
    """Controller protocol implementation wiring the blocks of Fig. 4.

    ``probe`` holds internal signals recorded into the trace each step
    (names in ``probe_names``): the roll reference, the roll block's a_d if
    it has one, and the encoder estimates of v and omega.
    """

    probe_names = ("roll_ref", "a_d", "v_est", "omega_est")

    def __init__(self, wip: WipController, yaw: YawRateController, roll: RollController) -> None:
        self.wip, self.yaw, self.roll = wip, yaw, roll
        self.probe = np.zeros(len(self.probe_names))

    def reset(self, robot: RobotInfo) -> None:
        self.robot = robot
        self.wip.reset()
        self.yaw.reset()
        self.roll.reset(robot)
        self._has_ad = hasattr(self.roll, "a_d")
        self._r, self._d, self._g = robot.wheel_radius, robot.tread, robot.g

    def update(self, meas: Measurements, ref: References, out: Command) -> None:
        theta_ref = roll_reference(ref.v_ref, ref.omega_ref, self._g)
        tau_v = self.wip.update(meas, ref.v_ref)
        tau_w = self.yaw.update(meas, ref.omega_ref)
        out.tau_left, out.tau_right = mix(tau_v, tau_w, self._r, self._d)
        out.tau_roll = self.roll.update(meas, theta_ref)
        p = self.probe
        p[0] = theta_ref
        p[1] = self.roll.a_d if self._has_ad else math.nan
        p[2] = self.wip.v
        p[3] = self.yaw.omega
