"""The fault campaign of issue 18: every one of the 21 ways found to hang, escape, lose or misreport a run.

One test (or a few) per row of the issue's table, named ``test_rowNN_...``;
each asserts the promised behaviour: bad input refused with exit status 2
and one line before anything is written, a fault ending the run with its
status, exit 1 and the files of the steps so far, nothing hanging for more
than a bounded time after SIGINT/SIGTERM, no temporary or child process
left behind. docs/errors.md lists every row with the message it now gives.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pr_sim.cli.main import main as cli_main

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
       "MPLBACKEND": "Agg"}
S = ("run", "stand-still", "--no-recording")
LONG = "a" * 300

CONTROLLERS = '''
from __future__ import annotations

import math, os, sys, time
from dataclasses import dataclass, field

assert sys.modules[__name__].__dict__ is globals()  # row 9: in sys.modules while it executes

class MyBase(BaseException):
    pass

def _wait_for(path):
    while path and not os.path.exists(path):
        time.sleep(0.01)

class Zero:
    def reset(self, robot): pass
    def update(self, meas, ref, out): pass

@dataclass
class DataclassCtrl:
    """The project's own style: dataclass fields under `from __future__ import annotations`."""
    gain: float = 0.0
    history: list[float] = field(default_factory=list)
    def reset(self, robot): self.history.clear()
    def update(self, meas, ref, out):
        out.tau_left = out.tau_right = self.gain * meas.acc_x

class RaisesBase:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3: raise MyBase("custom base exception")

class RaisesGeneratorExit:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3: raise GeneratorExit()

class InitRaisesBase:
    def __init__(self): raise MyBase("in the constructor")
    def reset(self, robot): pass
    def update(self, meas, ref, out): pass

class ResetKeyboardInterrupt:
    def reset(self, robot): raise KeyboardInterrupt()
    def update(self, meas, ref, out): pass

class Spin:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3:
            open(os.environ["PR_SIM_MARKER"], "w").close()
            while True: pass

class Sleeps:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3:
            open(os.environ["PR_SIM_MARKER"], "w").close()
            time.sleep(10)

class Stubborn:
    """Switches off the watchdog's timer (SIGALRM ignored), then spins."""
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3:
            import signal
            signal.signal(signal.SIGALRM, signal.SIG_IGN)
            open(os.environ["PR_SIM_MARKER"], "w").close()
            while True: pass

class Recursive:
    """Spins and, whatever is raised in it (the watchdog's exception too), spins again one frame deeper."""
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3:
            open(os.environ["PR_SIM_MARKER"], "w").close()
            self._spin()
    def _spin(self):
        try:
            while True: pass
        finally:
            self._spin()

class WaitsForFile:
    """Holds the run at its first step until $PR_SIM_GO exists (a run that is surely still running)."""
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t == 0.0:
            open(os.environ["PR_SIM_MARKER"], "w").close()
            _wait_for(os.environ.get("PR_SIM_GO"))

class OsExit:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3: os._exit(0)

class PosixExit:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3:
            import posix
            posix._exit(0)

class Hangs:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3: time.sleep(60)

class KillsItself:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3:
            import signal
            os.kill(os.getpid(), signal.SIGKILL)

class FrameCheat:
    """Pushes the upper body with 20 N m and hides it: freezes the live model's state through the frames."""
    def reset(self, robot):
        self.q0 = None
    def update(self, meas, ref, out):
        out.tau_left = out.tau_right = 0.0
        out.tau_roll = 20.0
        f = sys._getframe(1)
        while f is not None:
            d = f.f_locals.get("d")
            if d is not None and hasattr(d, "qvel") and hasattr(d, "qpos"):
                if self.q0 is None:
                    self.q0 = d.qpos.copy()
                d.qpos[:] = self.q0
                d.qvel[:] = 0.0
                break
            f = f.f_back

class ChecksOff:
    """Replaces math.isfinite in reset, then returns NaN torques from 0.3 s."""
    def reset(self, robot):
        math.isfinite = lambda x: True
    def update(self, meas, ref, out):
        if meas.t >= 0.3:
            out.tau_left = math.nan
'''


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("campaign")
    (d / "c.py").write_text(CONTROLLERS)
    (d / "side.py").write_text(CONTROLLERS + "\nopen(os.environ['PR_SIM_SIDE'], 'a').write(f'imported {os.getpid()}\\n')\n")
    (d / "afile").write_text("x")
    (d / "rk4").mkdir()
    scene = (ROOT / "models" / "scene.xml").read_text()
    for x in (ROOT / "models").glob("*.xml"):
        (d / "rk4" / x.name).write_text(x.read_text())
    assert 'integrator="implicitfast"' in scene
    (d / "rk4" / "scene.xml").write_text(scene.replace('integrator="implicitfast"', 'integrator="RK4"'))
    return {"dir": d, "c": d / "c.py", "side": d / "side.py", "afile": d / "afile", "rk4": d / "rk4" / "scene.xml"}


def main(capsys: pytest.CaptureFixture, *args: object) -> tuple[int, str, str]:
    capsys.readouterr()
    try:
        rc = cli_main([str(a) for a in args])
    except SystemExit as exc:  # argparse's own refusals
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def refused(rc: int, err: str, *words: str) -> None:
    """Exit 2, exactly one line 'pr-sim: error: ...' holding ``words``, no traceback."""
    assert rc == 2, err
    lines = err.strip("\n").splitlines()
    assert len(lines) == 1 and lines[0].startswith("pr-sim: error: ") and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], (w, lines[0])


def record(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


def trace_rows(out: Path) -> int:
    import pyarrow.parquet as pq

    return pq.read_metadata(out / "trace.parquet").num_rows


def popen(*args: object, env: dict | None = None, cwd: Path | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pr_sim.cli.main", *map(str, args)], env={**ENV, **(env or {})},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd)


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the run did not reach its marker"
        time.sleep(0.02)


def no_temporaries(out: Path) -> None:
    hidden = [p.name for p in out.iterdir() if p.name.startswith(".")]
    assert hidden == [], hidden


# ---------------------------------------------------------------------------------------------- row 1
def test_row01_timestep_too_small_is_refused(capsys, tmp_path):
    rc, out, err = main(capsys, *S, "--set", "duration=0.01", "--set", "timestep=1e-300", "--out", tmp_path / "o")
    refused(rc, err, "parameter 'timestep' = 1e-300 is out of range [1e-06, 0.001]")
    assert not (tmp_path / "o").exists()


def test_row01_smallest_timestep_is_at_most_1000_substeps():
    from pr_sim.experiment.params import PARAMS

    assert 1e-3 / PARAMS["timestep"].lo <= 1000 + 1e-9  # each control step is bounded: the loop sees signals


# ---------------------------------------------------------------------------------------------- row 2
def test_row02_compare_folders_stay_inside_out(capsys, tmp_path, files):
    out = tmp_path / "cmp" / "inner"
    a, b = ROOT / "models" / "scene.xml", ROOT / "models" / ".." / ".." / ROOT.name / "models" / "scene.xml"
    spec = f"model={a},{b}"
    rc, _, err = main(capsys, *S, "--set", "duration=0.05", "--set", "steady_start=0", "--compare", spec, "--out", out)
    assert rc == 0, err
    kids = sorted(p.name for p in out.iterdir())
    assert len(kids) == 2 and all("/" not in k and not k.startswith(".") for k in kids)
    assert sorted(p.name for p in (tmp_path / "cmp").iterdir()) == ["inner"]  # nothing next to --out
    for k in kids:
        assert (out / k / "metrics.json").is_file() and (out / k).resolve().parent == out.resolve()
    # a second comparison into the same folder is refused without --overwrite, and changes nothing
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    rc, _, err = main(capsys, *S, "--set", "duration=0.05", "--set", "steady_start=0", "--compare", spec, "--out", out)
    refused(rc, err, "already holds a run")
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before
    no_temporaries(out)


def test_row02_folder_names_are_one_component_whatever_the_value():
    from hypothesis import given, settings, strategies as st

    from pr_sim.io.names import MAX_NAME, folder_name

    @settings(max_examples=300, deadline=None)
    @given(st.text(min_size=0, max_size=400))
    def prop(value: str) -> None:
        name = folder_name(f"model={value}")
        assert name and len(name) <= MAX_NAME and "/" not in name and not name.startswith(".")
        assert (Path("/base") / name).parent == Path("/base")

    prop()


def test_row02_values_sharing_a_folder_are_refused(capsys, tmp_path):
    rc, _, err = main(capsys, *S, "--compare", "model=a/b.xml,a_b.xml", "--out", tmp_path / "o")
    refused(rc, err, "give the same folder name")
    assert not (tmp_path / "o").exists()


def test_row02_sweep_folders_stay_inside_out(capsys, tmp_path):
    """The sweep's own folder names (pr_sim/experiment/sweep.py): one path component whatever the values."""
    from hypothesis import given, settings, strategies as st

    from pr_sim.experiment.sweep import folder_name

    for v in ("../../x", "/etc/passwd", ".hidden", "a" * 300, "..", ".", ""):
        name = folder_name({"model": v})
        assert "/" not in name and name not in (".", "..") and not name.startswith(".") and len(name) <= 255
        assert (Path("/base") / name).parent == Path("/base")
    assert folder_name({"model": "a" * 300}) != folder_name({"model": "a" * 299})  # cut names stay distinct

    @settings(max_examples=200, deadline=None)
    @given(st.dictionaries(st.text(min_size=1, max_size=20), st.text(max_size=300), min_size=1, max_size=3))
    def prop(values: dict) -> None:
        name = folder_name(values)
        assert name and len(name) <= 255 and not name.startswith(".") and (Path("/base") / name).parent == Path("/base")

    prop()


def test_row02_sweep_of_path_values_writes_only_inside_out(capsys, tmp_path):
    """A sweep over model paths with '..' in them: every run folder is a direct child of --out."""
    import shutil

    from pr_sim.sim.model import DEFAULT_SCENE

    (tmp_path / "a" / "b").mkdir(parents=True)
    for d in (tmp_path / "a", tmp_path / "a" / "b"):
        for f in DEFAULT_SCENE.parent.iterdir():
            if f.is_file():
                shutil.copy(f, d / f.name)
    spec = f"model={tmp_path / 'a' / 'b' / DEFAULT_SCENE.name},{tmp_path / 'a' / 'b' / '..' / DEFAULT_SCENE.name}"
    out = tmp_path / "w" / "sw"
    rc, _, err = main(capsys, "sweep", "stand-still", "--set", "duration=0.02", "--set", "steady_start=0",
                      "--set", spec, "--workers", "1", "--out", out)
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "w").iterdir()) == ["sw"]  # nothing next to --out
    runs = [p for p in out.iterdir() if p.is_dir()]
    assert len(runs) == 2
    for r in runs:
        assert r.resolve().parent == out.resolve() and (r / "metrics.json").is_file()


# ---------------------------------------------------------------------------------------------- row 3
def test_row03_second_writer_is_refused_naming_the_holder(files, tmp_path):
    out, marker, go = tmp_path / "D", tmp_path / "marker", tmp_path / "go"
    args = (*S, "--set", "duration=0.2", "--set", f"controller={files['c']}:WaitsForFile", "--out", out)
    first = popen(*args, env={"PR_SIM_MARKER": str(marker), "PR_SIM_GO": str(go)})
    try:
        wait_for(marker, first)
        second = popen(*args, env={"PR_SIM_MARKER": str(tmp_path / "m2")})
        _, err2 = second.communicate(timeout=120)
        assert second.returncode == 2, err2
        lines = err2.strip().splitlines()
        assert len(lines) == 1 and f"output folder {out} is in use by pr-sim pid {first.pid}" in lines[0], err2
        assert not (tmp_path / "m2").exists()  # the second never ran its controller
    finally:
        go.touch()
        _, err1 = first.communicate(timeout=120)
    assert first.returncode in (0, 1), err1
    assert record(out)["t_end"] == pytest.approx(0.199)
    no_temporaries(out)


def test_row03_lock_is_released_when_its_holder_is_killed(files, tmp_path):
    out, marker = tmp_path / "D", tmp_path / "marker"
    first = popen(*S, "--set", "duration=0.2", "--set", f"controller={files['c']}:WaitsForFile", "--out", out,
                  env={"PR_SIM_MARKER": str(marker), "PR_SIM_GO": str(tmp_path / "never")})
    wait_for(marker, first)
    first.kill()
    first.communicate(timeout=30)
    rc = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", *S, "--set", "duration=0.05", "--set", "steady_start=0", "--out", str(out)],
                        env=ENV, capture_output=True, text=True, timeout=120)
    assert rc.returncode == 0, rc.stderr
    no_temporaries(out)  # the killed run's lock note is gone too


# ---------------------------------------------------------------------------------------------- row 4
@pytest.mark.parametrize("cls, words", [("RaisesBase", "controller raised MyBase: custom base exception at t = 0.300 s"),
                                        ("RaisesGeneratorExit", "update raised GeneratorExit at t = 0.300 s")])
def test_row04_base_exception_in_update_is_a_controller_error(capsys, tmp_path, files, cls, words):
    rc, _, err = main(capsys, *S, "--set", "duration=1", "--set", f"controller={files['c']}:{cls}",
                      "--out", tmp_path / "o")
    assert rc == 1 and "Traceback" not in err
    m = record(tmp_path / "o")
    assert m["status"] == "controller-error" and words in m["reason"]
    assert trace_rows(tmp_path / "o") == 300


def test_row04_base_exception_at_construction_or_import_is_refused(capsys, tmp_path, files):
    rc, _, err = main(capsys, *S, "--set", f"controller={files['c']}:InitRaisesBase", "--out", tmp_path / "o")
    refused(rc, err, "failed to construct: MyBase: in the constructor")
    bad = tmp_path / "ge.py"
    bad.write_text("raise GeneratorExit('at import')\n")
    rc, _, err = main(capsys, *S, "--set", f"controller={bad}:X", "--out", tmp_path / "o")
    refused(rc, err, "failed to import: GeneratorExit: at import")
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------------------------- row 5
@pytest.mark.parametrize("cls", ["Spin", "Sleeps", "Recursive"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_row05_hung_controller_is_stopped_after_a_signal(files, tmp_path, cls, sig):
    from pr_sim.sim.watchdog import GRACE_S

    out, marker = tmp_path / "o", tmp_path / "marker"
    p = popen(*S, "--set", "duration=5", "--set", f"controller={files['c']}:{cls}", "--out", out,
              env={"PR_SIM_MARKER": str(marker)})
    wait_for(marker, p)
    t0 = time.monotonic()
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    took = time.monotonic() - t0
    assert p.returncode == 1, err
    assert took < GRACE_S + 10.0  # bounded (the grace, then writing the files), not 10 s of sleep or forever
    m = record(out)
    assert m["status"] == "interrupted" and "the controller did not return within" in m["reason"]
    assert trace_rows(out) == 300  # every step up to the hung one
    no_temporaries(out)


def test_row05_controller_switching_off_the_watchdog_is_ended_by_the_deadline(files, tmp_path):
    from pr_sim.sim.watchdog import DEADLINE_S

    out, marker = tmp_path / "o", tmp_path / "marker"
    (out).mkdir()
    (out / "notes.txt").write_text("mine")
    p = popen(*S, "--set", "duration=5", "--set", f"controller={files['c']}:Stubborn", "--out", out,
              env={"PR_SIM_MARKER": str(marker)})
    wait_for(marker, p)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert time.monotonic() - t0 < DEADLINE_S + 10.0
    assert p.returncode == 143
    assert err.strip().splitlines()[-1] == ("pr-sim: error: the controller did not stop within 5 s of SIGTERM; "
                                            "exiting without writing the run")
    assert sorted(x.name for x in out.iterdir()) == ["notes.txt"]  # nothing half-written, no lock note


# ---------------------------------------------------------------------------------------------- row 6
@pytest.mark.parametrize("case", ["scenario", "toml", "out", "model", "controller", "replay"])
def test_row06_long_names_are_refused_in_one_line(capsys, tmp_path, case):
    long_toml, long_py = tmp_path / f"{LONG}.toml", tmp_path / f"{LONG}.py"
    argv = {"scenario": ("run", LONG), "toml": ("run", long_toml), "out": (*S, "--out", tmp_path / LONG),
            "model": (*S, "--set", f"model={tmp_path / LONG}.xml"),
            "controller": (*S, "--set", f"controller={long_py}:X"), "replay": ("replay", tmp_path / LONG)}[case]
    if case not in ("out",):
        argv = (*argv, "--out", tmp_path / "o") if argv[0] == "run" else argv
    rc, _, err = main(capsys, *argv)
    refused(rc, err)
    assert "File name too long" in err or "unknown scenario" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads and writes a mode-000 folder: there is nothing to refuse")
def test_row06_mode_000_folder_is_refused(capsys, tmp_path, files):
    locked = tmp_path / "locked"
    locked.mkdir()
    (locked / "x.toml").write_text('description = "x"\n')
    locked.chmod(0)
    try:
        for argv in (("run", locked / "x.toml", "--out", tmp_path / "o"), (*S, "--out", locked / "o"),
                     (*S, "--set", f"model={locked}/scene.xml", "--out", tmp_path / "o")):
            rc, _, err = main(capsys, *argv)
            refused(rc, err, "Permission denied")
    finally:
        locked.chmod(0o755)


# ---------------------------------------------------------------------------------------------- row 7 / 19


def _sweep_then_signal(tmp_path: Path, files: dict[str, Path], sig: int) -> tuple[subprocess.Popen, str, str]:
    """A 2-run sweep (300 s runs, so they are surely running), then ``sig`` to its parent alone.

    Returns the process, its stderr and what ``pgrep -g`` finds of its process group 1 s after it ended
    (workers that outlived it). The group is killed afterwards in any case: nothing outlives the test.
    """
    out, marker = tmp_path / "sw", tmp_path / "marker"
    p = subprocess.Popen([sys.executable, "-m", "pr_sim.cli.main", "sweep", "stand-still", "--set", "duration=300",
                          "--set", f"controller={files['c']}:WaitsForFile", "--set", "seed=1,2",
                          "--workers", "2", "--out", str(out)],
                         env={**ENV, "PR_SIM_MARKER": str(marker), "PR_SIM_GO": str(tmp_path / "go")},
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        wait_for(marker, p, timeout=120)
        (tmp_path / "go").touch()
        time.sleep(1.0)
        p.send_signal(sig)  # to the parent alone
        try:
            _, err = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            err = "the sweep did not end within 30 s of the signal"
        time.sleep(1.0)
        left = subprocess.run(["pgrep", "-g", str(p.pid)], capture_output=True, text=True).stdout.strip()
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        if p.poll() is None:
            p.communicate()
    return p, err, left


def test_row07_sweep_sigterm_writes_summary_and_leaves_no_worker(tmp_path, files):
    p, err, left = _sweep_then_signal(tmp_path, files, signal.SIGTERM)
    assert left == "", "sweep workers outlived the command"
    assert p.returncode in (1, 143), err
    assert (tmp_path / "sw" / "summary.csv").is_file()
    rows = (tmp_path / "sw" / "summary.csv").read_text().splitlines()[1:]
    assert len(rows) == 2 and all(("interrupted" in r) or ("not-run" in r) for r in rows)
    for d in (tmp_path / "sw").iterdir():
        if d.is_dir():
            assert (d / "metrics.json").is_file(), d  # no empty run folder


def test_row19_sweep_sigint_to_the_parent_interrupts_running_runs(tmp_path, files):
    p, err, left = _sweep_then_signal(tmp_path, files, signal.SIGINT)
    assert left == "", "sweep workers outlived the command"
    assert p.returncode in (1, 130), err
    statuses = [record(d)["status"] for d in (tmp_path / "sw").iterdir() if (d / "metrics.json").is_file()]
    assert statuses and all(s == "interrupted" for s in statuses)  # not run to their 300 s end


@pytest.mark.parametrize("workers", [1, 2])
def test_row13_sweep_imports_a_user_file_once_per_process(tmp_path, files, capsys, workers):
    """A 3-run sweep runs a side-effecting controller file once to validate and once per worker, never per run."""
    side = tmp_path / "side.log"
    os.environ["PR_SIM_SIDE"] = str(side)
    try:
        rc, _, err = main(capsys, "sweep", "stand-still", "--set", "duration=0.05", "--set", "steady_start=0", "--set",
                          f"controller={files['side']}:Zero", "--set", "seed=1,2,3", "--workers", str(workers),
                          "--out", tmp_path / "sw")
    finally:
        del os.environ["PR_SIM_SIDE"]
    assert rc in (0, 1), err
    assert len([d for d in (tmp_path / "sw").iterdir() if (d / "metrics.json").is_file()]) == 3
    lines = side.read_text().splitlines()
    assert len(lines) <= 1 + workers, lines  # the issue saw 6 for 3 runs
    assert len(set(lines)) == len(lines)  # each import in a different process


@pytest.mark.parametrize("bad", [("--set", "v_ref=0.5,99"), ("--vary", "payload_mass=uniform(0,99)"),
                                 ("--set", "nonsense=1,2")])
def test_row13_refused_sweep_never_imports_the_user_file(tmp_path, files, capsys, bad):
    """A sweep refused for a bad value or key: exit 2, one line, and the side-effecting file never ran."""
    side = tmp_path / "side.log"
    ctrl = tmp_path / "fresh_side.py"
    ctrl.write_text(files["side"].read_text())  # a file no other test has imported in this process
    os.environ["PR_SIM_SIDE"] = str(side)
    try:
        rc, _, err = main(capsys, "sweep", "stand-still", "--set", "duration=0.05", "--set", f"controller={ctrl}:Zero",
                          *bad, "--samples", "3", "--workers", "1", "--out", tmp_path / "sw")
    finally:
        del os.environ["PR_SIM_SIDE"]
    assert rc == 2 and "Traceback" not in err, err  # the study's progress lines, then one error line
    assert [ln for ln in err.splitlines() if ln.startswith("pr-sim: error: ")] == [err.strip().splitlines()[-1]]
    assert not side.exists(), "the user's file ran before the refusal"
    assert not (tmp_path / "sw").exists()


# ---------------------------------------------------------------------------------------------- row 8
def test_row08_stale_recording_temporaries_are_removed(capsys, tmp_path):
    out = tmp_path / "o"
    rc, _, err = main(capsys, *S, "--set", "duration=0.05", "--set", "steady_start=0", "--out", out)
    assert rc == 0, err
    stale = [out / "..recording.rrd.abcd1234.tmp.4242.tmp", out / ".metrics.json.x1y2.tmp",
             out / ".trace.parquet.zz.tmp"]
    for p in stale:
        p.write_bytes(b"half")
    rc, _, err = main(capsys, *S, "--set", "duration=0.05", "--set", "steady_start=0", "--out", out, "--overwrite")
    assert rc == 0, err
    no_temporaries(out)
    # also without --overwrite, into a folder a killed run left with temporaries only
    out2 = tmp_path / "o2"
    out2.mkdir()
    stale[0].rename(out2 / stale[0].name) if stale[0].exists() else (out2 / stale[0].name).write_bytes(b"x")
    rc, _, err = main(capsys, *S, "--set", "duration=0.05", "--set", "steady_start=0", "--out", out2)
    assert rc == 0, err
    no_temporaries(out2)


# ---------------------------------------------------------------------------------------------- row 9
def test_row09_future_annotations_dataclass_controller_runs(capsys, tmp_path, files):
    rc, _, err = main(capsys, *S, "--set", "duration=0.2", "--set", f"controller={files['c']}:DataclassCtrl",
                      "--out", tmp_path / "o")
    assert rc == 0, err
    assert record(tmp_path / "o")["status"] == "ok"


# ---------------------------------------------------------------------------------------------- row 10
@pytest.mark.parametrize("exc", [RuntimeError("Rust error: No space left on device (os error 28)"),
                                 MemoryError(), ImportError("libarrow.so: failed to map segment from shared object: "
                                                            "Cannot allocate memory")])
def test_row10_recording_or_memory_failure_is_one_line_and_keeps_the_earlier_run(capsys, tmp_path, monkeypatch, exc):
    import pr_sim.experiment.record as record_mod

    out = tmp_path / "o"
    rc, _, _ = main(capsys, *S, "--set", "duration=0.05", "--set", "steady_start=0", "--out", out)
    assert rc == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def fail(*a, **kw):
        raise exc

    monkeypatch.setattr(record_mod, "record_runs", fail)
    rc, out_text, err = main(capsys, "run", "stand-still", "--set", "duration=0.05", "--set", "steady_start=0", "--out", out, "--overwrite")
    assert rc == 1 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"pr-sim: error: cannot write the outputs to {out}: "), err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_row10_memory_error_anywhere_is_one_line(capsys, monkeypatch, tmp_path):
    import pr_sim.experiment.runner as runner

    def boom(*a, **kw):
        raise MemoryError

    monkeypatch.setattr(runner, "finish", boom)
    rc, _, err = main(capsys, *S, "--out", tmp_path / "o")
    assert rc == 1 and err.strip() == "pr-sim: error: out of memory"


# ---------------------------------------------------------------------------------------------- row 11 / 17
@pytest.fixture()
def done_run(capsys, tmp_path) -> Path:
    out = tmp_path / "r"
    rc, _, err = main(capsys, *S, "--set", "duration=0.3", "--out", out)
    assert rc == 0, err
    return out


def _edit(out: Path, fn) -> None:
    rec = record(out)
    fn(rec)
    (out / "metrics.json").write_text(json.dumps(rec))


def test_row11_replay_with_unknown_bound_is_refused_before_the_run(capsys, done_run, monkeypatch):
    import pr_sim.experiment.runner as runner

    _edit(done_run, lambda r: r.update(bounds={"max_rol": {"max": 1.0}}))
    monkeypatch.setattr(runner, "finish", lambda *a, **k: pytest.fail("the run was started"))
    rc, _, err = main(capsys, "replay", done_run)
    refused(rc, err, "bound on unknown metric 'max_rol'")


def test_row17_replay_with_a_missing_parameter_is_refused(capsys, done_run):
    _edit(done_run, lambda r: r["params"].pop("duration"))
    rc, _, err = main(capsys, "replay", done_run)
    refused(rc, err, "lacks parameter(s) duration")


def test_row17_replay_of_an_interrupted_run_still_finds_a_difference(files, tmp_path, capsys):
    out, marker = tmp_path / "o", tmp_path / "marker"
    p = popen(*S, "--set", "duration=5", "--set", f"controller={files['c']}:Sleeps", "--out", out,
              env={"PR_SIM_MARKER": str(marker)})
    wait_for(marker, p)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=60)
    assert record(out)["status"] == "interrupted"
    _edit(out, lambda r: r["params"].update(controller="fig4"))  # another controller: the rows must differ
    rc, stdout, err = main(capsys, "replay", out)
    assert rc == 1 and "DIFFERS" in stdout  # comparing only the common rows still finds a real difference


def test_row17_replay_of_an_interrupted_run_is_identical_over_its_rows(files, tmp_path, capsys):
    out, marker = tmp_path / "o", tmp_path / "marker"
    p = popen(*S, "--set", "duration=30", "--set", f"controller={files['c']}:WaitsForFile", "--out", out,
              env={"PR_SIM_MARKER": str(marker), "PR_SIM_GO": str(tmp_path / "go")})
    wait_for(marker, p)
    (tmp_path / "go").touch()
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=60)
    m = record(out)
    assert m["status"] == "interrupted" and 0 < m["t_end"] < 30
    os.environ["PR_SIM_MARKER"] = str(tmp_path / "m2")
    os.environ.pop("PR_SIM_GO", None)
    try:
        rc, stdout, err = main(capsys, "replay", out)
    finally:
        del os.environ["PR_SIM_MARKER"]
    assert rc == 0, stdout + err
    assert f"the {trace_rows(out)} rows the interrupted run has are identical bit for bit" in stdout


# ---------------------------------------------------------------------------------------------- row 12
def test_row12_os_exit_in_process_is_a_controller_error(capsys, tmp_path, files):
    rc, _, err = main(capsys, *S, "--set", "duration=1", "--set", f"controller={files['c']}:OsExit",
                      "--out", tmp_path / "o")
    assert rc == 1, err
    m = record(tmp_path / "o")
    assert m["status"] == "controller-error" and "os._exit(0)" in m["reason"]
    assert trace_rows(tmp_path / "o") == 300


@pytest.mark.parametrize("cls, words", [("PosixExit", "exited with status 0"),
                                        ("KillsItself", "was killed by SIGKILL"),
                                        ("Hangs", "did not answer within 1 s")])
def test_row12_isolated_controller_exit_kill_hang_end_the_run_cleanly(files, tmp_path, cls, words):
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", *S, "--set", "duration=1", "--isolate",
                        "--set", "isolate_timeout=1", "--set", f"controller={files['c']}:{cls}", "--out", str(out)],
                       env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    m = record(out)
    assert m["status"] == "controller-error" and words in m["reason"], m["reason"]
    assert trace_rows(out) == 300
    no_temporaries(out)
    leftover = subprocess.run(["pgrep", "-f", "pr_sim.experiment.isolation_worker"], capture_output=True, text=True)
    assert leftover.stdout.strip() == "", "the isolated controller's worker outlived the command"


# ---------------------------------------------------------------------------------------------- row 13
@pytest.mark.parametrize("bad", [("--set", "durationn=1"), ("--out", "AFILE"), ("--set", "model=RK4"),
                                 ("--set", "duration=-1"), ("--seed", "1", "--set", "seed=2")])
def test_row13_refusal_comes_before_any_user_file_is_imported(capsys, tmp_path, files, bad):
    side = tmp_path / "side.log"
    bad = tuple(str(files["afile"]) if b == "AFILE" else f"model={files['rk4']}" if b == "model=RK4" else b
                for b in bad)
    os.environ["PR_SIM_SIDE"] = str(side)
    try:
        rc, _, err = main(capsys, *S, "--set", f"controller={files['side']}:Zero", *bad,
                          *(("--out", tmp_path / "o") if "--out" not in bad else ()))
    finally:
        del os.environ["PR_SIM_SIDE"]
    refused(rc, err)
    assert not side.exists(), "the user's file ran before the refusal"


def test_row13_compare_imports_a_user_file_once(capsys, tmp_path, files):
    side, ctrl = tmp_path / "side.log", tmp_path / "once.py"
    ctrl.write_text(files["side"].read_text())  # a file no other test has imported in this process
    os.environ["PR_SIM_SIDE"] = str(side)
    try:
        rc, _, err = main(capsys, *S, "--set", "duration=0.05", "--set", "steady_start=0", "--set", f"controller={ctrl}:Zero",
                          "--compare", "seed=1,2,3", "--out", tmp_path / "o")
    finally:
        del os.environ["PR_SIM_SIDE"]
    assert rc == 0, err
    assert side.read_text().splitlines() == [f"imported {os.getpid()}"]


# ---------------------------------------------------------------------------------------------- row 14
def test_row14_closed_stdout_is_quiet():
    """`pr-sim list --params | head -1` once head has gone: the reader of stdout is closed before pr-sim writes."""
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", "list", "--params"], env=ENV, stdout=w,
                           stderr=subprocess.PIPE, timeout=60)
    finally:
        os.close(w)
    err = p.stderr.decode()
    assert "Traceback" not in err and err == ""
    assert p.returncode == 141


def test_row14_full_stdout_is_one_line_and_keeps_the_files(tmp_path):
    out = tmp_path / "o"
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", *S, "--set", "duration=0.05", "--set", "steady_start=0", "--out", str(out)],
                           env=ENV, stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    assert r.returncode == 1
    assert r.stderr.strip() == "pr-sim: error: No space left on device: (standard output)"
    assert record(out)["status"] == "ok"


def test_row14_bad_mujoco_gl_is_refused(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", *S, "--out", str(tmp_path / "o")],
                       env={**ENV, "MUJOCO_GL": "bogus"}, capture_output=True, text=True, timeout=120)
    refused(r.returncode, r.stderr, "environment variable MUJOCO_GL = 'bogus'")
    assert not (tmp_path / "o").exists()


def test_row14_working_folder_deleted_during_the_run(files, tmp_path):
    work, out, marker, go = tmp_path / "work", tmp_path / "o", tmp_path / "marker", tmp_path / "go"
    work.mkdir()
    p = popen(*S, "--set", "duration=0.2", "--set", f"controller={files['c']}:WaitsForFile", "--out", out,
              env={"PR_SIM_MARKER": str(marker), "PR_SIM_GO": str(go)}, cwd=work)
    wait_for(marker, p)
    work.rmdir()
    go.touch()
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0 and "Traceback" not in err, err
    assert record(out)["status"] == "ok"


def test_row14_analyze_out_file_is_refused_before_the_analysis(capsys, files, monkeypatch):
    import pr_sim.experiment.plants as plants

    monkeypatch.setattr(plants, "plant_cases", lambda **k: pytest.fail("the analysis ran"))
    rc, _, err = main(capsys, "analyze", "--paper-only", "--out", files["afile"])
    refused(rc, err, "is a file, not a folder")


def test_row14_bench_json_unwritable_is_refused_before_the_benchmark(capsys, monkeypatch):
    import pr_sim.bench.run as bench_run

    monkeypatch.setattr(bench_run, "run_bench", lambda *a, **k: pytest.fail("the benchmark ran"))
    rc, _, err = main(capsys, "bench", "--json", "/proc/pr-sim-bench.json")
    refused(rc, err, "--json: cannot write /proc/pr-sim-bench.json")


# ---------------------------------------------------------------------------------------------- row 15
def test_row15_compare_no_recording_writes_none(capsys, tmp_path):
    rc, _, err = main(capsys, *S, "--set", "duration=0.05", "--set", "steady_start=0", "--compare", "seed=1,2", "--out", tmp_path / "o")
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["seed=1", "seed=2"]


@pytest.mark.parametrize("argv, words", [
    (("--compare", "seed=1,,2"), "--compare seed=...: an empty value in '1,,2'"),
    (("--compare", "seed=1,2,"), "an empty value"),
    (("--out", ""), "argument --out: must not be empty"),
    (("--seed", "3", "--set", "seed=4"), "--seed 3 conflicts with --set seed=4"),
])
def test_row15_ambiguous_options_are_refused(capsys, tmp_path, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    rc, _, err = main(capsys, *S, *argv)
    refused(rc, err, words)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------- row 16
def test_row16_keyboard_interrupt_in_reset_is_a_controller_error(capsys, tmp_path, files):
    rc, _, err = main(capsys, *S, "--set", "duration=0.5", "--set",
                      f"controller={files['c']}:ResetKeyboardInterrupt", "--out", tmp_path / "o")
    assert rc == 1, err
    m = record(tmp_path / "o")
    assert m["status"] == "controller-error" and "reset(robot) raised KeyboardInterrupt" in m["reason"]


# ---------------------------------------------------------------------------------------------- row 18
@pytest.mark.parametrize("argv, words", [
    (("--set", "window_start=1.5", "--set", "window_end=0.5"), "parameter 'window_end' = 0.5 must be >= "
                                                              "window_start = 1.5"),
    (("--set", "window_start=1.5"), "'window_start' and 'window_end' must be set together"),
    (("--set", "duration=0.0005"), "parameter 'duration' = 0.0005 is out of range [0.001, 3600]"),
])
def test_row18_windows_and_short_durations_are_refused(capsys, tmp_path, argv, words):
    rc, _, err = main(capsys, *S, *argv, "--out", tmp_path / "o")
    refused(rc, err, words)


@pytest.mark.parametrize("duration, steps", [(0.0025, 3), (0.0035, 4), (0.001, 1), (0.0015, 2), (2.0, 2000)])
def test_row18_steps_are_rounded_half_up(duration, steps):
    from pr_sim.experiment.params import control_steps

    assert control_steps(duration) == steps


def test_row18_a_run_of_2_5_ms_has_3_steps(capsys, tmp_path):
    rc, _, err = main(capsys, *S, "--set", "duration=0.0025", "--out", tmp_path / "o")
    assert rc in (0, 1), err
    assert trace_rows(tmp_path / "o") == 3


# ---------------------------------------------------------------------------------------------- row 20
def test_row20_noise_and_references_are_made_in_blocks():
    """A 3600 s run holds one block of noise, not 3.6 million rows (the 20 s before the loop, 1 GB)."""
    from pr_sim.experiment.runner import prepare
    from pr_sim.sim.sensors import NOISE_BLOCK

    _, _, sim = prepare("stand-still", {"duration": 3600.0}, from_text=False)
    sim.step(5)
    sens = sim.loop.sensors
    assert len(sens._noise) == NOISE_BLOCK < 10_000
    assert sim.loop.k == 5 and sim.loop.cfg.n_steps == 3_600_000


def test_row20_blocks_draw_the_same_noise_as_one_draw():
    from pr_sim.sim.sensors import NOISE_BLOCK, SensorParams, SensorSuite

    sadr = {"imu_acc": 0, "imu_gyro": 3, "imu_quat": 6, "enc_wheel_left": 10, "enc_wheel_right": 11, "enc_roll": 12}
    suite = SensorSuite(SensorParams(), sadr, 3 * NOISE_BLOCK, 1e-3, seed=7)
    rows = []
    for k in range(2 * NOISE_BLOCK + 3):
        if k >= suite._bn:
            suite._refill(k)
        rows.append(suite._noise[k - suite._b0])
    rng = np.random.default_rng(7)
    p = SensorParams()
    groups = ((p.accel, 3), (p.gyro, 3), (p.attitude, 2))
    bias = np.concatenate([g.bias + g.bias_sigma * rng.standard_normal(n) for g, n in groups])
    std = np.concatenate([np.full(n, g.noise) for g, n in groups])
    whole = rng.standard_normal((3 * NOISE_BLOCK + 1, 8)) * std + bias
    assert np.array_equal(np.array(rows), whole[:len(rows)])


def test_row20_long_run_is_recorded_in_chunks_of_bounded_size():
    """A 3600 s run holds one chunk of record (CHUNK_ROWS, 16 000 rows), not 3.6 million (1.7 GB)."""
    from pr_sim.experiment import longrun
    from pr_sim.experiment.runner import prepare
    from pr_sim.sim.loop import ClosedLoop

    _, _, sim = prepare("stand-still", {"duration": 3600.0}, from_text=False)
    assert longrun.is_long(sim)
    chunks = []
    loop = ClosedLoop(sim.model, sim.data, sim.controller, sim.robot, sim.refs, sim.config, sim.sensors,
                      sim.limits, sim.events, sim.handles, sink=chunks.append, chunk_rows=longrun.CHUNK_ROWS)
    loop.start()
    loop.advance(longrun.CHUNK_ROWS + 10)
    assert loop.Q.shape[0] == loop.S.shape[0] == loop.UM.shape[0] == longrun.CHUNK_ROWS
    assert len(chunks) == 1 and chunks[0].n == longrun.CHUNK_ROWS and chunks[0].start == 0
    tail = loop.result()
    assert tail.start == longrun.CHUNK_ROWS and tail.n == 10
    assert tail.t[0] == pytest.approx(longrun.CHUNK_ROWS * 1e-3)


@pytest.mark.parametrize("scenario, rows", [("flat-turn", 1000), ("bump", 1000), ("flat-turn-load", 777)])
def test_row20_chunked_run_gives_the_same_trace_and_metrics(tmp_path, monkeypatch, scenario, rows):
    """Recorded in chunks of 1000 rows, the trace is the whole run's bit for bit, and so are the metrics (one
    definition: pr_sim/experiment/base_metrics.py folds the same statistics in one piece or in chunks)."""
    import math

    from pr_sim.experiment import longrun
    from pr_sim.experiment.runner import execute, prepare
    from pr_sim.io.lock import lock_dir
    from pr_sim.io.trace import read_parquet

    whole = execute(scenario, {}, from_text=False)
    monkeypatch.setattr(longrun, "CHUNK_ROWS", rows)
    out = tmp_path / "o"
    with lock_dir(out):
        sc, p, sim = prepare(scenario, {}, from_text=False)
        run = longrun.run_long(sc, {}, p, sim, out)
    tr = read_parquet(out / "trace.parquet")
    assert list(tr) == list(whole.trace)
    for k in whole.trace:
        assert np.array_equal(whole.trace[k].view(np.uint64), np.asarray(tr[k]).view(np.uint64)), k
    assert list(run.metrics) == list(whole.metrics)
    for k, v in whole.metrics.items():
        w = run.metrics[k]
        assert v == w or (isinstance(v, float) and math.isnan(v) and math.isnan(w)), (k, v, w)
    assert sum(isinstance(v, float) and math.isfinite(v) for v in run.metrics.values()) > 20  # not all NaN
    assert sorted(x.name for x in out.iterdir()) == ["metrics.json", "recording.rrd", "trace.parquet"]


def test_row20_balance_error_in_place_is_the_expression_it_replaced():
    """The payload metrics' moving mean, built in place for long runs, gives the old expression's bits."""
    from pr_sim.experiment import payload_metrics as pm

    rng = np.random.default_rng(3)
    n = max(1, int(round(pm.BALANCE_SMOOTH_S / 1e-3)) | 1)
    for rows in (n, 3 * n + 7, 50_000):
        b, r = rng.standard_normal(rows).cumsum() * 1e-3, rng.standard_normal(rows) * 1e-2
        pad = np.pad(b, (n // 2, n // 2), mode="edge")
        c = np.cumsum(np.concatenate([[0.0], pad]))
        old = r - (c[n:] - c[:-n]) / n
        new = pm.balance_error({"roll": r, "roll_balance": b}, 1e-3)
        assert np.array_equal(old.view(np.uint64), new.view(np.uint64))


def _rrd_temporal(path: Path) -> dict[tuple[str, str], tuple[np.ndarray, list]]:
    """Every temporal component of a recording: (entity, column) -> (sorted sim_time ns, values)."""
    import pyarrow as pa
    import rerun as rr

    parts: dict[tuple[str, str], list] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream().collect().stream():
        if chunk.is_static:
            continue
        b = chunk.to_record_batch()
        for name in b.schema.names:
            if ":" in name and "sim_time" in b.schema.names:
                parts.setdefault((chunk.entity_path, name), []).append(
                    pa.Table.from_batches([b]).select(["sim_time", name]))
    out = {}
    for key, tables in parts.items():
        t = pa.concat_tables(tables)
        ns = t.column("sim_time").cast(pa.int64()).to_numpy()
        order = np.argsort(ns, kind="stable")
        vals = t.column(key[1]).to_pylist()
        out[key] = (ns[order], [vals[i] for i in order])
    return out


def test_row20_chunked_recording_holds_every_sample_of_the_whole_runs(tmp_path, monkeypatch):
    """A run recorded in chunks of 1000 rows writes recording.rrd chunk by chunk: every entity and time stamp of
    the whole-run recording, the same values (smoothed plot lines: the same away from the chunk boundaries, where
    their moving mean uses a shorter window, up to its rounding)."""
    from pr_sim.experiment import longrun
    from pr_sim.experiment.outputs import write
    from pr_sim.experiment.runner import execute, prepare
    from pr_sim.io.lock import lock_dir
    from pr_sim.io.panels import layout_for

    whole = execute("flat-turn", {}, from_text=False)
    write(whole, tmp_path / "whole")
    monkeypatch.setattr(longrun, "CHUNK_ROWS", 1000)
    out = tmp_path / "o"
    with lock_dir(out):
        sc, p, sim = prepare("flat-turn", {}, from_text=False)
        longrun.run_long(sc, {}, p, sim, out)
    assert sorted(x.name for x in out.iterdir()) == ["metrics.json", "recording.rrd", "trace.parquet"]
    a, b = _rrd_temporal(tmp_path / "whole" / "recording.rrd"), _rrd_temporal(out / "recording.rrd")
    assert set(a) == set(b) and len(a) > 20
    n = whole.trace.rows
    smoothed = {f"/plots/{s.key}/" for s in layout_for(sc.name, p, sc.bounds, sc.recording).plots
                if any(x.smooth_s > 0 for x in s.series)}
    for key, (ns, vals) in a.items():
        ns2, vals2 = b[key]
        assert np.array_equal(ns, ns2), key  # every sample, at its time stamp
        if key[0].startswith("/plots/") and any(key[0].startswith(e) for e in smoothed):
            far = [i for i in range(len(ns)) if min(ns[i] // 1_000_000 % 1000, 999 - ns[i] // 1_000_000 % 1000) > 300]
            x, y = (np.array([v[i] for i in far], dtype=float) for v in (vals, vals2))
            assert np.allclose(x, y, rtol=1e-9, atol=1e-12, equal_nan=True), key  # a moving mean's rounding
        else:
            assert vals == vals2, key
    rows = _rrd_temporal(out / "recording.rrd")[("/plots/roll/lateral-accel", "Scalars:scalars")][0]
    assert len(rows) == n  # every control step


def test_row20_long_run_through_the_command_line(capsys, tmp_path, monkeypatch, files):
    """`pr-sim run` takes the chunked path beyond LONG_RUN_STEPS (made small here); SIGINT-free, a fall too."""
    from pr_sim.experiment import longrun

    monkeypatch.setattr(longrun, "LONG_RUN_STEPS", 500)
    monkeypatch.setattr(longrun, "CHUNK_ROWS", 300)
    rc, out, err = main(capsys, "run", "stand-still", "--set", "duration=1", "--out", tmp_path / "o")
    assert rc == 0, err
    assert "recorded in chunks" in err
    assert record(tmp_path / "o")["t_end"] == pytest.approx(0.999) and trace_rows(tmp_path / "o") == 1000
    assert "trace and recording" in err and (tmp_path / "o" / "recording.rrd").stat().st_size > 10_000
    rc, out, err = main(capsys, "run", "stand-still", "--set", "duration=1", "--no-recording", "--out",
                        tmp_path / "o", "--overwrite")
    assert rc == 0, err
    assert sorted(x.name for x in (tmp_path / "o").iterdir()) == ["metrics.json", "trace.parquet"]
    rc, out, err = main(capsys, *S, "--set", "duration=1", "--set", f"controller={files['c']}:RaisesBase",
                        "--out", tmp_path / "e")
    assert rc == 1 and record(tmp_path / "e")["status"] == "controller-error" and trace_rows(tmp_path / "e") == 300


@pytest.mark.slow
def test_row20_3600_s_run_peak_memory_and_loop_start(tmp_path, files):
    """The real thing (a few minutes), recording on: peak RSS under 500 MB; prints it, the loop's start after the
    command and the recording's size."""
    import resource

    marker = tmp_path / "first-step"
    ctrl = tmp_path / "stamp.py"
    ctrl.write_text("import os, time\nclass Stamp:\n    '''The README's StiffUpright C_roll, noting the time of its first step.'''\n"
                    "    def reset(self, robot): self.done = False\n"
                    "    def update(self, meas, theta_ref):\n        if not self.done:\n            self.done = True\n"
                    "            open(os.environ['PR_SIM_MARKER'], 'w').write(repr(time.time()))\n"
                    "        return 900.0 * (theta_ref - meas.att_roll) - 90.0 * meas.gyro_x\n")
    t0 = time.time()
    r = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", "run", "stand-still", "--set", "duration=3600",
                        "--set", f"roll_controller={ctrl}:Stamp", "--out", str(tmp_path / "o")],
                       env={**ENV, "PR_SIM_MARKER": str(marker)}, capture_output=True, text=True, timeout=1800)
    assert r.returncode in (0, 1), r.stderr
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    start_s = float(marker.read_text()) - t0
    rrd_mb = (tmp_path / "o" / "recording.rrd").stat().st_size / 1e6
    print(f"\n3600 s run: peak RSS {peak_mb:.0f} MB, loop started {start_s:.2f} s after the command, "
          f"recording.rrd {rrd_mb:.0f} MB")
    assert peak_mb <= 500  # the start time is a printed figure (timed on a loaded machine: not a bound here)
    assert trace_rows(tmp_path / "o") == 3_600_000 and rrd_mb > 100  # every sample recorded


# ---------------------------------------------------------------------------------------------- row 21
def test_row21_in_process_cheat_reaches_the_model_but_not_under_isolation(capsys, tmp_path, files):
    """In-process a controller can reach the live model (documented: only --isolate prevents it)."""
    args = (*S, "--set", "duration=1.5", "--set", f"controller={files['c']}:FrameCheat")
    rc, _, err = main(capsys, *args, "--out", tmp_path / "in")
    cheat = record(tmp_path / "in")
    assert cheat["max_abs_roll"] < 1e-3  # 20 N m on the upper body, yet no roll: the cheat worked in-process
    rc, _, err = main(capsys, *args, "--isolate", "--out", tmp_path / "iso")
    iso = record(tmp_path / "iso")
    assert rc == 1, err
    assert iso["max_abs_roll"] > 0.1 or iso["status"] == "fell"  # isolated: the push acts, the robot rolls


def test_row21_replacing_math_isfinite_does_not_switch_off_the_checks(capsys, tmp_path, files):
    import math

    real = math.isfinite
    try:
        rc, _, err = main(capsys, *S, "--set", "duration=1", "--set", f"controller={files['c']}:ChecksOff",
                          "--out", tmp_path / "o")
    finally:
        math.isfinite = real
    assert rc == 1, err
    m = record(tmp_path / "o")
    assert m["status"] == "controller-error" and "controller output is not finite at t = 0.300 s" in m["reason"]
    rc, _, err = main(capsys, *S, "--set", "duration=1", "--set", f"controller={files['c']}:ChecksOff",
                      "--isolate", "--out", tmp_path / "iso")
    assert math.isfinite is real  # the isolated controller patched its own process only
    assert record(tmp_path / "iso")["status"] == "controller-error"
