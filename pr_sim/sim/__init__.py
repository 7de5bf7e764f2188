"""The plant: the MJCF model, sensors, actuators, the 1 kHz loop, terrain, disturbances and ground truth.

Nothing here imports the experiment, io or cli layers."""
