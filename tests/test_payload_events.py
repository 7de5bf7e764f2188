"""[[payload]] events: the carrier's mass, cg and inertia follow each load and unload; bad events are refused."""
from __future__ import annotations

from pathlib import Path

import pytest

from pr_sim.experiment.runner import execute
from pr_sim.experiment.scenario import Scenario

BASE = {"duration": 3.0, "v_ref": 0.0, "omega_ref": 0.0, "steady_start": 2.5, "noise": False}


def _toml(tmp_path: Path, payload: str, duration: float = 3.0) -> Path:
    f = tmp_path / "bag.toml"
    f.write_text(f'description = "baggage"\n[params]\nduration = {duration}\nv_ref = 0.0\n{payload}\n')
    return f


@pytest.mark.parametrize("payload, words", [
    ('[[payload]]\nt = 1.0\naction = "unload"\nmass = 5.0', ("unloads 5.0 kg", "0 kg")),
    ('[[payload]]\nt = 1.0\nmass = 5.0\n[[payload]]\nt = 2.0\naction = "unload"\nmass = 6.0', ("unloads 6.0 kg",)),
    ('[[payload]]\nt = 1.0\nmass = -2.0', ("mass must be > 0",)),
    ('[[payload]]\nt = 9.0\nmass = 2.0', ("past the end",)),
    ('[[payload]]\nt = 1.0\nmass = 2.0\nheight = 1.4', ("outside the carrier",)),
    ('[[payload]]\nt = 1.0\nmass = 2.0\noffset_y = 0.3', ("outside the carrier",)),
    ('[[payload]]\nt = 1.0\nmass = 2.0\naction = "drop"', ("load or unload",)),
    ('[[payload]]\nt = 1.0\nmas = 2.0', ("unknown key 'mas'",)),
])
def test_bad_payload_events_are_refused_with_one_line(tmp_path, capsys, payload, words) -> None:
    from pr_sim.cli.main import main

    f = _toml(tmp_path, payload)
    out = tmp_path / "out"
    rc = main(["run", str(f), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("pr-sim: error:"), err
    assert all(w in err[0] for w in words), err[0]
    assert not out.exists()


def test_event_past_the_scenarios_end_is_refused_when_built_in_python() -> None:
    from pr_sim.errors import InputError

    with pytest.raises(InputError, match="past the end"):
        Scenario("bag", "x", params=dict(BASE), payload=[{"t": 4.0, "mass": 5.0}])


def test_a_shorter_duration_at_run_time_ends_the_run_before_later_events() -> None:
    sc = Scenario("bag", "x", params=dict(BASE), payload=[{"t": 0.5, "mass": 5.0}, {"t": 2.0, "mass": 5.0}])
    run = execute(sc, {"duration": 1.0}, from_text=False)
    assert run.metrics["status"] == "ok"
    assert run.metrics["load_events"] == 1
    assert run.metrics["upper_mass"] == pytest.approx(23.0)


def test_load_then_unload_restores_the_nominal_body() -> None:
    mass, height, off = 10.0, 0.6, 0.05
    sc = Scenario("bag", "x", params=dict(BASE), payload=[
        {"t": 0.5, "mass": mass, "height": height, "offset_y": off},
        {"t": 1.5, "action": "unload", "mass": 4.0},
        {"t": 2.0, "action": "unload", "mass": 6.0}])
    run = execute(sc, {}, from_text=False)
    tr = run.trace
    assert run.metrics["load_events"] == 3
    assert run.metrics["upper_mass"] == pytest.approx(18.0, abs=1e-9)  # all unloaded at the end
    h0 = tr["cg_height"][200]
    assert h0 == pytest.approx(0.40, abs=1e-6)
    # loaded: the cg of 18 kg at 0.40 m on the centre line and 10 kg at (0.05, 0.6), distance from the roll axis
    hz, hy = (18.0 * 0.40 + mass * height) / 28.0, mass * off / 28.0
    assert tr["cg_height"][1000] == pytest.approx((hz ** 2 + hy ** 2) ** 0.5, abs=1e-6)
    hz2, hy2 = (18.0 * 0.40 + 6.0 * height) / 24.0, 6.0 * off / 24.0
    assert tr["cg_height"][1800] == pytest.approx((hz2 ** 2 + hy2 ** 2) ** 0.5, abs=1e-6)
    assert tr["cg_height"][2800] == pytest.approx(0.40, abs=1e-6)


def test_box_inertia_about_the_roll_axis() -> None:
    import numpy as np

    from pr_sim.sim.payload import body_with_items

    base = (18.0, np.array([0.0, 0.0, 0.40]), np.array([0.32, 0.3, 0.1]))
    M, c, inertia = body_with_items(base, [[10.0, 0.6, 0.0, 0.35, 0.25, 0.25]])
    J_axis = inertia[0] + M * (c[1] ** 2 + c[2] ** 2)
    J_expected = 0.32 + 18.0 * 0.40 ** 2 + 10.0 / 12.0 * (0.25 ** 2 + 0.25 ** 2) + 10.0 * 0.6 ** 2
    assert M == 28.0 and J_axis == pytest.approx(J_expected, rel=1e-12)


def test_a_run_with_payload_events_replays_bit_for_bit(tmp_path, capsys) -> None:
    from pr_sim.cli.main import main

    f = _toml(tmp_path, '[[payload]]\nt = 0.5\nmass = 8.0\nheight = 0.6\n[[payload]]\nt = 1.5\naction = "unload"\n'
                        'mass = 8.0', duration=2.0)
    assert main(["run", str(f), "--out", str(tmp_path / "a"), "--no-recording"]) == 0
    capsys.readouterr()
    assert main(["replay", str(tmp_path / "a"), "--out", str(tmp_path / "b"), "--no-recording"]) == 0
    assert "identical bit for bit" in capsys.readouterr().out
