"""`pr-sim run` recordings read back with Rerun's own reader, against trace.parquet."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from pr_sim.io.trace import read_parquet
from test_recording import Rrd, expected_ns, line_index


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pr_sim.cli.main", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def test_run_recording_matches_trace(tmp_path: Path) -> None:
    root = Path(__file__).resolve().parent.parent
    out = tmp_path / "run"
    p = _cli("run", "flat-turn", "--set", "duration=5", "--out", str(out), cwd=root)
    assert p.returncode in (0, 1), p.stderr  # a 5 s turn has no steady window: bounds may fail
    trace = read_parquet(out / "trace.parquet")
    rrd = Rrd(out / "recording.rrd")
    entity = "/plots/roll/lateral-accel"
    ns, values = rrd.series(entity, "Scalars:scalars")
    np.testing.assert_array_equal(ns, expected_ns(trace["t"]))
    i = line_index(rrd, entity, "roll")
    np.testing.assert_array_equal(np.array([v[i] for v in values]), trace["roll"])
    # every moving body of the robot has poses, the blueprint is stored
    for body in ("base", "upper", "wheel_left", "wheel_right"):
        assert f"/lateral-accel/world/bodies/{body}" in rrd.temporal


def test_compare_recording_holds_both_variants(tmp_path: Path) -> None:
    root = Path(__file__).resolve().parent.parent
    out = tmp_path / "cmp"
    p = _cli("run", "flat-turn", "--set", "duration=3", "--compare", "roll_controller=lateral-accel,roll-angle",
             "--out", str(out), cwd=root)
    assert p.returncode in (0, 1), p.stderr
    rrd = Rrd(out / "recording.rrd")
    for v in ("lateral-accel", "roll-angle"):
        trace = read_parquet(out / f"roll_controller={v}" / "trace.parquet")
        ns, values = rrd.series(f"/plots/roll/{v}", "Scalars:scalars")
        np.testing.assert_array_equal(ns, expected_ns(trace["t"]))
        i = line_index(rrd, f"/plots/roll/{v}", "roll")
        np.testing.assert_array_equal(np.array([v_[i] for v_ in values]), trace["roll"])


def test_the_recording_child_is_chosen_by_the_tasks_running_now_not_the_disk_wait(tmp_path: Path, monkeypatch) -> None:
    """A child only with a core to spare: the running count (this process included) <= the cores; the load average,
    which also counts tasks waiting for the disk, only where the running count is unknown."""
    import os

    from pr_sim.experiment import record_child as rc

    f = tmp_path / "loadavg"
    f.write_text("3.10 1.20 1.10 2/115 12345\n")
    assert rc.running_now(path=str(f), gap_s=0.0) == 2
    assert rc.running_now(path=str(tmp_path / "missing"), gap_s=0.0) is None
    monkeypatch.delenv("PR_SIM_RECORDING_CHILD", raising=False)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setattr(os, "getloadavg", lambda: (3.1, 1.2, 1.1))  # disk wait: high, yet the cores are idle
    for running, child in ((1, True), (2, True), (3, False)):
        monkeypatch.setattr(rc, "running_now", lambda running=running: running)
        assert rc.worth_a_child() is child, running
    monkeypatch.setattr(rc, "running_now", lambda: None)
    assert rc.worth_a_child() is False  # falls back on the load average: 3.1 > 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    monkeypatch.setattr(rc, "running_now", lambda: 1)
    assert rc.worth_a_child() is False  # one core: nothing to spare
    monkeypatch.setenv("PR_SIM_RECORDING_CHILD", "1")
    assert rc.worth_a_child() is True
