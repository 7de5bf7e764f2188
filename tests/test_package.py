"""One installed namespace: the wheel holds only ``pr_sim``, and an installed copy finds its data anywhere."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import pr_sim

REPO = Path(pr_sim.__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The project's wheel, built from this checkout without network (setuptools from the test extras)."""
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(out), str(REPO)], capture_output=True, text=True, cwd=out)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = out.glob("pr_sim-*.whl")
    return whl


def test_wheel_top_level_is_only_pr_sim(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        (top,) = [n for n in names if n.endswith(".dist-info/top_level.txt")]
        assert z.read(top).decode().split() == ["pr_sim"]
    roots = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert roots == {"pr_sim"}
    assert "pr_sim/models/scene.xml" in names and "pr_sim/models/robot.xml" in names
    assert "pr_sim/controllers/fig4.py" in names
    assert {Path(n).name for n in names if n.startswith("pr_sim/scenarios/") and n.endswith(".toml")
            and n.count("/") == 2} == {p.name for p in (REPO / "scenarios").glob("*.toml")}
    assert "pr_sim/scenarios/suites/courses.toml" in names  # the course suite of issue 14
    # Every subpackage of the checkout is in the wheel (a package missing from pyproject's list
    # works in an editable install and fails in a real one).
    for init in sorted((REPO / "pr_sim").rglob("__init__.py")):
        assert init.relative_to(REPO).as_posix() in names, f"{init.parent.name} missing from the wheel"


def test_installed_copy_finds_every_model_and_scenario(wheel: Path, tmp_path: Path) -> None:
    """A non-editable install, run from another folder, loads every packaged scenario and scene."""
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-compile", "-q", "--target",
                        str(target), str(wheel)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = (
        "import json, pr_sim\n"
        "from pr_sim.experiment.runner import prepare\n"
        "from pr_sim.sim.model_check import check_model, packaged_scenes\n"
        "names = pr_sim.list_scenarios()\n"
        "for n in names: prepare(n, {'duration': '0.01'})\n"
        "scenes = [str(p) for p in packaged_scenes()]\n"
        "ok = [check_model(p, duration=0.05).ok for p in scenes]\n"
        "print(json.dumps({'file': pr_sim.__file__, 'names': names, 'scenes': scenes, 'ok': ok}))\n")
    env = {**os.environ, "PYTHONPATH": str(target)}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=elsewhere, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert Path(got["file"]).is_relative_to(target), got["file"]  # the installed copy, not this checkout
    assert sorted(got["names"]) == sorted(p.stem for p in (REPO / "scenarios").glob("*.toml"))
    assert got["scenes"] and all(Path(s).is_relative_to(target) for s in got["scenes"])
    assert all(got["ok"])
