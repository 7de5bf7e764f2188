"""Rerun recordings of pr-sim runs: the robot in 3D beside the paper's plots.

:func:`write_recording` turns one or several :class:`RunRecord` (one per
controller variant) into a single Rerun ``.rrd`` file, headless by default,
and optionally streams the same data to a viewer. Everything is sent in
columns (``RecordingStream.send_columns``): there is no per-step ``log`` call,
so a 16 s run at 1 kHz costs a few tens of milliseconds to write. The file is
written where it is asked to be; atomic output goes through :mod:`pr_sim.io.atomic`.

Entity layout (``{run}`` is the run's name, escaped for entity paths)::

    /                                     ViewCoordinates RIGHT_HAND_Z_UP (static)
    /{run}/world                          Transform3D: the run's offset (static)
    /{run}/world/bodies/{body}            Transform3D over sim_time (world pose)
    /{run}/world/bodies/{body}/geom_{g}   Transform3D (geom in body) + shape (static)
    /{run}/world/bodies/world/geom_{g}    floor / terrain at their world pose (static)
    /{run}/world/path                     LineStrips3D: base_x, base_y on the floor (static)
    /{run}/world/accel/centripetal        Arrows3D over sim_time at the IMU: a_cg
    /{run}/world/accel/lateral            Arrows3D over sim_time at the IMU: a_y * y'
    /follow                               Transform3D over sim_time: run 0's axle centre (the 3D view's origin)
    /plots/{plot}/{run}                   Scalars over sim_time, one line per column
    /plots/{plot}/marks/{j}               Scalars: a marked time window of the layout (NaN outside it)

Body and geom names come from the model (``body_{i}`` / ``geom_{i}`` when
unnamed). All runs share the world frame by default (``spacing=0``), so the
variants' robots and paths overlay; pass ``spacing`` [m] to set them side by
side along world y.

Units: SI throughout (s, m, rad, rad/s, m/s^2, N, N m). Time is the
``sim_time`` duration timeline, sent as integer nanoseconds.

Modules: :mod:`.record` (the run record), :mod:`.geometry` (model -> shapes),
:mod:`.plots` (sending the plots of a :class:`pr_sim.io.panels.Layout`), :mod:`.blueprint`
(the view layout), :mod:`.stream` (streams, sinks, sending), :mod:`.viewer` (starting or
finding a viewer), :mod:`.screenshot` (a headless picture of a recording).
"""
from __future__ import annotations

from pr_sim.io.recording.blueprint import build_blueprint
from pr_sim.io.recording.plots import OTHER_PLOTS, PAPER_PLOTS, PlotSpec, SeriesSpec
from pr_sim.io.recording.record import TIMELINE, RunRecord
from pr_sim.io.recording.stream import ACCEL_ARROW_SCALE, grpc_url, write_recording

__all__ = [
    "RunRecord",
    "PlotSpec",
    "SeriesSpec",
    "PAPER_PLOTS",
    "OTHER_PLOTS",
    "TIMELINE",
    "ACCEL_ARROW_SCALE",
    "build_blueprint",
    "grpc_url",
    "write_recording",
]
