"""Studies: samplers, study files, resuming, engines with one result, signals, dead workers, the report."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pr_sim.cli.main import main
from pr_sim.errors import InputError
from pr_sim.experiment.study import samplers
from pr_sim.experiment.study.report import wilson

TIMING_FIELDS = ("wall_time_s", "real_time_factor")


# ---------------------------------------------------------------------------------------------
# Samplers and study files


def test_samplers_are_seeded_prefix_stable_and_in_range():
    s = {"a": samplers.parse("a", "uniform(0, 20)"), "b": samplers.parse("b", "normal(1.0, 0.1)"),
         "c": samplers.parse("c", "choice(['x', 'y', 'z'])"), "d": samplers.parse("d", "loguniform(1e-3, 1e1)"),
         "e": samplers.parse("e", "randint(3, 5)")}
    t1 = samplers.draw_table(s, 7, 2000)
    assert samplers.draw_table(s, 7, 10) == t1[:10]  # more samples keep the earlier draws
    only_a = samplers.draw_table({"a": s["a"]}, 7, 10)
    assert [r["a"] for r in only_a] == [r["a"] for r in t1[:10]]  # adding axes keeps them too
    assert samplers.draw_table(s, 8, 10) != t1[:10]
    a = [r["a"] for r in t1]
    assert min(a) >= 0 and max(a) <= 20 and abs(sum(a) / len(a) - 10) < 0.5
    b = [r["b"] for r in t1]
    mean_b = sum(b) / len(b)
    assert abs(mean_b - 1.0) < 0.01 and abs(math.sqrt(sum((x - mean_b) ** 2 for x in b) / len(b)) - 0.1) < 0.01
    assert {r["c"] for r in t1} == {"x", "y", "z"} and {r["e"] for r in t1} == {3, 4, 5}
    logs = sorted(math.log10(r["d"]) for r in t1)
    assert -3 <= logs[0] and logs[-1] <= 1 and abs(logs[len(logs) // 2] - (-1)) < 0.25  # median of log: midpoint


@pytest.mark.parametrize("text", ["uniform(2, 1)", "normal(0)", "gauss(0, 1)", "choice([])", "loguniform(0, 1)",
                                  "randint(1.5, 3)", "uniform(0, nan)", "uniform(0, 'x')"])
def test_bad_samplers_refused(text):
    with pytest.raises(InputError):
        samplers.parse("k", text)


def test_wilson_interval():
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)  # textbook values
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)
    assert wilson(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)


BAD_FILES = [
    ("scenario = 'stand-still'\n[random]\npayload_mass = 'uniform(0, 20'\n", "not a sampler"),
    ("scenario = 'stand-still'\n[grid]\npayload_mass = [0, 60]\n", "out of range"),
    ("scenario = 'stand-still'\n[grid]\npayload_mas = [0, 1]\n", "did you mean: payload_mass"),
    ("scenario = 'stand-still'\nsampels = 3\n[grid]\nv_ref = [0, 1]\n", "unknown top-level key 'sampels'"),
    ("scenario = 'no-such'\n[grid]\nv_ref = [0, 1]\n", "unknown scenario"),
    ("scenario = 'stand-still'\n[grid\nv_ref = [0, 1]\n", "not valid TOML"),
    ("scenario = 'stand-still'\nsamples = 5\n[grid]\nv_ref = [0, 1]\n", "needs at least one random axis"),
    ("scenario = 'stand-still'\n[grid]\nv_ref = [0, 1]\n[report]\nheatmap = ['v_ref', 'seed']\n", "not an axis"),
]


@pytest.mark.parametrize("text, message", BAD_FILES)
def test_bad_study_file_exit_2_one_line_nothing_written(tmp_path, capsys, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    assert main(["study", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("pr-sim: error:")]
    assert len(errors) == 1 and message in errors[0] and str(f) in errors[0] + str(f)
    assert not any(line.startswith("Traceback") for line in err)
    assert not out.exists()


def test_bad_study_file_as_a_command_is_one_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("scenario = 'stand-still'\n[random]\nseed = 'randint(5, 1)'\n")
    p = subprocess.run([sys.executable, "-m", "pr_sim", "study", str(f), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("pr-sim: error: study file")  # one line, no traceback
    assert "randint(a, b) needs integers a <= b" in p.stderr


def test_dask_missing_is_one_line(tmp_path, monkeypatch, capsys):
    import builtins

    real = builtins.__import__

    def no_dask(name, *a, **k):
        if name.split(".")[0] in ("distributed", "dask"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    out = tmp_path / "o"
    rc = main(["sweep", "stand-still", "--set", "seed=1,2", "--engine", "dask", "--cluster", "local:2",
               "--out", str(out)])
    assert rc == 2
    assert "pip install 'pr-sim[cluster]'" in capsys.readouterr().err
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# Resuming


def _summary(out: Path) -> list[dict[str, str]]:
    return list(csv.DictReader((out / "summary.csv").read_text().splitlines()))


def test_resumed_study_runs_only_what_is_missing_or_damaged(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("scenario = 'stand-still'\nstudy_seed = 3\nsamples = 4\n[params]\nduration = 0.4\n"
                 "[random]\npayload_mass = 'uniform(0, 5)'\nseed = 'randint(0, 1000)'\n")
    out = tmp_path / "out"
    args = ["study", str(f), "--out", str(out), "--workers", "2"]
    assert main(args) == 0
    first = _summary(out)
    assert len(first) == 4 and all(r["status"] == "ok" for r in first)
    mtimes = {n: (out / n / "metrics.json").stat().st_mtime_ns for n in ("run-00000", "run-00003")}
    traces = {n: (out / n / "trace.parquet").read_bytes() for n in ("run-00001", "run-00002")}
    import shutil

    shutil.rmtree(out / "run-00001")  # missing
    (out / "run-00002" / "trace.parquet").write_bytes(b"damaged")  # fails verification
    capsys.readouterr()
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "2 of 4 run(s) done and verified, skipped" in err
    assert "run-00001: ok" in err and "run-00002: ok" in err and "run-00000: ok" not in err
    assert {n: (out / n / "metrics.json").stat().st_mtime_ns for n in mtimes} == mtimes  # untouched
    assert {n: (out / n / "trace.parquet").read_bytes() for n in traces} == traces  # the same bytes again
    assert _summary(out) == first
    plan = json.loads((out / "plan.json").read_text())
    assert [r["name"] for r in plan["runs"]] == [f"run-{i:05d}" for i in range(4)]
    assert all(0 <= r["overrides"]["payload_mass"] <= 5 and r["seed"] == r["overrides"]["seed"] for r in plan["runs"])


# ---------------------------------------------------------------------------------------------
# One result on every engine


def _run_files(out: Path) -> dict[str, tuple[bytes, dict]]:
    files = {}
    for d in sorted(p for p in out.iterdir() if p.is_dir()):
        rec = json.loads((d / "metrics.json").read_text())
        for k in TIMING_FIELDS:
            rec.pop(k)
        files[d.name] = ((d / "trace.parquet").read_bytes(), rec)
    return files


def _children() -> list:
    import psutil

    return [c for c in psutil.Process().children(recursive=True) if c.is_running() and
            c.status() != psutil.STATUS_ZOMBIE]


def test_dask_local_cluster_gives_the_local_pools_results(tmp_path, capsys):
    pytest.importorskip("distributed")
    sets = ["--set", "duration=2", "--set", "v_ref=0.5,1.0", "--vary", "payload_mass=uniform(0,10)",
            "--vary", "seed=randint(0,99999)", "--samples", "2", "--study-seed", "5"]
    assert main(["sweep", "straight", *sets, "--workers", "2", "--out", str(tmp_path / "local")]) == 1
    assert main(["sweep", "straight", *sets, "--engine", "dask", "--cluster", "local:2",
                 "--out", str(tmp_path / "dask")]) == 1  # 2 s is shorter than straight's steady window
    err = capsys.readouterr().err
    assert "Dask LocalCluster of 2 worker(s) on 127.0.0.1" in err
    import distributed

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                                  silence_logs=40) as cluster:  # an existing cluster, as `dask scheduler` gives
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert main(["sweep", "straight", *sets, "--engine", "dask", "--scheduler", cluster.scheduler_address,
                     "--out", str(tmp_path / "remote")]) == 1
    from pr_sim.experiment.study.engines import reap_helpers

    reap_helpers()  # the resource tracker this test's own cluster started
    local, dask = _run_files(tmp_path / "local"), _run_files(tmp_path / "dask")
    assert list(local) == [f"run-{i:05d}" for i in range(4)]
    assert local == dask == _run_files(tmp_path / "remote")  # byte-identical traces, same metrics but timing
    summary = (tmp_path / "local" / "summary.csv").read_bytes()
    assert summary == (tmp_path / "dask" / "summary.csv").read_bytes() == (tmp_path / "remote" / "summary.csv").read_bytes()
    rows = _summary(tmp_path / "local")
    assert [r["v_ref"] for r in rows] == ["0.5", "0.5", "1.0", "1.0"]
    assert rows[0]["payload_mass"] == rows[2]["payload_mass"] != rows[1]["payload_mass"]  # sample j shared
    assert all(r["status"] == "ok" and float(r["max_abs_roll"]) < 0.05 for r in rows)
    deadline = time.monotonic() + 10
    while _children() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert [c.cmdline() for c in _children()] == []  # the cluster's and the pool's processes are gone


# ---------------------------------------------------------------------------------------------
# Signals and dead workers


def _session_processes(sid: int) -> list[int]:
    pids = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # field 6 of stat: the session id
            pids.append(int(p.name))
    return pids


@pytest.mark.parametrize("sig, command", [(signal.SIGTERM, "study"), (signal.SIGINT, "sweep")])
def test_signal_stops_the_study_cleanly(tmp_path, sig, command):
    out = tmp_path / "out"
    seeds = list(range(1, 9))
    if command == "study":
        (tmp_path / "s.toml").write_text(f"scenario = 'flat-turn'\n[grid]\nseed = {seeds}\n")
        cmd = [sys.executable, "-m", "pr_sim", "study", str(tmp_path / "s.toml")]
    else:
        cmd = [sys.executable, "-m", "pr_sim", "sweep", "flat-turn", "--set", "seed=" + ",".join(map(str, seeds))]
    # the process pool (these runs would run in batch mode by default: tests/test_batch_engine.py stops one)
    cmd += ["--engine", "local", "--workers", "2", "--out", str(out), "--no-report"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not any(out.glob("*/metrics.json")) and time.monotonic() < deadline:  # one run done, two running
            time.sleep(0.05)
        time.sleep(0.2)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 128 + sig, err
    rows = _summary(out)
    status = [r["status"] for r in rows]
    assert len(rows) == 8 and status.count("ok") >= 1 and "not-run" in status
    assert "interrupted" in status  # the runs in their loops were stopped, not left to finish
    assert f"stopped by {signal.Signals(sig).name}" in err and "not run" in err
    for r in rows:
        if r["status"] == "interrupted" and (out / r["run"]).exists():  # stopped in its loop: written
            rec = json.loads((out / r["run"] / "metrics.json").read_text())
            assert rec["status"] == "interrupted" and rec["t_end"] < 16.0
        elif r["status"] == "interrupted":  # stopped while being built: nothing to write
            assert r["reason"] == "interrupted before its loop"
        if r["status"] == "not-run":
            assert not (out / r["run"]).exists()
    deadline = time.monotonic() + 5
    while _session_processes(p.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _session_processes(p.pid) == []  # no worker, fork server or other child outlives the command
    # the same command again resumes: only the runs not done are run
    p2 = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p2.returncode == 0, p2.stderr
    assert f"{status.count('ok')} of 8 run(s) done and verified, skipped" in p2.stderr
    assert [r["status"] for r in _summary(out)] == ["ok"] * 8


KILLER = """
import os, signal
from pr_sim.controllers import registry

def make(ctx):
    if ctx.params["seed"] == 2:
        os.kill(os.getpid(), signal.SIGKILL)  # a run whose process dies (as if out of memory)
    return registry.build("roll_controller", "lateral-accel", ctx)
"""


def test_a_dead_worker_is_reported_for_its_run_and_the_rest_go_on(tmp_path, capsys):
    (tmp_path / "killer.py").write_text(KILLER)
    out = tmp_path / "out"
    rc = main(["sweep", "stand-still", "--set", "seed=1,2,3,4", "--set", "duration=0.3",
               "--set", f"roll_controller={tmp_path / 'killer.py'}:make", "--workers", "2", "--out", str(out)])
    assert rc == 1
    rows = _summary(out)
    assert [r["status"] for r in rows] == ["ok", "worker-died", "ok", "ok"]
    assert "SIGKILL" in rows[1]["reason"]
    assert "FAILED" in capsys.readouterr().err


def test_a_worker_that_died_idle_is_replaced_and_blamed_for_nothing(tmp_path, monkeypatch):
    """A pool worker whose process is gone before it got a run (its pipe closed): handing it a run fails, the run goes
    to a new worker, and no run is reported as the dead one's (before, the send's BrokenPipeError ended the study with
    exit 141; tests/test_batch_engine.py's killer run met it about once in eight)."""
    from pr_sim.experiment.study.engines import LocalPool
    from pr_sim.experiment.study.execute import run_study
    from pr_sim.experiment.study.spec import Study, parse_grid

    pool = LocalPool(1)
    spawn = pool._spawn
    calls = []

    def first_dead():
        w = spawn()
        if not calls:
            w.proc.kill()
            w.proc.join()
        calls.append(w.proc.pid)
        return w

    monkeypatch.setattr(pool, "_spawn", first_dead)
    study = Study("stand-still", {"duration": "0.2", "steady_start": "0"}, tuple(parse_grid(["seed=1,2,3"])))
    res = run_study(study, tmp_path / "o", engine=pool, report=False)
    assert [r["status"] for r in res.rows] == ["ok", "ok", "ok"], [r.get("reason") for r in res.rows]
    assert len(calls) == 2 and {r["pid"] for r in res.rows} == {calls[1]}


# ---------------------------------------------------------------------------------------------
# The report, and replaying one run alone


def test_report_and_replaying_the_worst_run_alone(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["sweep", "stand-still", "--set", "duration=0.5", "--vary", "accel_bias=uniform(-0.1,0.1)",
               "--vary", "payload_mass=uniform(0,20)", "--samples", "6", "--workers", "2", "--out", str(out)])
    rows = _summary(out)
    k = sum(r["passed"] == "true" for r in rows)
    assert rc == (0 if k == 6 else 1) and all(r["status"] == "ok" for r in rows)
    rep = (out / "report.md").read_text()
    lo, hi = wilson(k, 6)
    assert f"Pass rate: {k}/6 = {k / 6:.1%}** (Wilson 95 % interval {lo:.1%} to {hi:.1%})" in rep
    for png in ("metrics.png", "heatmap.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cmds = [line.split(": ", 1)[1] for line in rep.splitlines() if line.startswith("run-0")]
    assert len(cmds) == 6
    import pyarrow.parquet as pq
    import shlex

    name = rep.split("| run-", 1)[1].split(" ", 1)[0]  # the worst run: first in the table
    worst = [line for line in rep.splitlines() if line.startswith(f"run-{name}: ")][0].split(": ", 1)[1]
    argv = shlex.split(worst)[1:]
    passed = next(r["passed"] for r in rows if r["run"] == f"run-{name}") == "true"
    assert main([*argv, "--out", str(tmp_path / "alone"), "--no-recording"]) == (0 if passed else 1)
    a = (tmp_path / "alone" / "trace.parquet").read_bytes()
    assert a == (out / f"run-{name}" / "trace.parquet").read_bytes()  # bit for bit the study's run
    t = pq.read_table(out / "summary.parquet")
    assert t.num_rows == 6 and t.schema.field("accel_bias").type == "double"
    assert t.column("passed").to_pylist() == [r["passed"] == "true" for r in rows]


def test_accel_bias_shifts_the_balance_the_loop_holds():
    """The loop drives the measured lateral acceleration to zero: a bias b leaves a true a_y of about -b."""
    from pr_sim.experiment.runner import execute

    base = execute("flat-turn", {"noise": "false"})
    biased = execute("flat-turn", {"noise": "false", "accel_bias": "0.1"})
    shift = biased.metrics["steady_a_y_true"] - base.metrics["steady_a_y_true"]
    assert -0.13 < shift < -0.07, shift


def test_report_of_text_grid_and_choice_axes_without_running(tmp_path):
    """The report's heat map bins grid values (given as text) numerically and choice values as categories."""
    from pr_sim.experiment.scenario import load
    from pr_sim.experiment.study import plan
    from pr_sim.experiment.study.report import score, write_report
    from pr_sim.experiment.study.spec import Study, parse_grid, parse_vary

    study = Study("flat-turn", {}, tuple(parse_grid(["v_ref=10e-1,0.9,1.1"])),
                  tuple(parse_vary(["roll_controller=choice(['lateral-accel','roll-angle'])"])), samples=4)
    runs = plan.build(study)
    rows = []
    for r in runs:
        ok = r.values["roll_controller"] == "lateral-accel"
        v = 0.01 if ok else 0.2
        rows.append({"index": r.index, "status": "ok", "passed": ok, "reason": "", "metrics": {"steady_a_y_true": v},
                     "checks": [{"metric": "steady_a_y_true", "op": "abs_max", "limit": 0.05, "value": v, "pass": ok}]})
    write_report(tmp_path, study, load("flat-turn"), runs, rows)
    rep = (tmp_path / "report.md").read_text()
    k = sum(r["passed"] for r in rows)
    assert f"Pass rate: {k}/12" in rep and (tmp_path / "heatmap.png").stat().st_size > 1000
    assert score(rows[0]) == pytest.approx(0.2 if rows[0]["passed"] else 4.0)
    worst = [line for line in rep.splitlines() if line.startswith("| v_ref=") or line.startswith("| run-")]
    assert worst and "roll-angle" in worst[0]  # the failing runs come first


def test_validation_resolves_every_run_and_builds_one_per_structure(monkeypatch):
    """1000 combinations: every value range-checked, but only one model build per distinct structure."""
    from pr_sim.experiment import runner
    from pr_sim.experiment.scenario import load
    from pr_sim.experiment.study import plan
    from pr_sim.experiment.study.spec import Study, parse_grid

    built = []
    real = runner.prepare
    monkeypatch.setattr(runner, "prepare", lambda sc, ov, *a: built.append(dict(ov)) or real(sc, ov, *a))
    grid = parse_grid(["v_ref=" + ",".join(f"{0.1 * i:.1f}" for i in range(1, 26)),
                       "payload_mass=" + ",".join(str(i) for i in range(20)),
                       "roll_controller=lateral-accel,roll-angle"])
    sc = load("flat-turn")
    ticks = []
    runs = plan.validate(sc, plan.build(Study("flat-turn", {}, tuple(grid))), lambda *a: ticks.append(a))
    assert len(runs) == 1000 and len(built) == 2
    assert {b["roll_controller"] for b in built} == {"lateral-accel", "roll-angle"}
    assert ticks[0] == ("resolving parameters", 1, 1000) and len(ticks) >= 16  # progress all along
    bad = parse_grid(["v_ref=0.5,1.0,3.5", "payload_mass=0,1"])
    with pytest.raises(InputError, match=r"v_ref=3.5,payload_mass=0: parameter 'v_ref' = 3.5 is out of range"):
        plan.validate(sc, plan.build(Study("flat-turn", {}, tuple(bad))))


# ---------------------------------------------------------------------------------------------
# One nominal model per worker


_MISMATCHES = [  # what a study varies: none of it changes the nominal model the controller is designed from
    {"friction": 0.4, "tyre_stiffness": 2.0e4, "seed": 1},
    {"friction": 1.0, "wheel_radius_left_scale": 0.93, "payload_mass": 15.0, "seed": 2},
    {"tyre_damping": 150.0, "wheel_radius_right_scale": 1.07, "accel_bias": 0.08, "seed": 3},
    {"friction": 0.7, "payload_mass": 4.0, "seed": 4},
]


def _tasks(sc):
    base = {"duration": 1.5, "steady_start": 1.0}
    return [{"index": i, "name": f"run-{i}", "scenario": sc, "overrides": {**base, **ov}, "fingerprint": "f" * 64,
             "recording": False, "cwd": os.getcwd()} for i, ov in enumerate(_MISMATCHES)]


def _outcome(row):
    m = {k: v for k, v in row["metrics"].items() if k not in TIMING_FIELDS}
    return row["status"], row["files"]["trace.parquet"], json.dumps(m, sort_keys=True, default=repr), row["checks"]


def test_a_worker_compiles_the_nominal_model_once_for_n_runs_bit_identically(monkeypatch):
    """With the worker's cache, N runs compile the nominal model once (and the plant N times), and every run's
    trace and metrics are the bytes of the same run built from scratch."""
    from pr_sim.experiment import assembly, nominal
    from pr_sim.experiment.scenario import load
    from pr_sim.experiment.study.worker import run_task

    plant_compiles = []
    real = assembly.compile_spec
    monkeypatch.setattr(assembly, "compile_spec", lambda spec: plant_compiles.append(1) or real(spec))
    sc = load("flat-turn")
    monkeypatch.setattr(nominal, "CACHE", False)
    c0 = nominal.COMPILES
    fresh = [run_task(t) for t in _tasks(sc)]
    assert nominal.COMPILES - c0 == len(fresh)  # without the cache: one nominal compile per run
    monkeypatch.setattr(nominal, "CACHE", True)
    nominal.clear()
    c1, p1 = nominal.COMPILES, len(plant_compiles)
    try:
        cached = [run_task(t) for t in _tasks(sc)]
    finally:
        nominal.clear()
    assert all(r["status"] == "ok" for r in cached), [r["reason"] for r in cached]
    assert nominal.COMPILES - c1 == 1 and len(plant_compiles) - p1 == len(cached)
    assert [_outcome(r) for r in cached] == [_outcome(r) for r in fresh]
    assert len({r["files"]["trace.parquet"] for r in cached}) == len(cached)  # the runs do differ


def test_pool_workers_each_compile_the_nominal_model_once(tmp_path, capsys):
    from pr_sim.experiment.study.engines import LocalPool
    from pr_sim.experiment.study.execute import run_study
    from pr_sim.experiment.study.spec import Study, parse_grid

    study = Study("stand-still", {"duration": "0.2", "steady_start": "0"},
                  tuple(parse_grid(["friction=0.4,0.6,0.8,1.0", "seed=1,2"])))
    res = run_study(study, tmp_path / "o", engine=LocalPool(2), report=False)
    assert len(res.rows) == 8 and all(r["status"] == "ok" for r in res.rows)
    by_pid = {}
    for r in res.rows:
        by_pid.setdefault(r["pid"], []).append(r["nominal_compiles"])
    assert all(c == [1] * len(c) for c in by_pid.values()), by_pid  # 8 runs, 1 compile per worker
