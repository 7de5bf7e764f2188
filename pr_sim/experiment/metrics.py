"""Run metrics from ground truth, and the pass/fail check of scenario bounds.

Each metric is defined once here (the README repeats these definitions).
Windows: the *steady window* is [steady_start, end of run]; the *window* is
[window_start, window_end] when a scenario sets it (e.g. the bump's plateau).
Means are plain sample means over the window's control steps.
"""
from __future__ import annotations

import math
from typing import Any

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy is imported when metrics are computed: a scenario's check of its bounds needs none
    import numpy as np
from pr_sim.status import Status
from pr_sim.experiment.follow_metrics import FOLLOW_METRICS, compute_follow
from pr_sim.experiment.payload_metrics import PAYLOAD_METRICS

METRICS: dict[str, str] = {
    "status": "how the run ended: " + ", ".join(s.value for s in Status if s is not Status.NOT_RUN),
    "fell": "true if the upper body or the axle housing tilted beyond fall_angle from vertical, or an upper-body "
            "geom touched the ground (the housing touching it is a scrape: scrape_time)",
    "t_end": "simulated time reached [s]",
    "max_abs_roll": "max |roll| of the upper body over the whole run [rad]",
    "min_fz": "smallest normal force on either wheel over the whole run [N] (> 0: both wheels loaded)",
    "min_fz_left": "smallest normal force on the left wheel over the whole run [N]",
    "min_fz_right": "smallest normal force on the right wheel over the whole run [N]",
    "lift_time": "total time with either wheel's normal force below 1 N [s] (a wheel off the ground)",
    "unstable": "true if the robot fell or the roll joint reached its mechanical stop (the roll diverged)",
    "stop_time": "total time the roll joint rested on its mechanical stop (|roll joint| >= stop - 0.01 rad) [s]; "
                 "over 0.5 s fails every scenario's implicit bound (a latch on the stop is not a good run)",
    "stop_time_last": "longest stretch on the stop ending at the end of the run [s] (> 0: the run ended on the stop)",
    "max_drift": "largest horizontal distance of the axle centre from its start [m]",
    "steady_roll": "mean roll over the steady window [rad]",
    "steady_roll_ref": "mean roll reference (eq. 2) over the steady window [rad]",
    "steady_roll_balance": "-atan(mean a_cg_lat / g) over the steady window: the true balance angle [rad]",
    "steady_roll_error": "steady_roll - steady_roll_balance [rad]",
    "steady_roll_ref_error": "steady_roll - steady_roll_ref [rad]",
    "steady_a_y": "mean lateral acceleration as the controller measured it, steady window [m/s^2]",
    "steady_a_y_true": "mean true lateral specific force at the IMU (the unloaded cg's height), steady window [m/s^2]",
    "steady_a_y_cg_true": "mean true lateral specific force at the loaded upper body's centre of gravity "
                          "(what the baggage feels), steady window [m/s^2]",
    "steady_a_cg": "mean centripetal acceleration of the centre of gravity, steady window [m/s^2]",
    "steady_v": "mean true forward speed, steady window [m/s]",
    "steady_omega": "mean true yaw rate, steady window [rad/s]",
    "steady_v_error": "(steady_v - mean v_ref) / |mean v_ref|, steady window",
    "steady_omega_error": "(steady_omega - mean omega_ref) / |mean omega_ref|, steady window",
    "steady_a_d_std": "standard deviation of the controller's a_d over the steady window [m/s^2] (noise)",
    "window_max_abs_roll": "max |roll| over the window [rad]",
    "window_mean_abs_roll": "mean |roll| over the window [rad]",
    "roll_over_rigid": "max_abs_roll / asin(height / d): roll relative to a rigid axle on the bump",
    **FOLLOW_METRICS,
    **PAYLOAD_METRICS,
    "scrape_time": "total time the axle housing touched the ground [s] (checked every 10 ms; a scrape, not a fall)",
    "scrape_count": "number of separate housing-ground contacts",
    "first_scrape_t": "time of the first housing-ground contact [s] (nan: none)",
    "min_support_margin": "smallest support_margin over the whole run (0: a wheel unloaded, or both off the ground at once; nan: no contact sensors)",
    "upper_mass": "upper-body mass as built at the end of the run (with payload) [kg]",
    "cg_height": "roll axis to the upper body's cg as built at the end of the run, h [m]",
    "roll_inertia": "upper-body inertia about the roll axis as built at the end of the run, J [kg m^2]",
}


STOP_TIME_MAX = 0.5
"""Longest total time a run may rest on the roll stop before its implicit bound fails it [s] (issue 14)."""


def compute(col: dict[str, np.ndarray], p: dict[str, Any], status: str, tread: float, g: float,
            roll_stop: float = math.inf, dt: float = 1e-3, load_times: tuple[float, ...] = ()) -> dict[str, Any]:
    """All metrics of :data:`METRICS` for one run (NaN where a window is empty).

    ``g``: gravity of the model [m/s^2]; ``roll_stop``: the roll joint's mechanical limit [rad]; ``dt``: the trace's step [s];
    ``load_times``: when baggage was loaded or unloaded [s].
    """
    from pr_sim.experiment.base_metrics import BaseStats, base_metrics

    t = col["t"]
    st = BaseStats.of(col, p, roll_stop)
    out = base_metrics(st, p, status, tread, g, dt)  # long runs fold the same statistics chunk by chunk
    complete = status == Status.OK
    s = (t >= p["steady_start"] - 1e-9) & complete
    out.update(event_metrics(col, p, dt, st))
    from pr_sim.experiment.payload_metrics import compute_payload

    out.update(compute_payload(col, s, load_times, dt, complete) if len(t) else {})
    return out


EVENT_COLUMNS = ("t", "a_y_true", "follow_error", "person_speed",
                 "person_distance", "path_offset", "track_age", "roll", "roll_balance", "bag_fwd", "bag_lat", "bag_up",
                 "bag_f_lat", "bag_f_up")
"""The trace columns :func:`event_metrics` and the payload metrics read whole (a long run reads only these back,
see :mod:`pr_sim.experiment.longrun`)."""


def event_metrics(col: dict[str, np.ndarray], p: dict[str, Any], dt: float, stats: Any) -> dict[str, Any]:
    """Scrapes and the support margin (from ``stats``, the run's
    :class:`~pr_sim.experiment.base_metrics.BaseStats`), the turn transient and following (columns of
    :data:`EVENT_COLUMNS`)."""
    from pr_sim.experiment.base_metrics import scrape_metrics
    from pr_sim.experiment.follow_metrics import compute_follow

    out = scrape_metrics(stats, dt)
    out.update(compute_follow(col, p, dt))
    return out


def implicit_bounds(p: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Bounds every scenario has: no MuJoCo warning or fault, no fall unless one is expected, and no more than
    :data:`STOP_TIME_MAX` resting on the roll stop (``status=ok`` alone does not mean the posture held)."""
    if p["expect_fall"]:
        return {"unstable": {"equals": True}}
    return {"status": {"equals": Status.OK.value}, "stop_time": {"max": STOP_TIME_MAX}}


def check(metrics: dict[str, Any], bounds: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (metric, op): measured value, limit, pass."""
    rows = []
    for name, spec in bounds.items():
        v = metrics.get(name, math.nan)
        for op, lim in spec.items():
            if op == "equals":
                ok = v == lim
            elif not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                ok = False
            elif op == "max":
                ok = v <= lim
            elif op == "min":
                ok = v >= lim
            else:  # abs_max
                ok = abs(v) <= lim
            rows.append({"metric": name, "op": op, "limit": lim, "value": v, "pass": bool(ok)})
    return rows
