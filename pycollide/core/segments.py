"""The segment walls' grid: which segments a disc centred in a cell can touch.

Segments are static, so their grid is built once, when the engine is made,
here with numpy (a few array passes over the segments; no per-disc work).
A disc looks its cell up (``segment_cell`` in ``_system.pxd``) and tests the
segments listed there, in file order: its cost does not depend on how many
segments the scene has elsewhere.

The grid is uniform: square cells of side ``2 * pad`` (pad = the largest
disc radius + H, the farthest a touching disc's centre can be from a
segment), over the bounding box of the segments grown by pad.  A segment is
listed in every cell whose discs it may touch: for each row of cells that
its padded extent crosses, the part of the segment within pad of the row,
grown by pad sideways.  A long diagonal segment so covers about
length / side x 3 cells, not its whole bounding box.  The margins are a
little more than pad (relative 1e-9 plus a few ulps of the coordinates),
and a cell index is ``floor((x - ox) * (1 / side))`` both here and in the
kernel: a monotone function of x, so the rounding of either side stays
within the margin and no touching segment is missed (the kernel then
applies the exact contact test).

Memory is bounded: while the cells would exceed ``MAX_CELLS`` or the
listed (segment, cell) entries ``max(MAX_ENTRIES, ENTRIES_PER_SEGMENT * M)``,
the side is doubled (a very long segment, or segments spread over a huge
area, make coarser cells: slower per disc, never more memory).
"""
from __future__ import annotations

from typing import NamedTuple

import math

import numpy as np

MAX_CELLS = 1 << 22             # 32 MiB of int64 cell starts
MAX_ENTRIES = 1 << 22           # 16 MiB of int32 segment indices ...
ENTRIES_PER_SEGMENT = 64        # ... or this many per segment, if more
_EPS = np.finfo(np.float64).eps


class SegmentGrid(NamedTuple):
    """A built grid: ``ox, oy`` the corner of cell (0, 0), ``side`` the cell
    side, ``ncx, ncy`` the cells per row and column, ``start`` int64
    (ncx * ncy + 1,) and ``idx`` int32 (E,): cell c = cy * ncx + cx lists the
    segments ``idx[start[c]:start[c + 1]]``, ascending."""

    ox: float
    oy: float
    side: float
    ncx: int
    ncy: int
    start: np.ndarray
    idx: np.ndarray


def _cell(coord, origin: float, inv_side: float):
    # the kernel's formula (segment_cell): floor((x - ox) * (1 / side))
    return np.floor((coord - origin) * inv_side)


def segment_grid(segments: np.ndarray, pad: float) -> SegmentGrid:
    """The grid of ``segments`` (float64 (M, 5): x1 y1 x2 y2 K, M >= 1) for
    discs whose centres touch a segment only within ``pad`` (> 0) of it."""
    seg = np.ascontiguousarray(segments, dtype=np.float64)
    m = seg.shape[0]
    if not (pad > 0.0 and np.isfinite(pad)):
        raise ValueError(f"segment grid: pad must be finite and > 0, got {pad!r}")
    x1, y1, x2, y2 = seg[:, 0], seg[:, 1], seg[:, 2], seg[:, 3]
    scale = float(np.abs(seg[:, :4]).max())
    margin = pad * (1.0 + 1e-9) + 16.0 * _EPS * scale
    xlo, xhi = np.minimum(x1, x2), np.maximum(x1, x2)
    ylo, yhi = np.minimum(y1, y2), np.maximum(y1, y2)
    ox = float(xlo.min()) - 2.0 * margin
    oy = float(ylo.min()) - 2.0 * margin
    width = float(xhi.max()) + 2.0 * margin - ox
    height = float(yhi.max()) + 2.0 * margin - oy
    if not all(math.isfinite(v) for v in (margin, ox, oy, width, height)):
        # as the hash's "too far apart": the run cannot represent the grid
        raise FloatingPointError(
            f"the segment walls and the contact reach {pad!r} span more than float64 holds")
    max_entries = max(MAX_ENTRIES, ENTRIES_PER_SEGMENT * m)
    side = 2.0 * pad
    while True:
        with np.errstate(over="ignore", divide="ignore"):
            inv = 1.0 / side
            cx, cy = width * inv, height * inv
        if not (cx < MAX_CELLS and cy < MAX_CELLS):
            # (too many cells in a row -- or inf, a reach tiny against the span -- so
            # too many in all: coarser, without an int of inf)
            side *= 2.0
            continue
        ncx = int(np.floor(cx)) + 1
        ncy = int(np.floor(cy)) + 1
        if ncx * ncy <= MAX_CELLS:
            rows = _rows(x1, y1, x2, y2, ylo, yhi, oy, inv, side, margin, ncy)
            if rows is not None and rows[0].size <= max_entries:
                built = _entries(rows, x1, x2, xlo, xhi, y1, y2, ox, oy, inv, side, margin,
                                 ncx, max_entries)
                if built is not None:
                    cell, which = built
                    break
        side *= 2.0
    order = np.argsort(cell, kind="stable")        # within a cell: ascending segment
    counts = np.bincount(cell, minlength=ncx * ncy)
    start = np.zeros(ncx * ncy + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    return SegmentGrid(ox, oy, side, ncx, ncy, start, which[order].astype(np.int32))


def _rows(x1, y1, x2, y2, ylo, yhi, oy, inv, side, margin, ncy):
    """(segment, cell row) of every row a segment's padded extent crosses, in
    segment order; None past the entry cap (the caller coarsens)."""
    r0 = np.clip(_cell(ylo - margin, oy, inv), 0, ncy - 1).astype(np.int64)
    r1 = np.clip(_cell(yhi + margin, oy, inv), 0, ncy - 1).astype(np.int64)
    nrows = r1 - r0 + 1
    total = int(nrows.sum())
    if total > max(MAX_ENTRIES, ENTRIES_PER_SEGMENT * len(x1)):
        return None
    which = np.repeat(np.arange(len(x1), dtype=np.int64), nrows)
    first = np.repeat(np.cumsum(nrows) - nrows, nrows)
    cy = r0[which] + (np.arange(total, dtype=np.int64) - first)
    return which, cy


def _entries(rows, x1, x2, xlo, xhi, y1, y2, ox, oy, inv, side, margin, ncx, max_entries):
    """(cell, segment) of every listed pair, in segment order; None past the cap."""
    which, cy = rows
    ex = (x2 - x1)[which]
    ey = (y2 - y1)[which]
    band_lo = oy + cy * side - margin
    band_hi = oy + (cy + 1) * side + margin
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (band_lo - y1[which]) / ey
        tb = (band_hi - y1[which]) / ey
    flat = ey == 0.0
    tlo = np.where(flat, 0.0, np.clip(np.minimum(ta, tb), 0.0, 1.0))
    thi = np.where(flat, 1.0, np.clip(np.maximum(ta, tb), 0.0, 1.0))
    xa = x1[which] + tlo * ex
    xb = x1[which] + thi * ex
    # the exact ends where the clip reached them (x1 + 1 * ex need not be x2)
    xa = np.where(tlo >= 1.0, x2[which], xa)
    xb = np.where(thi >= 1.0, x2[which], xb)
    qlo = np.maximum(np.minimum(xa, xb) - 4.0 * _EPS * np.abs(xa), xlo[which])
    qhi = np.minimum(np.maximum(xa, xb) + 4.0 * _EPS * np.abs(xb), xhi[which])
    c0 = np.clip(_cell(qlo - margin, ox, inv), 0, ncx - 1).astype(np.int64)
    c1 = np.clip(_cell(qhi + margin, ox, inv), 0, ncx - 1).astype(np.int64)
    ncell = c1 - c0 + 1
    total = int(ncell.sum())
    if total > max_entries:
        return None
    seg = np.repeat(which, ncell)
    first = np.repeat(np.cumsum(ncell) - ncell, ncell)
    cx = np.repeat(c0, ncell) + (np.arange(total, dtype=np.int64) - first)
    cell = np.repeat(cy, ncell) * ncx + cx
    return cell, seg


def segment_contacts(positions: np.ndarray, radii: np.ndarray, thickness: float,
                     segments: np.ndarray, grid: "SegmentGrid | None" = None):
    """Every disc-segment contact of a state, with numpy (``check`` and the tests).

    positions float64 (N, 2), radii float64 (N,), segments float64 (M, 5).
    Returns (disc int64 (P,), segment int64 (P,), delta float64 (P,), normal
    float64 (P, 2)), sorted by disc then segment: the contacts with delta =
    r + H - distance > 0, computed as ``_system.segment_overlap`` computes
    them (the same operations; the normal of a centre on a segment is its
    left normal).  Candidates come from the grid, so the cost is that of the
    contacts, not N x M."""
    x = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 2)
    r = np.ascontiguousarray(radii, dtype=np.float64).reshape(-1)
    seg = np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 5)
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 2)))
    if len(x) == 0 or len(seg) == 0:
        return empty
    if grid is None:
        grid = segment_grid(seg, float(r.max()) + float(thickness))
    inv = 1.0 / grid.side
    fx = (x[:, 0] - grid.ox) * inv
    fy = (x[:, 1] - grid.oy) * inv
    inside = (fx >= 0) & (fx < grid.ncx) & (fy >= 0) & (fy < grid.ncy)
    disc = np.flatnonzero(inside)
    cell = (np.floor(fy[disc]).astype(np.int64) * grid.ncx
            + np.floor(fx[disc]).astype(np.int64))
    lo, hi = grid.start[cell], grid.start[cell + 1]
    cnt = hi - lo
    i = np.repeat(disc, cnt)
    first = np.repeat(np.cumsum(cnt) - cnt, cnt)
    k = grid.idx[np.repeat(lo, cnt) + (np.arange(int(cnt.sum())) - first)].astype(np.int64)
    q = seg[k]
    ex, ey = q[:, 2] - q[:, 0], q[:, 3] - q[:, 1]
    px, py = x[i, 0] - q[:, 0], x[i, 1] - q[:, 1]
    l2 = ex * ex + ey * ey
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(l2 > 0.0, (px * ex + py * ey) / l2, 0.0)
    dx = np.where(t <= 0.0, px, np.where(t >= 1.0, x[i, 0] - q[:, 2], x[i, 0] - (q[:, 0] + t * ex)))
    dy = np.where(t <= 0.0, py, np.where(t >= 1.0, x[i, 1] - q[:, 3], x[i, 1] - (q[:, 1] + t * ey)))
    d = np.sqrt(dx * dx + dy * dy)
    delta = (r[i] + thickness) - d
    keep = delta > 0.0
    i, k, delta, d, dx, dy, ex, ey, l2 = (a[keep] for a in (i, k, delta, d, dx, dy, ex, ey, l2))
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_d = 1.0 / d
        inv_l = 1.0 / np.sqrt(l2)
        nx = np.where(d > 0, dx * inv_d, np.where(l2 > 0, -ey * inv_l, 0.0))
        ny = np.where(d > 0, dy * inv_d, np.where(l2 > 0, ex * inv_l, 1.0))
    order = np.lexsort((k, i))
    return i[order], k[order], delta[order], np.stack([nx, ny], axis=1)[order]
