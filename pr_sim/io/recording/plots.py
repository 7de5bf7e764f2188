"""The plots of a recording: which trace columns go where, in which colour, and sending them.

:data:`PAPER_PLOTS` are the paper's panels (a), (b), (c); :data:`OTHER_PLOTS`
are shown in tabs. Each run's lines of one plot are one ``Scalars`` column
group at ``/plots/{plot}/{run}``; run ``k`` gets a shade of the run-0 colour
(:func:`shade`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr

from pr_sim.io.recording.record import RunRecord


@dataclass(frozen=True)
class SeriesSpec:
    """One line of a plot: a trace column, its legend label and its colour."""

    column: str
    label: str
    color: tuple[int, int, int]


@dataclass(frozen=True)
class PlotSpec:
    """One time-series view: entity ``/plots/{key}/{run}`` and its title (with units)."""

    key: str
    title: str
    series: tuple[SeriesSpec, ...]
    legend: str = "RightBottom"
    """Corner of the legend (a ``rrb.Corner2D`` member name)."""


_RED = (228, 26, 28)
_BLUE = (55, 126, 230)
_GREEN = (77, 175, 74)
_ORANGE = (255, 140, 0)
_GREY = (170, 170, 170)

PAPER_PLOTS: tuple[PlotSpec, ...] = (
    PlotSpec("wheel_speed", "(a) wheel angular velocity [rad/s]", (
        SeriesSpec("wheel_speed_left", "left wheel", _RED),
        SeriesSpec("wheel_speed_right", "right wheel", _BLUE),
    )),
    PlotSpec("roll", "(b) roll angle [rad]", (
        SeriesSpec("roll_balance", "roll_balance", _GREEN),
        SeriesSpec("roll_ref", "roll_ref", _RED),
        SeriesSpec("roll", "roll", _BLUE),
    ), legend="LeftBottom"),
    PlotSpec("lateral_accel", "(c) lateral acceleration [m/s^2]", (
        SeriesSpec("a_d", "a_d", _ORANGE),
        SeriesSpec("a_y_true", "a_y true", _GREY),
        SeriesSpec("a_y", "a_y (IMU)", _BLUE),
    ), legend="LeftBottom"),
)
"""The three panels of the paper's Fig. 8 / Fig. 9 (lines listed bottom to top: the
paper's main signal is drawn last, on top)."""

OTHER_PLOTS: tuple[PlotSpec, ...] = (
    PlotSpec("pitch", "pitch angle [rad]", (SeriesSpec("pitch", "pitch", _BLUE),)),
    PlotSpec("torque", "torques [N m]", (
        SeriesSpec("tau_left", "tau_left", _RED),
        SeriesSpec("tau_right", "tau_right", _BLUE),
        SeriesSpec("tau_roll", "tau_roll", _GREEN),
    )),
    PlotSpec("normal_force", "wheel normal forces [N]", (
        SeriesSpec("fz_left", "fz_left", _RED),
        SeriesSpec("fz_right", "fz_right", _BLUE),
    )),
    PlotSpec("speed", "forward speed [m/s]", (
        SeriesSpec("v", "v", _BLUE),
        SeriesSpec("v_ref", "v_ref", _RED),
    )),
    PlotSpec("yaw_rate", "yaw rate [rad/s]", (
        SeriesSpec("omega", "omega", _BLUE),
        SeriesSpec("omega_ref", "omega_ref", _RED),
    )),
)
"""The other series, shown in tabs."""


def shade(color: tuple[int, int, int], k: int) -> tuple[int, int, int]:
    """Colour of run ``k`` for a signal whose run-0 colour is ``color``.

    Odd runs are lighter, even runs (k >= 2) darker, so variants on the same
    plot stay distinguishable and keep the paper's hue.
    """
    if k == 0:
        return color
    level = (k + 1) // 2
    if k % 2:
        s = 1.0 - 0.5 ** level  # 0.5, 0.75, ...
        mixed = [c + (255 - c) * s * 0.8 for c in color]
    else:
        s = 1.0 - 0.6 ** level  # 0.4, 0.64, ...
        mixed = [c * (1.0 - s) for c in color]
    return tuple(int(round(c)) for c in mixed)  # type: ignore[return-value]


def _plot_entity(spec: PlotSpec, run_name: str) -> str:
    """Entity path of one run's lines in one plot."""
    return f"/plots/{spec.key}/{rr.escape_entity_path_part(run_name)}"


def _send_plot(rec: rr.RecordingStream, spec: PlotSpec, run: RunRecord, k: int, times: rr.TimeColumn) -> None:
    """One Scalars column group (all present lines of one plot) + static SeriesLines styling."""
    present = [s for s in spec.series if s.column in run.trace]
    if not present:
        return
    entity = _plot_entity(spec, run.name)
    suffix = f" [{run.name}]"
    rec.log(entity, rr.SeriesLines(colors=[shade(s.color, k) for s in present],
                                   names=[s.label + suffix for s in present],
                                   widths=[2.0 if k == 0 else 1.5] * len(present)), static=True)
    if len(present) == 1:
        values = np.asarray(run.trace[present[0].column], dtype=np.float64)
    else:
        values = np.column_stack([np.asarray(run.trace[s.column], dtype=np.float64) for s in present])
    rec.send_columns(entity, indexes=[times], columns=rr.Scalars.columns(scalars=values))


def send_plots(rec: rr.RecordingStream, run: RunRecord, k: int, times: rr.TimeColumn) -> None:
    """Every plot's lines of run ``k`` (paper panels, then the others), stamped with ``times``."""
    for spec in PAPER_PLOTS + OTHER_PLOTS:
        _send_plot(rec, spec, run, k, times)
