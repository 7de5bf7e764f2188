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
    return {"R": c.reference, "wip": c.wip, "yaw": c.yaw, "mixer": c.mixer, "roll": c.roll}


def _inputs(seed: int) -> list[tuple[Measurements, Any]]:
    """Measurement rows and (v_ref, omega_ref, theta_ref, tau pair) inputs, with the awkward cases mixed in."""
    rng = np.random.default_rng(seed)
    rows, held = [], (0.0, 0.0)
    for k in range(STEPS):
        # Measurements' field order: acc xyz, gyro xyz, att roll/pitch, wheel angles, wheel speeds, roll joint
        v = rng.normal(0.0, [1, 2, 1, 0.5, 0.5, 1, 0, 0, 3, 3, 0.05, 0.05, 0.1, 0.5])
        v[10:12] += rng.normal(0.0, 5.0)
        if k % 10 == 0:
            held = (float(rng.normal(0, 0.1)), float(rng.normal(0, 0.05)))
        v[6], v[7] = held
        if rng.random() < 0.01:
            v[13] += rng.choice([-1.0, 1.0]) * 5.0  # a housing-rate spike: the wheel-lift guard
        if rng.random() < 0.01:
            v[11] += 3.0  # the wheels disagree with the gyro: C_omega's slip check
        if rng.random() < 0.003:
            v[rng.choice([1, 3])] = rng.choice([math.nan, math.inf])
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
    return block.update(meas, theta_ref)


def _twin_input(slot: str, u: tuple) -> Any:
    v_ref, omega_ref, theta_ref, taus = u
    return {"R": References(v_ref, omega_ref), "wip": v_ref, "yaw": omega_ref, "mixer": taus}.get(slot, theta_ref)


def _bits(x: Any) -> bytes:
    return np.asarray(x, dtype=float).tobytes()


def compare(slot: str, block: Any, twin: Any, seed: int = 0) -> int:
    """Step ``block`` and ``twin`` side by side; return the first step whose output or probe differs (-1: none)."""
    from pr_sim.sim.compiled import blocks as B

    cp, cs, arr = np.zeros(B.NCP), np.zeros(B.NCS), {"M": np.zeros((1, 1)), "buf": np.zeros((2, 1))}
    twin.pack(block, cp, cs, arr)
    arr = {k: np.ascontiguousarray(v) for k, v in arr.items()}
    probe = getattr(block, "probe", None) or []
    pr = np.array(probe, dtype=float)
    for k, (meas, u) in enumerate(_inputs(seed)):
        want = _py_call(slot, block, meas, u)
        got = twin.step(cp, cs, arr, _mv(meas), _twin_input(slot, u), pr)
        if _bits(want) != _bits(got) or _bits(getattr(block, "probe", None) or []) != _bits(pr):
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

    lat, ang, none = _blocks("lateral-accel"), _blocks("roll-angle"), _blocks("none")
    no_guard = _blocks("lateral-accel", lift_guard_rate=0.0)["roll"]
    no_slip = lat["yaw"]
    no_slip.p = replace(no_slip.p, slip_threshold=None)
    return {ReferenceGenerator: [("R", lat["R"])], WipController: [("wip", lat["wip"])],
            YawRateController: [("yaw", ang["yaw"]), ("yaw", no_slip)], Mixer: [("mixer", lat["mixer"])],
            LateralAccelRollController: [("roll", lat["roll"]), ("roll", no_guard)],
            RollAngleController: [("roll", ang["roll"])], NoRollTorque: [("roll", none["roll"])]}


CASES = _cases()


def test_every_registered_twin_has_a_case() -> None:
    from pr_sim.sim.compiled.twins import TWINS

    assert set(TWINS) == set(CASES), "a twin registered without a comparison here (or a case without a twin)"


@pytest.mark.parametrize("cls", list(CASES), ids=lambda c: c.__name__)
def test_twin_matches_its_block_bit_for_bit(cls: type) -> None:
    from pr_sim.sim.compiled.twins import TWINS

    for slot, block in CASES[cls]:
        assert type(block) is cls
        assert compare(slot, block, TWINS[cls]) == -1, f"{cls.__name__} ({slot}) differs from its twin"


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


def test_a_twin_one_rounding_step_off_is_caught() -> None:
    """A twin that drifts by one ulp (as a hand-written dot product did) fails the comparison."""
    from pr_sim.sim.compiled.twins import TWINS, Twin

    roll = _blocks("lateral-accel")["roll"]
    good = TWINS[type(roll)]

    def off_by_one_ulp(cp, cs, arr, mv, u, pr):  # noqa: ANN001, ANN202
        return float(np.nextafter(good.step(cp, cs, arr, mv, u, pr), math.inf))

    assert compare("roll", roll, Twin(good.pack, good.unpack, "roll", off_by_one_ulp)) >= 0
