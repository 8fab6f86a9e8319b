"""Neighbour queries: which discs touch.

:func:`find_pairs` is the public window into the spatial hash that the
simulator uses (same cells, same buckets, same exact contact test), returning
plain numpy results in the style of freud's neighbour queries.
"""
from __future__ import annotations

import numpy as np

from . import _hash
from .threads import resolve_threads


def find_pairs(positions, radii, thickness: float = 0.0, box=None, threads=None) -> np.ndarray:
    """All pairs i < j of touching discs: d_ij < r_i + r_j + thickness.

    positions  float64 (N, 2); radii float64 (N,), > 0; thickness >= 0.
    box        None for open space, or (xmin, ymin, xmax, ymax) for a periodic
               box (minimum-image distances; each side must be at least twice
               the largest reach 2*r_max + thickness so the image is unique).
               Positions outside the box are wrapped into it first.
    threads    OpenMP threads (default: OMP_NUM_THREADS, else all cores).

    Returns int64 (P, 2), rows sorted lexicographically; identical for every
    thread count.  Exact at every magnitude: any radius ratio, coordinates up
    to +-1e300 (d is computed without over- or underflow); a reach or a
    spread of positions that overflows float64 is a ValueError /
    FloatingPointError.  Ctrl-C interrupts it (KeyboardInterrupt).

    >>> find_pairs([[0, 0], [0.9, 0], [5, 5]], [0.5, 0.5, 0.5]).tolist()
    [[0, 1]]
    >>> find_pairs([[0.1, 0], [9.9, 0]], [0.5, 0.5], box=(0, -5, 10, 5)).tolist()
    [[0, 1]]
    """
    x = np.ascontiguousarray(np.asarray(positions, dtype=np.float64))
    if x.size == 0:
        x = x.reshape(0, 2)
    r = np.ascontiguousarray(np.asarray(radii, dtype=np.float64)).reshape(-1)
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"positions must have shape (N, 2), got {x.shape}")
    if r.shape[0] != x.shape[0]:
        raise ValueError(f"radii has {r.shape[0]} entries, positions has {x.shape[0]} rows")
    if not np.all(np.isfinite(x)):
        raise ValueError("positions must be finite")
    if not (np.all(np.isfinite(r)) and np.all(r > 0)):
        raise ValueError("radii must be finite and > 0")
    thickness = float(thickness)
    if not (np.isfinite(thickness) and thickness >= 0):
        raise ValueError(f"thickness must be finite and >= 0, got {thickness}")
    if len(r) and not np.isfinite(2.0 * float(r.max()) + thickness):
        # the contact reach r_i + r_j + thickness must be a float64
        raise ValueError(f"radii too large: 2 r_max + thickness = 2 * {float(r.max()):g} + "
                         f"{thickness:g} overflows float64")
    if box is not None:
        xmin, ymin, xmax, ymax = (float(b) for b in box)
        if not (np.isfinite([xmin, ymin, xmax, ymax]).all() and xmin < xmax and ymin < ymax):
            raise ValueError(f"box must be finite (xmin, ymin, xmax, ymax) with min < max, got {box}")
        box = (xmin, ymin, xmax, ymax)
        if len(r):
            reach = 2.0 * float(r.max()) + thickness
            if min(xmax - xmin, ymax - ymin) < 2.0 * reach:
                raise ValueError(f"periodic box sides must be >= twice the largest reach ({2 * reach:g})")
        x = wrap_into_box(x, box)
    return _hash.find_pairs_kernel(x, r, thickness, box, resolve_threads(threads))


def wrap_into_box(x: np.ndarray, box) -> np.ndarray:
    """Positions (N, 2) wrapped into [xmin, xmax) x [ymin, ymax) (a copy when any move)."""
    lo = np.array(box[:2])
    size = np.array(box[2:]) - lo
    inside = (x >= lo) & (x < lo + size)
    if inside.all():
        return x
    w = lo + np.mod(x - lo, size)
    w = np.where(w >= lo + size, lo, w)  # mod can round up onto the upper edge
    return np.ascontiguousarray(w)
