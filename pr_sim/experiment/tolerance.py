"""Margins of the roll loops over model error (issue 14, item 3): k from 0.8 to 1.2 x the IMU's height above
the roll axis and J_nominal from 0.5 to 2 x the model's roll inertia, on the linearised MuJoCo roll plants
(straight drive and turn 1; :mod:`pr_sim.experiment.plants`).

``loop="robust"`` (default): the new loop's linear part (``lateral-accel-robust``, balance core, LOOP mode;
:mod:`pr_sim.experiment.tolerance_balance`); ``loop="printed"``: the paper's loop as printed.

``python -m pr_sim.experiment.tolerance [printed]`` prints the table.
"""
from __future__ import annotations

import sys
from dataclasses import replace
from typing import Any

K_SCALES = (0.8, 0.9, 1.0, 1.1, 1.2)
J_SCALES = (0.5, 0.75, 1.0, 1.5, 2.0)


def _loop(loop: str, robot: Any, plant: Any, k: float, J: float) -> Any:
    from pr_sim.controllers.roll_lateral_accel import LateralAccelParams
    from pr_sim.design.analysis import open_loop

    p = replace(LateralAccelParams(), k=k, J=J)
    if loop == "printed":
        return open_loop(p, robot, plant)
    from pr_sim.controllers.roll_robust import RobustParams
    from pr_sim.experiment.tolerance_balance import open_loop_balance

    rp = RobustParams()
    w = p.omega_ob if rp.push_omega is None else rp.push_omega
    return open_loop_balance(robot, plant, J_nominal=J, k=k, omega_c=rp.recover.omega_c,
                             balance_tau=rp.balance_tau, push_omega=w, push_zeta=p.zeta_ob)


def tolerance_margins(k_scales: tuple[float, ...] = K_SCALES, j_scales: tuple[float, ...] = J_SCALES,
                      loop: str = "robust") -> list[dict[str, Any]]:
    """One row per (plant, k scale, J scale): stable?, upward/downward gain margin [dB], phase margin [deg]."""
    from pr_sim.design.analysis import analyse_loop
    from pr_sim.experiment.plants import mujoco_cases

    rows = []
    for case in mujoco_cases(J_nominal=None):
        robot = case.robot
        for ks in k_scales:
            for js in j_scales:
                a = analyse_loop(_loop(loop, robot, case.plant, ks * robot.imu_height, js * robot.roll_inertia))
                # stable: every closed-loop pole inside the unit circle (the Nyquist count is fragile here: the
                # PID's integrator and the heading mode put open-loop poles within 1e-4 of z = 1)
                rows.append({"plant": case.name, "k_scale": ks, "J_scale": js,
                             "stable": a["closed_loop_max_abs_pole"] < 1.0,
                             "max_abs_pole": a["closed_loop_max_abs_pole"],
                             "gm_up_db": a.get("gm_up_db"), "gm_down_db": a.get("gm_down_db"),
                             "pm_deg": a.get("pm_deg"), "w_gm_up": a.get("w_gm_up")})
    return rows


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    loop = args[0] if args else "robust"
    rows = tolerance_margins(loop=loop)
    print(f"loop: {loop}")
    print("| plant | k / imu_height | J / J_true | closed-loop stable (max \\|pole\\|) | GM up [dB] | GM down [dB] | PM [deg] |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        f = lambda x: "—" if x is None else f"{x:.1f}"  # noqa: E731
        print(f"| {r['plant']} | {r['k_scale']:.1f} | {r['J_scale']:.2f} | {'yes' if r['stable'] else 'NO'} ({r['max_abs_pole']:.5f}) | "
              f"{f(r['gm_up_db'])} | {f(r['gm_down_db'])} | {f(r['pm_deg'])} |")


if __name__ == "__main__":
    main()
