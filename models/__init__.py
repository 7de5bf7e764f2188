"""The packaged MJCF models, installed as ``pr_sim.models`` (read through :mod:`importlib.resources`).

``robot.xml`` is the robot (Menagerie conventions); ``scene.xml`` puts it on a flat floor.
Terrain for a scenario is added in code with MjSpec (:mod:`pr_sim.sim.terrain`).
"""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def path(name: str) -> Path:
    """The file ``name`` of this package as a filesystem path (MuJoCo reads includes from disk)."""
    return Path(str(files(__name__).joinpath(name)))


def scenes() -> list[str]:
    """Names of the packaged scene files (every ``*.xml`` that is not the bare robot)."""
    return sorted(p.name for p in files(__name__).iterdir() if p.name.endswith(".xml") and p.name != "robot.xml")


DEFAULT_SCENE = path("scene.xml")
"""The robot on a flat floor."""
