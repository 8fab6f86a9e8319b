"""The optional overlays: hash cells, contacts, velocity arrows and tangential forces.

Each turns a :class:`~pycollide.frames.Frame`'s data into the arrays of one
Rerun archetype (``world/cells``: Boxes2D, ``world/contacts``: LineStrips2D,
``world/velocities`` and ``world/tangential``: Arrows2D); the components that never change (colours,
line widths, draw order) are logged once, by :func:`log_overlay_styles`.
"""
from __future__ import annotations

from typing import Iterable, Optional, Union

import numpy as np

from .colours import ARROW_COLOR, CELL_RGBA, CONTACT_COLOR, SPOKE_COLOR, TANGENT_COLOR, ui_points

OVERLAYS = ("cells", "contacts", "velocities", "tangential")


def parse_overlays(text: Union[str, Iterable[str], None]) -> frozenset:
    """``"cells,contacts"`` -> ``frozenset({"cells", "contacts"})``.

    Accepts ``None`` or ``""`` (no overlay), ``"all"``, a comma-separated list
    (spaces ignored) or an iterable of names.  An unknown name raises
    :class:`ValueError` naming it and the valid ones.
    """
    if text is None:
        return frozenset()
    items = text.split(",") if isinstance(text, str) else list(text)
    names = [str(s).strip() for s in items]
    names = [s for s in names if s]
    if names == ["all"]:
        return frozenset(OVERLAYS)
    bad = [s for s in names if s not in OVERLAYS]
    if bad:
        raise ValueError(f"unknown overlay {bad[0]!r}; expected a comma-separated list of "
                         f"{', '.join(OVERLAYS)} (or 'all')")
    return frozenset(names)


def arrow_tau(moving_radii: np.ndarray, v_ref: float) -> float:
    """Seconds: ``2 * median(radius) / v_ref``, so a disc at ``v_ref`` gets an arrow one
    (median) diameter long; 0 with no moving disc.  ``moving_radii`` float64 (n,), world units."""
    return (2.0 * float(np.median(moving_radii)) / v_ref) if moving_radii.size else 0.0


def velocity_arrows(v: np.ndarray, tau: float) -> np.ndarray:
    """float32 (n, 2): the arrows ``v * tau`` (world units) of float64 (n, 2) velocities."""
    return (v * tau).astype(np.float32)


def tangential_sigma(scene) -> float:
    """Metres per newton of the tangential-force arrows, fixed for a recording: an arrow
    one median radius long is the Coulomb limit MU K delta of a contact whose overlap
    delta is a tenth of the median radius (the disc-disc K), so a typical sliding contact
    draws about a radius.  0 without friction, contacts or moving discs."""
    f = getattr(scene, "friction", None)
    if f is None or scene.contact is None or scene.n == 0:
        return 0.0
    r = float(np.median(scene.radii))
    f_ref = float(f.mu) * float(scene.contact.stiffness) * 0.1 * r
    return r / f_ref if f_ref > 0 else 0.0


def tangential_arrows(forces: np.ndarray, sigma: float) -> np.ndarray:
    """float32 (P, 2): the arrows ``F_t * sigma`` (world units) of float64 (P, 2) forces."""
    return (np.asarray(forces, np.float64) * sigma).astype(np.float32)


def contact_segments(pos: np.ndarray, pairs: Optional[np.ndarray],
                     period: Optional[np.ndarray], box_lo: Optional[np.ndarray] = None) -> np.ndarray:
    """float32 (S, 2, 2): segment end points of the touching pairs.

    pos     float64 (N, 2) positions, world units
    pairs   int (P, 2) touching pairs ``i < j``, or None (no segment)
    period  float64 (2,) periodic box lengths, or None: ``d_ij`` is then the plain
            difference, else its minimum image
    box_lo  float64 (2,) the periodic box's lower-left corner (with ``period``)

    Row k < P is pair k's segment ``x_i -> x_i + d_ij``.  With ``box_lo``, a pair
    whose segment crosses the periodic seam is cut where it leaves the box: row k
    then runs from x_i to the box edge, and the rest of it, shifted by box lengths
    into the box (one piece, two across a corner, ending at x_j), is appended after
    the P rows.  So every segment lies in the box and joins the discs as drawn.
    Without ``box_lo`` (or without ``period``) S = P and a pair across the seam sticks out.
    """
    if pairs is None or len(pairs) == 0:
        return np.zeros((0, 2, 2), np.float32)
    pairs = np.asarray(pairs).reshape(-1, 2)
    a = pos.take(pairs[:, 0], axis=0)
    d = pos.take(pairs[:, 1], axis=0)
    d -= a
    if period is not None:
        d -= period * np.rint(d / period)
    seg = np.empty((len(pairs), 2, 2), np.float32)
    seg[:, 0] = a
    end = a + d
    seg[:, 1] = end
    if period is None or box_lo is None:
        return seg
    lo = np.asarray(box_lo, np.float64)
    hi = lo + period
    out_of_box = np.flatnonzero(((end < lo) | (end > hi)).any(axis=1))
    if len(out_of_box) == 0:
        return seg
    extra = []
    for k in out_of_box:
        ak, dk = a[k], d[k]
        ts = []
        for ax in (0, 1):
            if end[k, ax] > hi[ax]:
                ts.append((hi[ax] - ak[ax]) / dk[ax])
            elif end[k, ax] < lo[ax]:
                ts.append((lo[ax] - ak[ax]) / dk[ax])
        cuts = [0.0] + sorted(t for t in ts if 0.0 < t < 1.0) + [1.0]
        pieces = []
        for t0, t1 in zip(cuts[:-1], cuts[1:]):
            p0, p1 = ak + t0 * dk, ak + t1 * dk
            shift = -period * np.floor((0.5 * (p0 + p1) - lo) / period)
            pieces.append((p0 + shift, p1 + shift))
        seg[k] = pieces[0]
        extra.extend(pieces[1:])
    if extra:
        seg = np.concatenate([seg, np.asarray(extra, np.float64).astype(np.float32)])
    return seg


def angle_spokes(pos: np.ndarray, radii: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """float32 (n, 2, 2): each disc's radius line, from its centre x to
    x + r (cos theta, sin theta), turning with the disc (``world/angles``, friction only).

    pos float64 (n, 2), radii float64 (n,), angles float64 (n,) [rad, counter-clockwise].
    """
    seg = np.empty((len(pos), 2, 2), np.float32)
    seg[:, 0] = pos
    end = np.empty((len(pos), 2), np.float64)
    np.cos(angles, out=end[:, 0])
    np.sin(angles, out=end[:, 1])
    end *= radii[:, None]
    end += pos
    seg[:, 1] = end
    return seg


def cell_boxes(info):
    """``(centers, half_sizes, colours)`` of the occupied cells of a :class:`~pycollide.frames.CellInfo`.

    centers, half_sizes  float32 (C, 2), world units
    colours              uint32 (C,) packed RGBA: slate, red for an aliased cell
    ``info`` None gives C = 0.
    """
    if info is None:
        z = np.zeros((0, 2), np.float32)
        return z, z, np.zeros(0, np.uint32)
    cells = np.asarray(info.cells, np.int64).reshape(-1, 2)
    if hasattr(info, "sizes"):        # per-cell sides (cells of several radius classes)
        sizes = np.asarray(info.sizes(), np.float64).reshape(-1, 2)
        corners = np.asarray(info.corners(), np.float64).reshape(-1, 2)
    else:
        sizes = np.broadcast_to(np.asarray(info.size, np.float64), cells.shape)
        corners = np.asarray(info.origin, np.float64) + cells * sizes
    half = 0.5 * sizes
    centers = (corners + half).astype(np.float32)
    colors = CELL_RGBA[np.asarray(info.aliased, bool).astype(np.intp)]
    # Boxes2D draws as many boxes as it has half sizes: one per cell, not one splatted
    return centers, np.ascontiguousarray(half, np.float32), colors


def log_overlay_styles(rr, stream, overlays) -> None:
    """Log (static) the unchanging components of each overlay in ``overlays``."""
    if "cells" in overlays:
        stream.log("world/cells", rr.Boxes2D.from_fields(radii=ui_points(0.5), draw_order=40.0),
                   static=True)
    if "contacts" in overlays:
        stream.log("world/contacts", rr.LineStrips2D.from_fields(
            colors=[CONTACT_COLOR], radii=ui_points(1.0), draw_order=50.0), static=True)
    if "velocities" in overlays:
        stream.log("world/velocities", rr.Arrows2D.from_fields(colors=[ARROW_COLOR], draw_order=45.0),
                   static=True)
    if "tangential" in overlays:
        stream.log("world/tangential", rr.Arrows2D.from_fields(colors=[TANGENT_COLOR],
                                                               draw_order=55.0), static=True)


def log_spoke_style(rr, stream) -> None:
    """Log (static) the radius lines' colour, width and draw order (above the discs, 30)."""
    stream.log("world/angles", rr.LineStrips2D.from_fields(
        colors=[SPOKE_COLOR], radii=ui_points(1.0), draw_order=35.0), static=True)


def legend_lines(overlays, tau: float, sigma: float = 0.0) -> list:
    """The legend's sentences (markdown) for the overlays in ``overlays``; ``tau`` in
    seconds, ``sigma`` (the tangential arrows) in metres per newton."""
    lines = []
    if "cells" in overlays:
        lines.append("cells: slate outlines; aliased (shared hash bucket): red.")
    if "contacts" in overlays:
        lines.append("contacts: white segments between touching discs.")
    if "velocities" in overlays:
        lines.append(f"arrows (pink): v * {tau:.4g} s (a disc at v_ref gets one diameter).")
    if "tangential" in overlays:
        lines.append(f"arrows (amber) at the contact points: the tangential force on the "
                     f"first disc of each pair and on each disc touching a wall or a segment, "
                     f"F_t * {sigma:.4g} m/N.")
    return lines
