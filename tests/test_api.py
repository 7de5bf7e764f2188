"""The Python API: the README's "Python API" block runs as written, and controllers go in as objects."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import pr_sim
from pr_sim.controllers import register
from pr_sim.interface import BuildContext, Measurements, RobotInfo

README = Path(pr_sim.__file__).resolve().parent.parent / "README.md"


def readme_python_api_block() -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "the README's Python API section has no python block"
    return blocks[0]


def test_readme_python_api_block_runs(tmp_path, monkeypatch, capsys) -> None:
    """Load, run the paper's turn with a controller object, read the trace, plot: the physics as the paper says."""
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(readme_python_api_block(), "README.md:Python API", "exec"), ns)
    paper, mine = ns["paper"], ns["mine"]
    # The paper's loop zeroes a_y in the turn; a roll-angle PD fed eq. (2) leans too far and leaves a_y < 0.
    assert paper.status == "ok" and abs(paper.metrics["steady_a_y_true"]) <= 0.05
    assert mine.status == "ok" and mine.metrics["steady_a_y_true"] < -0.1
    assert abs(paper.metrics["steady_roll"] - paper.metrics["steady_roll_balance"]) <= 0.005
    # The block's own signal reached the trace: theta_ref - att_roll, small in the steady turn.
    err = mine.trace["roll_error"][mine.trace["t"] > 10.0]
    assert np.all(np.abs(err) < 0.01)
    assert (tmp_path / "turn1-a_y.png").stat().st_size > 10_000
    assert {p.name for p in (tmp_path / "out" / "my-roll").iterdir()} >= {"metrics.json", "trace.parquet",
                                                                           "recording.rrd"}
    assert ns["table"].num_rows == len(mine.trace["t"])
    out = capsys.readouterr().out
    assert "True" in out  # the tighter turn, built in Python, held its bound
    sim = ns["sim"]
    assert sim.t == pytest.approx(2.0) and abs(sim.truth["roll"]) < 0.02


class Zero:
    """A C_roll commanding nothing (on a free roll joint the body falls toward the stop)."""

    def reset(self, robot: RobotInfo) -> None:
        self.dt = robot.dt

    def update(self, meas: Measurements, theta_ref: float) -> float:
        return 0.0


def test_controller_as_object_class_or_factory_gives_the_same_run() -> None:
    kw = dict(duration=1.0, roll_lock=True)
    by_obj = pr_sim.run("stand-still", roll_controller=Zero(), **kw)
    by_cls = pr_sim.run("stand-still", roll_controller=Zero, **kw)
    by_factory = pr_sim.run("stand-still", roll_controller=lambda ctx: Zero(), **kw)
    assert by_obj.params["roll_controller"] == "python:Zero"
    for other in (by_cls, by_factory):
        for col in ("roll", "pitch", "tau_roll"):
            assert np.array_equal(by_obj.trace[col], other.trace[col])


def test_register_a_named_block_then_use_it_by_name() -> None:
    made: list[BuildContext] = []

    def factory(ctx: BuildContext) -> Zero:
        made.append(ctx)
        return Zero()

    register("test-zero", factory)
    run = pr_sim.run("stand-still", roll_controller="test-zero", duration=0.5, roll_lock=True)
    assert run.status == "ok" and made and made[0].robot.g == pytest.approx(9.81)
    assert made[0].params["duration"] == 0.5
    assert "test-zero" in pr_sim.controllers.names("roll_controller")


def test_bad_input_through_the_api_raises_input_error_with_the_cli_message() -> None:
    with pytest.raises(pr_sim.InputError, match=r"unknown parameter 'v_reff' \(did you mean: v_ref"):
        pr_sim.run("flat-turn", v_reff=1.0)
    with pytest.raises(pr_sim.InputError, match="unknown roll_controller 'lateral-acel'"):
        pr_sim.run("flat-turn", roll_controller="lateral-acel")
    with pytest.raises(pr_sim.InputError, match="neither a block, a class nor a factory"):
        pr_sim.run("flat-turn", roll_controller=object())
    with pytest.raises(pr_sim.InputError, match="lacks reset"):
        pr_sim.run("flat-turn", roll_controller=lambda: object())
    with pytest.raises(pr_sim.InputError, match="unknown scenario"):
        pr_sim.load("flat-trun")
    with pytest.raises(pr_sim.InputError, match="out of range"):
        pr_sim.Scenario("x", "y", params={"v_ref": 99.0})
    with pytest.raises(pr_sim.InputError, match="bound on unknown metric"):
        pr_sim.Scenario("x", "y", bounds={"no_such_metric": {"max": 1.0}})


def test_stepping_matches_a_whole_run_bit_for_bit() -> None:
    whole = pr_sim.run("bump", duration=2.0)
    sim = pr_sim.load("bump", duration=2.0)
    while not sim.done:
        sim.step(137)
    res = sim.loop.result()
    assert res.n == len(whole.trace["t"])
    assert np.array_equal(res.qpos, whole.result.qpos) and np.array_equal(res.tau, whole.result.tau)
    sim.reset()
    assert sim.t == 0.0 and not sim.done
    sim.step(500)
    assert sim.truth["roll"] == whole.trace["roll"][499]
    m = sim.measurements
    assert isinstance(m, Measurements) and math.isfinite(m.acc_y)
    assert not hasattr(m, "roll") and "roll" in sim.truth  # truth kept apart from what the controller sees
