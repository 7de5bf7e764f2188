"""The plots of a recording: which trace columns go where, in which colour, and sending them.

The panels come from a :class:`~pr_sim.io.panels.Layout` (per scenario, see
:mod:`pr_sim.io.panels`). Each run's lines of one plot are one ``Scalars``
column group at ``/plots/{plot}/{run}``, listed bottom to top (noisy signals
first, the panel's subject last); marked windows are a further group at
``/plots/{plot}/marks``. With one run the lines keep their own colours; with
several (``--compare``) every line of run ``k`` is drawn in that variant's
colour (:data:`~pr_sim.io.panels.VARIANT_COLORS`), references only once.
"""
from __future__ import annotations

import numpy as np
import rerun as rr

from pr_sim.io.panels import (OTHER_PLOTS, PAPER_PLOTS, VARIANT_COLORS, Band, Layout, PlotSpec, SeriesSpec,
                              layout_for)
from pr_sim.io.recording.columns import scalars_column
from pr_sim.io.recording.record import RunRecord

__all__ = ["OTHER_PLOTS", "PAPER_PLOTS", "PlotSpec", "SeriesSpec", "send_plots", "shade", "variant_color",
           "default_layout", "smooth", "sample_dt"]


def default_layout(run: RunRecord) -> Layout:
    """The run's own layout, else the paper's Fig. 8 panels under the run's name."""
    return run.layout if run.layout is not None else layout_for(run.name, {})


def variant_color(k: int) -> tuple[int, int, int]:
    """The distinct colour of variant ``k`` of a compare."""
    return VARIANT_COLORS[k % len(VARIANT_COLORS)][1]


def shade(color: tuple[int, int, int], k: int) -> tuple[int, int, int]:
    """Colour of run ``k`` for a signal whose run-0 colour is ``color``: run 0 keeps it, others get their own hue."""
    return color if k == 0 else variant_color(k)


def _pale(color: tuple[int, int, int], amount: float = 0.55) -> tuple[int, int, int]:
    return tuple(int(round(c + (255 - c) * amount)) for c in color)  # type: ignore[return-value]


def sample_dt(t: np.ndarray) -> float:
    """The sample interval :func:`smooth` assumes: the median step of ``t`` [s] (1 ms for a single sample)."""
    return float(np.median(np.diff(t))) if len(t) > 1 else 1e-3


def smooth(x: np.ndarray, t: np.ndarray, window_s: float, dt: float | None = None) -> np.ndarray:
    """Centred moving mean of ``x`` over ``window_s`` seconds (NaN-free input; ends use the shorter window).

    ``dt`` is ``sample_dt(t)`` if given (computed once for a run's many columns), else computed here.
    """
    if window_s <= 0 or len(x) < 3:
        return x
    if dt is None:
        dt = sample_dt(t)
    n = max(1, int(round(window_s / dt)))
    if n < 2:
        return x
    finite = np.isfinite(x)
    c = np.concatenate([[0.0], np.cumsum(np.where(finite, x, 0.0))])
    w = np.concatenate([[0], np.cumsum(finite)])
    i = np.arange(len(x))
    lo, hi = np.clip(i - n // 2, 0, len(x)), np.clip(i + (n - n // 2), 0, len(x))
    cnt = w[hi] - w[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, (c[hi] - c[lo]) / cnt, np.nan)


def _style(s: SeriesSpec, k: int, n_runs: int) -> tuple[tuple[int, ...], float]:
    """Colour and width of one line of run ``k`` of ``n_runs``."""
    if n_runs == 1:
        if s.role == "noisy":
            return s.color, 1.0
        return s.color, 2.0 if s.role == "main" else 1.5
    base = variant_color(k)
    if s.role == "ref":
        return (110, 110, 110), 1.5
    if s.role == "noisy":
        return _pale(base, 0.6), 1.0
    return (base if s.role == "main" else _pale(base, 0.35)), 2.0 if s.role == "main" else 1.5


def _plot_entity(spec: PlotSpec, run_name: str) -> str:
    """Entity path of one run's lines in one plot."""
    return f"/plots/{spec.key}/{rr.escape_entity_path_part(run_name)}"


def _present(spec: PlotSpec, run: RunRecord, k: int, n_runs: int) -> list[SeriesSpec]:
    out = [s for s in spec.series if s.column in run.trace]
    if n_runs > 1:  # a compare: references once, raw noisy signals left out (their filtered lines stay)
        out = [s for s in out if (s.role != "ref" or k == 0) and s.role != "noisy"]
    return out


def _values(run: RunRecord, present: list[SeriesSpec], dt: float) -> np.ndarray:
    """The plotted lines as (T,) or (T, n) float64: each smoothed column written once, into its place."""
    t = np.asarray(run.t, dtype=np.float64)
    if len(present) == 1:
        s = present[0]
        return np.ascontiguousarray(smooth(np.asarray(run.trace[s.column], dtype=np.float64), t, s.smooth_s, dt))
    values = np.empty((len(t), len(present)))
    for j, s in enumerate(present):
        values[:, j] = smooth(np.asarray(run.trace[s.column], dtype=np.float64), t, s.smooth_s, dt)
    return values


def _send_plot(rec: rr.RecordingStream, spec: PlotSpec, run: RunRecord, k: int, n_runs: int,
               times: rr.TimeColumn, dt: float) -> None:
    """One Scalars column group (all present lines of one plot) + static SeriesLines styling."""
    present = _present(spec, run, k, n_runs)
    if not present:
        return
    entity = _plot_entity(spec, run.name)
    suffix = f" [{run.name}]" if n_runs > 1 else ""
    styles = [_style(s, k, n_runs) for s in present]
    rec.log(entity, rr.SeriesLines(colors=[c for c, _ in styles], widths=[w for _, w in styles],
                                   names=[s.label + (suffix if s.role != "ref" else "") for s in present]),
            static=True)
    rec.send_columns(entity, indexes=[times], columns=[scalars_column(_values(run, present, dt))])


def _band_values(band: Band, t: np.ndarray) -> np.ndarray:
    inside = (t >= band.t0) & (t <= band.t1)
    vals = np.full((len(t), len(band.levels)), np.nan)
    for j, lv in enumerate(band.levels):
        vals[inside, j] = lv
    return vals[:, 0] if len(band.levels) == 1 else vals


def _send_bands(rec: rr.RecordingStream, spec: PlotSpec, run: RunRecord, times: rr.TimeColumn) -> None:
    """The panel's marked windows (once per recording, on run 0's time stamps)."""
    t = np.asarray(run.t, dtype=np.float64)
    for j, band in enumerate(spec.bands):
        entity = f"/plots/{spec.key}/marks/{j}"
        n = len(band.levels)
        rec.log(entity, rr.SeriesLines(colors=[band.color] * n, widths=[3.0] * n,
                                       names=[band.label] + ["(lower bound)"] * (n - 1)), static=True)
        rec.send_columns(entity, indexes=[times], columns=[scalars_column(_band_values(band, t))])


def send_plots(rec: rr.RecordingStream, run: RunRecord, k: int, times: rr.TimeColumn,
               layout: Layout | None = None, n_runs: int = 1) -> None:
    """Every plot's lines of run ``k`` of ``n_runs`` (main panels, then the tabs), stamped with ``times``."""
    layout = layout or default_layout(run)
    dt = sample_dt(np.asarray(run.t, dtype=np.float64))
    for spec in layout.plots:
        if k == 0:
            _send_bands(rec, spec, run, times)
        _send_plot(rec, spec, run, k, n_runs, times, dt)
