"""One run buffered for recording (:class:`RunRecord`), its checks, and where it goes in the file.

A run's entities live under :func:`world_root` (``/{run}/world``) and its
samples on the ``sim_time`` duration timeline (:data:`TIMELINE`), stamped in
integer nanoseconds.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import rerun as rr

if TYPE_CHECKING:
    from pr_sim.io.panels import Layout

TIMELINE = "sim_time"
"""Name of the Rerun timeline (a duration, in ns)."""
FOLLOW_ENTITY = "/follow"
"""A frame that moves with the first run's axle centre (translation only): the 3D view's origin."""
PATH_LIFT = 0.004
"""Height of the drawn floor path above z = 0 [m], so it is not hidden by the floor."""


@dataclass(frozen=True)
class RunRecord:
    """One simulated run, buffered for recording.

    ``trace`` holds (T,) float64 columns in SI units (see the module's
    ``PAPER_PLOTS`` / ``OTHER_PLOTS`` for the names plotted; ``a_d`` is
    optional, and any missing column is simply left out of the recording).
    """

    name: str
    """Variant label, e.g. ``"lateral-accel"``; used in entity paths."""
    model: mujoco.MjModel
    """The compiled model that was simulated."""
    t: np.ndarray
    """(T,) float64 time of each control step [s]."""
    body_pos: np.ndarray
    """(Tp, nbody, 3) world body positions ``MjData.xpos`` at ``t[::pose_stride]`` [m]."""
    body_quat: np.ndarray
    """(Tp, nbody, 4) world body quaternions ``MjData.xquat`` (w, x, y, z)."""
    pose_stride: int
    """Body poses are stored every ``pose_stride`` control steps."""
    trace: Mapping[str, np.ndarray]
    """(T,) float64 columns by name (SI units)."""
    layout: Layout | None = None
    """The panels to show (:func:`pr_sim.io.panels.layout_for`); None: the paper's Fig. 8 panels.
    With several runs, the first run's layout is used."""
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)
    """What the world recorded: the laser scans (see :mod:`pr_sim.io.recording.follow`); empty if none."""


# --------------------------------------------------------------------------
# Where a run goes: entity root, timeline, floor path
# --------------------------------------------------------------------------


def world_root(name: str) -> str:
    """Entity path of a run's world frame, ``/{run}/world`` (the name escaped)."""
    return f"/{rr.escape_entity_path_part(name)}/world"


def time_ns(t: np.ndarray) -> np.ndarray:
    """Seconds (float) -> ``timedelta64[ns]`` integer nanoseconds (rounded)."""
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64).view("timedelta64[ns]")


def time_column(ns: np.ndarray) -> rr.TimeColumn:
    """A ``sim_time`` duration column from ``timedelta64[ns]`` stamps."""
    return rr.TimeColumn(TIMELINE, duration=ns)


def base_points(run: RunRecord) -> np.ndarray | None:
    """Floor path of the axle centre (T, 3) [m] at z = PATH_LIFT, or None."""
    if "base_x" not in run.trace or "base_y" not in run.trace:
        return None
    bx = np.asarray(run.trace["base_x"], dtype=np.float64)
    pts = np.empty((bx.size, 3))
    pts[:, 0] = bx
    pts[:, 1] = run.trace["base_y"]
    pts[:, 2] = PATH_LIFT
    return pts


# --------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------


def _pose_count(run: RunRecord) -> int:
    """Number of pose samples implied by ``len(t)`` and ``pose_stride``."""
    return -(-len(run.t) // int(run.pose_stride))


def _check_run(run: RunRecord) -> None:
    """Raise ValueError if the run's arrays do not fit together."""
    T = len(run.t)
    nbody = run.model.nbody
    if run.pose_stride < 1:
        raise ValueError(f"run {run.name!r}: pose_stride must be >= 1")
    if T < 1 or np.shape(run.t) != (T,):
        raise ValueError(f"run {run.name!r}: t must be a non-empty (T,) array")
    tp = run.body_pos.shape[0]
    if run.body_pos.shape[1:] != (nbody, 3) or run.body_quat.shape != (tp, nbody, 4):
        raise ValueError(f"run {run.name!r}: body_pos/body_quat must be (Tp, {nbody}, 3/4), got "
                         f"{run.body_pos.shape} / {run.body_quat.shape}")
    if tp < 1 or tp > _pose_count(run):
        raise ValueError(f"run {run.name!r}: {tp} poses but t[::{run.pose_stride}] has {_pose_count(run)} stamps")
    for key, col in run.trace.items():
        if np.shape(col) != (T,):
            raise ValueError(f"run {run.name!r}: trace column {key!r} has shape {np.shape(col)}, expected ({T},)")


def check_runs(runs: Sequence[RunRecord]) -> None:
    """Validate every run and that names are unique and non-empty."""
    if not runs:
        raise ValueError("write_recording needs at least one RunRecord")
    names = [r.name for r in runs]
    if any(not n for n in names) or len(set(names)) != len(names) or "plots" in names:
        raise ValueError(f"run names must be unique, non-empty and not 'plots', got {names}")
    for run in runs:
        _check_run(run)
