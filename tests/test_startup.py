"""Start-up (issue 17, part 2): the light commands import no heavy library, `pr-sim run` ends without the
interpreter's teardown yet keeps every output and exit status, and its recording, written by a child that
imported Rerun during the run, is the one the Python API writes. No timing is asserted here: the figures are
in `pr-sim bench` and docs/performance-startup.md."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

HEAVY = ("mujoco", "numpy", "rerun", "pyarrow", "scipy", "pandas", "matplotlib", "control", "numba")
ENV = {**os.environ, "PYTHONUNBUFFERED": "", "PR_SIM_PROGRESS": "", "PR_SIM_RECORDING_CHILD": "1"}
"""The child that writes the recording is forced (by default it depends on the load average)."""
TIMING_FIELDS = ("wall_time_s", "real_time_factor", "cwd", "overrides", "engine", "engine_note")
"""metrics.json fields that differ between two identical runs (the wall clock; the working folder; the overrides
as given: text on the command line, typed values through the API; the engine ``auto`` chose, which depends on
whether this process already holds the compiled kernel: the trace is bit-identical either way)."""

_PROBE = """
import contextlib, io, json, sys
from pr_sim.cli.main import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        rc = main(sys.argv[1:])
    except SystemExit as exc:
        rc = exc.code
heavy = sorted(m for m in sys.modules if m.split('.')[0] in {heavy!r})
print(json.dumps({{"rc": rc, "stdout": out.getvalue(), "heavy": heavy}}))
""".format(heavy=HEAVY)


def _probe(*argv: str) -> dict:
    """Run ``pr_sim.cli.main.main(argv)`` in a fresh interpreter: exit status, its stdout, the heavy modules loaded."""
    r = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, env=ENV, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("argv", [["list"], ["--help"], ["run", "--help"], ["list", "--params"]],
                         ids=lambda a: " ".join(a))
def test_light_commands_import_no_heavy_library(argv):
    res = _probe(*argv)
    assert res["rc"] == 0
    assert res["heavy"] == [], f"`pr-sim {' '.join(argv)}` imported {res['heavy']}"
    if argv == ["list"]:  # it did its job: every packaged scenario, with its description
        from pr_sim import list_scenarios

        lines = res["stdout"].splitlines()
        assert [ln.split()[0] for ln in lines] == list_scenarios()
        assert all(len(ln.split()) > 1 for ln in lines)
    else:
        assert "usage:" in res["stdout"] or "--set" in res["stdout"] or "duration" in res["stdout"]


def test_list_with_importtime_shows_no_heavy_import():
    """The same through ``python -X importtime`` (what the issue names): no line for mujoco, numpy or rerun."""
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "pr_sim", "list"], capture_output=True,
                       text=True, env=ENV, timeout=120)
    assert r.returncode == 0
    imported = {ln.rsplit("|", 1)[-1].strip() for ln in r.stderr.splitlines() if ln.startswith("import time:")}
    assert "pr_sim.experiment.scenario" in imported  # the probe sees pr-sim's own imports
    assert not {m for m in imported if m.split(".")[0] in HEAVY}


def _rrd_content(path: Path) -> dict:
    """(entity, static, column) -> sorted rows of an .rrd (row ids left out: Rerun draws them at random)."""
    import pyarrow as pa
    import rerun as rr

    rows: dict = defaultdict(list)
    for chunk in rr.chunk.RrdReader(str(path)).stream().collect().stream():
        table = pa.Table.from_batches([chunk.to_record_batch()])
        times = table.column("sim_time").cast(pa.int64()).to_pylist() if "sim_time" in table.schema.names \
            else [None] * table.num_rows
        for name in table.schema.names:
            if "RowId" in name or "row_id" in name.lower() or name == "sim_time":
                continue
            for t, v in zip(times, table.column(name).to_pylist()):
                rows[(chunk.entity_path, chunk.is_static, name)].append(repr((t, v)))
    return {k: sorted(v) for k, v in rows.items()}


def _metrics(out: Path) -> dict:
    m = json.loads((out / "metrics.json").read_text())
    return {k: v for k, v in m.items() if k not in TIMING_FIELDS}


SHORT = ("stand-still", "--set", "duration=0.3", "--set", "steady_start=0")


def test_cli_run_outputs_match_the_python_api_and_rerun_stays_out_of_the_parent(tmp_path):
    """`pr-sim run` (recording by the child, exit without teardown) writes what `pr_sim.run(...).write()` writes."""
    import pr_sim

    cli_out = tmp_path / "cli"
    code = ("import sys; import pr_sim.cli.exit as e; e.STANDALONE = True; "
            "from pr_sim.cli.main import main; rc = main(sys.argv[1:]); "
            "print('RERUN_IN_PARENT', 'rerun' in sys.modules); sys.stdout.flush(); "
            "from pr_sim.cli.exit import fast_exit; fast_exit(rc)")
    r = subprocess.run([sys.executable, "-c", code, "run", *SHORT, "--out", str(cli_out)], capture_output=True,
                       text=True, env=ENV, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "RERUN_IN_PARENT False" in r.stdout  # the recording was the child's
    run = pr_sim.run("stand-still", duration=0.3, steady_start=0)
    api_out = run.write(tmp_path / "api")
    assert (cli_out / "trace.parquet").read_bytes() == (Path(api_out) / "trace.parquet").read_bytes()
    assert _metrics(cli_out) == _metrics(Path(api_out))
    assert _rrd_content(cli_out / "recording.rrd") == _rrd_content(Path(api_out) / "recording.rrd")
    assert not [p for p in cli_out.iterdir() if p.name.startswith(".")]  # no temporary, no lock file left


def test_console_entry_keeps_stdout_and_the_exit_status(tmp_path):
    """Through the real entry point (os._exit at the end): the piped stdout is complete and a FAIL exits 1."""
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "pr_sim", "run", "flat-turn", "--set", "duration=0.2", "--out", str(out)],
                       capture_output=True, text=True, env=ENV, timeout=300)
    lines = r.stdout.splitlines()
    assert lines[0].startswith("flat-turn: status=ok") and lines[-1].startswith("FAIL (")  # steady_* need 10 s
    assert r.returncode == 1
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ok" and m["passed"] is False
    import pyarrow.parquet as pq

    assert pq.read_table(out / "trace.parquet").num_rows == 200
    assert _rrd_content(out / "recording.rrd")  # complete: Rerun's reader takes it
    ok = subprocess.run([sys.executable, "-m", "pr_sim", "run", *SHORT, "--out", str(tmp_path / "p"),
                         "--no-recording"], capture_output=True, text=True, env=ENV, timeout=300)
    assert ok.returncode == 0 and ok.stdout.splitlines()[-1] == "PASS"
    assert not (tmp_path / "p" / "recording.rrd").exists()


def test_bad_input_is_still_refused_before_anything_runs(tmp_path):
    for extra in (["--set", "v_ref=fast"], ["--set", "roll_controller=nothere.py:Roll"]):
        out = tmp_path / "o"
        r = subprocess.run([sys.executable, "-m", "pr_sim", "run", "flat-turn", *extra, "--out", str(out)],
                           capture_output=True, text=True, env=ENV, timeout=120)
        assert r.returncode == 2, r.stderr
        assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1
        assert r.stderr.startswith("pr-sim: error: ") and "Traceback" not in r.stderr
        assert not out.exists()


def test_a_dead_recording_child_costs_nothing_but_time(tmp_path):
    """The child killed before it is asked: the parent writes the same recording itself, and reaps the child."""
    import pr_sim
    from pr_sim.experiment.outputs import write
    from pr_sim.experiment.record_child import RecordingChild

    run = pr_sim.run("stand-still", duration=0.2, steady_start=0)
    child = RecordingChild().start()
    pid = child.pid
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    write(run, tmp_path / "a", recorder=child)
    assert child.failure and child.pid is None
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # reaped: no zombie left
    write(run, tmp_path / "b")
    assert _rrd_content(tmp_path / "a" / "recording.rrd") == _rrd_content(tmp_path / "b" / "recording.rrd")
    assert not [p for p in (tmp_path / "a").iterdir() if p.name.startswith(".")]


def test_an_unused_recording_child_is_reaped():
    from pr_sim.experiment.record_child import RecordingChild

    with RecordingChild() as child:
        pid = child.pid
        assert pid is not None
    assert child.pid is None
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


def test_fast_exit_runs_atexit_handlers_and_keeps_the_status(tmp_path):
    flag = tmp_path / "atexit-ran"
    code = (f"import atexit, sys; atexit.register(lambda: open({str(flag)!r}, 'w').write('yes')); "
            "print('buffered line', end=''); from pr_sim.cli.exit import fast_exit; fast_exit(3)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=60)
    assert r.returncode == 3 and r.stdout == "buffered line"
    assert flag.read_text() == "yes"


def test_a_recording_that_fails_in_the_child_is_reported_as_before(tmp_path):
    """The child's write fails (disk full, say): the parent tries itself, fails the same way, says so in one line,
    exit 1, and the folder keeps the earlier run's files untouched."""
    out = tmp_path / "o"
    first = subprocess.run([sys.executable, "-m", "pr_sim", "run", *SHORT, "--out", str(out)], capture_output=True,
                           text=True, env=ENV, timeout=300)
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code = ("import sys; import pr_sim.io.recording as R\n"
            "def fail(*a, **k):\n    raise RuntimeError('Rust error: No space left on device (os error 28)')\n"
            "R.write_recording = fail\n"
            "import pr_sim.cli.exit as e; e.STANDALONE = True\n"
            "from pr_sim.cli.main import main; e.fast_exit(main(sys.argv[1:]))")
    r = subprocess.run([sys.executable, "-c", code, "run", *SHORT, "--out", str(out), "--overwrite"],
                       capture_output=True, text=True, env=ENV, timeout=300)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"pr-sim: error: cannot write the outputs to {out}: "), r.stderr
    assert "No space left on device" in lines[0]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_run_imports_only_what_it_writes(tmp_path):
    """`pr-sim run`: no SciPy, matplotlib, python-control, pandas or numba at all; Rerun only with a recording."""
    rest = ["scipy", "matplotlib", "control", "pandas", "numba"]
    plain = _probe("run", *SHORT, "--out", str(tmp_path / "a"), "--no-recording")
    assert plain["rc"] == 0 and (tmp_path / "a" / "trace.parquet").is_file()
    tops = {m.split(".")[0] for m in plain["heavy"]}
    assert {"mujoco", "numpy", "pyarrow"} <= tops and not tops & {"rerun", *rest}, tops
    recorded = _probe("run", *SHORT, "--out", str(tmp_path / "b"))  # in-process main(): written here, with Rerun
    assert recorded["rc"] == 0 and (tmp_path / "b" / "recording.rrd").is_file()
    tops = {m.split(".")[0] for m in recorded["heavy"]}
    assert "rerun" in tops and not tops & set(rest), tops
