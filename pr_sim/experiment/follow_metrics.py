"""Metrics of following a person and of the turn transients (ground truth; see :mod:`pr_sim.experiment.metrics`)."""
from __future__ import annotations

import math
from typing import Any

from pr_sim.sim.lazy import numpy as np  # numpy on first use: `pr-sim list` imports none

FOLLOW_METRICS: dict[str, str] = {
    "follow_error_rms": "rms of (along-path gap to the person - follow_distance) while the person walks [m]",
    "min_person_distance": "smallest straight-line distance from the axle centre to the person's hip centre [m]",
    "person_lost_time": "longest time the follower went without detecting the person, from its track_age [s]",
    "max_path_offset": "largest distance of the axle centre from the person's own path while following [m]",
    "max_transient_a_y": "peak |a_y_true| (50 ms moving mean) over the transient window "
                         "[transient_start, transient_end] (default: omega_ramp_start to steady_start) [m/s^2]",
}

WALKING = 0.2
"""The person counts as walking above this speed [m/s]."""


def compute_follow(col: dict[str, np.ndarray], p: dict[str, Any], dt: float) -> dict[str, Any]:
    """The metrics of :data:`FOLLOW_METRICS` (NaN where they do not apply)."""
    out: dict[str, Any] = {k: math.nan for k in FOLLOW_METRICS}
    t = col["t"]
    if not len(t):
        return out
    if "follow_error" in col:
        walk = col["person_speed"] > WALKING
        out["follow_error_rms"] = float(np.sqrt(np.mean(col["follow_error"][walk] ** 2))) if walk.any() else math.nan
        out["min_person_distance"] = float(np.min(col["person_distance"]))
        off = col["path_offset"][np.isfinite(col["path_offset"])]
        out["max_path_offset"] = float(np.max(off)) if len(off) else math.nan
    if "track_age" in col:
        out["person_lost_time"] = float(np.max(col["track_age"]))
    t0 = p["transient_start"] if math.isfinite(p["transient_start"]) else p["omega_ramp_start"]
    t1 = p["transient_end"] if math.isfinite(p["transient_end"]) else p["steady_start"]
    n = 50 if len(t) >= 50 else len(t)
    mean = np.convolve(col["a_y_true"], np.ones(n) / n, mode="same")
    w = (t >= t0) & (t <= t1)
    out["max_transient_a_y"] = float(np.max(np.abs(mean[w]))) if w.any() else math.nan
    return out
