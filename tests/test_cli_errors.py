"""Bad input is refused before the run: one line on stderr, exit status 2, no traceback, nothing written.

Every case goes through ``pr_sim.cli.main.main`` (the code behind ``pr-sim``) in
this process, which is fast; a representative subset also goes through the
real command line (``python -m pr_sim.cli.main`` in a subprocess) to prove that
the exit status and the single line hold end to end.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
       "MPLBACKEND": "Agg"}


def cli(*args: object, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The real command line, in a subprocess."""
    return subprocess.run([sys.executable, "-m", "pr_sim.cli.main", *map(str, args)], capture_output=True, text=True,
                          env=ENV, cwd=cwd, timeout=120)


def main(capsys: pytest.CaptureFixture, *args: object) -> tuple[int, str, str]:
    """``pr_sim.cli.main.main`` in this process: (exit status, stdout, stderr)."""
    from pr_sim.cli.main import main as cli_main

    try:
        rc = cli_main([str(a) for a in args])
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_refused(rc: int, err: str, *words: str) -> None:
    """Exit 2 and exactly one line 'pr-sim: error: ...' holding ``words``, no traceback."""
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.strip("\n").splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("pr-sim: error: "), err
    for w in words:
        assert w in lines[0], (w, lines[0])


# --------------------------------------------------------------------------
# Files the cases need
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("inputs")
    f: dict[str, Path] = {}

    def put(name: str, text: str | bytes) -> Path:
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
        f[name] = p
        return p

    put("bad.toml", 'description = "x"\n[params\nduration = 1\n')
    put("binary.toml", b"\xff\xfe\x00\x01")
    put("unknown-param.toml", 'description = "x"\n[params]\ndurationn = 1.0\n')
    put("nan.toml", 'description = "x"\n[params]\nduration = nan\n')
    put("no-description.toml", "[params]\nduration = 1.0\n")
    put("bad-dist.toml", 'description = "x"\ndisturbances = 3\n')
    put("bad-kind.toml", 'description = "x"\n[[disturbances]]\nkind = "shove"\n')
    put("bad-push.toml", 'description = "x"\n[[disturbances]]\nkind = "push"\nt = 0.5\nduration = 0.1\n'
                         'force = [0.0, inf, 0.0]\n')
    put("bad-bound.toml", 'description = "x"\n[bounds]\nmax_rol = { max = 1.0 }\n')
    put("top-level.toml", 'description = "x"\n[parameters]\nduration = 1.0\n')
    (d / "dir.toml").mkdir()
    f["dir.toml"] = d / "dir.toml"
    put("bad.xml", "<mujoco><worldbody><bodyx/></worldbody></mujoco>\n")
    put("not-xml.xml", "this is not XML\n")
    put("include.xml", '<mujoco><include file="nothere.xml"/></mujoco>\n')
    put("norobot.xml", '<mujoco><worldbody><body name="a"><freejoint/><geom size="0.1"/></body></worldbody>'
                       "</mujoco>\n")
    rk4 = d / "rk4"
    rk4.mkdir()
    for x in MODELS.glob("*.xml"):
        (rk4 / x.name).write_text(x.read_text())
    scene = rk4 / "scene.xml"
    scene.write_text(re.sub(r'integrator="\w+"', 'integrator="RK4"', scene.read_text()))
    f["rk4.xml"] = scene
    put("import_fails.py", "import no_such_module_for_pr_sim\n")
    put("syntax.py", "def f(:\n")
    put("exits.py", "import sys\nsys.exit(4)\n")
    put("ctrl.py", '''
class NoMethods:
    pass

class RollWrongArgs:
    def reset(self, robot): pass
    def update(self, meas): return 0.0

class WholeWrongArgs:
    def reset(self): pass
    def update(self, meas, ref, out): pass

class InitFails:
    def __init__(self):
        raise OSError("no IMU\\nfound")
    def reset(self, robot): pass
    def update(self, meas, theta_ref): return 0.0
''')
    put("afile", "a regular file\n")
    return f


S = ("run", "stand-still", "--set", "duration=0.2", "--no-recording")
"""A run that would take a fraction of a second."""

# (case id, extra arguments, words in the message); "{name}" is replaced by the path of files[name].
CASES = [
    ("unknown-scenario", ("run", "strait"), ("unknown scenario 'strait'", "did you mean: straight")),
    ("unknown-key", S + ("--set", "durationn=1"), ("unknown parameter 'durationn'", "did you mean: duration")),
    ("set-without-value", S + ("--set", "duration"), ("--set expects KEY=VALUE",)),
    ("float-type", S + ("--set", "duration=abc"), ("parameter 'duration' must be a number", "'abc'")),
    ("int-type", S + ("--set", "seed=1.5"), ("parameter 'seed' must be an integer",)),
    ("bool-type", S + ("--set", "noise=maybe"), ("parameter 'noise' must be true or false",)),
    ("choice", S + ("--set", "terrain=moon"), ("parameter 'terrain'", "flat, bump")),
    ("nan", S + ("--set", "duration=nan"), ("'duration' must be a finite number",)),
    ("inf", S + ("--set", "duration=inf"), ("'duration' must be a finite number",)),
    ("inf-where-nan-allowed", S + ("--set", "k=inf"), ("'k' must be a finite number",)),
    ("overflow", S + ("--set", "duration=1e400"), ("'duration' must be a finite number",)),
    ("negative-duration", S + ("--set", "duration=-1"), ("'duration' = -1.0 is out of range [0.001, 3600]",)),
    ("zero-duration", S + ("--set", "duration=0"), ("'duration' = 0.0 is out of range",)),
    ("timestep", S + ("--set", "timestep=0.0003"), ("'timestep' = 0.0003 does not divide the 1 ms",)),
    ("timestep-too-big", S + ("--set", "timestep=0.002"), ("'timestep' = 0.002 is out of range",)),
    ("wheel-radius-zero", S + ("--set", "wheel_radius=0"), ("'wheel_radius' = 0.0 is out of range (0, 0.5]",)),
    ("torque-limit-negative", S + ("--set", "wheel_torque_limit=-1"), ("'wheel_torque_limit' = -1.0 is out of range",)),
    ("roll-limit-negative", S + ("--set", "roll_actuator_limit=-0.5"), ("'roll_actuator_limit'", "out of range")),
    ("negative-seed", S + ("--seed", "-1"), ("'seed' = -1 is out of range [0, 2^63 - 1]",)),
    ("seed-not-int", S + ("--seed", "x"), ("argument --seed: invalid int value",)),
    ("ramp-order", S + ("--set", "v_ramp_start=3", "--set", "v_ramp_end=1"), ("'v_ramp_end' = 1.0 must be >=",)),
    ("unknown-option", S + ("--bogus",), ("unrecognized arguments: --bogus",)),
    ("scenario-missing", ("run", "{nothere.toml}"), ("scenario file not found",)),
    ("scenario-path-no-toml", ("run", "{afile}"), ("must be a .toml file",)),
    ("scenario-dir", ("run", "{dir.toml}"), ("is not a file",)),
    ("scenario-unparsable", ("run", "{bad.toml}"), ("is not valid TOML", "line 2")),
    ("scenario-binary", ("run", "{binary.toml}"), ("cannot read scenario file",)),
    ("scenario-unknown-param", ("run", "{unknown-param.toml}"), ("scenario unknown-param: unknown parameter 'durationn'",)),
    ("scenario-nan", ("run", "{nan.toml}"), ("scenario nan: parameter 'duration' must be a finite number",)),
    ("scenario-no-description", ("run", "{no-description.toml}"), ("needs a one-line 'description'",)),
    ("scenario-top-level", ("run", "{top-level.toml}"), ("unknown top-level key 'parameters'",)),
    ("scenario-disturbances-type", ("run", "{bad-dist.toml}"), ("'disturbances' must be an array of tables",)),
    ("scenario-disturbance-kind", ("run", "{bad-kind.toml}"), ("unknown kind 'shove'",)),
    ("scenario-disturbance-value", ("run", "{bad-push.toml}"), ("field 'force' must be 3 finite numbers",)),
    ("scenario-bound", ("run", "{bad-bound.toml}"), ("bound on unknown metric 'max_rol'", "max_abs_roll")),
    ("model-missing", S + ("--set", "model={nothere.xml}"), ("model file not found",)),
    ("model-dir", S + ("--set", "model={dir.toml}"), ("is not a file",)),
    ("model-invalid", S + ("--set", "model={bad.xml}"), ("invalid model file", "unrecognized element")),
    ("model-not-xml", S + ("--set", "model={not-xml.xml}"), ("invalid model file", "XML parse error")),
    ("model-include", S + ("--set", "model={include.xml}"), ("invalid model file", "nothere.xml")),
    ("model-not-robot", S + ("--set", "model={norobot.xml}"), ("model has no joint named 'root'",)),
    ("model-rk4", S + ("--set", "model={rk4.xml}"), ("RK4 integrator",)),
    ("roll-controller-name", S + ("--set", "roll_controller=lateral-acel"),
     ("unknown roll_controller 'lateral-acel'", "did you mean: lateral-accel")),
    ("roll-controller-missing", S + ("--set", "roll_controller={nothere.py}:X"), ("roll controller file not found",)),
    ("roll-controller-import", S + ("--set", "roll_controller={import_fails.py}:X"),
     ("failed to import", "ModuleNotFoundError", "no_such_module_for_pr_sim")),
    ("roll-controller-syntax", S + ("--set", "roll_controller={syntax.py}:X"), ("failed to import", "SyntaxError")),
    ("roll-controller-no-class", S + ("--set", "roll_controller={ctrl.py}:Nope"), ("has no class 'Nope'",)),
    ("roll-controller-no-methods", S + ("--set", "roll_controller={ctrl.py}:NoMethods"), ("lacks reset(robot)",)),
    ("roll-controller-signature", S + ("--set", "roll_controller={ctrl.py}:RollWrongArgs"),
     ("update() must take meas, theta_ref",)),
    ("roll-controller-init", S + ("--set", "roll_controller={ctrl.py}:InitFails"),
     ("failed to construct", "OSError: no IMU found")),
    ("controller-name", S + ("--set", "controller=fig5"), ("unknown controller 'fig5'",)),
    ("controller-missing", S + ("--set", "controller={nothere.py}:X"), ("controller file not found",)),
    ("controller-import", S + ("--set", "controller={import_fails.py}:X"), ("failed to import", "ModuleNotFoundError")),
    ("controller-no-class", S + ("--set", "controller={ctrl.py}:Nope"), ("has no class 'Nope'",)),
    ("controller-no-methods", S + ("--set", "controller={ctrl.py}:NoMethods"), ("lacks reset(robot) / update",)),
    ("controller-signature", S + ("--set", "controller={ctrl.py}:WholeWrongArgs"), ("reset() must take robot",)),
    ("controller-sys-exit", S + ("--set", "controller={exits.py}:X"), ("exited (SystemExit 4)",)),
    ("check-unknown", ("check", "strait"), ("unknown scenario 'strait'",)),
    ("check-bad-seed", ("check", "stand-still", "--seed", "-3"), ("'seed' = -3 is out of range",)),
    ("unknown-command", ("frobnicate",), ("invalid choice: 'frobnicate'",)),
]


def _expand(args: tuple[str, ...], files: dict[str, Path], base: Path) -> list[str]:
    def sub(m: re.Match) -> str:
        name = m.group(1)
        return str(files.get(name, base / name))
    return [re.sub(r"\{([^}]+)\}", sub, a) for a in args]


@pytest.mark.parametrize("case,args,words", CASES, ids=[c[0] for c in CASES])
def test_bad_input_refused(case, args, words, files, tmp_path, capsys):
    out = tmp_path / "out"
    argv = _expand(args, files, files["afile"].parent)
    if argv[0] == "run":
        argv += ["--out", str(out)]
    rc, stdout, err = main(capsys, *argv)
    assert_refused(rc, err, *words)
    assert not out.exists(), "a refused run must not create its output folder"


# --------------------------------------------------------------------------
# Output folders that cannot be written
# --------------------------------------------------------------------------


@pytest.mark.parametrize("where,words", [
    ("{afile}/sub", ("cannot create output folder", "Not a directory")),
    ("{afile}", ("is a file, not a folder",)),
    ("/proc/pr-sim-test-out", ("cannot create output folder",)),
    ("/proc/self", ("output folder /proc/self is not writable",)),
], ids=["under-a-file", "a-file", "under-proc", "proc-self"])
def test_unwritable_output_folder(where, words, files, capsys):
    before = files["afile"].read_bytes()
    out = _expand((where,), files, files["afile"].parent)[0]
    rc, _, err = main(capsys, *S, "--out", out)
    assert_refused(rc, err, *words)
    assert files["afile"].read_bytes() == before
    assert not Path("/proc/pr-sim-test-out").exists()


def test_refused_run_leaves_existing_folder_untouched(files, tmp_path, capsys):
    """An existing output folder (here holding a user's own file) is not touched by a refused run."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    rc, _, err = main(capsys, *S, "--set", "duration=-1", "--out", out)
    assert_refused(rc, err, "out of range")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_message_with_newlines_is_one_line(files, tmp_path, capsys):
    """A user's exception text with a newline still gives one line."""
    rc, _, err = main(capsys, *S, "--set", f"roll_controller={files['ctrl.py']}:InitFails", "--out", tmp_path / "o")
    assert_refused(rc, err, "no IMU found")


# --------------------------------------------------------------------------
# `pr-sim replay` on folders that do not hold a run
# --------------------------------------------------------------------------


def test_rerun_bad_folders(files, tmp_path, capsys):
    rc, _, err = main(capsys, "replay", tmp_path / "nothere")
    assert_refused(rc, err, "run folder not found")
    rc, _, err = main(capsys, "replay", tmp_path)
    assert_refused(rc, err, "holds no metrics.json")
    (tmp_path / "metrics.json").write_text("{not json")
    rc, _, err = main(capsys, "replay", tmp_path)
    assert_refused(rc, err, "is not valid JSON")
    (tmp_path / "metrics.json").write_text('{"status": "ok"}')
    rc, _, err = main(capsys, "replay", tmp_path)
    assert_refused(rc, err, "lacks", "not written by `pr-sim run`")


# --------------------------------------------------------------------------
# The same through the real command line
# --------------------------------------------------------------------------

SUBPROCESS_CASES = ["unknown-scenario", "nan", "scenario-unparsable", "model-invalid", "roll-controller-import"]


def test_bad_input_refused_by_the_real_command(files, tmp_path):
    by_id = {c[0]: c for c in CASES}
    jobs = []
    for i, cid in enumerate(SUBPROCESS_CASES):
        _, args, words = by_id[cid]
        argv = _expand(args, files, files["afile"].parent)
        out = tmp_path / f"out{i}"
        if argv[0] == "run":
            argv += ["--out", str(out)]
        jobs.append((cid, argv, words, out))
    jobs.append(("out-under-file", list(S) + ["--out", str(files["afile"] / "sub")], ("Not a directory",),
                 tmp_path / "unused"))
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda j: cli(*j[1], cwd=tmp_path), jobs))
    for (cid, _, words, out), r in zip(jobs, results):
        assert r.stdout == "", (cid, r.stdout)
        assert_refused(r.returncode, r.stderr, *words)
        assert not out.exists(), cid
