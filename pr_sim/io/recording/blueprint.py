"""The Rerun blueprint stored in a recording: the 3D view, the plots, and the 3D view's eye."""
from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
import rerun.blueprint as rrb

from pr_sim.io.panels import VARIANT_COLORS, PlotSpec
from pr_sim.io.recording.geometry import hidden_geom_paths
from pr_sim.io.recording.plots import default_layout
from pr_sim.io.recording.record import FOLLOW_ENTITY, TIMELINE, RunRecord, world_root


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


FOLLOW_DISTANCE = 5.0
"""Distance of the 3D view's eye from the robot, in robot radii (the robot fills about a third of the view)."""


def _eye(runs: Sequence[RunRecord]) -> rrb.EyeControls3D | None:
    """An orbit eye that follows run 0's robot, from behind-left and above.

    The 3D view's origin is :data:`FOLLOW_ENTITY`, which moves with the
    robot's axle centre (translation only, so the floor does not spin), so
    an eye fixed in that frame follows the robot.

    It starts about :data:`FOLLOW_DISTANCE` robot radii away, so the robot is
    drawn at a readable size wherever it drives; the user can orbit and zoom freely.
    """
    run = runs[0]
    root = _root_body(run.model)
    if root is None or run.body_pos.shape[0] == 0:
        return None
    size = max(0.3, _robot_size(run, root))
    target = np.array([0.0, 0.0, size])  # in the frame of FOLLOW_ENTITY: over the robot's axle centre
    position = target + np.array([-0.55, -0.65, 0.45]) * FOLLOW_DISTANCE * size
    return rrb.EyeControls3D(position=position.tolist(), look_target=target.tolist(), eye_up=[0.0, 0.0, 1.0])


def _legend_title(spec: PlotSpec, runs: Sequence[RunRecord]) -> str:
    """A compare's legend lives in the view's title (outside the data): which colour is which variant."""
    if len(runs) == 1:
        return spec.title
    key = ", ".join(f"{VARIANT_COLORS[k % len(VARIANT_COLORS)][0]} = {r.name}" for k, r in enumerate(runs))
    return f"{spec.title}  |  {key}"


def _series_view(spec: PlotSpec, runs: Sequence[RunRecord]) -> rrb.TimeSeriesView:
    """A time-series view spanning every run's lines of one plot."""
    legend = (rrb.PlotLegend(visible=False) if len(runs) > 1
              else rrb.PlotLegend(getattr(rrb.Corner2D, spec.legend)))
    extra = {"axis_y": rrb.ScalarAxis(range=spec.y_range, zoom_lock=False)} if spec.y_range else {}
    return rrb.TimeSeriesView(origin=f"/plots/{spec.key}", name=_legend_title(spec, runs), plot_legend=legend,
                              **extra)


def build_blueprint(runs: Sequence[RunRecord]) -> rrb.Blueprint:
    """3D view (top left) with the other series in tabs below it, beside the layout's main panels.

    The layout (run 0's, :mod:`pr_sim.io.panels`) names the scenario in the
    right column's title; with several runs each variant has its own colour,
    named in every plot's title instead of a legend over the data.
    """
    layout = default_layout(runs[0])
    names = ", ".join(r.name for r in runs)
    hidden = [path for run in runs for path in hidden_geom_paths(run.model, world_root(run.name))]
    contents = ["+ /**", "- /plots/**"] + [f"- {path}" for path in hidden]
    view3d = rrb.Spatial3DView(origin=FOLLOW_ENTITY, contents=contents, name=f"{layout.title}  |  3D, following {names}",
                               eye_controls=_eye(runs), line_grid=rrb.LineGrid3D(visible=False))
    tabs = rrb.Tabs(*(_series_view(s, runs) for s in layout.tabs), name="other series")
    left = rrb.Vertical(view3d, tabs, row_shares=[3, 2])
    right = rrb.Vertical(*(_series_view(s, runs) for s in layout.main), name=layout.title)
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[1, 1]),
                         rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="following"),
                         rrb.BlueprintPanel(state="hidden"), rrb.SelectionPanel(state="hidden"))
