"""The default blueprint (layout) a recording carries: the 2-D view beside the plots."""
from __future__ import annotations

import numpy as np

from ..box import scene_extent


def y_range(lo: float, hi: float):
    """``[lo - m, hi + m]`` with m = 10 % of the span (at least 5 % of the larger |value|,
    or 0.1 when both are 0), so no line runs along the plot's edge; None if not finite."""
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return None
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi)))
    m = 0.1 * span if span > 0 else 0.1
    return [float(lo - m), float(hi + m)]


def default_blueprint(scene, ranges=None):
    """A ``rerun.blueprint.Blueprint`` for ``scene``.

    ``ranges``: {plot origin: (lo, hi)} of the values logged (the Recorder sends
    the blueprint again at close with the whole run's ranges); each plot's y axis
    is then :func:`y_range` of it: the extremes (the total energy) sit inside the
    frame, not on its edge.  Without it the viewer fits the data.

    Left, 3/5 of the width: the 2-D view of ``/world/**``, bounded to the
    scene's extent plus 3 %.  Right: the energy, contact-count, largest-overlap
    and wall-time plots (each over the whole run) in a 2 x 2 grid, the legend
    below them.  Blueprint and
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

    ranges = ranges or {}

    def series(origin, name):
        kw = {}
        r = ranges.get(origin)
        yr = None if r is None else y_range(*r)
        if yr is not None:
            kw["axis_y"] = rrb.ScalarAxis(range=yr, zoom_lock=False)
        return rrb.TimeSeriesView(origin=origin, name=name, axis_x=rrb.TimeAxis(
            view_range=rr.TimeRange(start=inf, end=inf)), **kw)

    # the four plots in a 2 x 2 grid above the legend: each is then tall enough
    # for the viewer to label several ticks of its y axis (it labels only grid
    # lines at powers of ten that are some 25 px apart)
    plots = [
        rrb.Grid(series("/plots/energy", "energy"),
                 series("/plots/contacts", "contacts"),
                 series("/plots/max_overlap", "largest overlap"),
                 series("/plots/wall_per_step", "wall s / step"), grid_columns=2),
        rrb.TextDocumentView(origin="/legend", name="legend"),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/", contents="/world/**", name="discs",
                              visual_bounds=bounds),
            rrb.Vertical(*plots, row_shares=[5, 1]),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="step", state="collapsed"),
    )
