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
