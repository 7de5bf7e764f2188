"""A Menagerie-style model test: a scene compiles, has what the simulator needs, and steps cleanly.

After MuJoCo Menagerie's ``test/model_test.py``: the model is compiled,
reset to its first keyframe (if any) and stepped for ``duration`` seconds
under random control noise (uniform over each actuator's control range,
redrawn every control period); any MuJoCo warning (MuJoCo resets a
diverging simulation silently) or a non-finite state fails it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from pr_sim.sim.model import Handles, check_simulable, compile_spec, load_spec


@dataclass(frozen=True)
class ModelReport:
    """What :func:`check_model` found."""

    path: str
    steps: int
    """Physics steps taken."""
    problems: tuple[str, ...]
    """Empty when the model passed."""

    @property
    def ok(self) -> bool:
        return not self.problems


def load_checked(path: str | Path) -> mujoco.MjModel:
    """Compile ``path``; :class:`~pr_sim.errors.InputError` if it is missing, does not parse or compile,
    lacks a name the simulator needs, or uses RK4."""
    m = compile_spec(load_spec(path))
    Handles.resolve(m)  # the names pr-sim relies on
    check_simulable(m)
    return m


def check_model(path: str | Path, duration: float = 1.0, seed: int = 0, control_dt: float = 1e-3,
                model: mujoco.MjModel | None = None) -> ModelReport:
    """Compile ``path`` (unless ``model`` is given) and step it for ``duration`` seconds under random controls.

    Bad input raises as in :func:`load_checked`. A model that compiles but
    warns or goes non-finite while stepping is a failed check: its problems
    are listed in the report.
    """
    m = load_checked(path) if model is None else model
    d = mujoco.MjData(m)
    if m.nkey:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(seed)
    lo, hi = m.actuator_ctrlrange[:, 0].copy(), m.actuator_ctrlrange[:, 1].copy()
    unlimited = ~m.actuator_ctrllimited.astype(bool)
    lo[unlimited], hi[unlimited] = -1.0, 1.0
    n_sub = max(1, round(control_dt / m.opt.timestep))
    n_steps = max(1, round(duration / m.opt.timestep))
    problems: list[str] = []
    for k in range(n_steps):
        if k % n_sub == 0:
            d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(m, d)
        warned = [mujoco.mjtWarning(i).name for i in range(len(d.warning)) if d.warning[i].number]
        if warned:
            problems.append(f"MuJoCo warning {', '.join(warned)} at t = {d.time:.3f} s")
            break
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            problems.append(f"non-finite state at t = {d.time:.3f} s")
            break
    return ModelReport(str(path), k + 1, tuple(problems))


def packaged_scenes() -> list[Path]:
    """Every scene file shipped in :mod:`pr_sim.models`."""
    from pr_sim import models

    return [models.path(name) for name in models.scenes()]



