"""What following a person adds to a recording: the laser scans, the follower's track, the person's path.

The person's body needs nothing here: its mocap bodies are geoms of the
model, drawn from the body poses like the robot's. Entities, under the
run's world root:

* ``scan``: the returns of each scan as points, at the scanner's true pose
  when the scan was taken (on the ``sim_time`` timeline at its stamp);
* ``track``: the follower's estimate of the person (from ``track_x``,
  ``track_y``, which are in the frame the robot started in), as a point
  over time, and ``track/path`` its trail;
* ``person_path``: the person's true hip path (static line strip).
"""
from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr

from pr_sim.io.recording.record import RunRecord, time_column, time_ns

SCAN_COLOR = (255, 40, 40)
TRACK_COLOR = (40, 200, 255)
PERSON_PATH_COLOR = (230, 150, 40)


def _scan_points(ex: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """All returns as world points (n, 3) and the count per scan."""
    ranges, ang = ex["scan_ranges"], ex["scan_angles"]
    dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
    pts, counts = [], []
    for i in range(len(ranges)):
        ok = np.isfinite(ranges[i])
        R = ex["scan_xmat"][i].reshape(3, 3)
        p = ex["scan_origin"][i] + (dirs[ok] * ranges[i][ok, None]) @ R.T
        pts.append(p)
        counts.append(int(ok.sum()))
    return (np.concatenate(pts) if pts else np.zeros((0, 3))), np.asarray(counts)


def _odom_to_world(run: RunRecord, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Points of the frame the robot started in -> world (z on the floor)."""
    tr = run.trace
    x0, y0 = float(tr["base_x"][0]), float(tr["base_y"][0])
    base = max(0, mujoco.mj_name2id(run.model, mujoco.mjtObj.mjOBJ_BODY, "base"))
    q = run.body_quat[0, base]
    yaw = np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([x0 + c * x - s * y, y0 + s * x + c * y, np.full_like(x, 0.01)], axis=1)


def send_follow(rec: rr.RecordingStream, root: str, run: RunRecord) -> None:
    """Scans, track and the person's path of one run (nothing if the run had none)."""
    ex = run.extras
    if ex.get("scan_stamp") is not None and len(ex["scan_stamp"]):
        pts, counts = _scan_points(ex)
        rec.log(f"{root}/scan", rr.Points3D.from_fields(colors=[SCAN_COLOR], radii=[0.02]), static=True)
        rec.send_columns(f"{root}/scan", indexes=[time_column(time_ns(ex["scan_stamp"]))],
                         columns=rr.Points3D.columns(positions=pts.astype(np.float32)).partition(counts))
    tr = run.trace
    if "track_x" in tr and "track_y" in tr:
        idx = np.arange(0, len(run.t), run.pose_stride)
        w = _odom_to_world(run, np.asarray(tr["track_x"])[idx], np.asarray(tr["track_y"])[idx])
        rec.log(f"{root}/track", rr.Points3D.from_fields(colors=[TRACK_COLOR], radii=[0.05]), static=True)
        rec.send_columns(f"{root}/track", indexes=[time_column(time_ns(run.t[idx]))],
                         columns=rr.Points3D.columns(positions=w.astype(np.float32)))
        rec.log(f"{root}/track/path", rr.LineStrips3D([w.astype(np.float32)], colors=[TRACK_COLOR], radii=[0.008]),
                static=True)
    if "person_x" in tr:
        idx = np.arange(0, len(run.t), run.pose_stride)
        p = np.stack([np.asarray(tr["person_x"])[idx], np.asarray(tr["person_y"])[idx],
                      np.full(len(idx), 0.006)], axis=1)
        rec.log(f"{root}/person_path", rr.LineStrips3D([p.astype(np.float32)], colors=[PERSON_PATH_COLOR],
                                                       radii=[0.006]), static=True)
