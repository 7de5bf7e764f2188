"""Sensor and actuator faults as scenario disturbances: the run ends cleanly, torques stay bounded."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pr_sim.experiment.runner import execute

BASE = """description = "fault injection test"
[params]
duration = 7.0
v_ref = 1.0
steady_start = 6.0
"""


def _scenario(tmp_path: Path, name: str, block: str) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(BASE + block)
    return p


SENSOR = [(ch, kind) for ch in ("acc_y", "gyro_x", "att_roll", "att_pitch", "wheel_speed_left")
          for kind in ("dropout", "freeze", "spike")]


@pytest.mark.parametrize("channel,fault", SENSOR)
def test_sensor_fault_ends_cleanly(tmp_path: Path, channel: str, fault: str) -> None:
    mag = {"acc_y": 30.0, "gyro_x": 2.0, "att_roll": 0.3, "att_pitch": 0.3, "wheel_speed_left": 50.0}[channel]
    sc = _scenario(tmp_path, f"{channel}-{fault}", f"""
[[disturbances]]
kind = "sensor"
channel = "{channel}"
fault = "{fault}"
t = 4.0
duration = {0.003 if fault == "spike" else 0.2}
magnitude = {mag}
""")
    run = execute(str(sc), {}, from_text=False)
    assert run.metrics["status"] in ("ok", "fell")  # it may fall; the run must end cleanly
    tau = np.column_stack([run.trace["tau_left"], run.trace["tau_right"], run.trace["tau_roll"]])
    assert np.all(np.isfinite(tau))
    assert np.max(np.abs(tau[:, 2])) <= 35.0 + 1e-9 and np.max(np.abs(tau[:, :2])) <= 20.0 + 1e-9
    # the fault is really injected: the measured channel departs from its neighbour samples
    col = {"acc_y": "acc_y", "gyro_x": "gyro_x", "att_roll": "att_roll", "att_pitch": "att_pitch",
           "wheel_speed_left": "wheel_speed_left"}[channel]
    from pr_sim.sim.sensors import MEAS_FIELDS

    meas = run.result.meas[:, MEAS_FIELDS.index(col)]
    k = 4001
    if fault == "dropout":
        assert meas[k] == 0.0
    elif fault == "freeze":
        assert meas[k] == meas[k + 50]
    else:
        assert abs(meas[4000] - meas[3990]) > 0.5 * mag


@pytest.mark.parametrize("actuator,fault,mag", [("roll", "stuck", 0.0), ("roll", "saturated", 35.0),
                                                ("roll", "limited", 2.0), ("left", "stuck", 0.0),
                                                ("right", "saturated", -20.0)])
def test_actuator_fault_ends_cleanly(tmp_path: Path, actuator: str, fault: str, mag: float) -> None:
    sc = _scenario(tmp_path, f"{actuator}-{fault}", f"""
[[disturbances]]
kind = "actuator"
actuator = "{actuator}"
fault = "{fault}"
t = 4.0
duration = 0.3
magnitude = {mag}
""")
    run = execute(str(sc), {}, from_text=False)
    assert run.metrics["status"] in ("ok", "fell")
    col = {"roll": "tau_roll", "left": "tau_left", "right": "tau_right"}[actuator]
    tau = run.trace[col]
    assert np.all(np.isfinite(tau))
    k0, k1 = 4000, 4299
    if run.result.n > k1:
        seg = tau[k0:k1]
        if fault == "stuck":
            assert np.all(seg == seg[0])
        elif fault == "saturated":
            assert np.all(seg == mag)
        else:
            assert np.max(np.abs(seg)) <= mag + 1e-12


def test_unknown_fault_is_refused(tmp_path: Path) -> None:
    from pr_sim.errors import InputError

    sc = _scenario(tmp_path, "bad", """
[[disturbances]]
kind = "sensor"
channel = "acc_q"
fault = "dropout"
t = 1.0
duration = 0.1
""")
    with pytest.raises(InputError, match="channel"):
        execute(str(sc), {}, from_text=False)
