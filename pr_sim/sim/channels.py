"""Names of the sensor channels (a light module: scenario checks import it without numpy or MuJoCo)."""
from __future__ import annotations

IMU_CHANNELS = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "att_roll", "att_pitch")
"""IMU channel order in the sensor model's internal vectors."""
MEAS_FIELDS = IMU_CHANNELS + ("wheel_angle_left", "wheel_angle_right", "roll_joint_angle",
                              "wheel_speed_left", "wheel_speed_right", "roll_joint_speed")
"""Columns of the recorded measurement array, in :class:`pr_sim.interface.Measurements` order (after ``t``)."""
FAULT_KINDS = ("dropout", "freeze", "spike")
"""Sensor faults a scenario can inject."""
FAULT_CHANNELS = IMU_CHANNELS + ("wheel_speed_left", "wheel_speed_right")
"""Channels a sensor fault can act on."""
