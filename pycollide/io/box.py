"""The scene's box as the recording's 2-D view and the GSD file show it: its extent,
its outline, the walls' sides (world units)."""
from __future__ import annotations

import numpy as np


def scene_extent(scene):
    """``((x0, y0), (x1, y1))``, world units: the corners of what the 2-D view shows.

    The periodic box; else the bounding box of the initial discs and of the
    segment walls' ends, each side replaced by the wall where that side has one.
    """
    if scene.n:
        r = scene.radii[:, None]
        plo = (scene.positions - r).min(axis=0)
        phi = (scene.positions + r).max(axis=0)
    else:
        plo, phi = np.zeros(2), np.ones(2)
    seg = getattr(scene, "segments", None)
    if seg is not None:
        ends = seg[:, :4].reshape(-1, 2)
        lo_s, hi_s = ends.min(axis=0), ends.max(axis=0)
        plo, phi = (np.minimum(plo, lo_s), np.maximum(phi, hi_s)) if scene.n else (lo_s, hi_s)
    if scene.periodic is not None:
        b = scene.periodic
        return (b.xmin, b.ymin), (b.xmax, b.ymax)
    lo, hi = clamp_to_walls([float(plo[0]), float(plo[1])], [float(phi[0]), float(phi[1])],
                            scene.walls)
    return (lo[0], lo[1]), (hi[0], hi[1])


def clamp_to_walls(lo, hi, walls):
    """``(lo, hi)`` (lists [x, y], world units) with each side replaced by the wall
    where ``walls`` (a :class:`pycollide.Walls` or None) has one on that side."""
    lo, hi = list(lo), list(hi)
    if walls is not None:
        for k, v in enumerate((walls.xmin, walls.ymin)):
            if np.isfinite(v):
                lo[k] = float(v)
        for k, v in enumerate((walls.xmax, walls.ymax)):
            if np.isfinite(v):
                hi[k] = float(v)
    return lo, hi


def box_outline(scene):
    """The box's line strips, world units, and whether the box is periodic; None in open space.

    A periodic box is one closed strip.  Walls are one 2-point strip per side
    that has one (an ``inf`` side has none); each spans the extent plus 5 %
    beyond an open side, so it reaches past the discs where nothing closes the box.
    """
    if scene.periodic is not None:
        b = scene.periodic
        return [[(b.xmin, b.ymin), (b.xmax, b.ymin), (b.xmax, b.ymax), (b.xmin, b.ymax),
                 (b.xmin, b.ymin)]], True
    if scene.walls is None:
        return None
    w = scene.walls
    (x0, y0), (x1, y1) = scene_extent(scene)
    m = 0.05 * max(x1 - x0, y1 - y0, 1e-12)
    xs = (w.xmin if np.isfinite(w.xmin) else x0 - m, w.xmax if np.isfinite(w.xmax) else x1 + m)
    ys = (w.ymin if np.isfinite(w.ymin) else y0 - m, w.ymax if np.isfinite(w.ymax) else y1 + m)
    strips = []
    if np.isfinite(w.xmin):
        strips.append([(w.xmin, ys[0]), (w.xmin, ys[1])])
    if np.isfinite(w.xmax):
        strips.append([(w.xmax, ys[0]), (w.xmax, ys[1])])
    if np.isfinite(w.ymin):
        strips.append([(xs[0], w.ymin), (xs[1], w.ymin)])
    if np.isfinite(w.ymax):
        strips.append([(xs[0], w.ymax), (xs[1], w.ymax)])
    return strips, False


def segment_strips(scene):
    """float32 (M, 2, 2): each segment wall as a 2-point line strip, world units;
    None without segments."""
    seg = getattr(scene, "segments", None)
    if seg is None:
        return None
    return seg[:, :4].reshape(-1, 2, 2).astype(np.float32)
