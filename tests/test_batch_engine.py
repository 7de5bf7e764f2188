"""Batch mode as studies use it: many robots per compiled call, chosen by default for runs that share a model,
isolated in a worker process (a run that kills its process is pinned on that run), results as the pool's."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("numba")

from pr_sim.cli.main import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _summary(out: Path) -> list[dict[str, str]]:
    with open(out / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


def _session(out: Path) -> dict[str, Any]:
    return json.loads((out / "study.json").read_text())["session"]


def test_gang_steps_robots_of_different_lengths_and_events_as_alone() -> None:
    """One compiled call per segment for up to 4 robots: 5 robots (padding, robots joining and leaving), a payload
    loaded mid-run (an event between calls), four durations; each robot's record as alone (Python loop)."""
    import numpy as np

    from pr_sim.experiment.runner import prepare
    from pr_sim.experiment.study.batch import run_robots
    from pr_sim.sim.compiled import many

    ov = [{"seed": s, "duration": d, "payload_mass": 5.0, "payload_time": 0.5}
          for s, d in ((0, 2.5), (1, 0.7), (2, 1.9), (3, 2.5), (4, 1.2))]
    sims = [prepare("flat-turn", {**o, "engine": "compiled"}, from_text=False)[2] for o in ov]
    seen: list[many.Gang] = []
    real = many.Gang.__enter__

    def spy(self: many.Gang) -> many.Gang:
        seen.append(self)
        return real(self)

    many.Gang.__enter__ = spy  # type: ignore[method-assign]
    try:
        assert run_robots(sims, 1) > 0
    finally:
        many.Gang.__enter__ = real  # type: ignore[method-assign]
    gang = seen[0]
    assert gang.calls > 0 and gang.robot_segments > gang.calls  # several robots per call
    assert many.CURRENT is None
    for o, sim in zip(ov, sims):
        alone = prepare("flat-turn", dict(o), from_text=False)[2]
        os.environ["PR_SIM_ENGINE"] = "python"
        try:
            ref = alone.run()
        finally:
            del os.environ["PR_SIM_ENGINE"]
        got = sim.loop.result()
        assert sim.loop.engine == "compiled" and alone.loop.engine == "python"
        assert got.meas.shape[0] == round(o["duration"] * 1000)
        assert got.status == ref.status and got.reason == ref.reason
        for name in ("qpos", "qvel", "sensordata", "tau", "meas", "probe", "body_pos", "body_quat", "cg"):
            assert np.array_equal(getattr(got, name), getattr(ref, name), equal_nan=True), (o, name)
    assert not np.array_equal(sims[0].loop.result().meas, sims[3].loop.result().meas)  # seeds differ


def _sweep(out: Path, *extra: str, seeds: str = "0,1,2,3,4", duration: str = "0.6") -> int:
    return main(["sweep", "flat-turn", "--set", f"seed={seeds}", "--set", f"duration={duration}", "--workers", "2",
                 "--out", str(out), "--no-report", *extra])


def test_default_engine_is_batch_for_runs_that_share_a_model_with_the_pools_results(tmp_path: Path) -> None:
    assert _sweep(tmp_path / "auto") in (0, 1)
    assert _sweep(tmp_path / "local", "--engine", "local") in (0, 1)
    auto, local = _session(tmp_path / "auto"), _session(tmp_path / "local")
    assert auto["engine"].startswith("batch of robots") and auto["engine_choice"].startswith("batch")
    assert local["engine"].startswith("local pool")
    for name in ("summary.csv", "summary.parquet"):
        assert (tmp_path / "auto" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name
    runs = [r["run"] for r in _summary(tmp_path / "auto")]
    assert len(runs) == 5
    for run in runs:  # every run's files too (the metrics but the engine and timings)
        assert (tmp_path / "auto" / run / "trace.parquet").read_bytes() == \
            (tmp_path / "local" / run / "trace.parquet").read_bytes()
        a = json.loads((tmp_path / "auto" / run / "metrics.json").read_text())
        b = json.loads((tmp_path / "local" / run / "metrics.json").read_text())
        assert a["engine"] == "compiled"
        for k in set(a) - {"engine", "engine_note", "wall_time_s", "real_time_factor", "trace_sha256"}:
            assert a[k] == b[k] or a[k] != a[k], k


def test_runs_that_change_the_plant_keep_the_pool(tmp_path: Path) -> None:
    rc = main(["sweep", "flat-turn", "--set", "payload_mass=0,5", "--set", "duration=0.3", "--workers", "2",
               "--out", str(tmp_path / "o"), "--no-report"])
    assert rc in (0, 1)
    s = _session(tmp_path / "o")
    assert s["engine"].startswith("local pool") and "do not share a model" in s["engine_choice"]


KILLER = """
import os, signal
from pr_sim.controllers import registry

def make(ctx):
    if ctx.params["seed"] == 2:
        os.kill(os.getpid(), signal.SIGKILL)  # a run whose process dies (as if out of memory)
    return registry.build("roll_controller", "lateral-accel", ctx)
"""


def test_a_run_that_kills_the_batch_worker_is_pinned_on_that_run(tmp_path: Path, capsys) -> None:
    (tmp_path / "killer.py").write_text(KILLER)
    out = tmp_path / "out"
    rc = main(["sweep", "stand-still", "--set", "seed=1,2,3,4,5,6", "--set", "duration=0.3",
               "--set", f"roll_controller={tmp_path / 'killer.py'}:make", "--engine", "batch", "--workers", "2",
               "--out", str(out), "--no-report"])
    assert rc == 1
    rows = _summary(out)
    assert [r["status"] for r in rows] == ["ok", "worker-died", "ok", "ok", "ok", "ok"]
    assert "SIGKILL" in rows[1]["reason"]
    assert _session(out)["engine"].startswith("batch of robots")
    for r in rows:
        if r["status"] == "ok":
            assert (out / r["run"] / "trace.parquet").exists()
    assert "FAILED" in capsys.readouterr().err


def _session_processes(sid: int) -> list[int]:
    pids = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(p.name))
    return pids


def test_signal_stops_a_batch_study_cleanly(tmp_path: Path) -> None:
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pr_sim", "sweep", "flat-turn", "--set", "seed=" + ",".join(map(str, range(1, 13))),
           "--set", "duration=40", "--workers", "2", "--out", str(out), "--no-report"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         cwd=ROOT)
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob(".spool")) and time.monotonic() < deadline:  # the runs are handed out
            time.sleep(0.05)
        time.sleep(2.0)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 128 + signal.SIGINT, err
    assert "batch of robots" in err
    rows = _summary(out)
    status = [r["status"] for r in rows]
    assert len(rows) == 12 and set(status) <= {"ok", "interrupted", "not-run"}
    assert "interrupted" in status
    for r in rows:
        if r["status"] == "interrupted" and (out / r["run"]).exists():  # stopped in its loop: written
            rec = json.loads((out / r["run"] / "metrics.json").read_text())
            assert rec["status"] == "interrupted" and rec["t_end"] < 40.0
        elif r["status"] == "interrupted":
            assert r["reason"] == "interrupted before its loop"
        if r["status"] == "not-run":
            assert not (out / r["run"]).exists()
    deadline = time.monotonic() + 5
    while _session_processes(p.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _session_processes(p.pid) == []  # no batch worker, pool worker or fork server outlives the command
