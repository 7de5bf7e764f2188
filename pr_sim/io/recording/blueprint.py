"""The Rerun blueprint stored in a recording: the 3D view, the plots, and the 3D view's eye."""
from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
import rerun.blueprint as rrb

from pr_sim.io.recording.geometry import hidden_geom_paths
from pr_sim.io.recording.plots import OTHER_PLOTS, PAPER_PLOTS, PlotSpec
from pr_sim.io.recording.record import TIMELINE, RunRecord, base_points, world_root


def _root_body(model: mujoco.MjModel) -> int | None:
    """The heaviest child of the world body (the robot's base), or None."""
    roots = [b for b in range(1, model.nbody) if int(model.body_parentid[b]) == 0]
    return max(roots, key=lambda b: float(model.body_subtreemass[b])) if roots else None


def _robot_size(run: RunRecord, root: int) -> float:
    """Radius [m] of a sphere around the root body that holds every moving geom at the first pose."""
    pos0 = np.asarray(run.body_pos[0], dtype=np.float64)
    moving = np.asarray(run.model.geom_bodyid) > 0
    if not moving.any():
        return 0.5
    reach = np.linalg.norm(pos0[run.model.geom_bodyid[moving]] - pos0[root], axis=1) + run.model.geom_rbound[moving]
    return float(np.max(reach))


def _eye(runs: Sequence[RunRecord]) -> rrb.EyeControls3D | None:
    """A fixed orbit eye over the floor paths of all runs, from behind-left and above.

    Its distance grows with the paths' extent (at least six robot radii), so
    the whole manoeuvre is in view; the user can orbit and zoom freely.
    """
    run = runs[0]
    root = _root_body(run.model)
    if root is None or run.body_pos.shape[0] == 0:
        return None
    size = max(0.3, _robot_size(run, root))
    pts = [p for r in runs if (p := base_points(r)) is not None]
    allp = np.concatenate(pts) if pts else np.asarray(run.body_pos[:, root], dtype=np.float64)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = max(6.0 * size, float(np.max(hi[:2] - lo[:2])))
    target = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, size])
    position = target + np.array([-0.45, -0.7, 0.5]) * span
    return rrb.EyeControls3D(position=position.tolist(), look_target=target.tolist(), eye_up=[0.0, 0.0, 1.0])


def _series_view(spec: PlotSpec) -> rrb.TimeSeriesView:
    """A time-series view spanning every run's lines of one plot."""
    return rrb.TimeSeriesView(origin=f"/plots/{spec.key}", name=spec.title,
                              plot_legend=rrb.PlotLegend(getattr(rrb.Corner2D, spec.legend)))


def build_blueprint(runs: Sequence[RunRecord]) -> rrb.Blueprint:
    """3D view (top left) with the other series in tabs below it, beside the paper's (a), (b), (c)."""
    names = ", ".join(r.name for r in runs)
    hidden = [path for run in runs for path in hidden_geom_paths(run.model, world_root(run.name))]
    contents = ["+ /**", "- /plots/**"] + [f"- {path}" for path in hidden]
    view3d = rrb.Spatial3DView(origin="/", contents=contents, name=f"3D ({names})",
                               eye_controls=_eye(runs), line_grid=rrb.LineGrid3D(visible=False))
    tabs = rrb.Tabs(*(_series_view(s) for s in OTHER_PLOTS), name="other series")
    left = rrb.Vertical(view3d, tabs, row_shares=[3, 2])
    right = rrb.Vertical(*(_series_view(s) for s in PAPER_PLOTS), name="paper Fig. 8 (a) (b) (c)")
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[1, 1]),
                         rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="following"),
                         rrb.BlueprintPanel(state="hidden"), rrb.SelectionPanel(state="hidden"))
