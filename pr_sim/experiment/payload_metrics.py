"""Metrics of the baggage envelope: the roll's steadiness and the transient of each load or unload.

``roll - balance`` is the roll minus the true balance angle (trace ``roll_balance``) smoothed by a centred
moving mean over :data:`BALANCE_SMOOTH_S` (the instantaneous balance angle carries the cg's own roll motion).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # numpy only when metrics are computed
    import numpy as np

BALANCE_SMOOTH_S = 0.2
"""Width of the centred moving mean applied to roll_balance before comparing the roll with it [s]."""
RECOVERY_BAND = 0.01
"""|roll - balance| within this after a load or unload counts as recovered [rad]."""
TRANSIENT_WINDOW_S = 3.0
"""How long after a load or unload its transient is looked at (cut at the next event) [s]."""

PAYLOAD_METRICS: dict[str, str] = {
    "steady_roll_std": "standard deviation of the roll over the steady window [rad] (a limit cycle shows here)",
    "steady_max_balance_error": "max |roll - balance| over the steady window [rad] (balance smoothed over 0.2 s)",
    "load_events": "number of payload load/unload events after t = 0 in the run (baggage at t = 0 is there from the start)",
    "load_transient_max": "largest |roll - balance| within 3 s after any load or unload [rad] (nan: none)",
    "bag_slip": "largest displacement of the free bag on the tray from where it started, in the tray's plane [m] "
                "(nan: no bag)",
    "bag_friction_use": "|mean lateral / mean normal specific force| of the free bag over the steady window: the "
                        "friction coefficient the tray must provide to hold it (nan: no bag)",
    "bag_lost": "true if the free bag left the tray (its centre off the tray's footprint or 0.1 m below its top)",
    "load_recovery_time": "longest time after a load or unload until |roll - balance| stays within 0.01 rad [s] "
                          "(inf: never within the 3 s looked at)",
}


def balance_error(col: dict[str, np.ndarray], dt: float) -> np.ndarray:
    """roll - moving mean of roll_balance [rad]."""
    import numpy as np

    n = max(1, int(round(BALANCE_SMOOTH_S / dt)) | 1)
    b = col["roll_balance"]
    if len(b) < n:
        return col["roll"] - b
    pad = np.pad(b, (n // 2, n // 2), mode="edge")
    c = np.empty(len(pad) + 1)  # the running sum with a leading 0, built in place (a long run: 3.6 M rows)
    c[0] = 0.0
    np.cumsum(pad, out=c[1:])
    del pad
    mean = c[n:] - c[:-n]
    del c
    mean /= n
    return np.subtract(col["roll"], mean, out=mean)


def compute_payload(col: dict[str, np.ndarray], steady: np.ndarray, event_t: Sequence[float], dt: float,
                    complete: bool) -> dict[str, Any]:
    """The :data:`PAYLOAD_METRICS` of one run; ``steady`` selects the steady window, ``event_t`` the load times."""
    import numpy as np

    t = col["t"]
    out: dict[str, Any] = {"load_events": sum(1 for x in event_t if x > 0.0)}
    err = balance_error(col, dt) if len(t) else np.zeros(0)
    out["steady_roll_std"] = float(np.std(col["roll"][steady])) if steady.any() else math.nan
    out["steady_max_balance_error"] = float(np.max(np.abs(err[steady]))) if steady.any() else math.nan
    out.update(_bag(col, steady))
    ts = sorted(x for x in event_t if x > 0.0)  # baggage at t = 0 rests there from the start: no transient
    worst, slowest = (math.nan, math.nan) if not ts else (0.0, 0.0)
    for i, te in enumerate(ts):
        end = min(te + TRANSIENT_WINDOW_S, ts[i + 1] if i + 1 < len(ts) else math.inf)
        w = (t >= te - 1e-9) & (t < end - 1e-9)
        if not complete or not w.any():
            return {**out, "load_transient_max": math.nan, "load_recovery_time": math.inf}
        e = np.abs(err[w])
        worst = max(worst, float(e.max()))
        out_band = np.flatnonzero(e > RECOVERY_BAND)
        rec = 0.0 if not len(out_band) else float(t[w][out_band[-1]] - te + dt)
        if len(out_band) and out_band[-1] == len(e) - 1:
            rec = math.inf
        slowest = max(slowest, rec)
    out["load_transient_max"] = worst
    out["load_recovery_time"] = slowest
    return out


def _bag(col: dict[str, np.ndarray], steady: np.ndarray) -> dict[str, Any]:
    import numpy as np

    from pr_sim.sim.bag import BAG_SIZE, TRAY_HALF, TRAY_TOP

    if "bag_lat" not in col or not len(col["bag_lat"]):
        return {"bag_slip": math.nan, "bag_lost": False, "bag_friction_use": math.nan}
    fwd, lat, up = col["bag_fwd"], col["bag_lat"], col["bag_up"]
    slip = float(np.max(np.hypot(fwd - fwd[0], lat - lat[0])))
    lost = bool(np.any((np.abs(fwd) > TRAY_HALF[0]) | (np.abs(lat) > TRAY_HALF[1]) |
                       (up < TRAY_TOP + BAG_SIZE[2] / 2 - 0.1)))
    use = (abs(float(np.mean(col["bag_f_lat"][steady])) / float(np.mean(col["bag_f_up"][steady])))
           if steady.any() else math.nan)
    return {"bag_slip": slip, "bag_lost": lost, "bag_friction_use": use}
