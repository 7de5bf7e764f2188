"""Shared fixtures: scenario runs are cached per session (each costs ~0.5 s)."""
from __future__ import annotations

import functools
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@functools.lru_cache(maxsize=None)
def _run(scenario: str, items: tuple[tuple[str, object], ...]):
    from pr_sim.experiment.runner import execute

    return execute(scenario, dict(items), from_text=False)


@pytest.fixture(scope="session")
def run_scenario():
    """run_scenario(name, **overrides) -> pr_sim.experiment.runner.Run (cached)."""

    def go(scenario: str, **overrides: object):
        return _run(scenario, tuple(sorted(overrides.items())))

    return go
