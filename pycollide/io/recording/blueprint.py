"""The default blueprint (layout) a recording carries: the 2-D view beside the plots."""
from __future__ import annotations

from .box import scene_extent


def default_blueprint(scene):
    """A ``rerun.blueprint.Blueprint`` for ``scene``.

    Left, 3/5 of the width: the 2-D view of ``/world/**``, bounded to the
    scene's extent plus 3 %.  Right: the energy, contact-count, largest-overlap
    and wall-time plots (each over the whole run) and the legend.  Blueprint and
    selection panels collapsed; time panel collapsed, on ``step``.
    """
    import rerun as rr
    import rerun.blueprint as rrb

    (x0, y0), (x1, y1) = scene_extent(scene)
    m = 0.03 * max(x1 - x0, y1 - y0, 1e-12)
    # view space is world with y flipped (the static Transform3D on world, see the package doc)
    bounds = rrb.VisualBounds2D(x_range=[x0 - m, x1 + m], y_range=[-(y1 + m), -(y0 - m)])
    # the whole run on the x axis (the viewer's default is a window around the cursor)
    inf = rr.TimeRangeBoundary.infinite()

    def series(origin, name):
        return rrb.TimeSeriesView(origin=origin, name=name, axis_x=rrb.TimeAxis(
            view_range=rr.TimeRange(start=inf, end=inf)))

    plots = [
        series("/plots/energy", "energy"),
        series("/plots/contacts", "contacts"),
        series("/plots/max_overlap", "largest overlap"),
        series("/plots/wall_per_step", "wall s / step"),
        rrb.TextDocumentView(origin="/legend", name="legend"),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/", contents="/world/**", name="discs",
                              visual_bounds=bounds),
            rrb.Vertical(*plots, row_shares=[3, 2, 2, 2, 2]),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="step", state="collapsed"),
    )
