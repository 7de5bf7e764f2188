"""The packaged scenarios, installed as ``pr_sim.scenarios``: one TOML file each.

Read through :mod:`importlib.resources`; the format is in :mod:`pr_sim.experiment.scenario`.
"""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path

DIRECTORY = Path(str(files(__name__)))
"""The folder holding the packaged ``*.toml`` files."""
