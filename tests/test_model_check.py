"""Menagerie-style model test: every packaged scene, and a user's MJCF, steps 1 s under control noise cleanly."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pr_sim.errors import InputError
from pr_sim.models import DEFAULT_SCENE
from pr_sim.sim.model_check import check_model, packaged_scenes


@pytest.mark.parametrize("scene", packaged_scenes(), ids=lambda p: p.name)
def test_packaged_scene_steps_under_control_noise(scene: Path) -> None:
    for seed in (0, 1):
        r = check_model(scene, duration=1.0, seed=seed)
        assert r.ok, r.problems
        assert r.steps == 1000


def _user_copy(tmp_path: Path, edit: tuple[str, str] | None = None) -> Path:
    for f in ("scene.xml", "robot.xml"):
        shutil.copy(DEFAULT_SCENE.parent / f, tmp_path / f)
    if edit:
        p = tmp_path / "robot.xml"
        text = p.read_text()
        assert edit[0] in text
        p.write_text(text.replace(edit[0], edit[1]))
    return tmp_path / "scene.xml"


def test_user_model_that_diverges_fails_the_check(tmp_path: Path) -> None:
    """A wheel motor 10^6 times too strong on a near-massless hub diverges: MuJoCo warns, the check fails."""
    scene = _user_copy(tmp_path, ('<motor gear="20" ctrlrange="-1.0 1.0"/>', '<motor gear="2e7" ctrlrange="-1.0 1.0"/>'))
    r = check_model(scene)
    assert not r.ok and "MuJoCo warning" in r.problems[0]


def test_user_model_without_a_required_name_is_refused(tmp_path: Path) -> None:
    scene = _user_copy(tmp_path, ('<motor name="roll"', '<motor name="roll_motor"'))
    with pytest.raises(InputError, match="model has no actuator named 'roll'"):
        check_model(scene)


def test_check_model_command(tmp_path: Path) -> None:
    good = _user_copy(tmp_path)
    r = subprocess.run([sys.executable, "-m", "pr_sim", "check-model", str(good)], capture_output=True, text=True)
    assert r.returncode == 0 and "ok (1000 steps)" in r.stdout, r.stderr
    r = subprocess.run([sys.executable, "-m", "pr_sim", "check-model", str(tmp_path / "nothere.xml"), str(good)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == "" and r.stderr.count("\n") == 1 and "model file not found" in r.stderr
