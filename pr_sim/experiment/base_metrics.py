"""The base metrics (extremes, counts, window means) from sufficient statistics folded row block by block.

One definition for every run: :func:`pr_sim.experiment.metrics.compute` folds
a whole trace as one block, a long run (:mod:`pr_sim.experiment.longrun`)
folds it chunk by chunk, and both finish with :func:`base_metrics`. Every
statistic folds exactly, whatever the chunking: extremes and counts are
exact, and sums are strictly sequential (``np.cumsum`` from the running
total), so a chunked run gives the same metrics as the same run in one piece,
bit for bit. The standard deviation uses sums shifted by the first sample of
its window, so it does not suffer from cancellation.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pr_sim.status import Status

MEANS = ("roll", "roll_ref", "a_cg_lat", "a_y", "a_y_true", "a_y_cg_true", "v", "omega", "v_ref", "omega_ref")
"""Columns averaged over the steady window."""
STOP_MARGIN = 0.01
"""The roll joint counts as on its stop within this of the limit [rad]."""


def seq_sum(carry: float, x: np.ndarray) -> float:
    """``carry + x[0] + x[1] + ...`` strictly left to right (so folding in blocks changes nothing)."""
    if not len(x):
        return carry
    buf = np.empty(len(x) + 1)
    buf[0] = carry
    buf[1:] = x
    return float(np.cumsum(buf)[-1])


@dataclass
class BaseStats:
    """What the base metrics need, for the rows folded so far (:meth:`add` one block of trace columns)."""

    steady_start: float
    """Start of the steady window [s]."""
    window: tuple[float, float]
    """The scenario's window [s] (nan: none)."""
    roll_stop: float = math.inf
    n: int = 0
    t_end: float = 0.0
    max_roll: float = -math.inf
    min_fz_left: float = math.inf
    min_fz_right: float = math.inf
    lift: int = 0
    on_stop: int = 0
    trailing: int = 0
    """Rows on the stop at the end of the rows folded so far."""
    x0: tuple[float, float] | None = None
    max_drift: float = -math.inf
    steady_n: int = 0
    sums: dict[str, float] = field(default_factory=lambda: dict.fromkeys(MEANS, 0.0))
    ad: list[float] = field(default_factory=lambda: [0.0, math.nan, 0.0, 0.0])
    """a_d over the steady window: count, shift (its first value), sum and sum of squares of x - shift."""
    w_max: float = -math.inf
    w_sum: float = 0.0
    w_n: int = 0
    scrape_n: int = 0
    """Rows with the axle housing on the ground (``housing_contact`` > 0)."""
    scrape_rises: int = 0
    first_scrape_t: float = math.nan
    scraping: bool = False
    """The last row folded had the housing on the ground."""
    sm_min: float = math.nan
    """Smallest non-NaN ``support_margin`` (NaN: none)."""
    sm_finite: bool = False
    sm_unsupported: bool = False
    """Some row had neither wheel loaded (``support_margin`` NaN): no support at all, counted as margin 0."""

    @classmethod
    def of(cls, col: Mapping[str, np.ndarray], p: Mapping[str, Any], roll_stop: float = math.inf) -> BaseStats:
        """The statistics of a whole trace."""
        s = cls(p["steady_start"], (p["window_start"], p["window_end"]), roll_stop)
        s.add(col)
        return s

    def add(self, col: Mapping[str, np.ndarray]) -> None:
        """Fold the next rows (trace columns of equal length, in time order)."""
        t = col["t"]
        if not len(t):
            return
        self.n += len(t)
        self.t_end = float(t[-1])
        self.max_roll = max(self.max_roll, float(np.max(np.abs(col["roll"]))))
        self.min_fz_left = min(self.min_fz_left, float(col["fz_left"].min()))
        self.min_fz_right = min(self.min_fz_right, float(col["fz_right"].min()))
        self.lift += int(np.count_nonzero(np.minimum(col["fz_left"], col["fz_right"]) < 1.0))
        on = np.abs(col["roll_joint"]) >= self.roll_stop - STOP_MARGIN
        self.on_stop += int(np.count_nonzero(on))
        off = np.flatnonzero(~on)
        self.trailing = self.trailing + len(on) if not len(off) else len(on) - (int(off[-1]) + 1)
        if self.x0 is None:
            self.x0 = (float(col["base_x"][0]), float(col["base_y"][0]))
        drift = np.hypot(col["base_x"] - self.x0[0], col["base_y"] - self.x0[1])
        self.max_drift = max(self.max_drift, float(np.max(drift)))
        self._add_steady(col, t >= self.steady_start - 1e-9)
        self._add_events(col)
        w0, w1 = self.window
        if math.isfinite(w0) and math.isfinite(w1):
            w = (t >= w0) & (t <= w1)
            if w.any():
                r = np.abs(col["roll"][w])
                self.w_max = max(self.w_max, float(np.max(r)))
                self.w_sum = seq_sum(self.w_sum, r)
                self.w_n += int(np.count_nonzero(w))

    def _add_events(self, col: Mapping[str, np.ndarray]) -> None:
        """Scrapes (``housing_contact``) and the support margin, when the trace has them."""
        hc = col.get("housing_contact")
        if hc is not None:
            on = hc > 0
            self.scrape_n += int(np.count_nonzero(on))
            prev = np.empty(len(on), dtype=bool)
            prev[0] = self.scraping
            prev[1:] = on[:-1]
            rise = np.flatnonzero(on & ~prev)
            if len(rise) and self.scrape_rises == 0:
                self.first_scrape_t = float(col["t"][rise[0]])
            self.scrape_rises += int(len(rise))
            self.scraping = bool(on[-1])
        sm = col.get("support_margin")
        if sm is not None:
            ok = ~np.isnan(sm)
            self.sm_unsupported = self.sm_unsupported or not bool(ok.all())
            if ok.any():
                m = float(np.min(sm[ok]))
                self.sm_min = m if math.isnan(self.sm_min) else min(self.sm_min, m)
                self.sm_finite = self.sm_finite or bool(np.any(np.isfinite(sm)))

    def _add_steady(self, col: Mapping[str, np.ndarray], s: np.ndarray) -> None:
        ns = int(np.count_nonzero(s))
        if not ns:
            return
        self.steady_n += ns
        for k in MEANS:
            self.sums[k] = seq_sum(self.sums[k], col[k][s])
        if "a_d" in col:
            x = col["a_d"][s]
            if self.ad[0] == 0:
                self.ad[1] = float(x[0])
            dx = x - self.ad[1]
            self.ad = [self.ad[0] + ns, self.ad[1], seq_sum(self.ad[2], dx), seq_sum(self.ad[3], dx * dx)]


def base_metrics(st: BaseStats, p: Mapping[str, Any], status: str, tread: float, g: float,
                 dt: float = 1e-3) -> dict[str, Any]:
    """The metrics of :data:`pr_sim.experiment.metrics.METRICS` that come from :class:`BaseStats`.

    The steady window only counts if the run reached its planned end (``status`` ok).
    """
    nan = math.nan
    some = st.n > 0
    out: dict[str, Any] = {"status": status, "fell": status == Status.FELL, "t_end": st.t_end}
    out["max_abs_roll"] = st.max_roll if some else nan
    out["min_fz_left"] = st.min_fz_left if some else nan
    out["min_fz_right"] = st.min_fz_right if some else nan
    out["min_fz"] = min(out["min_fz_left"], out["min_fz_right"])
    out["lift_time"] = float(st.lift * dt)
    out["unstable"] = out["fell"] or st.on_stop > 0
    out["stop_time"] = float(st.on_stop * dt)
    out["stop_time_last"] = float(st.trailing * dt)
    out["max_drift"] = st.max_drift if some else nan
    ok = status == Status.OK and st.steady_n > 0
    mean = {k: (st.sums[k] / st.steady_n if ok else nan) for k in MEANS}
    out["steady_roll"], out["steady_roll_ref"] = mean["roll"], mean["roll_ref"]
    a_cg = mean["a_cg_lat"]
    out["steady_a_cg"] = a_cg
    out["steady_roll_balance"] = -math.atan2(a_cg, g) if math.isfinite(a_cg) else nan
    out["steady_roll_error"] = out["steady_roll"] - out["steady_roll_balance"]
    out["steady_roll_ref_error"] = out["steady_roll"] - out["steady_roll_ref"]
    out["steady_a_y"], out["steady_a_y_true"] = mean["a_y"], mean["a_y_true"]
    out["steady_a_y_cg_true"] = mean["a_y_cg_true"]
    out["steady_v"], out["steady_omega"] = mean["v"], mean["omega"]
    vr, wr = mean["v_ref"], mean["omega_ref"]
    out["steady_v_error"] = (out["steady_v"] - vr) / abs(vr) if vr else nan
    out["steady_omega_error"] = (out["steady_omega"] - wr) / abs(wr) if wr else nan
    n_ad, _, s1, s2 = st.ad
    out["steady_a_d_std"] = math.sqrt(max(0.0, s2 / n_ad - (s1 / n_ad) ** 2)) if ok and n_ad else nan
    out["window_max_abs_roll"] = st.w_max if st.w_n else nan
    out["window_mean_abs_roll"] = st.w_sum / st.w_n if st.w_n else nan
    out["roll_over_rigid"] = (out["max_abs_roll"] / math.asin(p["height"] / tread)
                              if p["terrain"] == "bump" else nan)
    return out


def scrape_metrics(st: BaseStats, dt: float = 1e-3) -> dict[str, Any]:
    """``scrape_time``, ``scrape_count``, ``first_scrape_t`` and ``min_support_margin`` from :class:`BaseStats`."""
    return {"scrape_time": float(st.scrape_n * dt), "scrape_count": st.scrape_rises,
            "first_scrape_t": st.first_scrape_t, "min_support_margin": min_support_margin(st)}


def min_support_margin(st: BaseStats) -> float:
    """The run's smallest support margin: 0 if both wheels were ever off the ground at once (no support:
    the ZMP is undefined, and a bound "margin >= x throughout" must not pass over it), NaN if the model
    has no contact sensors (no row was ever defined)."""
    if not st.sm_finite:
        return math.nan
    return 0.0 if st.sm_unsupported else st.sm_min
