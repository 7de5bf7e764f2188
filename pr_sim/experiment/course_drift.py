"""Where a course's robot goes after a one-sided feature: the yaw kick, the heading change, the drift and
when a wheel leaves the feature's level (issue 14; docs/courses.md).

``python -m pr_sim.experiment.course_drift [--controller robust] COURSE ...`` (default: every kerb and ramp
course) runs each course once and prints one Markdown row per course.

The wheel on the feature's side leaves its level when the robot has drifted (base_y, toward the feature's side
positive) below -(lane half-width - tyre half-width) (its tyre crosses the lane's inner edge), or, without
``outward``, above the same (its outer edge); with ``outward`` the other wheel meets the inner edge once the
drift exceeds tread - lane half-width - tyre half-width (0.335 m).
"""
from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

TYRE_HALF_WIDTH = 0.025
"""Half-width of the crowned tyre across the wheel plane (models/robot.xml, class tyre) [m]."""
TREAD = 0.40
"""Wheel track of the model [m] (wheels at y = +/-0.20 m)."""


def drift_row(course, controller: str = "robust", seed: int = 0) -> dict[str, float]:
    """The numbers of one course (see the module docstring); times [s], angles [rad], rates [rad/s], drift [m]."""
    import numpy as np

    from pr_sim.experiment.courses import CONTROLLERS
    from pr_sim.experiment.runner import execute

    run = execute(course.scenario, {**CONTROLLERS[controller], "seed": seed}, from_text=False)
    tr = run.trace
    t, om, by, roll, bx = (np.asarray(tr[k]) for k in ("t", "omega", "base_y", "roll", "base_x"))
    ter = course.scenario.terrain[0]
    d = (1.0 if ter["side"] == "left" else -1.0) * by
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (om[1:] + om[:-1]) * np.diff(t))])
    i0 = int(np.searchsorted(bx, ter["start"] - 0.12))  # the tyre's front reaches the feature
    half = 0.5 * ter.get("width", 0.08) - TYRE_HALF_WIDTH
    hi = TREAD - 0.5 * ter.get("width", 0.08) - TYRE_HALF_WIDTH if ter.get("outward", 0.0) > 0 else half
    bad = np.flatnonzero((d > hi) | (d < -half))
    iend = int(bad[0]) if len(bad) else len(t) - 1
    k = int(np.argmax(np.abs(roll)))
    return {"t_feature": float(t[i0]), "peak_yaw_rate": float(np.max(np.abs(om[i0:iend + 1]))),
            "heading_change": float(psi[iend]), "t_left": float(t[iend]) if len(bad) else math.nan,
            "max_roll_before": float(np.max(np.abs(roll[:iend + 1]))), "max_roll": float(abs(roll[k])),
            "t_max_roll": float(t[k]), "base_y_end": float(by[-1]), "fell": bool(run.metrics["fell"])}


def main(argv: Sequence[str] | None = None) -> int:
    from pr_sim.experiment.courses import expand

    ap = argparse.ArgumentParser(prog="python -m pr_sim.experiment.course_drift", description=__doc__.split("\n")[0])
    ap.add_argument("courses", nargs="*")
    ap.add_argument("--controller", default="robust")
    a = ap.parse_args(argv)
    allc = {c.name: c for c in expand()}
    names = a.courses or [n for n, c in allc.items() if c.family in ("kerb", "ramp")]
    unknown = [n for n in names if n not in allc]
    if unknown:
        ap.error(f"unknown course '{unknown[0]}'")
    print("| course | feature at t [s] | peak \\|yaw rate\\| [rad/s] | heading change [rad] | leaves its level at t [s] "
          "| max \\|roll\\| before [rad] | max \\|roll\\| [rad] at t [s] | base_y at the end [m] |\n|---|---|---|---|---|---|---|---|")
    for n in names:
        r = drift_row(allc[n], a.controller)
        left = "never" if math.isnan(r["t_left"]) else f"{r['t_left']:.2f}"
        mx = f"{'falls, ' if r['fell'] else ''}{r['max_roll']:.3f} at {r['t_max_roll']:.2f}"
        print(f"| {n} | {r['t_feature']:.2f} | {r['peak_yaw_rate']:.2f} | {r['heading_change']:+.3f} | {left} | "
              f"{r['max_roll_before']:.3f} | {mx} | {r['base_y_end']:+.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
