"""The whole control system of Fig. 4: R, C_WIP, C_omega, Q and a pluggable C_roll, wired as a diagram."""
from __future__ import annotations

from pr_sim.controllers.mixer import Mixer
from pr_sim.controllers.reference import ReferenceGenerator
from pr_sim.controllers.wip import WipController
from pr_sim.controllers.yaw_rate import YawRateController
from pr_sim.interface import (Block, Command, Measurements, PreviewUser, References, RobotInfo, RollController,
                              signals_of)


class Fig4Controller:
    """The :class:`~pr_sim.interface.Controller` of Fig. 4, made of blocks of one protocol.

    Signal flow per control period: with a follower (a person to follow), it
    maps the measurements (the laser scan among them) to the references
    (v_ref, omega_ref and a preview of them) that replace the scenario's; R maps (v_ref, omega_ref) to theta_ref
    (eq. 2); C_WIP maps v_ref to tau_v; C_omega maps omega_ref to tau_omega;
    Q mixes them into (tau_L, tau_R) (eq. 1); C_roll maps theta_ref to
    tau_roll. ``signals`` is every block's signals in that order, and
    ``probe`` their values after the last update.
    """

    def __init__(self, wip: WipController, yaw: YawRateController, roll: RollController,
                 reference: ReferenceGenerator | None = None, mixer: Mixer | None = None,
                 follower: Block | None = None) -> None:
        self.reference = reference or ReferenceGenerator()
        self.wip, self.yaw, self.roll = wip, yaw, roll
        self.mixer = mixer or Mixer()
        self.follower = follower
        """The block that makes the references when the robot follows a person (None: the scenario's own)."""
        self.blocks = ((follower,) if follower is not None else ()) + (self.reference, self.wip, self.yaw,
                                                                        self.mixer, self.roll)
        self.signals = tuple(s for b in self.blocks for s in signals_of(b))
        self.probe = [0.0] * len(self.signals)
        self._slices: tuple[tuple[object, int, int], ...] = ()
        self._wip_preview = isinstance(wip, PreviewUser)
        self._roll_preview = isinstance(roll, PreviewUser)
        """C_roll takes a preview of the references (:class:`~pr_sim.interface.Preview`)."""

    def reset(self, robot: RobotInfo) -> None:
        for b in self.blocks:
            b.reset(robot)
        spans, i = [], 0
        for b in self.blocks:
            n = len(signals_of(b))
            if n:
                spans.append((b, i, i + n))
            i += n
        self._slices = tuple(spans)

    def update(self, meas: Measurements, ref: References, out: Command) -> None:
        if self.follower is not None:
            ref = self.follower.update(meas, ref)
        theta_ref = self.reference.update(meas, ref)
        if self._wip_preview:
            self.wip.preview = ref.preview
        tau_v = self.wip.update(meas, ref.v_ref)
        tau_w = self.yaw.update(meas, ref.omega_ref)
        out.tau_left, out.tau_right = self.mixer.update(meas, (tau_v, tau_w))
        if self._roll_preview:
            self.roll.preview = ref.preview
        out.tau_roll = self.roll.update(meas, theta_ref)
        p = self.probe
        for b, i, j in self._slices:
            p[i:j] = b.probe
