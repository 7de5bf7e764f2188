"""What a recording shows: its panels (plots), their lines, scales and marked windows, per scenario.

Pure data, no Rerun import (a scenario file is checked against it cheaply).
A scenario chooses a packaged layout, or declares its own panels, in its TOML::

    [recording]
    layout = "bump"                  # "turn" (Fig. 8/9, the default), "bump" (Fig. 12), "drive"

    [[recording.panels]]             # optional: these replace the layout's main panels
    title = "roll on the plateau [rad]"
    columns = ["roll_ref", "roll"]   # trace columns, drawn in this order (the last on top)
    y_range = [-0.02, 0.02]          # optional fixed scale
    smooth = 0.0                     # optional moving mean [s] (0 = raw)
    window = true                    # mark [window_start, window_end] (and the window bound)

:func:`layout_for` turns that, the resolved parameters and the bounds into a
:class:`Layout`.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

RGB = tuple[int, int, int]

RED: RGB = (228, 26, 28)
BLUE: RGB = (55, 126, 230)
GREEN: RGB = (77, 175, 74)
ORANGE: RGB = (255, 140, 0)
GREY: RGB = (150, 150, 150)
PURPLE: RGB = (152, 78, 163)
WINDOW: RGB = (255, 215, 0)

VARIANT_COLORS: tuple[tuple[str, RGB], ...] = (
    ("blue", (40, 110, 240)), ("orange", (255, 127, 0)), ("green", (60, 190, 60)),
    ("magenta", (230, 60, 200)), ("cyan", (0, 200, 220)), ("yellow", (240, 220, 40)),
)
"""One distinct colour per variant of ``--compare`` (named: the views' titles say which is which)."""


@dataclass(frozen=True)
class SeriesSpec:
    """One line of a plot: a trace column, its legend label and its colour.

    ``role``: ``main`` (the panel's subject), ``ref`` (a reference, the same
    for every variant: drawn once in a compare), ``noisy`` (a raw, noisy
    signal: thin and pale, drawn first so the filtered ones are on top), ``aux``.
    ``smooth_s`` > 0 draws the column's centred moving mean over that many seconds.
    """

    column: str
    label: str
    color: RGB
    role: str = "main"
    smooth_s: float = 0.0


@dataclass(frozen=True)
class Band:
    """A marked time window [t0, t1] [s], drawn as lines at ``levels`` inside it (NaN outside)."""

    t0: float
    t1: float
    levels: tuple[float, ...]
    label: str
    color: RGB = WINDOW


@dataclass(frozen=True)
class PlotSpec:
    """One time-series view: entity ``/plots/{key}/{run}``, its title (with units), lines, scale and marks."""

    key: str
    title: str
    series: tuple[SeriesSpec, ...]
    legend: str = "RightBottom"
    """Corner of the legend (a ``rrb.Corner2D`` member name) for a single run."""
    y_range: tuple[float, float] | None = None
    bands: tuple[Band, ...] = ()


@dataclass(frozen=True)
class Layout:
    """The plots of a recording: ``main`` beside the 3D view, ``tabs`` below it, and the column's title."""

    title: str
    main: tuple[PlotSpec, ...]
    tabs: tuple[PlotSpec, ...] = field(default_factory=tuple)

    @property
    def plots(self) -> tuple[PlotSpec, ...]:
        return self.main + self.tabs


S = SeriesSpec
WHEEL_SPEED = PlotSpec("wheel_speed", "(a) wheel angular velocity [rad/s]", (
    S("wheel_speed_left", "left wheel", RED), S("wheel_speed_right", "right wheel", BLUE)))
ROLL_TURN = PlotSpec("roll", "(b) roll angle [rad]", (
    S("roll_balance", "balance angle (0.1 s mean)", GREEN, "aux", 0.1),
    S("roll_ref", "roll_ref (eq. 2)", RED, "ref"),
    S("roll", "roll", BLUE)), legend="LeftBottom")
LATERAL = PlotSpec("lateral_accel", "(c) lateral acceleration [m/s^2]", (
    S("a_d", "a_d (raw control variable)", (255, 200, 140), "noisy"),
    S("a_y", "a_y (IMU, raw)", (150, 185, 240), "noisy"),
    S("a_y_true", "a_y true (noise-free)", (230, 230, 230), "aux"),
    S("a_y", "a_y (IMU, 0.1 s mean)", (20, 80, 220), "main", 0.1)), legend="LeftBottom")
BALANCE = PlotSpec("balance", "true balance angle -atan(a_cg,lat / g) [rad]", (
    S("roll_balance", "balance angle (raw)", (150, 210, 150), "noisy"),
    S("roll_balance", "balance angle (0.25 s mean)", GREEN, "main", 0.25)), legend="RightTop")
PITCH = PlotSpec("pitch", "pitch angle [rad]", (S("pitch", "pitch", BLUE),))
TORQUE = PlotSpec("torque", "torques [N m]", (
    S("tau_left", "tau_left", RED), S("tau_right", "tau_right", BLUE), S("tau_roll", "tau_roll", GREEN)))
NORMAL_FORCE = PlotSpec("normal_force", "wheel normal forces [N]", (
    S("fz_left", "fz_left", RED), S("fz_right", "fz_right", BLUE)))
SPEED = PlotSpec("speed", "forward speed [m/s]", (S("v_ref", "v_ref", RED, "ref"), S("v", "v", BLUE)))
YAW_RATE = PlotSpec("yaw_rate", "yaw rate [rad/s]", (
    S("omega_ref", "omega_ref", RED, "ref"), S("omega", "omega", BLUE)))

PAPER_PLOTS: tuple[PlotSpec, ...] = (WHEEL_SPEED, ROLL_TURN, LATERAL)
"""The three panels of the paper's Fig. 8 / Fig. 9 (lines listed bottom to top: the main signal is drawn last)."""
OTHER_PLOTS: tuple[PlotSpec, ...] = (BALANCE, PITCH, TORQUE, NORMAL_FORCE, SPEED, YAW_RATE)
"""The other series, shown in tabs."""

LAYOUTS = ("turn", "bump", "drive")
"""Packaged layouts a scenario's ``[recording] layout`` may name."""
PANEL_KEYS = ("title", "columns", "y_range", "smooth", "window")
BUMP_ROLL_RANGE = (-0.035, 0.02)
"""Roll scale of the bump panel [rad]: the paper's Fig. 12 (a) shows +/-0.02; the extra 0.015 below holds the
legend, clear of the data."""


def _window(p: Mapping[str, Any], bounds: Mapping[str, Mapping[str, Any]]) -> Band | None:
    """The metric window [window_start, window_end], at +/- its roll bound when there is one."""
    t0, t1 = p.get("window_start", math.nan), p.get("window_end", math.nan)
    if not (isinstance(t0, (int, float)) and isinstance(t1, (int, float)) and math.isfinite(t0)
            and math.isfinite(t1)):
        return None
    lim = bounds.get("window_max_abs_roll", {}).get("max")
    if isinstance(lim, (int, float)):
        return Band(float(t0), float(t1), (float(lim), -float(lim)),
                    f"window {t0:g}-{t1:g} s: |roll| <= {lim:g}")
    return Band(float(t0), float(t1), (0.0,), f"window {t0:g}-{t1:g} s")


def _on_bump(p: Mapping[str, Any], level: float) -> Band | None:
    """When the wheel is on the bump (from the bump's geometry and the speed), as in Fig. 12's dotted lines."""
    v = p.get("initial_speed") or p.get("v_ref") or 0.0
    if p.get("terrain") != "bump" or not v or v <= 0:
        return None
    t_on = p["bump_start"] / v
    t_off = (p["bump_start"] + p["slope_length"] + p["plateau_length"]) / v
    return Band(t_on, t_off, (level,), f"{p.get('side', 'left')} wheel on the bump {t_on:.1f}-{t_off:.1f} s", GREY)



def _bump(p: Mapping[str, Any], bounds: Mapping[str, Mapping[str, Any]]) -> tuple[PlotSpec, ...]:
    bands = tuple(b for b in (_window(p, bounds), _on_bump(p, -0.018)) if b)
    roll = PlotSpec("roll", "(a) roll angle [rad], Fig. 12 scale", (
        S("roll_ref", "roll_ref", RED, "ref"), S("roll", "roll", BLUE)),
        legend="RightBottom", y_range=BUMP_ROLL_RANGE, bands=bands)
    lateral = replace(LATERAL, title="(b) lateral acceleration [m/s^2]", y_range=(-3.0, 3.0))
    return roll, lateral


def _custom(panels: Sequence[Mapping[str, Any]], p: Mapping[str, Any],
            bounds: Mapping[str, Mapping[str, Any]]) -> tuple[PlotSpec, ...]:
    palette = (BLUE, RED, GREEN, ORANGE, PURPLE, GREY)
    out = []
    for i, panel in enumerate(panels):
        cols = list(panel["columns"])
        smooth = float(panel.get("smooth", 0.0))
        series = tuple(S(c, c, palette[(len(cols) - 1 - j) % len(palette)], "main", smooth)
                       for j, c in enumerate(cols))
        yr = panel.get("y_range")
        band = _window(p, bounds) if panel.get("window") else None
        out.append(PlotSpec(f"panel_{i}", str(panel["title"]), series,
                            y_range=(float(yr[0]), float(yr[1])) if yr else None, bands=(band,) if band else ()))
    return tuple(out)


def layout_for(scenario: str, params: Mapping[str, Any], bounds: Mapping[str, Mapping[str, Any]] | None = None,
               recording: Mapping[str, Any] | None = None) -> Layout:
    """The layout of a scenario's recording (its ``[recording]`` table, else from its terrain)."""
    bounds = bounds or {}
    recording = recording or {}
    name = recording.get("layout") or ("bump" if params.get("terrain") == "bump" else "turn")
    if name == "bump":
        main, title = _bump(params, bounds), f"{scenario}: roll and a_y over the bump (paper Fig. 12)"
        tabs = (BALANCE, NORMAL_FORCE, WHEEL_SPEED, TORQUE, PITCH, SPEED)
    elif name == "drive":
        main, title = (SPEED, YAW_RATE, ROLL_TURN), f"{scenario}: speed, yaw rate and roll"
        tabs = (LATERAL, WHEEL_SPEED, BALANCE, PITCH, TORQUE, NORMAL_FORCE)
    else:
        main, title = PAPER_PLOTS, f"{scenario}: (a) (b) (c) as in the paper's Fig. 8"
        tabs = OTHER_PLOTS
    if recording.get("panels"):
        main = _custom(recording["panels"], params, bounds)
        title = f"{scenario}: {recording.get('title') or 'panels of the scenario'}"
    elif recording.get("title"):
        title = f"{scenario}: {recording['title']}"
    return Layout(title, main, tuple(t for t in tabs if t.key not in {m.key for m in main}))


def check_recording_table(table: Any, where: str) -> str | None:
    """Why a scenario's ``[recording]`` table is invalid, or None."""
    if not isinstance(table, Mapping):
        return f"{where}: [recording] must be a table"
    unknown = set(table) - {"layout", "title", "panels"}
    if unknown:
        return f"{where}: unknown key 'recording.{sorted(unknown)[0]}'; accepted: layout, title, panels"
    if "layout" in table and table["layout"] not in LAYOUTS:
        return f"{where}: recording.layout = {table['layout']!r} is not one of {', '.join(LAYOUTS)}"
    if "title" in table and not isinstance(table["title"], str):
        return f"{where}: recording.title must be text"
    panels = table.get("panels", [])
    if not isinstance(panels, list) or not all(isinstance(x, Mapping) for x in panels):
        return f"{where}: recording.panels must be an array of tables ([[recording.panels]])"
    for i, panel in enumerate(panels):
        bad = set(panel) - set(PANEL_KEYS)
        if bad:
            return f"{where}: unknown key '{sorted(bad)[0]}' in recording.panels[{i}]; accepted: {', '.join(PANEL_KEYS)}"
        if not isinstance(panel.get("title"), str) or not panel["title"].strip():
            return f"{where}: recording.panels[{i}] needs a 'title'"
        cols = panel.get("columns")
        if not isinstance(cols, list) or not cols or not all(isinstance(c, str) and c for c in cols):
            return f"{where}: recording.panels[{i}].columns must be a non-empty list of trace column names"
        yr = panel.get("y_range")
        if yr is not None and not (isinstance(yr, list) and len(yr) == 2 and
                                   all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in yr)
                                   and yr[0] < yr[1]):
            return f"{where}: recording.panels[{i}].y_range must be [low, high] with low < high"
        sm = panel.get("smooth", 0.0)
        if isinstance(sm, bool) or not isinstance(sm, (int, float)) or not 0 <= sm <= 10:
            return f"{where}: recording.panels[{i}].smooth must be a number of seconds in [0, 10]"
        if not isinstance(panel.get("window", False), bool):
            return f"{where}: recording.panels[{i}].window must be true or false"
    return None
