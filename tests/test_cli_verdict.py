"""The command line as users expect it: one verdict line, per-command folders, CI reports, progress, messages."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

PR_SIM = [sys.executable, "-m", "pr_sim.cli.main"]


def pr_sim(*args: str, cwd: Path, env: dict | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*PR_SIM, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def test_verdict_lines() -> None:
    from pr_sim.experiment.verdict import verdict

    ok = {"metric": "status", "op": "equals", "limit": "ok", "value": "ok", "pass": True}
    good = {"metric": "max_abs_roll", "op": "max", "limit": 0.02, "value": 0.01, "pass": True}
    bad = {"metric": "steady_a_y_true", "op": "abs_max", "limit": 0.05, "value": -0.27, "pass": False}
    fell = {**ok, "value": "fell", "pass": False}
    assert verdict("ok", "", [ok, good]) == ("PASS", 0)
    assert verdict("ok", "", [ok, good, bad]) == ("FAIL (1 of 2 bounds)", 1)
    assert verdict("fell", "tilt beyond 0.7 rad at t = 3.200 s", [fell, bad]) == \
        ("FELL (tilt beyond 0.7 rad at t = 3.200 s)", 1)
    assert verdict("ok", "", [ok], judged=False) == ("OK (bounds not judged)", 0)
    unstable = {"metric": "unstable", "op": "equals", "limit": True, "value": True, "pass": True}
    assert verdict("fell", "tilt", [unstable]) == ("PASS", 0)  # an expected fall


def test_default_folders_differ_per_command() -> None:
    from pr_sim.experiment.verdict import default_out

    plain = default_out("flat-turn", {})
    a = default_out("flat-turn", {"v_ref": "1.2", "omega_ref": "-2.0"})
    b = default_out("flat-turn", {"omega_ref": "-2.0", "v_ref": "1.2"})
    c = default_out("flat-turn", {"v_ref": "1.3", "omega_ref": "-2.0"})
    d = default_out("flat-turn", {}, "--compare roll_controller=a,b")
    assert plain == Path("out/flat-turn") and a == b and len({plain, a, c, d}) == 4
    assert default_out("scenarios/my.toml", {}) == Path("out/my")


def test_user_controller_judged_and_not(tmp_path: Path) -> None:
    """A run that ends ok but misses bounds says FAIL (n of m bounds) last, exit 1; --no-bounds: OK, exit 0."""
    (tmp_path / "stiff.py").write_text(
        "class Stiff:\n"
        "    def reset(self, robot):\n        pass\n"
        "    def update(self, meas, theta_ref):\n"
        "        return 900.0 * (theta_ref - meas.att_roll) - 90.0 * meas.gyro_x\n")
    ov = ["--set", "roll_controller=stiff.py:Stiff", "--set", "duration=12"]
    judged = pr_sim("run", "flat-turn", *ov, "--no-recording", cwd=tmp_path)
    assert judged.returncode == 1, judged.stdout + judged.stderr
    last = judged.stdout.splitlines()[-1]
    assert last.startswith("FAIL (") and last.endswith(" bounds)"), judged.stdout
    n, m = (int(x) for x in last[len("FAIL ("):-len(" bounds)")].split(" of "))
    assert 1 <= n <= m
    assert "status=ok" in judged.stdout
    free = pr_sim("run", "flat-turn", *ov, "--no-recording", "--no-bounds", "--quiet", cwd=tmp_path)
    assert free.returncode == 0 and free.stdout == "OK (bounds not judged)\n", free.stdout + free.stderr
    folders = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert len(folders) == 2 and all(f.startswith("flat-turn-") for f in folders)
    rec = json.loads((tmp_path / "out" / folders[0] / "metrics.json").read_text())
    assert rec["status"] == "ok"


def test_short_run_warns_about_nan_steady_metrics(tmp_path: Path) -> None:
    p = pr_sim("run", "flat-turn", "--set", "duration=2", "--no-recording", cwd=tmp_path)
    assert "ends before steady_start 10 s" in p.stderr and "nan" in p.stderr
    assert p.returncode == 1 and p.stdout.splitlines()[-1].startswith("FAIL (")


def test_warnings_for_windows_the_run_does_not_reach() -> None:
    from pr_sim.experiment.verdict import steady_warning

    assert steady_warning({"duration": 14.0, "steady_start": 14.0}) is None  # no steady window (the follow scenarios)
    assert "ends before steady_start 14.1 s" in steady_warning({"duration": 14.0, "steady_start": 14.1})

    base = {"duration": 6.0, "steady_start": 5.0, "window_start": 2.5, "window_end": 3.4}
    assert steady_warning(base) is None
    assert "steady_start" in steady_warning({**base, "duration": 4.0})
    assert "nan" in steady_warning({**base, "duration": 2.0, "steady_start": 1.0})
    assert "only part" in steady_warning({**base, "duration": 3.0, "steady_start": 1.0})


def test_max_duration_env_caps_runs(tmp_path: Path) -> None:
    p = pr_sim("run", "stand-still", "--no-recording", "--quiet", cwd=tmp_path, env={"PR_SIM_MAX_DURATION": "1.5"})
    rec = json.loads((tmp_path / "out" / "stand-still" / "metrics.json").read_text())
    assert rec["params"]["duration"] == 1.5 and abs(rec["t_end"] - 1.5) < 2e-3, p.stderr
    bad = pr_sim("run", "stand-still", cwd=tmp_path, env={"PR_SIM_MAX_DURATION": "soon"})
    assert bad.returncode == 2 and "PR_SIM_MAX_DURATION" in bad.stderr


def test_progress_only_when_asked_and_runs_bit_identical(tmp_path: Path) -> None:
    """--progress prints periodic lines on stderr; the chunked loop gives the same trace, bit for bit."""
    import pyarrow.parquet as pq

    quiet = pr_sim("run", "flat-turn", "--out", "a", "--no-recording", cwd=tmp_path)
    loud = pr_sim("run", "flat-turn", "--out", "b", "--no-recording", "--progress", cwd=tmp_path)
    assert "% " not in quiet.stderr  # stderr is a pipe here: no progress unless asked
    assert quiet.stdout.splitlines()[-1] == loud.stdout.splitlines()[-1] == "PASS"
    ta, tb = pq.read_table(tmp_path / "a" / "trace.parquet"), pq.read_table(tmp_path / "b" / "trace.parquet")
    assert ta.equals(tb)


def test_progress_is_off_unless_a_terminal_or_asked() -> None:
    import argparse

    from pr_sim.cli.progress import progress_enabled

    class Stream:
        def __init__(self, tty: bool) -> None:
            self.tty = tty

        def isatty(self) -> bool:
            return self.tty

    ns = argparse.Namespace
    assert progress_enabled(ns(progress=False, quiet=False), Stream(True))
    assert not progress_enabled(ns(progress=False, quiet=False), Stream(False))
    assert progress_enabled(ns(progress=True, quiet=False), Stream(False))
    assert not progress_enabled(ns(progress=False, quiet=True), Stream(True))


def test_runner_reports_progress_in_chunks() -> None:
    from pr_sim.experiment.runner import PROGRESS_CHUNK_S, finish, prepare

    sc, params, sim = prepare("stand-still", {"duration": "2.2"})
    seen: list[tuple[float, float]] = []
    run = finish(sc, {}, params, sim, progress=lambda t, d: seen.append((t, d)))
    ts = [t for t, _ in seen]
    assert len(seen) == 5 and all(d == 2.2 for _, d in seen)  # 0.5, 1.0, 1.5, 2.0, 2.2 s
    assert ts == sorted(ts) and abs(ts[0] - PROGRESS_CHUNK_S) < 1e-9 and abs(ts[-1] - 2.2) < 1e-6
    assert run.metrics["t_end"] > 2.19


def test_progress_line_rate_limited() -> None:
    import io

    from pr_sim.cli.progress import Progress

    buf = io.StringIO()
    bar = Progress("run", True, stream=buf, show_after_s=0.0)
    for i in range(100_000):
        bar.update(i * 1e-3, 100.0)
    bar.close()
    assert 1 <= buf.getvalue().count("\n") <= 20  # a few per second, not one per call
    assert "run " in buf.getvalue() and "%" in buf.getvalue()


def test_check_for_ci(tmp_path: Path) -> None:
    """check --set --out --junit --json --jobs: one test case per scenario, one failure per failed bound."""
    import junitparser

    p = pr_sim("check", "stand-still", "flat-turn-roll-angle", "straight", "--set", "duration=4", "--jobs", "2",
               "--out", "runs", "--junit", "report.xml", "--json", "report.json", cwd=tmp_path)
    assert p.returncode == 1, p.stdout + p.stderr  # 4 s is shorter than the turn's steady_start: its bounds fail
    data = json.loads((tmp_path / "report.json").read_text())
    by_name = {r["scenario"]: r for r in data["scenarios"]}
    assert set(by_name) == {"stand-still", "flat-turn-roll-angle", "straight"}
    xml = junitparser.JUnitXml.fromfile(str(tmp_path / "report.xml"))
    cases = {c.name: c for suite in xml for c in suite}
    assert set(cases) == set(by_name)
    for name, r in by_name.items():
        failed = [c for c in r["checks"] if not c["pass"]]
        results = [x for x in cases[name].result if isinstance(x, junitparser.Failure)]
        assert len(results) == len(failed), name
        for f, c in zip(results, failed):
            assert c["metric"] in f.message and "measured" in f.message and str(c["limit"]) in f.message
        assert (tmp_path / "runs" / name / "metrics.json").is_file()
    assert by_name["flat-turn-roll-angle"]["checks"] and not by_name["flat-turn-roll-angle"]["passed"]
    n_failed = sum(not c["pass"] for r in by_name.values() for c in r["checks"])
    n_all = sum(len(r["checks"]) for r in by_name.values())
    assert p.stdout.splitlines()[-1].startswith(f"FAIL ({n_failed} of {n_all} bounds")


def test_check_refuses_bad_input_first(tmp_path: Path) -> None:
    for args, text in ((["--set", "v_reff=1"], "unknown parameter"), (["--jobs", "0"], "--jobs"),
                       (["--junit", "nowhere/x.xml"], "does not exist")):
        p = pr_sim("check", "stand-still", *args, cwd=tmp_path)
        assert p.returncode == 2 and p.stderr.startswith("pr-sim: error:") and text in p.stderr, p.stderr
    assert not any(tmp_path.iterdir())


def test_list_shows_long_names_and_text_params(tmp_path: Path) -> None:
    p = pr_sim("list", cwd=tmp_path)
    assert p.returncode == 0
    for line in p.stdout.splitlines():
        name = line.split()[0]
        assert (Path(__file__).resolve().parent.parent / "scenarios" / f"{name}.toml").is_file(), line
    params = pr_sim("list", "--params", cwd=tmp_path).stdout
    assert "str [-inf, inf]" not in params and "[-inf, inf]" not in params
    line = next(ln for ln in params.splitlines() if ln.startswith("roll_controller "))
    assert "FILE.py:NAME" in line


def test_replay_on_a_compare_folder_names_the_variants(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    for v in ("a", "b"):
        (out / f"k={v}").mkdir(parents=True)
        (out / f"k={v}" / "metrics.json").write_text("{}")
    p = pr_sim("replay", str(out), cwd=tmp_path)
    assert p.returncode == 2 and "--compare folder" in p.stderr and "k=a" in p.stderr and "k=b" in p.stderr


def test_design_roll_help_does_not_start_the_search(tmp_path: Path) -> None:
    p = pr_sim("design-roll", "--help", cwd=tmp_path, timeout=60)
    assert p.returncode == 0 and p.stdout.startswith("usage: pr-sim design-roll") and "Grid search" in p.stdout
    q = subprocess.run([sys.executable, "-m", "pr_sim.design.roll_design", "--help"], capture_output=True,
                       text=True, timeout=60, cwd=tmp_path)
    assert q.returncode == 0 and "feasible" not in q.stdout + q.stderr


@pytest.mark.parametrize("args", [["screenshot", "missing.rrd", "x.png"], ["screenshot", "a.rrd", "x.jpg"],
                                  ["screenshot", "a.rrd", "x.png", "--size", "big"]])
def test_screenshot_refuses_bad_input(tmp_path: Path, args: list[str]) -> None:
    (tmp_path / "a.rrd").write_bytes(b"")
    p = pr_sim(*args, cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.startswith("pr-sim: error:") and p.stderr.count("\n") == 1, p.stderr


def test_a_follow_run_prints_its_follow_metrics_and_no_nan(tmp_path: Path) -> None:
    """A follow scenario has no steady window (steady_start = duration): no warning, no nan in the summary, and the
    following metrics the issue bounds on their own line."""
    p = pr_sim("run", "follow-zigzag", "--set", "duration=4", "--set", "steady_start=4", "--set", "transient_end=4",
               "--no-recording", "--no-bounds", cwd=tmp_path)
    assert p.returncode == 0 and "warning" not in p.stderr, p.stderr
    assert "nan" not in p.stdout, p.stdout
    line = next(s for s in p.stdout.splitlines() if "follow_error_rms=" in s)
    values = dict(kv.split("=") for kv in line.split())
    assert float(values["min_person_distance"]) >= 0.5 and float(values["person_lost_time"]) <= 1.0
