"""Every compiled twin gives its Python block's outputs and probe bit for bit on the same inputs.

Each registered twin (pr_sim.sim.compiled.twins.TWINS) is stepped next to its block on 3000 random
measurement rows (the attitude held between its 100 Hz updates, non-finite readings, housing-rate spikes
that trip the wheel-lift guard, wheels slipping against the gyro). A twin registered without a case here,
or one that drifts by one rounding step, fails this test, not a run.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

pytest.importorskip("numba")

from pr_sim.interface import Measurements, References  # noqa: E402
from pr_sim.sim.sensors import MEAS_FIELDS  # noqa: E402

STEPS = 3000


def _blocks(roll: str, **ov: Any) -> dict[str, Any]:
    from pr_sim.experiment.runner import prepare

    _, _, sim = prepare("flat-turn", {"roll_controller": roll, **ov}, from_text=False)
    c = sim.controller
    c.reset(sim.robot)
    return {"R": c.reference, "wip": c.wip, "yaw": c.yaw, "mixer": c.mixer, "roll": c.roll, "robot": sim.robot}


def _inputs(seed: int, joint: float | None = None, mild: bool = False) -> list[tuple[Measurements, Any]]:
    """Measurement rows and (v_ref, omega_ref, theta_ref, tau pair) inputs, with the awkward cases mixed in."""
    rng = np.random.default_rng(seed)
    rows, held = [], (0.0, 0.0)
    for k in range(STEPS):
        # Measurements' field order: acc xyz, gyro xyz, att roll/pitch, wheel angles, wheel speeds, roll joint
        v = rng.normal(0.0, [1, 2, 1, 0.5, 0.5, 1, 0, 0, 3, 3, 0.05, 0.05, 0.1, 0.5])
        v[10:12] += rng.normal(0.0, 5.0)
        if mild:  # small readings (the adaptive loop off its torque limit: its dither and damping run)
            v *= 0.01
        if k % 10 == 0:
            held = (float(rng.normal(0, 0.1)), float(rng.normal(0, 0.05)))
        v[6], v[7] = held
        if rng.random() < (0.001 if mild else 0.01):
            v[13] += rng.choice([-1.0, 1.0]) * 5.0  # a housing-rate spike: the wheel-lift guard
        if rng.random() < 0.01:
            v[11] += 3.0  # the wheels disagree with the gyro: C_omega's slip check
        if rng.random() < 0.003:
            v[rng.choice([1, 3])] = rng.choice([math.nan, math.inf])
        if joint is not None:  # the roll joint within its stops, now and then on one (the robust loop's RECOVER)
            v[12] = rng.normal(0.0, joint) if rng.random() > 0.02 else rng.choice([-1.0, 1.0]) * 0.44
        meas = Measurements(k * 1e-3, *map(float, v))
        rows.append((meas, (float(rng.normal(1, 0.5)), float(rng.normal(0, 1)), float(rng.normal(0, 0.1)),
                            (float(rng.normal(0, 5)), float(rng.normal(0, 5))))))
    return rows


def _mv(meas: Measurements) -> np.ndarray:
    return np.array([meas.t] + [getattr(meas, f) for f in MEAS_FIELDS])


def _py_call(slot: str, block: Any, meas: Measurements, u: tuple) -> Any:
    v_ref, omega_ref, theta_ref, taus = u
    if slot == "R":
        return block.update(meas, References(v_ref, omega_ref))
    if slot == "wip":
        return block.update(meas, v_ref)
    if slot == "yaw":
        return block.update(meas, omega_ref)
    if slot == "mixer":
        return block.update(meas, taus)
    if slot == "mixer-grip":  # the grip block's Q: (tau_v, (tau_yaw_L, tau_yaw_R))
        return block.update(meas, (taus[0] + taus[1], taus))
    return block.update(meas, theta_ref)


def _twin_input(slot: str, u: tuple) -> Any:
    v_ref, omega_ref, theta_ref, taus = u
    return {"R": References(v_ref, omega_ref), "wip": v_ref, "yaw": omega_ref, "mixer": taus,
            "mixer-grip": (taus[0] + taus[1], taus)}.get(slot, theta_ref)


def _bits(x: Any) -> bytes:
    return np.asarray(x, dtype=float).tobytes()


def _preview(seed: int, n: int = 76, dt: float = 0.02) -> Any:
    """A preview as the follower fills it (changed in place, ``version`` bumped); see :func:`_replan`."""
    from pr_sim.interface import Preview

    pv = Preview(0.0, dt, np.zeros(n), np.zeros(n), n, 0)
    _replan(pv, np.random.default_rng(seed), 0.0)
    return pv


def _replan(pv: Any, rng: np.random.Generator, t: float) -> None:
    """New samples from time t on (a smooth speed ramp, a turn), the next version."""
    s = np.arange(pv.n) * pv.dt
    pv.v_ref[:] = np.clip(rng.normal(1.0, 0.3) + rng.normal(0, 0.5) * s, 0.0, 2.0)
    pv.omega_ref[:] = rng.normal(0, 0.8) * np.sin(rng.uniform(0.5, 3.0) * s + rng.uniform(0, 3))
    pv.t0 = t
    pv.version += 1


def _yaw_inputs(seed: int, k_enc: float) -> list[tuple[Measurements, Any]]:
    """Rows where the encoders' yaw rate (k_enc (w_R - w_L)) agrees with the gyro's about the vertical but in bursts
    of 10-150 ms (a wheel slipping), and omega_ref wanders about the robot's yaw rate (the heading error swings
    +-0.07 rad); the attitude held between its 100 Hz updates, one infinite gyro reading near the end."""
    rng = np.random.default_rng(seed)
    rows, held, burst, kick = [], (0.0, 0.0), 0, 0.0
    for k in range(STEPS):
        t = k * 1e-3
        if k % 10 == 0:
            held = (float(rng.normal(0, 0.1)), float(rng.normal(0, 0.05)))
        roll, pitch = held
        w = 0.8 * math.sin(1.3 * t) + 0.3 * math.sin(7.0 * t)  # the robot's yaw rate [rad/s]
        if burst == 0 and rng.random() < 0.004:
            burst, kick = int(rng.integers(10, 150)), float(rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 3.0))
        slip = kick if burst > 0 else 0.0
        burst = max(0, burst - 1)
        v = rng.normal(0.0, [1, 2, 1, 0.01, 0.01, 0.01, 0, 0, 3, 3, 0, 0, 0.1, 0.5])
        v[3:6] += (-math.sin(pitch) * w, math.sin(roll) * math.cos(pitch) * w, math.cos(roll) * math.cos(pitch) * w)
        v[6], v[7] = held
        base = float(rng.normal(0.0, 5.0))
        v[10], v[11] = base - 0.5 * (w + slip) / k_enc, base + 0.5 * (w + slip) / k_enc
        if k == STEPS - 300:  # one infinite gyro reading: psi_hat is infinite from here, its term on the limit (a
            v[3] = math.inf   # second NaN meeting the first differs only in the NaN's sign; a run ends at the first)
        meas = Measurements(t, *map(float, v))
        omega_ref = w + 0.3 * math.cos(2 * math.pi * t / 1.5) + float(rng.normal(0, 0.05))
        rows.append((meas, (float(rng.normal(1, 0.5)), omega_ref, 0.0, (0.0, 0.0))))
    return rows


def compare(slot: str, block: Any, twin: Any, seed: int = 0, pv: Any = None, replan: int = 0,
            joint: float | None = None, rows: list[tuple[Measurements, Any]] | None = None) -> int:
    """Step ``block`` and ``twin`` side by side; return the first step whose output or probe differs (-1: none).

    A preview-reading block is given ``pv`` (as Fig. 4 does); with ``replan``, the preview changes every
    ``replan`` steps (as the follower's does) and the twin is told as the driver tells it."""
    from pr_sim.sim.compiled import blocks as B

    cp, cs, arr = np.zeros(B.NCP), np.zeros(B.NCS), {"M": np.zeros((1, 1)), "buf": np.zeros((2, 1))}
    twin.pack(block, cp, cs, arr)
    arr = {k: np.ascontiguousarray(v) for k, v in arr.items()}
    probe = getattr(block, "probe", None) or []
    pr = np.array(probe, dtype=float)
    rng = np.random.default_rng(seed + 100)
    if twin.preview is not None:
        twin.preview(block, pv, cs, arr)
    for k, (meas, u) in enumerate(_inputs(seed, joint) if rows is None else rows):
        if replan and k and k % replan == 0:
            _replan(pv, rng, meas.t)
            twin.preview(block, pv, cs, arr)
        if twin.preview is not None:
            block.preview = pv
        want = _py_call(slot, block, meas, u)
        got = twin.step(cp, cs, arr, _mv(meas), _twin_input(slot, u), pr)
        if _bits(want) != _bits(got) or _bits(getattr(block, "probe", None) or []) != _bits(pr):
            return k
    return -1


def _trim_inputs(seed: int, n: int = 14000) -> list[tuple[Measurements, Any]]:
    """Small readings (the adaptive loop off its torque limit) in a drive of 14 s: straight, a steady left turn
    (omega 1 rad/s from 2.8 to 6.0 s), a steady right turn (6.5-10.0 s), straight again; the roll leaning into the
    turns, g on the accelerometer's z', a housing-rate spike late in the right turn (the wheel-lift guard: the
    roll-angle fallback starts while turning) and one in the last straight. The balance trim learns the offset's
    torque and adapts both levers."""
    rng = np.random.default_rng(seed)
    rows, held = [], (0.0, 0.0)

    def omega(t: float) -> float:
        if t < 2.5 or t > 10.5:
            return 0.0
        if t < 2.8:
            return (t - 2.5) / 0.3
        if t < 6.0:
            return 1.0
        if t < 6.5:
            return 1.0 - 2.0 * (t - 6.0) / 0.5
        return -1.0 if t < 10.0 else -1.0 + 2.0 * (t - 10.0)

    spikes = {9700, 13000}
    for k in range(n):
        t = k * 1e-3
        w = omega(t)
        v = rng.normal(0.0, [0.01, 0.02, 0.01, 0.002, 0.002, 0.005, 0, 0, 0.03, 0.03, 0.0005, 0.0005, 0.001, 0.005])
        v[2] += 9.81
        v[5] += w
        v[10:12] += 5.0
        if k % 10 == 0:
            held = (float(-0.1 * w + rng.normal(0, 0.002)), float(rng.normal(0, 0.002)))
        v[6], v[7] = held
        if k in spikes:
            v[13] += 5.0
        rows.append((Measurements(t, *map(float, v)), (1.0, w, -0.1 * w, (0.0, 0.0))))
    return rows


def compare_two(slot: str, a: Any, b: Any, twin: Any, seed: int = 0, joint: float | None = None,
                mild: bool = False, rows: list[tuple[Measurements, Any]] | None = None) -> int:
    """For a twin that runs its block's own Python code at some steps: block ``a`` stepped in Python, a second one,
    ``b``, through its twin (u: (b, meas, theta_ref)); the first step whose output or probe differs, or -1."""
    from pr_sim.sim.compiled import blocks as B

    cp, cs, arr = np.zeros(B.NCP), np.zeros(B.NCS), {"M": np.zeros((1, 1)), "buf": np.zeros((2, 1))}
    twin.pack(b, cp, cs, arr)
    pr = np.array(b.probe, dtype=float)
    if rows is not None:
        mild = False
    for k, (meas, u) in enumerate(_inputs(seed, joint, mild) if rows is None else rows):
        want = a.update(meas, u[2] * (0.1 if mild else 1.0))
        got = twin.step(cp, cs, arr, _mv(meas), (b, meas, u[2] * (0.1 if mild else 1.0)), pr)
        if _bits(want) != _bits(got) or _bits(a.probe) != _bits(pr):
            return k
    return -1


def compare_scheduled(block: Any, twin: Any, seed: int = 0, seen: list[float] | None = None) -> int:
    """The scheduled C_WIP against its twin, its source's J_hat swept twice across the blend's range (noisy)."""
    from types import SimpleNamespace

    from pr_sim.sim.compiled import blocks as B

    rng = np.random.default_rng(seed + 7)
    block.source = SimpleNamespace(load_estimate=3.0)
    cp, cs, arr = np.zeros(B.NCP), np.zeros(B.NCS), {}
    twin.pack(block, cp, cs, arr)
    pr = np.array(block.probe, dtype=float)
    j = 3.0
    for k, (meas, u) in enumerate(_inputs(seed)):
        j = 9.0 + 6.5 * math.sin(2 * math.pi * k / 1500) + float(rng.normal(0.0, 0.3)) if k % 5 == 0 else j
        block.source.load_estimate = j
        want = block.update(meas, u[0])
        got = twin.step(cp, cs, arr, _mv(meas), (u[0], j), pr)
        if _bits(want) != _bits(got) or _bits(block.probe) != _bits(pr):
            return k
        if seen is not None:
            seen.append(block.alpha)
    return -1


def _follower_inputs(seed: int) -> list[Measurements]:
    """The robot driving at about 0.5 m/s with sensor noise and a person 1.2-1.5 m ahead, scanned at 25 Hz
    (two legs, then a lone leg, then nobody for 1.7 s, then two legs: acquire, follow, lose, acquire again)."""
    from pr_sim.interface import Scan

    rng = np.random.default_rng(seed)
    n_beams = 181
    ang = -math.pi / 2 + math.pi / 180 * np.arange(n_beams)
    scan = Scan(-math.pi / 2, math.pi / 180, 8.0, 0.9, 0.1, np.full(n_beams, np.inf), -1.0, 0)
    rows = []
    for k in range(STEPS):
        t = k * 1e-3
        if k % 40 == 0:
            scan = Scan(scan.angle_min, scan.angle_increment, scan.range_max, scan.height, scan.forward,
                        np.full(n_beams, np.inf), t, scan.seq + 1)
            d, y = 1.3 + 0.2 * math.sin(t), 0.15 * math.sin(0.7 * t)
            legs = [] if 1.1 < t < 2.8 else ([(d, y + 0.1)] if 0.8 < t < 1.1 else [(d, y - 0.1), (d, y + 0.1)])
            for cx, cy in legs:  # rays against circles of radius 0.06 (scanner frame, x' ahead of the scanner)
                bx, by = cx - scan.forward, cy
                proj = bx * np.cos(ang) + by * np.sin(ang)
                disc = proj ** 2 - (bx * bx + by * by - 0.06 ** 2)
                hit = (disc >= 0) & (proj > 0)
                r = np.where(hit, proj - np.sqrt(np.maximum(disc, 0.0)), np.inf)
                scan.ranges[:] = np.minimum(scan.ranges, r)
        v = rng.normal(0.0, [0.3, 0.3, 0.3, 0.02, 0.02, 0.05, 0.002, 0.002, 0.1, 0.1, 0.002, 0.1, 0.1, 0.05])
        v[10:12] += 5.0  # wheel speeds: 0.5 m/s
        v[6] += 0.01
        rows.append(Measurements(t, *map(float, v), scan=scan))
    return rows


def compare_follower(a: Any, b: Any, twin: Any, seed: int = 0) -> int:
    """Step follower ``a`` (Python) and a second one, ``b``, through its twin (the kernel's 1 kHz part, its own
    Python methods at the steps the kernel stops in); the first step whose references or probe differ, or -1."""
    from pr_sim.sim.compiled import blocks as B

    cp, cs, arr = np.zeros(B.NCP), np.zeros(B.NCS), {}
    twin.pack(b, cp, cs, arr)
    pr = np.zeros(len(b.probe))
    for k, meas in enumerate(_follower_inputs(seed)):
        ref = a.update(meas, References())
        got = twin.step(cp, cs, arr, _mv(meas), (b, meas), pr)
        if _bits([ref.v_ref, ref.omega_ref]) != _bits(got) or _bits(a.probe) != _bits(pr):
            return k
        if k % 10 == 0 and (_bits(a.preview.v_ref) != _bits(b.preview.v_ref)
                            or _bits(a.preview.omega_ref) != _bits(b.preview.omega_ref)):
            return k
    return -1


def _cases() -> dict[type, list[tuple[str, Any]]]:
    """For each block class with a twin: (slot, block) instances to compare, in several configurations."""
    from pr_sim.controllers.mixer import Mixer
    from pr_sim.controllers.reference import ReferenceGenerator
    from pr_sim.controllers.roll_angle import RollAngleController
    from pr_sim.controllers.roll_lateral_accel import LateralAccelRollController
    from pr_sim.controllers.roll_none import NoRollTorque
    from pr_sim.controllers.wip import WipController
    from pr_sim.controllers.yaw_rate import YawRateController
    from pr_sim.controllers.follower import FollowerBlock
    from pr_sim.controllers.roll_preview import PreviewRollController
    from pr_sim.controllers.roll_robust import RobustLateralAccelController
    from pr_sim.controllers.roll_adaptive import AdaptiveLateralAccelController
    from pr_sim.controllers.wip_robust import ScheduledWipController
    from pr_sim.controllers.yaw_heading import HeadingHoldController
    from pr_sim.controllers.yaw_grip import GripMixer, GripYawController
    from pr_sim.controllers.wip_coriolis import CoriolisWipController

    lat, ang, none = _blocks("lateral-accel"), _blocks("roll-angle"), _blocks("none")
    no_guard = _blocks("lateral-accel", lift_guard_rate=0.0)["roll"]
    no_slip = lat["yaw"]
    no_slip.p = replace(no_slip.p, slip_threshold=None)
    ff = [_blocks("lateral-accel", wip_feedforward=True)["wip"] for _ in range(3)]
    pre = [_blocks("lateral-accel-preview")["roll"] for _ in range(3)]
    pre_no_guard = _blocks("lateral-accel-preview", lift_guard_rate=0.0)["roll"]
    pre[2].use_preview = False
    robust_hz, robust_np = _blocks("lateral-accel-robust")["roll"], _blocks("lateral-accel-robust")["roll"]
    robust_hz.params = replace(robust_hz.params, balance_hold_zero=True)  # HOLD commands 0 (the recovery still runs)
    robust_np.push = None  # no external-torque observer (push_omega = 0)
    # (slot, block[, preview, replan every]): the feed-forward with a follower's changing preview, with the whole
    # timeline as the open-loop scenarios give it, and without any
    timeline = _preview(5, n=STEPS + 200, dt=1e-3)
    heading, heading_no_slip, heading_off = (_heading() for _ in range(3))
    heading_no_slip.p = replace(heading_no_slip.p, slip_threshold=None)
    heading_off.p = replace(heading_off.p, int_limit=0.02)  # its heading term on the limit (the clamp)
    heading_off.while_slipping = False  # and held off while a wheel slips
    heading_gyro, heading_sat = _heading(), _heading()  # issue 14's study options: damp the gyro's yaw rate
    heading_gyro.slip_damping, heading_sat.slip_damping = "gyro", "saturated"
    heading_sat.p = replace(heading_sat.p, int_limit=0.02)  # (while the heading term is on its limit)
    grip_1, grip_no_slip = _grip(), _grip()  # C_omega through the gripping wheel (the suite's configuration)
    grip_1.grip_gain = 1.0
    grip_no_slip.p = replace(grip_no_slip.p, slip_threshold=None)
    # C_WIP with the turn compensation: with the feed-forward (a follower's changing preview, the timeline, none),
    # without it, and with the preview's smoothing
    cor = [_blocks("lateral-accel", wip_feedforward=True, wip_coriolis=True)["wip"] for _ in range(3)]
    cor_noff = [_blocks("lateral-accel", wip_coriolis=True)["wip"] for _ in range(2)]
    return {ReferenceGenerator: [("R", lat["R"])],
            WipController: [("wip", lat["wip"]), ("wip", ff[0], _preview(1), 10), ("wip", ff[1], timeline, 0),
                            ("wip", ff[2], None, 0)],
            YawRateController: [("yaw", ang["yaw"]), ("yaw", no_slip)], Mixer: [("mixer", lat["mixer"])],
            HeadingHoldController: [("yaw", heading), ("yaw", heading_no_slip), ("yaw", heading_off),
                                    ("yaw", heading_gyro), ("yaw", heading_sat)],
            GripYawController: [("yaw", _grip()), ("yaw", grip_1), ("yaw", grip_no_slip)],
            GripMixer: [("mixer-grip", _blocks("lateral-accel-robust", yaw_controller="grip")["mixer"])],
            LateralAccelRollController: [("roll", lat["roll"]), ("roll", no_guard)],
            RollAngleController: [("roll", ang["roll"])], NoRollTorque: [("roll", none["roll"])],
            PreviewRollController: [("roll", pre[0], _preview(2), 10), ("roll", pre_no_guard, _preview(3), 7),
                                    ("roll", pre[1], timeline, 0), ("roll", pre[2], _preview(4), 10)],
            FollowerBlock: [("follower", "leg-tracker"), ("follower", "leg-tracker-plan")],
            AdaptiveLateralAccelController: [("roll-two", "lateral-accel-adaptive", {}),
                                             ("roll-two", "lateral-accel-adaptive", {"lift_guard_rate": 0.0}),
                                             ("roll-two", "lateral-accel-adaptive", {"joint": 0.2}),
                                             ("roll-two", "lateral-accel-adaptive", {"mild": True}),
                                             ("roll-two", "lateral-accel-adaptive", {"trim": True}),
                                             ("roll-two", "lateral-accel-adaptive",
                                              {"trim": True, "adaptive": {"fallback_ref": "balance", "dither_cap": 0.9,
                                                                          "damping_rate": "washout"}}),
                                             *(("roll-two", "lateral-accel-adaptive",
                                                {"trim": True, "adaptive": {"fallback_ref": ref}})
                                               for ref in ("held", "upright", "auto-held")),
                                             ("roll-two", "lateral-accel-adaptive", {"adaptive": {"trim": None}}),
                                             ("roll-two", "lateral-accel-adaptive",
                                              {"trim": True, "adaptive": {"trim": None, "fallback_ref": "balance"}})],
            ScheduledWipController: [("wip-scheduled", {}), ("wip-scheduled", {"wip_feedforward": True})],
            CoriolisWipController: [("wip", cor[0], _preview(6), 10), ("wip", cor[1], timeline, 0),
                                    ("wip", cor[2], None, 0), ("wip", cor_noff[0], _preview(7), 10),
                                    ("wip", cor_noff[1], None, 0), ("wip", _coriolis(0.05), _preview(8), 7),
                                    ("wip", _coriolis(0.05, False), _preview(9), 10)],
            RobustLateralAccelController: [("roll", _blocks("lateral-accel-robust")["roll"], None, 0, 0.2),
                                           ("roll", robust_hz, None, 0, 0.2), ("roll", robust_np, None, 0, 0.2),
                                           ("roll", _blocks("lateral-accel-robust")["roll"]),
                                           *(("roll", _turn_ff(gate, v), None, 0, 0.2)
                                             for gate, v in (("none", "mean"), ("hold", "mean"), ("zero", "min")))]}


def _adaptive(name: str, adaptive: dict[str, Any], **ov: Any) -> Any:
    """The adaptive C_roll, its AdaptiveParams changed by ``adaptive`` (then reset, as a run would)."""
    b = _blocks(name, **ov)["roll"]
    if adaptive:
        b.adaptive = replace(b.adaptive, **adaptive)
        b.reset(b._robot_info)
    return b


def _turn_ff(gate: str, v: str) -> Any:
    """lateral-accel-robust with issue 14's turn feed-forward (a study option; reset as a run would)."""
    blk = _blocks("lateral-accel-robust")
    b = blk["roll"]
    b.params = replace(b.params, turn_ff=True, turn_ff_gate=gate, turn_ff_v=v)
    b.reset(blk["robot"])
    return b


def _coriolis(smoothing: float, feedforward: bool = True) -> Any:
    """C_WIP with the turn compensation, its plans low-passing the preview (WipFeedforward.smoothing), reset."""
    from pr_sim.controllers.wip_coriolis import CoriolisWipController

    blk = _blocks("lateral-accel", wip_feedforward=True, wip_coriolis=True)
    b = blk["wip"]
    ff = replace(b._plan.turn.ff, smoothing=smoothing)
    w = CoriolisWipController(replace(b.p, feedforward=ff if feedforward else None), ff, b._plan.turn.c)
    w.reset(blk["robot"])
    return w


def _grip() -> Any:
    """C_omega through the gripping wheel as the course suite's robust configuration builds it."""
    from pr_sim.experiment.courses import CONTROLLERS

    cfg = dict(CONTROLLERS["robust"])
    assert cfg["yaw_controller"] == "grip"
    return _blocks(cfg.pop("roll_controller"), **cfg)["yaw"]


def _heading() -> Any:
    """C_omega's heading hold as the course suite's robust-heading configuration builds it."""
    from pr_sim.experiment.courses import CONTROLLERS

    cfg = dict(CONTROLLERS["robust-heading"])
    return _blocks(cfg.pop("roll_controller"), **cfg)["yaw"]


def _followers(name: str) -> tuple[Any, Any]:
    """Two followers ``name`` built and reset as a run builds them."""
    from pr_sim.experiment.runner import prepare

    out = []
    for _ in range(2):
        _, _, sim = prepare("follow-zigzag", {"follower": name}, from_text=False)
        f = sim.controller.follower
        f.reset(sim.robot)
        out.append(f)
    return out[0], out[1]


CASES = _cases()


def test_every_registered_twin_has_a_case() -> None:
    from pr_sim.sim.compiled.twins import TWINS

    assert set(TWINS) == set(CASES), "a twin registered without a comparison here (or a case without a twin)"


@pytest.mark.parametrize("cls", list(CASES), ids=lambda c: c.__name__)
def test_twin_matches_its_block_bit_for_bit(cls: type) -> None:
    from pr_sim.sim.compiled.twins import TWINS

    for slot, block, *pv in CASES[cls]:
        if slot == "roll-two":
            ov = dict(pv[0])
            joint, mild = ov.pop("joint", None), ov.pop("mild", False)
            rows = _trim_inputs(0) if ov.pop("trim", False) else None
            ad = ov.pop("adaptive", {})
            a, b = (_adaptive(block, ad, **ov) for _ in range(2))
            assert type(a) is cls
            assert compare_two("roll", a, b, TWINS[cls], 0, joint, mild, rows) == -1, \
                f"{block} {pv} differs from its twin"
            continue
        if slot == "wip-scheduled":
            w = _blocks("lateral-accel-adaptive", wip_design="scheduled", **block)["wip"]
            assert type(w) is cls
            assert compare_scheduled(w, TWINS[cls]) == -1, f"scheduled C_WIP {block} differs from its twin"
            continue
        if slot == "follower":
            a, b = _followers(block)
            assert type(a) is cls
            assert compare_follower(a, b, TWINS[cls]) == -1, f"{block} differs from its twin"
            continue
        assert type(block) is cls
        assert compare(slot, block, TWINS[cls], 0, *pv) == -1, f"{cls.__name__} ({slot}) differs from its twin"


def test_the_guard_and_the_slip_check_were_exercised() -> None:
    """The random inputs reach the branches the twins must copy (else the comparison proves little)."""
    from pr_sim.sim.compiled.twins import TWINS

    roll = _blocks("lateral-accel")["roll"]
    compare("roll", roll, TWINS[type(roll)], seed=1)
    assert roll.guard_steps > 50 and roll.rejected > 0
    yaw = _blocks("lateral-accel")["yaw"]
    slips = 0
    for meas, u in _inputs(2):
        yaw.update(meas, u[1])
        slips += yaw.slipping
    assert slips > 50
    # the random rows keep C_omega slipping nearly throughout; rows with slip bursts reach its re-trust and PI too
    yaw = _blocks("lateral-accel")["yaw"]
    slips = trusted = 0
    was = False
    for meas, u in _yaw_inputs(0, yaw._k):
        yaw.update(meas, u[1])
        slips += yaw.slipping
        trusted += was and not yaw.slipping
        was = yaw.slipping
    assert slips > 200 and trusted > 5 and 3000 - slips > 500
    assert compare("yaw", yaw, TWINS[type(yaw)], 1, rows=_yaw_inputs(1, yaw._k)) == -1


def test_the_heading_holds_branches_were_exercised() -> None:
    """The heading hold's comparison reaches its slip check (re-synchronising, with and without its heading term),
    the heading term on its limit on both sides and off it, and the 100 Hz attitude recompute."""
    from pr_sim.sim.compiled.twins import TWINS

    for p_lim, keep in ((None, True), (0.02, True), (0.02, False)):
        b = _heading()
        if p_lim is not None:
            b.p = replace(b.p, int_limit=p_lim)
        b.while_slipping = keep
        slips = trusted = high = low = free = 0
        was = False
        for meas, u in _yaw_inputs(0, b._k):
            b.update(meas, u[1])
            slips += b.slipping
            trusted += was and not b.slipping
            was = b.slipping
            high += b.heading_error > b.p.int_limit
            low += b.heading_error < -b.p.int_limit
            free += abs(b.heading_error) < b.p.int_limit and not b.slipping
        assert slips > 200 and trusted > 5 and free > 100, (p_lim, slips, trusted, free)
        if p_lim is not None:
            assert high > 100 and low > 100, (high, low)
        assert compare("yaw", b, TWINS[type(b)], 1, rows=_yaw_inputs(1, b._k)) == -1  # from this state, on more rows


def test_the_grip_blocks_branches_were_exercised() -> None:
    """C_omega through the gripping wheel: both wheels rolling, each wheel taken as the gripping one in the slip
    bursts, the encoders trusted again after them; compared with its twin on those rows."""
    from pr_sim.sim.compiled.twins import TWINS

    b = _grip()
    sides = {-1: 0, 0: 0, 1: 0}
    trusted, was = 0, False
    for meas, u in _yaw_inputs(0, b._k):
        b.update(meas, u[1])
        sides[b.grip_side] += 1
        trusted += was and not b.slipping
        was = b.slipping
    assert min(sides.values()) > 50 and trusted > 5, (sides, trusted)
    assert compare("yaw", b, TWINS[type(b)], 1, rows=_yaw_inputs(1, b._k)) == -1


def test_the_turn_feedforward_and_the_gyro_damping_were_exercised() -> None:
    """Issue 14's study options: the turn feed-forward acts (its probe), its gate sees sliding tyres (held or
    dropped); the heading hold's "gyro" and "saturated" rate terms differ from C_omega's rule while slipping."""
    from pr_sim.controllers.roll_robust import HOLD
    from pr_sim.sim.compiled.twins import TWINS

    for gate in ("hold", "zero"):
        b = _turn_ff(gate, "mean")
        ffs, gated = [], 0
        for meas, u in _inputs(4, 0.2):
            b.update(meas, u[2])
            if b.mode != HOLD:  # not HOLD with its zero command
                ffs.append(b.probe[2])
                omega_z = sum(w * g for w, g in zip(b._wz, (meas.gyro_x, meas.gyro_y, meas.gyro_z)))
                gated += abs(b._r_d * (meas.wheel_speed_right - meas.wheel_speed_left) - omega_z) > b._slip
        assert gated > 100 and len(set(ffs)) > 100, (gate, gated)
        assert compare("roll", b, TWINS[type(b)], 5, None, 0, 0.2) == -1
    outs = {}
    for sd in ("wheels", "gyro", "saturated"):
        h = _heading()
        h.slip_damping = sd
        h.p = replace(h.p, int_limit=0.02)
        outs[sd] = [h.update(meas, u[1]) for meas, u in _yaw_inputs(0, h._k)]
        assert compare("yaw", h, TWINS[type(h)], 1, rows=_yaw_inputs(1, h._k)) == -1
    for sd in ("gyro", "saturated"):
        assert sum(a != b for a, b in zip(outs[sd], outs["wheels"])) > 100, sd


def test_the_robust_loops_modes_were_exercised() -> None:
    """LOOP, HOLD (contact lost: housing-rate spikes, a lifted wheel's load) and RECOVER (the joint on its stop),
    the brake's switching curve and the push observer all ran in the comparison."""
    from pr_sim.controllers.roll_robust import HOLD, LOOP, RECOVER
    from pr_sim.sim.compiled.twins import TWINS

    b = _blocks("lateral-accel-robust")["roll"]
    modes, braked = set(), 0
    calls = []
    orig = b._out

    def spy(tau: float, mode: int) -> float:
        calls.append((tau, mode))
        return orig(tau, mode)

    b._out = spy
    assert compare("roll", b, TWINS[type(b)], 4, None, 0, 0.2) == -1
    modes = {m for _, m in calls}
    braked = sum(abs(t) == b._lim for t, _ in calls)
    assert modes == {LOOP, HOLD, RECOVER} and b.stop_entries > 5 and braked > 10 and b.push.d_hat != 0.0


def test_the_adaptive_loops_branches_were_exercised(monkeypatch: pytest.MonkeyPatch) -> None:
    """The kernel's own steps (the lock-in, the dither and damping, a fallback holding) and the block's Python
    steps (retunes, fallbacks starting) both ran; the scheduled C_WIP blended its gains across the range."""
    from pr_sim.sim.compiled import twins_adaptive
    from pr_sim.sim.compiled.twins import TWINS

    calls = [0]
    real = twins_adaptive.python_step

    def counting(*a: Any) -> float:
        calls[0] += 1
        return real(*a)

    monkeypatch.setattr(twins_adaptive, "python_step", counting)
    a, b = (_blocks("lateral-accel-adaptive")["roll"] for _ in range(2))
    assert compare_two("roll", a, b, TWINS[type(a)], 0, None, True) == -1
    kernel_dither = 3000 - calls[0] - a.fallback_steps - a.guard_steps
    assert a.retunes > 10 and a.fallbacks >= 1 and 0 < a.fallback_steps < 2500 and kernel_dither > 300
    assert a._est._z[0][6] != 0.0 and a.scale != 1.0
    w = _blocks("lateral-accel-adaptive", wip_design="scheduled")["wip"]
    seen: list[float] = []
    assert compare_scheduled(w, TWINS[type(w)], 0, seen) == -1
    assert len(set(seen)) > 20 and 0.0 in seen and 1.0 in seen


def test_the_balance_trims_branches_were_exercised() -> None:
    """The adaptive C_roll's balance trim learns the offset's torque driving straight and adapts both levers in the
    steady turns, frozen while the fallback holds; the fallback starts in a turn and holds the sensors' balance
    angle there ("auto"), the upright driving straight (the held roll with "auto-held"); the dither's cap and the
    Euler-rate damping act."""
    from pr_sim.sim.compiled.twins import TWINS

    a, b = (_adaptive("lateral-accel-adaptive", {}) for _ in range(2))
    refs: list[tuple[bool, float]] = []
    real = a._fallback_ref

    def spy() -> float:
        r = real()
        refs.append((r == a._bal_lp, a._trim.omega2_slow))
        return r

    a._fallback_ref = spy
    assert compare_two("roll", a, b, TWINS[type(a)], rows=_trim_inputs(0)) == -1
    trim = a._trim
    assert trim.tau_offset != 0.0 and trim.lever[0] != 0.0 and trim.lever[1] != 0.0, (trim.tau_offset, trim.lever)
    assert a.fallbacks >= 1 and a.fallback_steps > 500
    assert any(bal and w2 > 0.09 for bal, w2 in refs) and any(not bal and w2 < 0.09 for bal, w2 in refs)
    for ref, straight in (("auto", 0.0), ("auto-held", None)):  # what the fallback holds driving straight
        a = _adaptive("lateral-accel-adaptive", {"fallback_ref": ref})
        held = []
        orig = a._fallback_ref

        def spy2(orig: Any = orig, a: Any = a, held: list[float] = held) -> float:
            r = orig()
            if a._trim.omega2_slow < 0.09:
                held.append(r)
            return r

        a._fallback_ref = spy2
        for meas, u in _trim_inputs(0):
            a.update(meas, u[2])
        assert held and (all(r == 0.0 for r in held) if straight == 0.0 else all(r == a._hold_ref for r in held))
        assert straight == 0.0 or a._hold_ref != 0.0
    c = _adaptive("lateral-accel-adaptive", {"dither_cap": 0.9})
    assert c.scale > 0.9 or c.adaptive.s_min > 0.9  # the cap is below the gain scale: it acts


def test_the_compiled_speed_plan_preview_matches_its_method() -> None:
    """SpeedPlan.predict and CompiledPredict give the same bits from random states and queues of demands
    (committed demands due inside the horizon, rates that reverse, the speed limit and zero reached)."""
    from pr_sim.controllers.speed_plan import SpeedPlan, SpeedPlanParams
    from pr_sim.sim.compiled.follow import CompiledPredict

    rng = np.random.default_rng(3)
    hit_zero = hit_max = 0
    for i in range(300):
        plan = SpeedPlan(SpeedPlanParams(k_v=rng.uniform(1, 5), tau_a=rng.choice([0.0, 0.1, 0.15]), jerk=rng.uniform(2, 9),
                                         commit=rng.choice([0.0, 0.1, 0.3]), v_max=1.9), 1e-3)
        plan.v, plan.a, plan._t = rng.uniform(0, 1.9), rng.normal(0, 1), rng.uniform(0, 10)
        plan._active = (plan._t - rng.uniform(0, 2), rng.uniform(-0.5, 2.5), rng.normal(0, 2))
        for j in range(rng.integers(0, 12)):
            plan._queue.append((plan._t + 0.01 * j + rng.uniform(0, 0.3), rng.uniform(-0.2, 2.4), rng.normal(0, 1.5)))
        want, got = np.zeros(76), np.zeros(76)
        plan.predict(want, 0.02)
        CompiledPredict(plan)(got, 0.02)
        assert _bits(want) == _bits(got), i
        hit_zero += want.min() == 0.0
        hit_max += want.max() == 1.9
    assert hit_zero > 10 and hit_max > 10


def test_the_follower_and_preview_branches_were_exercised() -> None:
    """The follower acquires, follows (its preview replanned every 10 ms), loses the person and finds them again;
    the preview C_roll replans and runs its state space; the feed-forward plans from the preview."""
    from pr_sim.sim.compiled.twins import TWINS

    for name in ("leg-tracker", "leg-tracker-plan"):
        a, _ = _followers(name)
        seen, lost, v_max = 0, 0, 0.0
        for meas in _follower_inputs(0):
            ref = a.update(meas, References())
            age = meas.t - a.last_seen
            seen += a.tracking and age < 0.1
            lost += a.tracking and age > a.p.lost_after
            v_max = max(v_max, ref.v_ref)
        assert seen > 1000 and lost > 50 and v_max > 0.3 and a.preview.version > 200, name
    pre = _blocks("lateral-accel-preview", lift_guard_rate=0.0)["roll"]
    pv = _preview(2)
    compare("roll", pre, TWINS[type(pre)], 0, pv, 10)
    assert pre._version == pv.version > 250 and pre.guard_steps == 0 and abs(pre.probe[3]) > 0.0
    ff = _blocks("lateral-accel", wip_feedforward=True)["wip"]
    pv = _preview(1)
    compare("wip", ff, TWINS[type(ff)], 0, pv, 10)
    assert ff._plan._version == pv.version > 250 and abs(ff._plan.u_ff) > 0.1
    for feedforward in (True, False):  # the turn compensation plans from the preview (and with it the pitch plan)
        cor = _blocks("lateral-accel", wip_feedforward=feedforward, wip_coriolis=True)["wip"]
        pv = _preview(6)
        assert compare("wip", cor, TWINS[type(cor)], 0, pv, 10) == -1
        turn = cor._plan.turn
        assert turn._version == pv.version > 250 and abs(turn.u_ff) > 1e-3 and max(map(abs, turn._W)) > 0.01
        assert (cor._plan.plan is not None) == feedforward
        assert feedforward is False or cor._plan.plan._version == pv.version


def test_every_twin_was_checked_against_its_blocks_current_code() -> None:
    """A block edited after its twin was checked (a merge, a fix) fails here until the comparisons above pass on it
    again and its new fingerprint is recorded in pr_sim.sim.compiled.structure.FINGERPRINTS; meanwhile its runs
    take the Python path (next test)."""
    from pr_sim.controllers.fig4 import Fig4Controller
    from pr_sim.sim.compiled import structure

    assert set(structure.FINGERPRINTS) == set(structure.TWINNED) | {Fig4Controller}
    changed = {c.__name__: structure.current_fingerprint(c) for c, fp in structure.FINGERPRINTS.items()
               if structure.current_fingerprint(c) != fp}
    assert not changed, f"changed since their twins were checked (the new fingerprints, once checked): {changed}"


def test_a_changed_block_runs_the_python_path_and_says_why(monkeypatch: pytest.MonkeyPatch) -> None:
    from pr_sim.controllers.roll_lateral_accel import LateralAccelRollController
    from pr_sim.experiment.runner import execute
    from pr_sim.sim.compiled import fingerprint, structure

    run = execute("flat-turn", {"duration": 0.2, "engine": "compiled"}, from_text=False)
    assert run.metrics["engine"] == "compiled"
    monkeypatch.setitem(structure.FINGERPRINTS, LateralAccelRollController, "0123456789abcdef")
    run = execute("flat-turn", {"duration": 0.2, "engine": "compiled"}, from_text=False)
    assert run.metrics["engine"] == "python"
    assert "LateralAccelRollController's code changed since its compiled twin was checked" in run.metrics["engine_note"]
    # the fingerprint sees an edit inside a method, not one elsewhere in the module
    src = fingerprint._source(LateralAccelRollController._step.__code__)
    assert "np.dot(self._M, z, out=out)" in src and "def _hold" not in src


def test_the_fingerprint_follows_the_methods_not_the_rest_of_the_module(tmp_path: Any) -> None:
    """The same class under another module docstring keeps its fingerprint; one operation reordered changes it."""
    import importlib.util

    from pr_sim.sim.compiled.fingerprint import fingerprint

    body = ("class Base:\n    def reset(self):\n        self.x = 0.0\n\n"
            "class Block(Base):\n    signals = ('a',)\n\n    def update(self, m, u):\n        return {op}\n")
    fps = []
    for i, (doc, op) in enumerate([("one", "2.0 * u + 1.0"), ("two\nlines", "2.0 * u + 1.0"),
                                   ("one", "1.0 + 2.0 * u")]):
        (tmp_path / f"v{i}").mkdir()
        f = tmp_path / f"v{i}" / "blk.py"
        f.write_text(f'"""{doc}"""\n' + body.format(op=op))
        spec = importlib.util.spec_from_file_location("blk", f)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        fps.append(fingerprint(mod.Block))
    assert fps[0] == fps[1] != fps[2]


def test_a_twin_one_rounding_step_off_is_caught() -> None:
    """A twin that drifts by one ulp (as a hand-written dot product did) fails the comparison."""
    from pr_sim.sim.compiled.twins import TWINS, Twin

    roll = _blocks("lateral-accel")["roll"]
    good = TWINS[type(roll)]

    def off_by_one_ulp(cp, cs, arr, mv, u, pr):  # noqa: ANN001, ANN202
        return float(np.nextafter(good.step(cp, cs, arr, mv, u, pr), math.inf))

    assert compare("roll", roll, Twin(good.pack, good.unpack, "roll", off_by_one_ulp)) >= 0
