"""Faults during a run end it cleanly at that step, with the files written and exit status 1.

metrics.json records ``status`` (fell, diverged, controller-error,
interrupted), ``t_end`` (the last recorded control instant) and ``reason``;
trace.parquet keeps every step up to there.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
       "MPLBACKEND": "Agg"}
DT = 1e-3

CONTROLLERS = '''
import math, os

class HugeTorque:
    """A whole controller commanding 1e30 N m everywhere from 0.5 s."""
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        big = 1e30 if meas.t >= 0.5 else 0.0
        out.tau_left = out.tau_right = out.tau_roll = big

class NanRoll:
    """A C_roll that returns NaN from 0.5 s."""
    def reset(self, robot): pass
    def update(self, meas, theta_ref):
        return math.nan if meas.t >= 0.5 else 0.0

class RaisingRoll:
    """A C_roll that raises from 0.5 s."""
    def reset(self, robot): pass
    def update(self, meas, theta_ref):
        if meas.t >= 0.5:
            raise RuntimeError("boom in my controller")
        return 0.0

class FollowerReturnsInt:
    """A follower whose update() returns a number instead of References from 0.3 s."""
    def reset(self, robot):
        from pr_sim.interface import References
        self.ref = References()
    def update(self, meas, references):
        return 3 if meas.t >= 0.3 else self.ref

class FollowerBrokenAtOnce:
    """A follower whose first update() returns a number (the run ends at its first step: no trace rows)."""
    def reset(self, robot): pass
    def update(self, meas, references):
        return 3

class Creep:
    """A follower that drives straight at 0.3 m/s, whatever the scan says."""
    def reset(self, robot):
        from pr_sim.interface import References
        self.ref = References()
    def update(self, meas, references):
        self.ref.v_ref, self.ref.omega_ref = 0.3, 0.0
        return self.ref

class ResetRaises:
    def reset(self, robot): raise ValueError("cannot reset")
    def update(self, meas, ref, out): pass

class ReturnsNone:
    def reset(self, robot): pass
    def update(self, meas, theta_ref):
        return None if meas.t >= 0.3 else 0.0

class WritesText:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        out.tau_left = "0.0" if meas.t >= 0.3 else 0.0

class Exits:
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        if meas.t >= 0.3:
            raise SystemExit(3)

class ZeroTorque:
    """No wheel torque after a 5 N m nudge in the first 0.1 s: the robot tips over."""
    def reset(self, robot): pass
    def update(self, meas, ref, out):
        out.tau_left = out.tau_right = 5.0 if meas.t < 0.1 else 0.0
        out.tau_roll = 0.0

class Marker:
    """Zero torque; creates the file $PR_SIM_MARKER at its first step (the loop is running)."""
    def reset(self, robot):
        self.marked = False
    def update(self, meas, ref, out):
        if not self.marked:
            open(os.environ["PR_SIM_MARKER"], "w").close()
            self.marked = True
        out.tau_left = out.tau_right = out.tau_roll = 0.0
'''


@pytest.fixture(scope="module")
def ctrl(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("ctrl") / "faulty.py"
    p.write_text(CONTROLLERS)
    return p


@pytest.fixture(scope="module")
def stiff_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The robot with an absurd roll-joint spring (1e20 N m/rad): explicit integration blows up at once."""
    d = tmp_path_factory.mktemp("stiff")
    for x in MODELS.glob("*.xml"):
        (d / x.name).write_text(x.read_text())
    robot = d / "robot.xml"
    text, n = re.subn(r'(<joint\s+name="roll")', r'\1 stiffness="1e20"', robot.read_text())
    assert n == 1
    robot.write_text(text)
    return d / "scene.xml"


@pytest.fixture(scope="module")
def push_scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("scen") / "huge-push.toml"
    p.write_text('description = "a 1e30 N push at 0.5 s"\n[params]\nduration = 1.0\n'
                 '[[disturbances]]\nkind = "push"\nt = 0.5\nduration = 0.1\nforce = [0.0, 1e30, 0.0]\n')
    return p


def main(capsys: pytest.CaptureFixture, *args: object) -> tuple[int, str, str]:
    from pr_sim.cli.main import main as cli_main

    rc = cli_main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def outputs(out: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """metrics.json and the trace; checks no temporary file is left beside them."""
    from pr_sim.io.trace import read_parquet

    names = sorted(p.name for p in out.iterdir())
    assert names == ["metrics.json", "trace.parquet"], names
    return json.loads((out / "metrics.json").read_text()), read_parquet(out / "trace.parquet")


def assert_ended(out: Path, rc: int, stdout: str, err: str, status: str, reason: str, t_end: float | None = None,
                 tol: float = 0.0) -> tuple[dict, dict[str, np.ndarray]]:
    assert rc == 1, (stdout, err)
    assert "Traceback" not in err
    m, tr = outputs(out)
    assert m["status"] == status, m["reason"]
    assert reason in m["reason"], m["reason"]
    assert "\n" not in m["reason"]
    assert m["passed"] is False
    assert f"status={status}" in stdout
    n = len(tr["t"])
    # the trace holds every control step up to t_end, one row per millisecond
    if n:
        assert tr["t"][-1] == pytest.approx(m["t_end"])
        np.testing.assert_allclose(tr["t"], np.arange(n) * DT)
        assert all(len(v) == n for v in tr.values())
        assert np.isfinite(tr["roll"]).all()
    else:
        assert m["t_end"] == 0.0
    if t_end is not None:
        assert m["t_end"] == pytest.approx(t_end, abs=tol + 1e-9)
    return m, tr


S = ("run", "stand-still", "--no-recording", "--set", "duration=1")


def test_diverging_model(stiff_model, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path.parent)  # MuJoCo appends its warning to MUJOCO_LOG.TXT in the current folder
    rc, out, err = main(capsys, *S, "--set", f"model={stiff_model}", "--out", tmp_path)
    m, tr = assert_ended(tmp_path, rc, out, err, "diverged", "MuJoCo warning mjWARN_BADQACC")
    assert m["t_end"] < 0.01


def test_diverging_push(push_scenario, tmp_path, capsys, monkeypatch):
    """A 1e30 N push at 0.5 s (scenario given as a path): diverged at 0.5 s, the first half kept."""
    monkeypatch.chdir(tmp_path.parent)
    rc, out, err = main(capsys, "run", push_scenario, "--no-recording", "--out", tmp_path)
    m, tr = assert_ended(tmp_path, rc, out, err, "diverged", "simulation diverged", 0.5, tol=0.002)
    assert len(tr["t"]) >= 500
    assert m["disturbances"][0]["force"] == [0.0, 1e30, 0.0]


def test_huge_torque_is_saturated(ctrl, tmp_path, capsys):
    """1e30 N m from the controller is clipped at the actuators (20 N m wheels, 35 N m roll): the robot falls."""
    rc, out, err = main(capsys, *S, "--set", "fall_angle=0.25", "--set", f"controller={ctrl}:HugeTorque",
                        "--out", tmp_path)
    m, tr = assert_ended(tmp_path, rc, out, err, "fell", "tilt beyond 0.25 rad")
    assert m["t_end"] > 0.5
    assert np.abs(tr["tau_left"]).max() <= 20.0 + 1e-9
    assert np.abs(tr["tau_roll"]).max() <= 35.0 + 1e-9


def test_nan_controller_output(ctrl, tmp_path, capsys):
    rc, out, err = main(capsys, *S, "--set", f"roll_controller={ctrl}:NanRoll", "--out", tmp_path)
    m, tr = assert_ended(tmp_path, rc, out, err, "controller-error", "controller output is not finite at t = 0.500 s",
                         0.499)
    assert len(tr["t"]) == 500


def test_controller_exception(ctrl, tmp_path, capsys):
    rc, out, err = main(capsys, *S, "--set", f"roll_controller={ctrl}:RaisingRoll", "--out", tmp_path)
    assert_ended(tmp_path, rc, out, err, "controller-error",
                 "controller raised RuntimeError: boom in my controller at t = 0.500 s", 0.499)


def test_controller_reset_exception(ctrl, tmp_path, capsys):
    rc, out, err = main(capsys, *S, "--set", f"controller={ctrl}:ResetRaises", "--out", tmp_path)
    m, tr = assert_ended(tmp_path, rc, out, err, "controller-error", "reset(robot) raised ValueError: cannot reset",
                         0.0)
    assert len(tr["t"]) == 0


@pytest.mark.parametrize("cls,key,reason", [
    ("ReturnsNone", "roll_controller", "update() result is NoneType None, not a number"),
    ("WritesText", "controller", "out.tau_left is str '0.0', not a number"),
    ("Exits", "controller", "update raised SystemExit"),
])
def test_controller_breaks_contract(ctrl, tmp_path, capsys, cls, key, reason):
    rc, out, err = main(capsys, *S, "--set", f"{key}={ctrl}:{cls}", "--out", tmp_path)
    assert_ended(tmp_path, rc, out, err, "controller-error", reason, 0.299)


def test_a_users_follower_breaks_its_contract(ctrl, tmp_path, capsys):
    """The follower slot is guarded as the others are: a result that is not References ends the run cleanly."""
    rc, out, err = main(capsys, "run", "follow-zigzag", "--no-recording", "--set", "duration=1", "--set",
                        f"follower={ctrl}:FollowerReturnsInt", "--out", tmp_path)
    assert_ended(tmp_path, rc, out, err, "controller-error",
                 "the follower's update() returned int 3, not References at t = 0.300 s", 0.299)


def test_a_users_follower_broken_at_its_first_step(ctrl, tmp_path, capsys):
    """Ended at the first step, the follow metrics of an empty trace are nan, not a traceback."""
    rc, out, err = main(capsys, "run", "follow-zigzag", "--no-recording", "--set", "duration=1", "--set",
                        f"follower={ctrl}:FollowerBrokenAtOnce", "--out", tmp_path)
    m, tr = assert_ended(tmp_path, rc, out, err, "controller-error", "not References at t = 0.000 s", 0.0)
    assert len(tr["t"]) == 0 and m["follow_error_rms"] is None  # nan, written as null


def test_a_users_follower_from_a_file_drives_the_robot(ctrl, tmp_path, capsys):
    """A user's follower (FILE.py:NAME) takes the follower's place in Fig. 4: the robot drives at its 0.3 m/s."""
    rc, out, err = main(capsys, "run", "follow-zigzag", "--no-recording", "--no-bounds", "--set", "duration=4",
                        "--set", f"follower={ctrl}:Creep", "--out", tmp_path)
    m, tr = outputs(tmp_path)
    assert rc == 0 and m["status"] == "ok", err
    v = np.asarray(tr["v"])[np.asarray(tr["t"]) >= 3.0]
    assert abs(float(np.mean(v)) - 0.3) <= 0.05 and abs(float(np.mean(np.asarray(tr["omega"])[-1000:]))) <= 0.05


def test_fall(ctrl, tmp_path, capsys):
    """No wheel torque: the robot tips over and rests on its housing at about 0.29 rad (see docs/errors.md)."""
    rc, out, err = main(capsys, *S, "--set", "fall_angle=0.2", "--set", f"controller={ctrl}:ZeroTorque",
                        "--out", tmp_path)
    m, tr = assert_ended(tmp_path, rc, out, err, "fell", "tilt beyond 0.2 rad")
    assert m["fell"] is True
    assert 0.1 < m["t_end"] < 1.0
    assert abs(tr["pitch"][-1]) > 0.15


def test_signal_while_writing_outputs(tmp_path, capsys, monkeypatch):
    """A Ctrl-C while the files are being written is held until they are complete."""
    import pr_sim.experiment.outputs as run_outputs

    real_stage = run_outputs.stage

    def stage_then_signal(path, write):
        tmp = real_stage(path, write)
        if path.name == "trace.parquet":
            os.kill(os.getpid(), signal.SIGINT)
        return tmp

    monkeypatch.setattr(run_outputs, "stage", stage_then_signal)
    rc, out, err = main(capsys, *S, "--set", "duration=0.2", "--out", tmp_path)
    assert rc == 130 and "pr-sim: interrupted" in err
    m, tr = outputs(tmp_path)
    assert m["status"] == "ok" and len(tr["t"]) == 200


def _run_and_signal(sig: int, ctrl: Path, out: Path) -> tuple[subprocess.CompletedProcess, float]:
    marker = out.with_name(out.name + ".started")
    env = {**ENV, "PR_SIM_MARKER": str(marker)}
    p = subprocess.Popen([sys.executable, "-m", "pr_sim.cli.main", "run", "stand-still", "--set", "duration=600",
                          "--set", f"controller={ctrl}:Marker", "--no-recording", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    while not marker.exists():
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline, "the run did not start"
        time.sleep(0.05)
    time.sleep(0.5)  # well inside the loop (600 s of simulated time take half a minute)
    sent = time.monotonic()
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=60)
    return subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr), time.monotonic() - sent


def test_sigint_and_sigterm_end_the_run_cleanly(ctrl, tmp_path):
    outs = {signal.SIGINT: tmp_path / "int", signal.SIGTERM: tmp_path / "term"}
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {s: pool.submit(_run_and_signal, s, ctrl, o) for s, o in outs.items()}
        results = {s: f.result() for s, f in futures.items()}
    for sig, (r, after) in results.items():
        assert r.returncode == 1, (sig, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr
        assert "status=interrupted" in r.stdout
        assert after < 30
        m, tr = outputs(outs[sig])
        assert m["status"] == "interrupted"
        assert m["reason"].startswith("interrupted by signal at t = ")
        assert 0.0 < m["t_end"] < 600.0
        assert len(tr["t"]) == round(m["t_end"] / DT) + 1
        assert tr["t"][-1] == pytest.approx(m["t_end"])


def test_signal_after_the_loop_is_held_until_the_files_are_written(tmp_path, capsys, monkeypatch):
    """SIGTERM between the end of the loop and the writing (trace post-processing) does not lose the run."""
    import pr_sim.experiment.runner as runner

    real = runner.trace_columns

    def columns_then_signal(*a, **kw):
        os.kill(os.getpid(), signal.SIGTERM)
        return real(*a, **kw)

    monkeypatch.setattr(runner, "trace_columns", columns_then_signal)
    rc, out, err = main(capsys, *S, "--set", "duration=0.2", "--out", tmp_path)
    assert rc == 128 + signal.SIGTERM and "pr-sim: interrupted" in err
    m, tr = outputs(tmp_path)
    assert m["status"] == "ok" and len(tr["t"]) == 200
    assert "status=ok" in out


def test_signal_before_the_loop_stops_at_once(ctrl, tmp_path, capsys, monkeypatch):
    """SIGINT before the loop has started (here: in the controller's reset) ends the command, nothing written."""
    import pr_sim.experiment.runner as runner

    real = runner.finish

    def finish_after_signal(*a, **kw):
        os.kill(os.getpid(), signal.SIGINT)
        return real(*a, **kw)

    monkeypatch.setattr(runner, "finish", finish_after_signal)
    rc, out, err = main(capsys, *S, "--set", "duration=600", "--out", tmp_path / "o")
    assert rc == 130 and "pr-sim: interrupted" in err
    assert not (tmp_path / "o").exists()  # the folder this command made is removed again: nothing written
