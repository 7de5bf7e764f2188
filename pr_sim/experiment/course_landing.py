"""What a course's landing does to the upper body, and a bound on what any roll torque could do about it
(issue 14, kerb-3cm-1.5-*; docs/courses.md "Where the new configuration fails").

``python -m pr_sim.experiment.course_landing [--controller robust] [--window T0 T1] COURSE ...`` runs each course
once and prints, per course: how long both wheel loads were 0 (thrown) and one was (on one wheel), the largest
|roll| in the window, the largest moment on the body from outside the actuator, D = J roll'' - tau_roll [N m]
(J the model's roll inertia, roll'' from the truth), and the smallest max |roll| a torque |tau| <= the actuator's
limit could give over the window **if D were independent of the torque and known in advance** (a linear
programme). That bound ignores the housing's reaction to the torque (D depends on it on one wheel), so it is a
lower bound for an oracle, not a proof that the bar is reachable.
"""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any


def oracle_bound(t: Any, roll: Any, tau: Any, t0: float, t1: float, J: float, limit: float) -> tuple[float, float]:
    """(min over |u| <= limit of max |roll| on [t0, t1) with D = J roll'' - tau as measured, max |D|) [rad, N m]."""
    import numpy as np
    from scipy.optimize import linprog

    dt = float(t[1] - t[0])
    i0, i1 = int(np.searchsorted(t, t0)), int(np.searchsorted(t, t1))
    th = np.asarray(roll[i0 - 1:i1 + 1], dtype=float)
    d = J * (th[2:] - 2 * th[1:-1] + th[:-2]) / dt ** 2 - np.clip(tau[i0:i1], -limit, limit)
    n, c = len(d), dt * dt / J
    # x_{k+1} = 2 x_k - x_{k-1} + c (u_k + D_k), x_0 and x_1 as measured: x = A u + b
    A, b = np.zeros((n + 1, n)), np.empty(n + 1)
    b[0], b[1] = th[0], th[1]
    for k in range(1, n):
        b[k + 1] = 2 * b[k] - b[k - 1] + c * d[k]
        A[k + 1] = 2 * A[k] - A[k - 1]
        A[k + 1, k] += c
    A, b = A[2:], b[2:]
    ones = np.ones((len(A), 1))
    res = linprog(np.r_[np.zeros(n), 1.0], A_ub=np.vstack([np.hstack([A, -ones]), np.hstack([-A, -ones])]),
                  b_ub=np.r_[-b, b], bounds=[(-limit, limit)] * n + [(0.0, None)], method="highs")
    return float(res.x[-1]), float(np.max(np.abs(d)))


def landing_row(course: Any, controller: str, t0: float, t1: float, seed: int = 0) -> dict[str, float]:
    """The numbers of one course (module docstring); times [s], angles [rad], moments [N m]."""
    import numpy as np

    from pr_sim.experiment.courses import CONTROLLERS
    from pr_sim.experiment.plants import mujoco_robot_info
    from pr_sim.experiment.runner import execute

    run = execute(course.scenario, {**CONTROLLERS[controller], "seed": seed}, from_text=False)
    tr = run.trace
    t, roll, tau, fl, fr = (np.asarray(tr[k], dtype=float) for k in ("t", "roll", "tau_roll", "fz_left", "fz_right"))
    r = mujoco_robot_info()
    sel = (t >= t0) & (t < t1)
    bound, dmax = oracle_bound(t, roll, tau, t0, t1, r.roll_inertia, r.roll_torque_limit)
    dt = float(t[1] - t[0])
    off_l, off_r = fl < 1.0, fr < 1.0
    return {"thrown": float(np.sum(sel & off_l & off_r)) * dt, "one_wheel": float(np.sum(sel & (off_l ^ off_r))) * dt,
            "max_roll": float(np.max(np.abs(roll[sel]))), "max_d": dmax, "bound": bound}


def main(argv: Sequence[str] | None = None) -> int:
    from pr_sim.experiment.courses import expand

    ap = argparse.ArgumentParser(prog="python -m pr_sim.experiment.course_landing", description=__doc__.split("\n")[0])
    ap.add_argument("courses", nargs="+")
    ap.add_argument("--controller", default="robust")
    ap.add_argument("--window", nargs=2, type=float, default=(0.9, 1.6), metavar=("T0", "T1"))
    a = ap.parse_args(argv)
    allc = {c.name: c for c in expand()}
    unknown = [n for n in a.courses if n not in allc]
    if unknown:
        ap.error(f"unknown course '{unknown[0]}'")
    print("| course | controller | both loads 0 [s] | one wheel [s] | max \\|roll\\| [rad] | max \\|D\\| [N m] "
          "| oracle bound [rad] |\n|---|---|---|---|---|---|---|")
    for n in a.courses:
        r = landing_row(allc[n], a.controller, *a.window)
        print(f"| {n} | {a.controller} | {r['thrown']:.3f} | {r['one_wheel']:.3f} | {r['max_roll']:.3f} | "
              f"{r['max_d']:.0f} | {r['bound']:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
