"""Batch mode: a study's robots run together on threads (compiled loop), with results identical per seed to
single runs of the Python loop (the same trace.parquet bytes, the same metrics)."""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("numba")

from pr_sim.experiment.study.batch import BatchEngine, run_robots, shares_model  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OV = [{"seed": s, "duration": 1.5} for s in range(3)] + [{"seed": 0, "duration": 1.5, "Kp": 2.0},
                                                         {"seed": 1, "duration": 1.5, "roll_controller": "roll-angle"}]


def _tasks() -> list[dict[str, Any]]:
    return [{"index": i, "name": f"run-{i}", "scenario": "flat-turn", "overrides": ov, "fingerprint": str(i),
             "cwd": os.getcwd()} for i, ov in enumerate(OV)]


def _single_python(ov: dict[str, Any]) -> tuple[bytes, dict[str, Any]]:
    """One run alone, in the Python loop."""
    from pr_sim.experiment.runner import execute
    from pr_sim.experiment.study.worker import parquet_bytes

    os.environ["PR_SIM_ENGINE"] = "python"
    try:
        run = execute("flat-turn", dict(ov))
    finally:
        del os.environ["PR_SIM_ENGINE"]
    assert run.metrics["engine"] == "python"
    return parquet_bytes(run), run.metrics


def test_batch_results_are_identical_per_seed_to_single_runs() -> None:
    rows: list[dict[str, Any]] = []
    BatchEngine(2).run(_tasks(), rows.append, stop=False)
    assert sorted(r["index"] for r in rows) == list(range(len(OV)))
    for r in rows:
        ov = OV[r["index"]]
        trace, metrics = _single_python(ov)
        assert r["status"] == "ok", r["reason"]
        assert r["metrics"]["engine"] == "compiled"
        assert r["files"]["trace.parquet"] == trace, ov
        keys = set(metrics) - {"engine", "engine_note"}
        assert keys == set(r["metrics"]) - {"engine", "engine_note"}
        for k in keys:
            a, b = r["metrics"][k], metrics[k]
            assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), k
    # different seeds are different runs (the check above is not vacuous)
    by_seed = {OV[r["index"]]["seed"]: r["files"]["trace.parquet"] for r in rows if len(OV[r["index"]]) == 2}
    assert len(set(by_seed.values())) == 3


def test_robots_on_two_threads_equal_robots_one_by_one() -> None:
    import numpy as np

    from pr_sim.experiment.runner import prepare

    sims = [prepare("flat-turn", {"seed": s, "duration": 1.0, "engine": "compiled"}, from_text=False)[2]
            for s in range(4)]
    assert run_robots(sims, 2) > 0
    for s, sim in enumerate(sims):
        alone = prepare("flat-turn", {"seed": s, "duration": 1.0}, from_text=False)[2].run()
        assert sim.loop.engine == "compiled" and np.array_equal(sim.loop.result().meas, alone.meas)


def test_shares_model() -> None:
    assert shares_model(_tasks())
    assert not shares_model(_tasks() + [{"scenario": "flat-turn", "overrides": {"payload_mass": 5.0}}])
    assert not shares_model([{"scenario": "flat-turn", "overrides": {}}, {"scenario": "bump", "overrides": {}}])


def test_study_cli_runs_in_batch_mode(tmp_path: Path) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "flat-turn"\n[params]\nduration = 0.5\n[grid]\nseed = [0, 1, 2]\n')
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", "study", str(spec), "--engine", "batch",
                        "--workers", "2", "--out", str(out), "--no-report"], capture_output=True, text=True,
                       timeout=300, cwd=ROOT)
    assert p.returncode in (0, 1), p.stderr
    assert "batch of robots on 2 thread(s)" in p.stdout + p.stderr
    assert len(list(out.rglob("trace.parquet"))) == 3
