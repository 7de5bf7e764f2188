"""C_WIP's turn compensation (controllers/wip_coriolis.py, ``wip_coriolis``): the Coriolis and Euler forces on the
upper body as it rolls under yaw, their lean planned from the references to come (docs/follow.md, "C_WIP in tight
turns")."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pr_sim.errors import InputError

# The open-loop tight turn: 1.2 m/s, then the yaw rate ramped to 2.5 rad/s in 0.5 s (from 4.0 s).
TIGHT_TURN = dict(duration=8.0, v_ref=1.2, v_ramp_start=0.5, v_ramp_end=2.5, omega_ref=2.5, omega_ramp_start=4.0,
                  omega_ramp_end=4.5, steady_start=6.0, preview=True, wip_feedforward=True)


def _in_turn(run, ref: str) -> tuple[np.ndarray, np.ndarray]:
    """(v - reference [m/s], support margin) while the yaw rate exceeds 1 rad/s."""
    tr = run.trace
    turn = np.abs(np.asarray(tr["omega"])) > 1.0
    return (np.asarray(tr["v"]) - np.asarray(tr[ref]))[turn], np.asarray(tr["support_margin"])[turn]


def test_pseudo_forces_are_mujocos() -> None:
    """The module's Q_wheel, Q_pitch against MuJoCo: T' (qfrc_bias(q, qdot) - qfrc_bias(q, 0)) + T' M qdd along the
    sagittal coordinates of pr_sim.design.lqr.reduced_models, at rolled, yawing states (I_yy - I_zz left out: 5 %)."""
    import pr_sim
    from pr_sim.controllers.wip_coriolis import CoriolisParams, pseudo_forces
    from pr_sim.sim.model import Handles, model_facts, robot_info

    m = pr_sim.load("straight").model
    h, f, ri = Handles.resolve(m), model_facts(m), robot_info(m)
    r = f.wheel_radius
    c = CoriolisParams(ri.upper_mass, ri.cg_height, ri.roll_inertia, 70.6, ri.g)
    d = mujoco.MjData(m)
    v0, wl, wr, vr = h.vadr_root, h.vadr_wheel_left, h.vadr_wheel_right, h.vadr_roll
    T = np.zeros((m.nv, 2))
    T[v0, 0] = r
    T[wl, 0] = T[wr, 0] = T[v0 + 4, 1] = 1.0
    T[wl, 1] = T[wr, 1] = -1.0
    for v, om, roll, roll_rate, om_dot in [(1.2, 2.5, -0.2, -0.5, 0.0), (1.2, 2.5, -0.3, -0.5, 5.0),
                                           (1.0, -2.0, 0.25, 0.8, -4.0), (0.5, 2.5, -0.3, 0.8, -5.0)]:
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[m.jnt_qposadr[m.dof_jntid[vr]]] = roll
        mujoco.mj_forward(m, d)
        b0 = d.qfrc_bias.copy()
        d.qvel[v0], d.qvel[v0 + 5], d.qvel[vr] = v, om, roll_rate
        d.qvel[wl], d.qvel[wr] = v / r - om * f.tread / (2 * r), v / r + om * f.tread / (2 * r)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        qdd = np.zeros(m.nv)
        qdd[v0 + 5] = om_dot
        truth = -T.T @ (d.qfrc_bias - b0 + M @ qdd)
        q = pseudo_forces(c, r, np.array(roll), np.array(roll_rate), np.array(om), np.array(om_dot))
        assert float(q[0]) == pytest.approx(truth[0], rel=1e-6, abs=1e-9)
        assert float(q[1]) == pytest.approx(truth[1], rel=0.05)
        assert abs(truth[1]) > 2.0  # a push the size of the measured one, not a rounding error


def test_open_loop_tight_turn(run_scenario) -> None:
    """Without the compensation the speed runs 0.49 m/s over its reference in the turn and rings (support margin
    0.59); with it 0.09 m/s (margin 0.80)."""
    off = run_scenario("flat-turn", **TIGHT_TURN)
    on = run_scenario("flat-turn", wip_coriolis=True, **TIGHT_TURN)
    e_off, m_off = _in_turn(off, "v_ref")
    e_on, m_on = _in_turn(on, "v_ref")
    assert off.status == "ok" and on.status == "ok"
    assert np.max(e_off) > 0.4 and np.min(e_off) < -0.4
    assert np.max(np.abs(e_on)) <= 0.15
    assert np.min(m_off) < 0.65
    assert np.min(m_on) >= 0.75
    assert on.metrics["steady_v"] == pytest.approx(1.2, abs=0.03)


def test_u_turn_follows_with_less_speed_error(run_scenario) -> None:
    """follow-u-turn seed 0 with round 2's follower (ROUND2_TRACK; the scenario turns the compensation on) against
    ``wip_coriolis = false``: speed over the
    plan in the turns 0.57 -> 0.42 m/s, under it 0.47 -> 0.35, support margin 0.67 -> 0.72, follow_error_rms 0.147 ->
    0.129, max_transient_a_y 3.16 -> 2.16 m/s^2 (with the follower's jerk limit of 5 m/s^3 and its first corner cap:
    0.50 -> 0.35, 0.49 -> 0.33, 0.64 -> 0.75, 0.147 -> 0.125, 2.40 -> 1.46)."""
    from dataclasses import replace

    from pr_sim.controllers.follower import ROUND2_TRACK, FollowerBlock, planned_params

    def round2() -> FollowerBlock:  # measured with round 2's person track (round 3's numbers in docs/follow.md)
        return FollowerBlock(replace(planned_params(), **ROUND2_TRACK))

    off = run_scenario("follow-u-turn", wip_coriolis=False, follower=round2())
    on = run_scenario("follow-u-turn", follower=round2())
    e_off, _ = _in_turn(off, "follow_v_ref")
    e_on, _ = _in_turn(on, "follow_v_ref")
    assert np.max(e_off) > 0.45 and np.min(e_off) < -0.45
    assert np.max(e_on) <= np.max(e_off) - 0.1 and np.min(e_on) >= np.min(e_off) + 0.1
    mo, mf = on.metrics, off.metrics
    assert mo["follow_error_rms"] <= 0.135 < mf["follow_error_rms"]
    assert mo["min_support_margin"] >= 0.7 > mf["min_support_margin"]
    assert mo["min_person_distance"] >= 0.5
    assert mo["max_transient_a_y"] <= mf["max_transient_a_y"] - 0.5


def test_off_by_default_and_compiled_bit_for_bit(run_scenario) -> None:
    """Off: C_WIP is the twinned WipController itself; on: its subclass, which the compiled engine runs through its
    own twin (pr_sim/sim/compiled/twins_coriolis.py), every trace column bit for bit the result of engine =
    python."""
    pytest.importorskip("numba")
    from pr_sim.controllers.wip import WipController
    from pr_sim.controllers.wip_coriolis import CoriolisWipController
    from pr_sim.experiment.params import PARAMS

    assert PARAMS["wip_coriolis"].default is False
    assert type(run_scenario("flat-turn", **TIGHT_TURN).sim.controller.wip) is WipController
    on = run_scenario("flat-turn", wip_coriolis=True, engine="compiled", **TIGHT_TURN)
    assert type(on.sim.controller.wip) is CoriolisWipController
    assert on.metrics["engine"] == "compiled" and "CoriolisWipController" in on.metrics["engine_note"]
    ref = run_scenario("flat-turn", wip_coriolis=True, engine="python", **TIGHT_TURN)
    assert ref.metrics["engine"] == "python"
    assert list(on.trace.keys()) == list(ref.trace.keys())
    for k in ref.trace:
        a, b = np.asarray(on.trace[k]), np.asarray(ref.trace[k])
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), k


def test_refused_with_the_scheduled_design(run_scenario) -> None:
    with pytest.raises(InputError, match="wip_coriolis"):
        run_scenario("flat-turn", wip_coriolis=True, wip_design="scheduled", roll_controller="lateral-accel-adaptive")
