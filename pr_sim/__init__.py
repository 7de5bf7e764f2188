"""pr-sim: MuJoCo simulation of a personal robot with lateral-acceleration roll control.

The Python API (the README's section "Python API")::

    import pr_sim

    run = pr_sim.run("flat-turn", seed=1, v_ref=1.5)       # a packaged name, a .toml path or a Scenario
    run.status, run.metrics["steady_a_y_true"], run.trace["roll"]
    run.write("out/my-turn")                               # the files `pr-sim run` writes

    sim = pr_sim.load("bump")                              # step it yourself
    sim.step(500); sim.measurements.acc_y; sim.truth["roll"]

Controllers may be given as registered names, ``FILE.py:NAME`` strings, or
Python objects, classes and factories (``roll_controller=MyRoll()``); see
:mod:`pr_sim.controllers`. Bad input raises :class:`InputError` with the
command line's one-line message.

Submodules are imported lazily, so ``import pr_sim`` is cheap.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.2.0"

__all__ = ["InputError", "PrSimError", "Run", "Scenario", "Simulation", "Status", "__version__", "list_scenarios",
           "load", "run"]

if TYPE_CHECKING:
    from pr_sim.errors import InputError, PrSimError
    from pr_sim.experiment.assembly import Simulation
    from pr_sim.experiment.run import Run
    from pr_sim.experiment.scenario import Scenario
    from pr_sim.status import Status

_LAZY = {
    "InputError": "pr_sim.errors", "PrSimError": "pr_sim.errors", "Status": "pr_sim.status",
    "Run": "pr_sim.experiment.run", "Scenario": "pr_sim.experiment.scenario",
    "Simulation": "pr_sim.experiment.assembly",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name in ("controllers", "models", "scenarios", "sim", "design", "experiment", "io", "bench", "cli"):
        import importlib

        return importlib.import_module(f"pr_sim.{name}")
    raise AttributeError(f"module 'pr_sim' has no attribute '{name}'")


def run(scenario: Any, *, seed: int = 0, **params: Any) -> Run:
    """Run ``scenario`` (a packaged name, a TOML path or a :class:`Scenario`) to its end.

    ``params`` override the scenario's parameters (``pr-sim list --params``
    lists them); a controller slot (``controller``, ``roll_controller``, ``follower``) may be a Python object,
    class or factory.
    Raises :class:`InputError` on bad input, before anything runs.
    """
    from pr_sim.experiment.runner import execute

    return execute(_scenario(scenario), {**params, "seed": seed}, from_text=False)


def load(scenario: Any, *, seed: int = 0, **params: Any) -> Simulation:
    """Build ``scenario`` without running it: step it with ``step(n)``, read ``measurements`` and ``truth``."""
    from pr_sim.experiment.runner import prepare

    sc, _, sim = prepare(_scenario(scenario), {**params, "seed": seed}, from_text=False)
    sim.scenario = sc
    return sim


def list_scenarios() -> list[str]:
    """The names of the packaged scenarios."""
    from pr_sim.experiment.scenario import available

    return available()


def _scenario(scenario: Any) -> Any:
    from pathlib import Path

    from pr_sim.errors import InputError
    from pr_sim.experiment.scenario import Scenario

    if isinstance(scenario, Path):
        return str(scenario)
    if not isinstance(scenario, (str, Scenario)):
        raise InputError(f"scenario must be a name, a .toml path or a pr_sim.Scenario, got {type(scenario).__name__}")
    return scenario
