"""Margins of the roll loop over model error (issue 14, item 3): k from 0.8 to 1.2 x the IMU's height
above the roll axis and J_nominal from 0.5 to 2 x the model's roll inertia, on the linearised MuJoCo roll
plants (straight drive and turn 1; :mod:`pr_sim.experiment.plants`). The new loop's linear part is the
paper's loop (its modes only switch it off or hand over), so these are its margins in LOOP mode.

``python -m pr_sim.experiment.tolerance`` prints the table.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any

K_SCALES = (0.8, 0.9, 1.0, 1.1, 1.2)
J_SCALES = (0.5, 0.75, 1.0, 1.5, 2.0)


def tolerance_margins(k_scales: tuple[float, ...] = K_SCALES,
                      j_scales: tuple[float, ...] = J_SCALES) -> list[dict[str, Any]]:
    """One row per (plant, k scale, J scale): stable?, upward/downward gain margin [dB], phase margin [deg]."""
    from pr_sim.controllers.roll_lateral_accel import LateralAccelParams
    from pr_sim.design.analysis import analyse_loop, open_loop
    from pr_sim.experiment.plants import mujoco_cases

    rows = []
    for case in mujoco_cases(J_nominal=None):
        robot = case.robot
        for ks in k_scales:
            for js in j_scales:
                p = replace(LateralAccelParams(), k=ks * robot.imu_height, J=js * robot.roll_inertia)
                a = analyse_loop(open_loop(p, robot, case.plant))
                rows.append({"plant": case.name, "k_scale": ks, "J_scale": js,
                             "stable": bool(a["stable"]),
                             "gm_up_db": a.get("gm_up_db"), "gm_down_db": a.get("gm_down_db"),
                             "pm_deg": a.get("pm_deg"), "w_gm_up": a.get("w_gm_up")})
    return rows


def main() -> None:
    rows = tolerance_margins()
    print("| plant | k / imu_height | J / J_true | closed-loop stable | GM up [dB] | GM down [dB] | PM [deg] |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        f = lambda x: "—" if x is None else f"{x:.1f}"  # noqa: E731
        print(f"| {r['plant']} | {r['k_scale']:.1f} | {r['J_scale']:.2f} | {'yes' if r['stable'] else 'NO'} | "
              f"{f(r['gm_up_db'])} | {f(r['gm_down_db'])} | {f(r['pm_deg'])} |")


if __name__ == "__main__":
    main()
