"""The compiled fast path is bit-identical to the Python loop: the same trace.parquet bytes, the same metrics.

On the paper's turn 1 (flat-turn), the bump, a baggage run with [[payload]] events, a course with a lateral
push and kerb courses (the course suite's configuration: the robust C_roll with C_omega's heading hold, and two
kerb-study variants), and the roll-angle and locked robots; the preview C_roll with C_WIP's feed-forward on
the turn; following a person (follow-zigzag: the leg tracker's scan and path following in Python at the steps
the kernel stops in, its preview replanned 100 times a second; C_WIP's turn compensation, wip_coriolis;
leg-tracker-kerb over a kerb); the adaptive C_roll
with its balance trim and the scheduled C_WIP (flat-turn-load); a sensor delay, --isolate, a user's C_roll and
the robust C_roll's paper core fall back to the Python path and say so; the same seed twice gives the same bytes.
Which engine ran is in metrics.json (``engine``, ``engine_note``).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pr_sim.experiment.runner import execute
from pr_sim.status import Status

pytest.importorskip("numba")

ENGINE_KEYS = ("engine", "engine_note")
ZERO = "class Zero:\n    def reset(self, robot): pass\n    def update(self, meas, theta_ref): return 0.0\n"
"""A user's C_roll without a compiled twin."""
RECORD = ("qpos", "qvel", "sensordata", "tau", "meas", "probe", "body_pos", "body_quat", "cg", "scrape")


def _run(scenario: Any, ov: dict[str, Any], engine: str, out: Path) -> tuple[Any, bytes]:
    """A run on the Python path (PR_SIM_ENGINE=python) or with ``engine = compiled``."""
    import os

    old = os.environ.pop("PR_SIM_ENGINE", None)
    if engine == "python":
        os.environ["PR_SIM_ENGINE"] = "python"
    try:
        run = execute(scenario, {"engine": "compiled", **ov} if engine == "compiled" else dict(ov), from_text=False)
    finally:
        os.environ.pop("PR_SIM_ENGINE", None)
        if old is not None:
            os.environ["PR_SIM_ENGINE"] = old
    run.write(out, recording=False)
    return run, (out / "trace.parquet").read_bytes()


def _same(scenario: Any, ov: dict[str, Any], tmp_path: Path, engine: str = "compiled") -> tuple[Any, Any]:
    """Run both engines; assert the same trace bytes, raw record, metrics, status and reason."""
    py, py_bytes = _run(scenario, ov, "python", tmp_path / "py")
    fa, fa_bytes = _run(scenario, ov, engine, tmp_path / "fast")
    assert py.metrics["engine"] == "python"
    assert fa.result.n == py.result.n
    for f in RECORD:
        x, y = (np.ascontiguousarray(getattr(r.result, f)) for r in (fa, py))
        assert x.shape == y.shape and np.array_equal(x.view(np.uint8), y.view(np.uint8)), f  # bits: -0.0, NaN
    assert fa_bytes == py_bytes
    strip = lambda m: {k: v for k, v in m.items() if k not in ENGINE_KEYS}  # noqa: E731
    a, b = strip(fa.metrics), strip(py.metrics)
    a.pop("params", None), b.pop("params", None)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k] == b[k] or (isinstance(a[k], float) and np.isnan(a[k]) and np.isnan(b[k])), k
    assert (fa.result.status, fa.result.reason) == (py.result.status, py.result.reason)
    return py, fa


def test_flat_turn_is_bit_identical(tmp_path: Path) -> None:
    py, fa = _same("flat-turn", {}, tmp_path)
    assert fa.metrics["engine"] == "compiled", fa.metrics["engine_note"]
    assert fa.status == Status.OK and fa.result.n == 16_000
    assert abs(fa.metrics["steady_a_y_true"]) < 0.05  # the paper's turn, not a trivial run


def test_bump_is_bit_identical(tmp_path: Path) -> None:
    py, fa = _same("bump", {}, tmp_path)
    assert fa.metrics["engine"] == "compiled"
    assert fa.metrics["max_abs_roll"] > 0.001  # the bump moved the body


def test_payload_events_are_bit_identical(tmp_path: Path) -> None:
    """Baggage loaded at 9 s and unloaded at 13 s (mass, cg, inertia, mj_setConst between kernel calls)."""
    py, fa = _same("flat-turn-load", {"roll_controller": "lateral-accel", "wip_design": "nominal",
                                           "yaw_rate_gain": 1.0, "duration": 14.0}, tmp_path)
    assert fa.metrics["engine"] == "compiled"
    assert fa.sim.loop.events and all(e.label.startswith("payload") for e in fa.sim.loop.events)


def _course(name: str) -> Any:
    from pr_sim.experiment.courses import CONTROLLERS, expand

    return next(c for c in expand() if c.name == name), CONTROLLERS


def test_push_course_is_bit_identical(tmp_path: Path) -> None:
    course, ctl = _course("push-stand-100N-left")
    py, fa = _same(course.scenario, dict(ctl["guard"]), tmp_path)
    assert fa.metrics["engine"] == "compiled"
    assert [e.label for e in fa.sim.loop.events] == ["push on", "push off"]


def test_kerb_course_is_bit_identical(tmp_path: Path) -> None:
    course, ctl = _course("kerb-2cm-1.11-left")
    py, fa = _same(course.scenario, dict(ctl["printed"]), tmp_path)
    assert fa.metrics["engine"] == "compiled"


def test_flat_turn_with_the_preview_and_the_feedforward_is_bit_identical(tmp_path: Path) -> None:
    """lateral-accel-preview (its plan of the whole timeline) and C_WIP's reference feed-forward, compiled."""
    py, fa = _same("flat-turn", {"preview": True, "wip_feedforward": True}, tmp_path)
    assert fa.metrics["engine"] == "compiled", fa.metrics["engine_note"]
    assert "PreviewRollController" in fa.metrics["engine_note"]
    c = fa.sim.controller
    assert c.wip._plan is not None and c.wip._plan._version == 1 and c.roll._version == 1
    assert fa.status == Status.OK and abs(fa.metrics["steady_a_y_true"]) < 0.05
    assert np.abs(fa.result.probe[:, list(fa.result.probe_names).index("roll_plan")]).max() > 0.05  # it leaned


def test_preview_alone_is_bit_identical(tmp_path: Path) -> None:
    py, fa = _same("flat-turn", {"roll_controller": "lateral-accel-preview", "duration": 8.0}, tmp_path)
    assert fa.metrics["engine"] == "compiled" and "PreviewRollController" in fa.metrics["engine_note"]


def test_following_a_person_is_bit_identical(tmp_path: Path) -> None:
    """follow-zigzag (leg-tracker-plan, the feed-forward, the preview C_roll): the whole 16 s run compiled."""
    py, fa = _same("follow-zigzag", {}, tmp_path)
    assert fa.metrics["engine"] == "compiled", fa.metrics["engine_note"]
    assert "FollowerBlock" in fa.metrics["engine_note"]
    f = fa.sim.controller.follower
    assert f.tracking and f.preview.version > 1000  # the person was tracked and the preview replanned
    assert fa.metrics["min_person_distance"] > 0.5 and fa.metrics["person_lost_time"] <= 1.0  # the scenario's bounds


def test_the_first_leg_tracker_is_bit_identical(tmp_path: Path) -> None:
    """leg-tracker (no speed plan: the demand rate-limited, the references low-passed), the paper's C_roll."""
    py, fa = _same("follow-zigzag", {"follower": "leg-tracker", "wip_feedforward": False, "preview": False,
                                     "duration": 6.0}, tmp_path)
    assert fa.metrics["engine"] == "compiled" and "FollowerBlock" in fa.metrics["engine_note"]


def test_the_turn_compensation_is_bit_identical(tmp_path: Path) -> None:
    """C_WIP with the turn compensation (wip_coriolis: its TurnPlan planned from the follower's preview in Python at
    the steps the kernel stops in, stepped in the kernel) on follow-zigzag, with and without the feed-forward."""
    from pr_sim.controllers.wip_coriolis import CoriolisWipController

    for i, ov in enumerate(({}, {"follower": "leg-tracker", "wip_feedforward": False})):
        py, fa = _same("follow-zigzag", {"wip_coriolis": True, "duration": 5.0, **ov}, tmp_path / str(i))
        assert fa.metrics["engine"] == "compiled", fa.metrics["engine_note"]
        assert "CoriolisWipController" in fa.metrics["engine_note"]
        w = fa.sim.controller.wip
        assert type(w) is CoriolisWipController and (w._plan.plan is None) == bool(ov)
        assert w._plan.turn._version > 100  # replanned from the follower's preview
        assert np.max(np.abs(w._plan.turn._W)) > 0.1  # the plan had a turn in it (Q_wheel [N m])


def test_the_guarded_follower_is_bit_identical(tmp_path: Path) -> None:
    """leg-tracker-plan with its distance guard (follow_guard_decel; the guard reads the scan in ``_on_scan`` and caps
    the demand in ``_follow``, both Python at the steps the kernel stops in): follow-street to after the shop window."""
    py, fa = _same("follow-street", {"follow_guard_decel": 1.5, "duration": 9.0}, tmp_path)
    assert fa.metrics["engine"] == "compiled" and "FollowerBlock" in fa.metrics["engine_note"]
    f = fa.sim.controller.follower
    assert f.p.guard_decel == 1.5 and f.tracking  # the guard was on
    gap = np.asarray(fa.trace["follow_gap"])
    t = np.asarray(fa.trace["t"])
    assert np.mean(gap[t > 3.0]) > 1.2  # it held the robot back (without it: 0.90 m)


def test_the_kerb_follower_is_bit_identical(tmp_path: Path) -> None:
    """leg-tracker-kerb on follow-street with a 2 cm kerb (up at 6.0 m, down at 7.5 m): its kerb watch reads the
    downward range finder's casts in Python at the steps the kernel stops in, and caps the speed at both edges."""
    root = Path(__file__).resolve().parent.parent
    kerb = "".join(f'[[terrain]]\nkind = "step"\nside = "both"\nstart = {x}\nheight = {h}\nwidth = 0.10\n\n'
                   for x, h in ((6.0, 0.02), (7.5, -0.02)))
    f = tmp_path / "follow-street-kerb.toml"
    f.write_text((root / "scenarios" / "follow-street.toml").read_text().replace("[bounds]", kerb + "[bounds]", 1))
    py, fa = _same(str(f), {"follower": "leg-tracker-kerb", "ground_ranger": True}, tmp_path)
    assert fa.metrics["engine"] == "compiled" and "FollowerBlock" in fa.metrics["engine_note"]
    kw = fa.sim.controller.follower._kerb
    assert kw._seq > 1000 and kw.raised == 0 and fa.status == Status.OK  # its casts were read; up and down again
    bx, v = np.asarray(fa.trace["base_x"]), np.asarray(fa.trace["v"])
    i = int(np.searchsorted(bx, 6.0 - 0.08))
    assert 0.0 < v[i] <= 0.6  # the kerb watch capped the speed at the step up (test_follow_kerb.py's bound)


def test_the_robust_roll_loop_is_bit_identical_on_the_turn_and_the_courses(tmp_path: Path) -> None:
    """lateral-accel-robust (the course suite's new loop) on turn 1, a mid-turn push and a kerb."""
    py, fa = _same("flat-turn", {"roll_controller": "lateral-accel-robust", "duration": 10.0}, tmp_path / "turn")
    assert fa.metrics["engine"] == "compiled" and "RobustLateralAccelController" in fa.metrics["engine_note"]
    for name in ("push-stand-100N-left", "kerb-2cm-1.11-left"):
        course, ctl = _course(name)
        py, fa = _same(course.scenario, dict(ctl["robust-heading"]), tmp_path / name)
        assert fa.metrics["engine"] == "compiled", fa.metrics["engine_note"]
        roll = fa.sim.controller.roll
        assert roll.hold_steps + roll.recover_steps > 0 or abs(roll.push.d_hat) > 0.0, name  # its modes ran


def _slip_steps(run: Any) -> int:
    """Control steps at which C_omega re-synchronised the wheels with the gyro (its omega_est is the gyro's, not the
    encoders' r (w_R - w_L) / d)."""
    from pr_sim.sim.sensors import MEAS_FIELDS

    r = run.result
    meas = r.meas[:, :len(MEAS_FIELDS)]
    enc = run.sim.controller.yaw._k * (meas[:, MEAS_FIELDS.index("wheel_speed_right")]
                                       - meas[:, MEAS_FIELDS.index("wheel_speed_left")])
    return int(np.sum(r.probe[:, list(r.probe_names).index("omega_est")] != enc))


def test_the_heading_hold_is_bit_identical_on_a_kerb_and_turn_1(tmp_path: Path) -> None:
    """C_omega's heading hold (yaw_controller = "heading"): the suite's robust-heading configuration over a 3 cm kerb at
    1.11 m/s (the kerb's yaw kick: its slip check re-synchronises the wheels while the heading term turns the robot
    back), and turn 1 with the paper's C_roll."""
    course, ctl = _course("kerb-3cm-1.11-left")
    assert ctl["robust-heading"]["yaw_controller"] == "heading"
    py, fa = _same(course.scenario, dict(ctl["robust-heading"]), tmp_path / "kerb")
    assert fa.metrics["engine"] == "compiled", fa.metrics["engine_note"]
    assert "HeadingHoldController" in fa.metrics["engine_note"]
    assert _slip_steps(fa) > 10  # the kerb's kick: the slip branch ran
    py, fa = _same("flat-turn", {"yaw_controller": "heading"}, tmp_path / "turn")
    assert fa.metrics["engine"] == "compiled" and "HeadingHoldController" in fa.metrics["engine_note"]
    h = fa.result.probe[:, list(fa.result.probe_names).index("heading_error")]
    assert fa.status == Status.OK and np.abs(h).max() > 0.0


def _variant_run(course: Any, variant: str, engine: str, out: Path) -> tuple[Any, bytes]:
    """A course in the suite's robust-heading configuration with a kerb-study variant (course_kerb)."""
    import os

    from pr_sim.experiment.course_kerb import VARIANTS, _apply
    from pr_sim.experiment.courses import CONTROLLERS
    from pr_sim.experiment.runner import finish, prepare, split_blocks

    ov = {**CONTROLLERS["robust-heading"], **({"engine": "compiled"} if engine == "compiled" else {})}
    old = os.environ.pop("PR_SIM_ENGINE", None)
    if engine == "python":
        os.environ["PR_SIM_ENGINE"] = "python"
    try:
        sc, params, sim = prepare(course.scenario, ov, from_text=False)
        _apply(sim, VARIANTS[variant])
        run = finish(sc, split_blocks(ov)[0], params, sim)
    finally:
        os.environ.pop("PR_SIM_ENGINE", None)
        if old is not None:
            os.environ["PR_SIM_ENGINE"] = old
    run.write(out, recording=False)
    return run, (out / "trace.parquet").read_bytes()


@pytest.mark.parametrize("variant", ["yaw-gyro+turn-ff-hold", "yaw-saturated+turn-ff-min"])
def test_the_kerb_studys_variants_are_bit_identical(tmp_path: Path, variant: str) -> None:
    """Issue 14's study options (the heading hold's slip_damping, lateral-accel-robust's turn_ff and its gate) on
    the 3 cm kerb at 1.5 m/s in the suite's robust-heading configuration, compiled."""
    course, _ = _course("kerb-3cm-1.5-left")
    py, py_bytes = _variant_run(course, variant, "python", tmp_path / "py")
    fa, fa_bytes = _variant_run(course, variant, "compiled", tmp_path / "fast")
    assert py.metrics["engine"] == "python" and fa.metrics["engine"] == "compiled", fa.metrics["engine_note"]
    assert fa_bytes == py_bytes and fa.result.n == py.result.n
    for f in RECORD:
        x, y = (np.ascontiguousarray(getattr(r.result, f)) for r in (fa, py))
        assert np.array_equal(x.view(np.uint8), y.view(np.uint8)), f
    assert (fa.result.status, fa.result.reason) == (py.result.status, py.result.reason)
    ff = fa.result.probe[:, list(fa.result.probe_names).index("tau_ff")]  # the turn feed-forward [N m]
    assert _slip_steps(fa) > 10 and np.abs(ff).max() > 1.0


def test_the_course_suites_configuration_is_bit_identical(tmp_path: Path) -> None:
    """The suite's robust configuration (C_omega through the gripping wheel, controllers/yaw_grip.py, with its own
    Q, and lateral-accel-robust) on the 3 cm kerb at 1.5 m/s and a 150 N push in the turn: compiled, and a wheel
    was taken as the gripping one."""
    for name in ("kerb-3cm-1.5-left", "push-turn-150N-1.11-outward"):
        course, ctl = _course(name)
        assert ctl["robust"]["yaw_controller"] == "grip"
        py, fa = _same(course.scenario, dict(ctl["robust"]), tmp_path / name)
        assert fa.metrics["engine"] == "compiled", fa.metrics["engine_note"]
        assert "GripYawController" in fa.metrics["engine_note"] and "GripMixer" in fa.metrics["engine_note"]
        assert np.any(fa.result.probe[:, list(fa.result.probe_names).index("grip_side")] != 0.0), name


def test_the_baggage_configuration_is_bit_identical(tmp_path: Path) -> None:
    """flat-turn-load as it is: the adaptive C_roll (lock-in, retunes in Python every 10 ms) and the scheduled
    C_WIP, baggage loaded at 9 s and unloaded at 13 s."""
    py, fa = _same("flat-turn-load", {}, tmp_path)
    assert fa.metrics["engine"] == "compiled", fa.metrics["engine_note"]
    assert "AdaptiveLateralAccelController" in fa.metrics["engine_note"]
    assert "ScheduledWipController" in fa.metrics["engine_note"]
    roll = fa.sim.controller.roll
    assert roll.retunes > 10 and fa.status == Status.OK
    j = fa.result.probe[:, list(fa.result.probe_names).index("J_hat")]
    assert j.max() > 1.3 * j[1000]  # the load was seen


def test_the_adaptive_loops_fallback_is_bit_identical(tmp_path: Path) -> None:
    """The bump with the adaptive C_roll: its wheel-lift guard starts the roll-angle fallback (made in Python)."""
    py, fa = _same("bump", {"roll_controller": "lateral-accel-adaptive"}, tmp_path)
    assert fa.metrics["engine"] == "compiled"
    roll = fa.sim.controller.roll
    assert roll.fallbacks >= 1 and roll.fallback_steps > 100


def test_the_robust_loops_paper_core_falls_back(tmp_path: Path) -> None:
    from pr_sim.experiment.runner import prepare

    _, _, sim = prepare("flat-turn", {"duration": 0.2, "roll_controller": "lateral-accel-robust",
                                      "engine": "compiled"}, from_text=False)
    from dataclasses import replace

    sim.controller.roll.params = replace(sim.controller.roll.params, core="paper")
    sim.run()
    assert sim.loop.engine == "python" and "core 'paper' has no compiled twin" in sim.loop.engine_note


@pytest.mark.parametrize("scenario, ov", [("flat-turn-roll-angle", {"duration": 5.0}),
                                          ("bump-locked", {"duration": 3.0}),
                                          ("flat-turn", {"duration": 3.0, "imu_bandwidth": 40.0}),
                                          ("flat-turn", {"duration": 2.0, "noise": False})])
def test_other_builtin_blocks_are_bit_identical(tmp_path: Path, scenario: str, ov: dict[str, Any]) -> None:
    py, fa = _same(scenario, ov, tmp_path)
    assert fa.metrics["engine"] == "compiled"


@pytest.mark.parametrize("scenario, ov, why", [
    ("flat-turn", {"duration": 1.0, "isolate": True}, "has no compiled twin"),
    ("flat-turn", {"duration": 1.0, "imu_delay_steps": 2}, "general sensor path"),
    ("flat-turn", {"duration": 1.0, "roll_controller": "ZERO"}, "roll block GuardedRoll has no compiled twin"),
])
def test_unsupported_runs_fall_back_and_say_why(tmp_path: Path, scenario: str, ov: dict[str, Any], why: str) -> None:
    if ov.get("roll_controller") == "ZERO":  # a user's C_roll in Python (every built-in block has a twin)
        (tmp_path / "zero.py").write_text(ZERO)
        ov = {**ov, "roll_controller": f"{tmp_path / 'zero.py'}:Zero"}
    py, fa = _same(scenario, ov, tmp_path)
    assert fa.metrics["engine"] == "python"
    assert why in fa.metrics["engine_note"]


def test_compiled_requested_but_unsupported_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    run = execute("flat-turn", {"duration": 0.5, "engine": "compiled", "imu_delay_steps": 2}, from_text=False)
    assert run.metrics["engine"] == "python"
    assert "engine = compiled: running the Python path" in capsys.readouterr().err


def test_compiled_is_deterministic(tmp_path: Path) -> None:
    ov = {"duration": 3.0, "seed": 7, "engine": "compiled"}
    a, ab = _run("flat-turn", ov, "auto", tmp_path / "a")
    b, bb = _run("flat-turn", ov, "auto", tmp_path / "b")
    c, cb = _run("flat-turn", {**ov, "seed": 8}, "auto", tmp_path / "c")
    assert a.metrics["engine"] == "compiled"
    assert ab == bb
    assert cb != ab  # the seed reaches the compiled sensors' noise


def test_stepping_a_compiled_simulation_matches_one_run() -> None:
    """Simulation.step(n) in uneven pieces (pr_sim.load) gives the rows and measurements of one run."""
    import pr_sim

    whole = pr_sim.load("flat-turn", duration=2.0)
    res = whole.run()
    sim = pr_sim.load("flat-turn", duration=2.0)
    for n in (1, 7, 993, 5000):
        sim.step(n)
    assert sim.loop.engine == "compiled"
    part = sim.loop.result()
    assert np.array_equal(part.meas, res.meas) and np.array_equal(part.qpos, res.qpos)
    m = sim.measurements
    assert m.acc_y == res.meas[-1, 1] and m.t == res.t[-1]


@pytest.mark.parametrize("scenario, ov", [("follow-zigzag", {"duration": 2.0}),
                                          ("flat-turn-load", {"duration": 2.0}),
                                          ("bump", {"duration": 2.0, "roll_controller": "lateral-accel-adaptive"})])
def test_stepping_with_python_instants_matches_one_run(scenario: str, ov: dict[str, Any]) -> None:
    """Simulation.step(n) in uneven pieces ends and resumes the kernel around the follower's and the adaptive
    C_roll's Python steps: the same rows and probe as one compiled run and as the Python path."""
    import os

    import pr_sim

    whole = pr_sim.load(scenario, engine="compiled", **ov)
    res = whole.run()
    sim = pr_sim.load(scenario, engine="compiled", **ov)
    for n in (1, 9, 10, 11, 333, 5000):
        sim.step(n)
    assert sim.loop.engine == "compiled" and whole.loop.engine == "compiled", sim.loop.engine_note
    part = sim.loop.result()
    os.environ["PR_SIM_ENGINE"] = "python"
    try:
        ref = pr_sim.load(scenario, **ov).run()
    finally:
        os.environ.pop("PR_SIM_ENGINE")
    for r in (part, ref):
        assert r.n == res.n
        for f in ("qpos", "meas", "probe", "tau"):
            assert np.array_equal(getattr(r, f).view(np.uint8), getattr(res, f).view(np.uint8)), f


def test_a_user_roll_controller_opts_into_the_compiled_path(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """A user's C_roll with a numba ``fast_kernel`` and a ``fast_state`` array runs compiled, bit-identical."""
    from numba import njit

    from pr_sim.sim.compiled.blocks import M_GX, M_ROLL

    @njit
    def pd_kernel(state, mv, theta_ref):  # noqa: ANN001, ANN202  (state: the signal pd_tau first, then kp, kd, limit)
        tau = state[1] * (theta_ref - mv[M_ROLL]) - state[2] * mv[M_GX]
        tau = min(state[3], max(-state[3], tau))
        state[0] = tau
        return tau

    class PDRoll:
        signals = ("pd_tau",)

        def __init__(self) -> None:
            self.fast_state = np.zeros(4)
            self.probe = [0.0]

        fast_kernel = staticmethod(pd_kernel)

        def reset(self, robot: Any) -> None:
            self.fast_state[:] = (0.0, 120.0, 12.0, robot.roll_torque_limit)

        def update(self, meas: Any, theta_ref: float) -> float:
            mv = np.array([meas.t, meas.acc_x, meas.acc_y, meas.acc_z, meas.gyro_x, meas.gyro_y, meas.gyro_z,
                           meas.att_roll, meas.att_pitch])
            tau = float(pd_kernel(self.fast_state, mv, theta_ref))
            self.probe[0] = tau
            return tau

        def fast_sync(self) -> None:  # after compiled steps: the probe from the state the kernel kept
            self.probe[0] = float(self.fast_state[0])

    ov = {"duration": 2.0, "roll_controller": PDRoll}
    py, fa = _same("flat-turn", ov, tmp_path)
    assert fa.metrics["engine"] == "compiled" and "PDRoll" in capsys.readouterr().err
    assert fa.status == Status.OK and "pd_tau" in fa.result.probe_names


def test_auto_keeps_short_runs_on_python_until_the_kernel_is_loaded(monkeypatch: pytest.MonkeyPatch) -> None:
    """In a fresh process a short run would spend more loading numba than the kernel saves; a long one not."""
    import pr_sim.sim.compiled as compiled

    monkeypatch.setattr(compiled, "kernel_loaded", lambda: False)
    short = execute("flat-turn", {"duration": 0.5}, from_text=False)
    assert short.metrics["engine"] == "python" and short.metrics["engine_note"].startswith("auto:")
    forced = execute("flat-turn", {"duration": 0.5, "engine": "compiled"}, from_text=False)
    assert forced.metrics["engine"] == "compiled"
    monkeypatch.setattr(compiled, "AUTO_MIN_STEPS", 400)
    assert execute("flat-turn", {"duration": 0.5}, from_text=False).metrics["engine"] == "compiled"


def test_a_diverging_run_ends_the_same_way_on_both_paths(monkeypatch: pytest.MonkeyPatch) -> None:
    """MuJoCo's warning (raised inside the kernel, GIL released) ends the run at the same step with the same reason."""
    from pr_sim.experiment.runner import prepare
    from pr_sim.sim.loop import Event

    def kick(m: Any, d: Any, ctx: Any) -> None:
        d.qvel[:] = 1e12

    out = []
    for env in ("python", None):
        if env:
            monkeypatch.setenv("PR_SIM_ENGINE", env)
        else:
            monkeypatch.delenv("PR_SIM_ENGINE", raising=False)
        _, _, sim = prepare("flat-turn", {"duration": 1.0, "engine": "compiled"}, from_text=False)
        sim.events.append(Event(200, kick, "kick"))
        res = sim.run()
        out.append((sim.loop.engine, res.status, res.reason, res.n, res.qpos.tobytes()))
    (e0, *a), (e1, *b) = out
    assert (e0, e1) == ("python", "compiled")
    assert a == b and a[0] == Status.DIVERGED and "mjWARN_BADQVEL" in a[1] and a[2] == 201


def test_a_push_that_tips_the_locked_robot_over_is_bit_identical(tmp_path: Path) -> None:
    """The housing scrapes the ground (the 10 ms contact check) and the robot falls: same rows, same reason."""
    from pr_sim.experiment.scenario import Scenario

    sc = Scenario("push-over", "a forward push that tips the locked robot", params={
        "duration": 3.0, "fall_angle": 1.5, "roll_controller": "none", "roll_lock": True},
        disturbances=[dict(kind="push", t=1.0, duration=0.5, force=[300.0, 0.0, 0.0])])
    py, fa = _same(sc, {}, tmp_path)
    assert fa.metrics["engine"] == "compiled" and fa.status == Status.FELL
    assert fa.metrics["scrape_time"] > 0 and fa.result.scrape.any()


def test_the_kernel_is_compiled_once_and_cached_across_processes(tmp_path: Path) -> None:
    """A fresh cache: the first process compiles (one line on stderr); the next loads it from the cache."""
    import subprocess
    import sys

    code = ("import pr_sim; r = pr_sim.run('stand-still', duration=0.01, engine='compiled'); "
            "from pr_sim.sim.compiled import kernel; "
            "print(r.metrics['engine'], sum(kernel.segment.stats.cache_hits.values()))")
    env = {**__import__("os").environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    first = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    second = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    assert "compiling the fast path (built-in blocks; once, cached in" in first.stderr
    assert str(tmp_path / "cache") in first.stderr
    assert first.stdout.split() == ["compiled", "0"]
    assert "compiling the fast path" not in second.stderr
    assert second.stdout.split() == ["compiled", "1"]  # loaded from the cache, not compiled again


def test_an_edited_twin_is_compiled_anew_not_loaded_stale(tmp_path: Path) -> None:
    """numba checks a cached function against its own file only: the kernel's cache folder is named for all of the
    package's sources, so an edit of a twin in blocks*.py (not kernel.py) gives the kernel a new folder."""
    import shutil

    from pr_sim.sim.compiled import cache

    src = Path(cache.__file__).parent
    copy = tmp_path / "compiled"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert cache.sources_key(copy) == cache.sources_key() and cache.cache_dir().name == cache.sources_key()
    f = copy / "blocks_adaptive.py"
    f.write_text(f.read_text().replace("cs[AD_FBSTEPS] += 1.0", "cs[AD_FBSTEPS] += 2.0"))
    assert cache.sources_key(copy) != cache.sources_key()


def test_a_run_without_twins_never_imports_numba() -> None:
    """The structural precheck decides before numba is imported: a long run with a C_roll that has no twin pays
    neither numba's start-up nor its memory (the 3600 s run's memory bound, issue 18), and says why."""
    code = ("import sys, pr_sim\n" + ZERO +
            "r = pr_sim.run('stand-still', duration=41.0, roll_controller=Zero)\n"
            "print(r.metrics['engine'], 'numba' in sys.modules, r.metrics['engine_note'])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    engine, numba_loaded, note = out.stdout.split(maxsplit=2)
    assert (engine, numba_loaded) == ("python", "False") and "has no compiled twin" in note


def test_the_contact_layout_probe_finds_one_offset_every_time() -> None:
    """mjData's ``ncon`` and ``contact`` offsets are found by probing scenes with 4, 0, 1 and 8 contacts: 300 probes
    (cache cleared, two threads stepping MuJoCo meanwhile, the heap changing) all find the same offsets, and they read
    back the robot's own contact count. One resting / lifted pair alone found two candidates in about 1 of 300 probes
    (measured), which sent a run of the CI suite to the Python path."""
    import threading

    import mujoco

    from pr_sim.sim.compiled import capi

    stop = threading.Event()

    def busy() -> None:
        m = mujoco.MjModel.from_xml_string(capi._PROBE)
        d = mujoco.MjData(m)
        while not stop.is_set():
            mujoco.mj_step(m, d)

    threads = [threading.Thread(target=busy) for _ in range(2)]
    for t in threads:
        t.start()
    found, junk = set(), []
    try:
        for k in range(300):
            junk.append(np.full(1 + 37 * k % 4000, 4, dtype=np.int32))  # heap words that read 4
            capi.layout.cache_clear()
            lay = capi.layout()
            found.add((lay.ncon, lay.contact))
    finally:
        stop.set()
        for t in threads:
            t.join()
        capi.layout.cache_clear()
    assert len(found) == 1, found
    m = mujoco.MjModel.from_xml_path(str(Path(__file__).resolve().parent.parent / "models" / "scene.xml"))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    capi.check_layout(d, capi.layout())
