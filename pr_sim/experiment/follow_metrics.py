"""Metrics of following a person and of the turn transients (ground truth; see :mod:`pr_sim.experiment.metrics`)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

FOLLOW_METRICS: dict[str, str] = {
    "follow_error_rms": "rms of (along-path gap to the person - follow_distance) while the person walks [m]",
    "min_person_distance": "smallest straight-line distance from the axle centre to the person's hip centre [m]",
    "person_lost_time": "longest time the follower went without detecting the person, from its track_age [s]",
    "max_path_offset": "largest distance of the axle centre from the person's own path while following [m]",
    "max_transient_a_y": "peak |a_y_true| (50 ms moving mean) over the transient window "
                         "[transient_start, transient_end] (default: omega_ramp_start to steady_start) [m/s^2]",
    "min_support_margin": "smallest support margin over the run: 1 - |zmp_y| / (d/2), 1 = ZMP centred, 0 = on a "
                          "wheel (from the trace's support_margin, else from the wheel loads' 20 ms means)",
}

LOAD_MEAN_STEPS = 20
"""Wheel loads are averaged over this many control steps (20 ms) before the support margin is formed."""
WALKING = 0.2
"""The person counts as walking above this speed [m/s]."""


def support_margin(col: dict[str, np.ndarray]) -> np.ndarray:
    """The support margin per step: the trace's ``support_margin`` column when the plant writes one.

    Until then (issue 12 adds zmp_y/support_margin to pr_sim/sim/truth.py) it
    follows from the two wheel loads as point contacts at +-d/2:
    zmp_y = (d/2)(fz_l - fz_r)/(fz_l + fz_r), margin = 1 - |zmp_y|/(d/2), with the loads
    averaged over :data:`LOAD_MEAN_STEPS` first.
    """
    if "support_margin" in col:
        return np.asarray(col["support_margin"])
    # A 20 ms moving mean of the loads first: the touch sensors drop to 0 for single 1 ms steps (a contact
    # solver glitch: the total load falls by 80 % for one step) that do not move the real centre of pressure.
    n = min(LOAD_MEAN_STEPS, len(col["fz_left"])) or 1
    k = np.ones(n) / n
    fl = np.convolve(np.asarray(col["fz_left"]), k, mode="same")
    fr = np.convolve(np.asarray(col["fz_right"]), k, mode="same")
    tot = fl + fr
    return np.where(tot > 1e-6, 1.0 - np.abs(fl - fr) / np.maximum(tot, 1e-6), 0.0)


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
    out["min_support_margin"] = float(np.min(support_margin(col)))
    return out
