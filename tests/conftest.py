"""Shared fixtures: scenario runs are cached per session (each costs ~0.5 s)."""
from __future__ import annotations

import atexit
import functools
import os
import shutil
import tempfile

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# The design-gain cache (pr_sim.design.gain_cache) of this test session: tests leave the user's cache alone
# (the subprocesses they start inherit it). The tests of the cache itself give their own folders.
if "PR_SIM_CACHE_DIR" not in os.environ:
    os.environ["PR_SIM_CACHE_DIR"] = tempfile.mkdtemp(prefix="pr-sim-test-cache-")
    atexit.register(shutil.rmtree, os.environ["PR_SIM_CACHE_DIR"], True)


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
