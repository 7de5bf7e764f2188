"""Turn finished runs into Rerun recordings (see pr_sim.io.recording)."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pr_sim.experiment.run import Run
    from pr_sim.io.panels import Layout
    from pr_sim.io.recording.stream import Save


def run_record(run: Run, name: str | None = None):
    """The :class:`pr_sim.io.recording.RunRecord` of a finished run."""
    from pr_sim.io.recording import RunRecord

    r = run.result
    return RunRecord(name=name or run.params["roll_controller"], model=run.sim.model, t=r.t,
                     body_pos=r.body_pos, body_quat=r.body_quat, pose_stride=r.pose_stride, trace=run.trace,
                     layout=layout_of(run), extras=r.extras)


def layout_of(run: Run) -> Layout:
    """The recording layout of a run's scenario (:func:`pr_sim.io.panels.layout_for`)."""
    from pr_sim.io.panels import layout_for

    return layout_for(run.scenario.name, run.params, run.scenario.bounds, run.scenario.recording)


def record_runs(runs: Sequence[Run], path: Path | None, *, names: Sequence[str] | None = None,
                spawn: bool = False, connect: str | None = None, save: Save | None = None) -> None:
    """Write one recording holding every run (variants side by side).

    ``path`` is written in place unless ``save`` says otherwise (see
    :func:`pr_sim.io.recording.write_recording`; for an atomic file pass
    ``save=pr_sim.io.atomic.atomic_write``, or write to a staged temporary).
    """
    from pr_sim.io.recording import write_recording

    recs = [run_record(r, names[i] if names else None) for i, r in enumerate(runs)]
    write_recording(path, recs, spawn=spawn, connect=connect, save=save)
