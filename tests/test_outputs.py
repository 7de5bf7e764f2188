"""Outputs: nothing half-written, no run overwritten by accident, and the same run twice (`pr-sim replay`)."""
from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
       "MPLBACKEND": "Agg"}
S = ("run", "stand-still", "--set", "duration=0.3")
FILES = ["metrics.json", "trace.parquet"]


def main(capsys: pytest.CaptureFixture, *args: object) -> tuple[int, str, str]:
    from pr_sim.cli.main import main as cli_main

    rc = cli_main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def snapshot(d: Path) -> dict[str, tuple[bytes, int]]:
    """Every file in ``d`` (hidden ones too): content and modification time."""
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(d.iterdir())}


def trace(d: Path) -> dict[str, np.ndarray]:
    from pr_sim.io.trace import read_parquet

    return read_parquet(d / "trace.parquet")


def metrics(d: Path) -> dict:
    return json.loads((d / "metrics.json").read_text())


def bits_equal(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return list(a) == list(b) and all(np.array_equal(np.asarray(a[k]).view(np.uint64), np.asarray(b[k]).view(np.uint64))
                                      for k in a)


# --------------------------------------------------------------------------
# Overwrite
# --------------------------------------------------------------------------


def test_second_run_refused_without_overwrite(tmp_path, capsys):
    rc, _, err = main(capsys, *S, "--no-recording", "--out", tmp_path)
    assert rc == 0, err
    before = snapshot(tmp_path)
    assert sorted(before) == FILES
    rc, out, err = main(capsys, *S, "--no-recording", "--seed", "7", "--out", tmp_path)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "already holds a run (metrics.json, trace.parquet)" in err
    assert "--overwrite" in err
    assert snapshot(tmp_path) == before  # byte-identical, not even touched


def test_overwrite_replaces_everything(tmp_path, capsys):
    """--overwrite replaces every file; a recording.rrd of the earlier run goes when the new one has --no-rerun."""
    rc, _, err = main(capsys, *S, "--set", "duration=0.1", "--out", tmp_path)
    assert rc == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json", "recording.rrd", "trace.parquet"]
    assert (tmp_path / "recording.rrd").stat().st_size > 0
    rc, _, err = main(capsys, *S, "--no-recording", "--seed", "7", "--overwrite", "--out", tmp_path)
    assert rc == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == FILES  # no stale recording, no temporaries
    m = metrics(tmp_path)
    assert m["seed"] == 7 and m["params"]["duration"] == 0.3
    assert len(trace(tmp_path)["t"]) == 300


def test_files_have_ordinary_permissions(tmp_path, capsys):
    rc, _, err = main(capsys, *S, "--set", "duration=0.05", "--out", tmp_path)
    assert rc == 0, err
    mask = os.umask(0)
    os.umask(mask)
    for p in tmp_path.iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask, p.name


# --------------------------------------------------------------------------
# Nothing half-written
# --------------------------------------------------------------------------


@pytest.mark.parametrize("fault", [OSError(28, "No space left on device"), KeyboardInterrupt()],
                         ids=["disk-full", "ctrl-c"])
def test_failed_write_keeps_the_earlier_run(tmp_path, capsys, monkeypatch, fault):
    """A write that fails half-way (after the trace is staged) leaves the earlier run's files as they were."""
    import pr_sim.experiment.outputs as outputs

    rc, _, err = main(capsys, *S, "--no-recording", "--out", tmp_path)
    assert rc == 0, err
    before = snapshot(tmp_path)

    def broken(data):
        raise fault

    monkeypatch.setattr(outputs, "json_text", broken)
    rc, _, err = main(capsys, *S, "--no-recording", "--seed", "3", "--overwrite", "--out", tmp_path)
    if isinstance(fault, OSError):
        assert rc == 1
        errors = [ln for ln in err.splitlines() if not ln.startswith("pr-sim: warning:")]  # (steady_start)
        assert len(errors) == 1 and "cannot write the outputs to" in err and "No space left" in err
    else:
        assert rc == 130 and "interrupted" in err
    assert "Traceback" not in err
    assert snapshot(tmp_path) == before  # old files intact, no temporary left


def test_atomic_write_never_exposes_a_partial_file(tmp_path):
    from pr_sim.io.atomic import atomic_write

    target = tmp_path / "metrics.json"
    target.write_text("old\n")

    def half(p: Path) -> None:
        p.write_text("half")
        assert target.read_text() == "old\n"  # the destination is untouched while writing
        raise OSError(5, "I/O error")

    with pytest.raises(OSError):
        atomic_write(target, half)
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]
    atomic_write(target, lambda p: p.write_text("new\n"))
    assert target.read_text() == "new\n"
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_recording_is_renamed_into_place(tmp_path, capsys, monkeypatch):
    """pr_sim.io.atomic writes recording.rrd under a hidden temporary name and renames it (os.replace)."""
    import pr_sim.io.atomic as atomic

    moves: list[tuple[str, str]] = []
    real = os.replace

    def spy(src, dst):
        moves.append((Path(src).name, Path(dst).name))
        real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", spy)
    rc, _, err = main(capsys, *S, "--set", "duration=0.05", "--out", tmp_path)
    assert rc == 0, err
    rrd_moves = [m for m in moves if "recording.rrd" in m[1]]
    assert rrd_moves and all(src.startswith(".") and src.endswith(".tmp") for src, _ in rrd_moves)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json", "recording.rrd", "trace.parquet"]


# --------------------------------------------------------------------------
# Reproducibility
# --------------------------------------------------------------------------


def test_metrics_store_what_repeats_the_run(tmp_path, capsys):
    import mujoco

    from pr_sim import __version__
    from pr_sim.experiment.params import PARAMS

    rc, _, err = main(capsys, *S, "--no-recording", "--seed", "11", "--set", "v_ref=0.2", "--out", tmp_path)
    assert rc == 0, err
    m = metrics(tmp_path)
    assert m["seed"] == 11 and m["params"]["seed"] == 11
    assert m["version"] == __version__ and m["mujoco_version"] == mujoco.__version__
    assert set(m["params"]) == set(PARAMS)
    assert m["params"]["v_ref"] == 0.2 and m["params"]["duration"] == 0.3
    assert m["overrides"] == {"duration": "0.3", "v_ref": "0.2", "seed": "11"}
    assert m["scenario"] == "stand-still"
    assert Path(m["scenario_path"]).is_file() and Path(m["cwd"]).is_dir()
    assert m["input_files"]["model"]["sha256"] and m["input_files"]["model_include_1"]["sha256"]
    assert "bounds" in m and "disturbances" in m


def test_same_seed_same_trace_other_seed_other_noise(tmp_path):
    from pr_sim.experiment.runner import execute

    a = execute("stand-still", {"duration": 0.3, "seed": 1}, from_text=False)
    b = execute("stand-still", {"duration": 0.3, "seed": 1}, from_text=False)
    c = execute("stand-still", {"duration": 0.3, "seed": 2}, from_text=False)
    assert bits_equal(a.trace, b.trace)
    assert not np.array_equal(a.trace["a_y"], c.trace["a_y"])
    assert a.trace["a_y"][0] != c.trace["a_y"][0]  # the noise differs from the first sample
    np.testing.assert_array_equal(a.trace["t"], c.trace["t"])


def test_rerun_in_another_process_is_bit_identical(tmp_path, capsys):
    """`pr-sim run` in a subprocess, then `pr-sim replay` here: the trace is the same bit for bit."""
    run_dir = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", *S, "--no-recording", "--seed", "5", "--out", str(run_dir)],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert r.returncode == 0, r.stderr
    before = snapshot(run_dir)
    rc, out, err = main(capsys, "replay", run_dir)
    assert rc == 0, (out, err)
    assert "trace identical bit for bit (300 rows" in out and "seed 5" in out
    assert err == ""
    assert snapshot(run_dir) == before  # rerun without --out writes nothing

    rc, out, err = main(capsys, "replay", run_dir, "--out", tmp_path / "again", "--no-recording")
    assert rc == 0, err
    m = metrics(tmp_path / "again")
    assert m["rerun_of"] == str(run_dir.resolve()) and m["rerun_identical"] is True
    assert m["overrides"] == metrics(run_dir)["overrides"]
    assert bits_equal(trace(run_dir), trace(tmp_path / "again"))
    rc, out, err = main(capsys, "replay", run_dir, "--out", tmp_path / "again", "--no-recording")
    assert rc == 2 and "already holds a run" in err


def test_rerun_detects_a_changed_trace(tmp_path, capsys):
    import pyarrow as pa
    import pyarrow.parquet as pq

    rc, _, err = main(capsys, *S, "--no-recording", "--out", tmp_path)
    assert rc == 0, err
    t = pq.read_table(tmp_path / "trace.parquet")
    roll = t.column("roll").to_numpy().copy()
    roll[123] = np.nextafter(roll[123], np.inf)  # one bit
    t = t.set_column(t.column_names.index("roll"), "roll", pa.array(roll))
    pq.write_table(t, tmp_path / "trace.parquet")
    rc, out, err = main(capsys, "replay", tmp_path)
    assert rc == 1
    assert "trace DIFFERS" in out and "column roll: 1 of 300 values differ, first at row 123" in out


def test_rerun_warns_on_other_versions_and_changed_files(tmp_path, capsys, monkeypatch):
    ctrl = tmp_path / "mine.py"
    ctrl.write_text("class Zero:\n    def reset(self, robot): pass\n"
                    "    def update(self, meas, theta_ref): return 0.0\n")
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ctrl, work / "mine.py")
    monkeypatch.chdir(work)  # a relative controller path, resolved later against this folder
    rc, _, err = main(capsys, *S, "--no-recording", "--set", "roll_controller=mine.py:Zero", "--out", tmp_path / "run")
    assert rc == 0, err
    monkeypatch.chdir(tmp_path)
    m = metrics(tmp_path / "run")
    m["version"], m["mujoco_version"] = "0.0.1", "1.0.0"
    (tmp_path / "run" / "metrics.json").write_text(json.dumps(m))
    (work / "mine.py").write_text((work / "mine.py").read_text() + "\n# edited\n")
    rc, out, err = main(capsys, "replay", tmp_path / "run")
    assert rc == 0, (out, err)  # a comment does not change the run
    assert "made with pr-sim 0.0.1" in err and "made with MuJoCo 1.0.0" in err
    assert "roll controller file" in err and "has changed since the run" in err
    assert all(line.startswith("pr-sim: warning: ") for line in err.strip().splitlines())


def test_rerun_of_a_scenario_file_with_disturbances(tmp_path, capsys):
    """A scenario given as a path, with a push: repeated from metrics.json alone, even once the file is gone."""
    scen = tmp_path / "my-push.toml"
    scen.write_text('description = "a push"\n[params]\nduration = 0.6\n'
                    '[[disturbances]]\nkind = "push"\nt = 0.2\nduration = 0.1\nforce = [0.0, 60.0, 0.0]\n'
                    "[bounds]\nmax_abs_roll = { max = 0.5 }\n")
    rc, out, err = main(capsys, "run", scen, "--no-recording", "--seed", "9", "--out", tmp_path / "run")
    assert rc == 0, err
    m = metrics(tmp_path / "run")
    assert m["scenario_path"] == str(scen.resolve()) and m["disturbances"][0]["force"] == [0.0, 60.0, 0.0]
    assert any(c["metric"] == "max_abs_roll" for c in m["checks"])
    scen.unlink()
    rc, out, err = main(capsys, "replay", tmp_path / "run", "--out", tmp_path / "again", "--no-recording")
    assert rc == 0, (out, err)
    assert "my-push" in out and "identical bit for bit" in out
    m2 = metrics(tmp_path / "again")
    assert m2["checks"] == m["checks"] and m2["disturbances"] == m["disturbances"]


def test_temporaries_of_a_killed_run_are_removed(tmp_path, capsys):
    (tmp_path / ".trace.parquet.k1ll3d.tmp").write_bytes(b"half a parquet")
    (tmp_path / ".recording.rrd.4242.tmp").write_bytes(b"half a recording")
    (tmp_path / "notes.txt").write_text("mine")
    rc, _, err = main(capsys, *S, "--no-recording", "--out", tmp_path)
    assert rc == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(FILES + ["notes.txt"])
