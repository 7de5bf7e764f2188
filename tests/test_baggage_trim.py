"""The balance trim of lateral-accel-adaptive (controllers/roll_trim.py): what it sees and what it learns."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pr_sim.controllers.roll_trim import BalanceTrim, TrimParams


def test_the_static_torque_is_the_command_without_the_dither() -> None:
    """The two moving means (0.25 s and 1/7 s) remove the 4 and 7 Hz tones exactly, whatever their phase."""
    dt = 1e-3
    trim = BalanceTrim(TrimParams(), dt, 9.81)
    for k in range(2000):
        t = k * dt
        tau = 3.7 + 1.5 * math.sin(2 * math.pi * 4 * t + 0.3) + 1.5 * math.sin(2 * math.pi * 7 * t + 1.1)
        trim.update(tau, 0.0, 0.0, 0.0, 9.81, 10.0, adapt=True)
    assert trim.tau_static == pytest.approx(3.7, abs=0.01)  # 7 Hz in 143 ms: 0.1 % of a period left over


def test_standing_the_trim_learns_the_offset_cgs_torque_and_shifts_nothing(tmp_path) -> None:
    """20 kg 0.05 m to the left: the actuator holds M g y = 20 x 9.81 x 0.05 = 9.81 N m upright (the joint's
    Coulomb friction is 0.3 N m); standing, the trim must not move a_d (no turn: no IMU-vs-cg difference)."""
    from pr_sim.experiment.envelope import CONFIGURATIONS
    from pr_sim.experiment.runner import execute

    f = tmp_path / "offset.toml"
    f.write_text('description = "20 kg aside, standing"\n[params]\nduration = 4.0\nv_ref = 0.0\nomega_ref = 0.0\n'
                 'steady_start = 2.0\n[[payload]]\nt = 0.0\nmass = 20.0\nheight = 0.3\noffset_y = 0.05\n')
    run = execute(str(f), dict(CONFIGURATIONS["baggage"]), from_text=False)
    tr = run.trace
    late = tr["t"] > 2.0
    assert run.metrics["status"] == "ok"
    assert float(np.mean(tr["trim_tau"][late])) == pytest.approx(20 * 9.81 * 0.05, abs=0.5)
    assert np.all(tr["trim_a_d"] == 0.0)
    assert abs(float(np.mean(tr["roll"][late] - tr["roll_balance"][late]))) <= 0.002
