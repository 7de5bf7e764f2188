"""The linear part of ``lateral-accel-robust`` (``core="balance"``, LOOP mode) as a discrete state space, for
the margins of issue 14, item 3 (:mod:`pr_sim.experiment.tolerance`).

Inputs [a_y, gyro_x] (the linearised MuJoCo plants' outputs), output tau; theta_ref = 0. The AHRS roll is
modelled as the integral of gyro_x seen through the attitude output's 100 Hz sample-and-hold (a delay of
``att_delay`` periods, the hold's mean 4.5 rounded up); the integral leaks with ``att_leak`` [s] (the AHRS
measures the absolute roll, which a pure integral of gyro_x would only know up to a constant: that constant
is a closed-loop pole at z = 1 exactly, which rounding puts either side of the circle). Both observers are in the loop: the balance observer
unclamped (in a turn it is active; driving straight its clamp share x |theta_ref| holds it at 0, which only
removes a path) and the external-torque observer Q (J theta'' - tau_prev - M h a_d), tau_prev being the
loop's own last (unsaturated) command. Saturation and the mode switches are not in a linear model.
"""
from __future__ import annotations

from typing import Any

import numpy as np


def balance_controller(robot: Any, J_nominal: float, k: float, omega_c: float, balance_tau: float,
                       push_omega: float, push_zeta: float, att_delay: int = 5, att_leak: float = 20.0) -> Any:
    """K_y: [a_y, gyro_x] -> tau of the balance core (the same arithmetic as controllers/roll_balance.py)."""
    import control as ct

    dt, g = robot.dt, robot.g
    mh = robot.upper_mass * robot.cg_height
    kd, kp, ki = 3 * J_nominal * omega_c, 3 * J_nominal * omega_c ** 2 + mh * g, J_nominal * omega_c ** 3
    alpha = dt / (balance_tau + dt)
    # state: [theta_int, d_1..d_n, i, off, gx_prev, tau_prev, x1, x2, y1, y2]; z = [state; a_y, gyro_x]
    ii = 1 + att_delay
    io, ig, it, ix1, ix2, iy1, iy2 = range(ii + 1, ii + 8)
    n = iy2 + 1
    ua, ug = n, n + 1

    def row() -> np.ndarray:
        return np.zeros(n + 2)

    att = row(); att[att_delay] = 1.0  # the delayed roll
    thdd = row(); thdd[ug] = 1.0 / dt; thdd[ig] = -1.0 / dt
    a_d = row(); a_d[ua] = 1.0; a_d += k * thdd
    off = row(); off[io] = 1.0 - alpha; off += alpha * (att - a_d / g)
    e = off - att
    i_new = row(); i_new[ii] = 1.0; i_new += dt * e
    pid = kp * e + ki * i_new; pid[ug] -= kd
    tau = pid.copy()
    if push_omega > 0:
        K = 2.0 / dt
        w, z = push_omega, push_zeta
        a0 = K * K + 2 * z * w * K + w * w
        b, a1, a2 = w * w / a0, (2 * w * w - 2 * K * K) / a0, (K * K - 2 * z * w * K + w * w) / a0
        x = J_nominal * thdd - mh * a_d; x[it] -= 1.0
        d = b * x; d[ix1] += 2 * b; d[ix2] += b; d[iy1] -= a1; d[iy2] -= a2
        tau = pid - d
    nxt = np.zeros((n, n + 2))
    nxt[0, 0] = 1.0 - dt / att_leak; nxt[0, ug] = dt
    nxt[1, 0] = 1.0
    for j in range(2, 1 + att_delay):
        nxt[j, j - 1] = 1.0
    nxt[ii] = i_new
    nxt[io] = off
    nxt[ig, ug] = 1.0
    nxt[it] = tau
    if push_omega > 0:
        nxt[ix1] = x; nxt[ix2, ix1] = 1.0; nxt[iy1] = d; nxt[iy2, iy1] = 1.0
    return ct.ss(nxt[:, :n], nxt[:, n:], tau[None, :n], tau[None, n:], dt)


def open_loop_balance(robot: Any, plant: Any, **kw: Any) -> Any:
    """L = -K_y P broken at the plant input (as :func:`pr_sim.design.analysis.open_loop`)."""
    import control as ct

    return -ct.series(ct.ss(plant.A, plant.B, plant.C, plant.D, plant.dt), balance_controller(robot, **kw))
