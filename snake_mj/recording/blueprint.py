"""The default layout stored in every recording (``docs/recording.md``, "The default blueprint").

Left: the whole path seen from above and a view at body scale that follows the CM, over the run's status,
parameters and log. Right: the paper's Figs. 3-6, the offset φ0, the joint torques and Σβ, each over
the whole run (not a trailing window). One plot per signal entity that no figure names is added at the
end, so that a signal declared with an entity in ``snake_mj.signals`` shows up without a change here.
"""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from snake_mj.params import check_positive
from snake_mj.recording.contract import (
    CM, CM_TRAIL, CROSS_TRACK, FOLLOW, HEADING, HEADING_ERROR, JOINT_ERROR, JOINT_Q, JOINT_Q_REF, PHI0,
    RUN_LOG, RUN_PARAMETERS, RUN_STATUS, SUM_BETA, TIMELINE, TORQUE, WORLD, derived_entities,
    signal_entities,
)
from snake_mj.recording.geometry import check_polyline, scene_box

__all__ = ["FIGURES", "default_blueprint"]

#: the plots: title -> entities (the paper's figures first). θ̄ is written θ̅ (``contract.VIEWER_LABELS``)
FIGURES = {
    "Fig. 3 joints q, q_ref [rad]": (JOINT_Q, JOINT_Q_REF),
    "Fig. 3 q̃ = q_ref − q [rad]": (JOINT_ERROR,),
    "Fig. 4 heading θ̅, θ_d [rad]": (HEADING,),
    "Fig. 5 heading error [rad]": (HEADING_ERROR,),
    "Fig. 6 CM p_x, p_y [m]": (CM,),
    "Fig. 6 cross-track error e [m]": (CROSS_TRACK,),
    "Offset φ0 [rad]": (PHI0,),
    "Joint torques τ [N m]": (TORQUE,),
    "Σβ (eq. 22b) [-]": (SUM_BETA,),
}
#: where each plot's legend sits: away from the start-up transient (the left edge) and from where the
#: curves settle in the paper's runs (an error settles at 0, a heading at θ_d); the rest right top
_CORNER = rrb.components.Corner2D
LEGENDS = {
    "Fig. 3 q̃ = q_ref − q [rad]": _CORNER.RightBottom,
    "Fig. 4 heading θ̅, θ_d [rad]": _CORNER.RightBottom,
    "Offset φ0 [rad]": _CORNER.RightBottom,
}
#: the longest plot title that the 3-column grid shows whole in a 1600 px wide window (measured in the
#: web viewer: "Fig. 6 cross-track error e [m]", 30 characters, whole; the earlier 39-character Fig. 3
#: error title cut after 29)
MAX_TITLE = 30


#: the whole-path camera's height over the scene box's larger side: the view is about 0.7 times as wide
#: as it is tall in the default layout, and shows about 0.7 times its height across at vertical field of
#: view 55 degrees, so the box fits across it with a margin (1.2 clipped the 200 s circle's sides)
WHOLE_VIEW_HEIGHT = 1.6


def _eye(centre, height: float) -> rrb.archetypes.EyeControls3D:
    """A camera ``height`` above ``centre`` looking straight down, +y up on screen."""
    return rrb.archetypes.EyeControls3D(
        kind=rrb.components.Eye3DKind.Orbital,
        position=(float(centre[0]), float(centre[1]), float(height)),
        look_target=(float(centre[0]), float(centre[1]), 0.0),
        eye_up=(0.0, 1.0, 0.0),
    )


def default_blueprint(path_polylines=None, snake_length: float = 1.12) -> rrb.Blueprint:
    """The layout of the module docstring.

    Args:
        path_polylines: one (M, 2) or (M, 3) polyline, or a list of them (None entries allowed): the
            whole-path view is fitted to their bounding box. Give the recordings of one benchmark or
            sweep the same list, so that they share one layout.
        snake_length: 2 l N of the longest snake [m]; the follow view spans about three of it.
    """
    if path_polylines is None or (hasattr(path_polylines, "ndim") and path_polylines.ndim == 2):
        path_polylines = [path_polylines]
    polys = [check_polyline(p) for p in path_polylines]
    snake_length = check_positive("snake_length", snake_length)
    lo, hi = scene_box(polys)
    extent = float(max(hi - lo))
    whole = rrb.Spatial3DView(
        origin=WORLD, name="World: the whole path (top view)",
        eye_controls=_eye(0.5 * (lo + hi), max(1.5, WHOLE_VIEW_HEIGHT * extent + 1.0)), line_grid=False,
        overrides={CM_TRAIL: rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                                   end=rrb.TimeRangeBoundary.cursor_relative())},
    )
    # The follow view's origin is the frame that moves with the CM: the snake stays in the middle and
    # the world (path, grid, trail) moves under it.
    follow = rrb.Spatial3DView(
        origin=FOLLOW, contents=[f"+ /{WORLD}/**"], name="Follow the CM: θ̅ green, θ_d blue",
        eye_controls=_eye((0.0, 0.0), 1.9 * snake_length + 0.3), line_grid=False,
        overrides={CM_TRAIL: rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                                   end=rrb.TimeRangeBoundary.cursor_relative())},
    )
    # markers at the samples where a line is not aggregated: a run that stopped after one sample still
    # shows its point (a long run's plots are aggregated and draw no markers)
    points = rrb.PlotInteraction(points_display="Always")
    whole_run = rrb.TimeAxis(view_range=rr.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                     end=rrb.TimeRangeBoundary.infinite()))

    def plot(name: str, entities) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin="/", contents=[f"+ /{e}" for e in entities], name=name,
                                  axis_x=whole_run, interaction=points,
                                  plot_legend=rrb.PlotLegend(LEGENDS.get(name, _CORNER.RightTop)))

    placed = {e for entities in FIGURES.values() for e in entities}
    extra = [e for e in list(signal_entities()) + list(derived_entities()) if e not in placed]
    plots = [plot(name, entities) for name, entities in FIGURES.items()]
    plots += [plot(e.rsplit("/", 1)[-1], (e,)) for e in extra]
    text = rrb.Horizontal(
        rrb.Tabs(rrb.TextDocumentView(origin=RUN_STATUS, name="Run status"),
                 rrb.TextDocumentView(origin=RUN_PARAMETERS, name="Parameters"), active_tab=0),
        rrb.TextLogView(origin=RUN_LOG, name="Run log (markers on the timeline)",
                        columns=rrb.archetypes.TextLogColumns(text_log_columns=[
                            rrb.encodings.TextLogColumn("EntityPath", visible=False),
                            rrb.encodings.TextLogColumn("LogLevel"), rrb.encodings.TextLogColumn("Body")])),
        column_shares=[1.0, 1.0],
    )
    left = rrb.Vertical(rrb.Horizontal(whole, follow), text, row_shares=[1.6, 1.0])
    figures = rrb.Grid(*plots, grid_columns=3, name="Paper figures")
    return rrb.Blueprint(
        rrb.Horizontal(left, figures, column_shares=[1.0, 1.35]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline=TIMELINE),
    )
