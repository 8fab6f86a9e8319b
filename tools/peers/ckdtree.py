"""Plain numpy + scipy reference: cKDTree Verlet list, numpy force, velocity Verlet.

The neighbour list holds every pair closer than 2r + skin (``cKDTree.query_pairs``
with ``boxsize=L``, i.e. periodic) and is rebuilt when a disc has moved more
than skin/2 since the last build, the same criterion as pycollide and LAMMPS.
Forces: gather the listed pairs in contact, F = K delta n/d, scatter with
``np.bincount``.  numpy and scipy run these single-threaded (no BLAS call), so
``threads`` is ignored and the bench runs this once per N.  No JIT, no warm-up;
the timed part includes the first tree build and force evaluation.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.spatial import cKDTree   # at import: importing scipy.spatial is not part of a run

from . import CUTOFF, DT, K, MASS, SKIN, min_image, wrap

NAME = "cKDTree"
THREADS_KNOB = False


def version() -> str:
    import scipy

    return f"numpy {np.__version__}, scipy {scipy.__version__}"


def _pairs(x, L):
    p = cKDTree(x, boxsize=L).query_pairs(CUTOFF + SKIN, output_type="ndarray")
    return p[:, 0].copy(), p[:, 1].copy()


def _forces(x, i, j, L):
    """Forces and potential energy of the listed pairs that touch."""
    n = len(x)
    d = min_image(x[i] - x[j], L)
    r2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    touch = r2 < CUTOFF * CUTOFF
    d, it, jt = d[touch], i[touch], j[touch]
    r = np.sqrt(r2[touch])
    delta = CUTOFF - r
    s = K * delta / r
    fx, fy = s * d[:, 0], s * d[:, 1]
    f = np.empty((n, 2))
    f[:, 0] = np.bincount(it, fx, minlength=n) - np.bincount(jt, fx, minlength=n)
    f[:, 1] = np.bincount(it, fy, minlength=n) - np.bincount(jt, fy, minlength=n)
    return f, 0.5 * K * float(np.dot(delta, delta))


def run(x0, v0, L, steps, threads=1):
    x = wrap(np.array(x0, dtype=np.float64), L)
    v = np.array(v0, dtype=np.float64)
    h = DT
    t0 = time.perf_counter()
    i, j = _pairs(x, L)
    xref = x.copy()
    f, pe = _forces(x, i, j, L)
    for _ in range(int(steps)):
        v += (0.5 * h / MASS) * f
        x += h * v
        x = wrap(x, L)
        disp = min_image(x - xref, L)
        if np.max(disp[:, 0] ** 2 + disp[:, 1] ** 2) > (0.5 * SKIN) ** 2:
            i, j = _pairs(x, L)
            xref = x.copy()
        f, pe = _forces(x, i, j, L)
        v += (0.5 * h / MASS) * f
    seconds = time.perf_counter() - t0
    e = 0.5 * MASS * float(np.sum(v * v)) + pe
    return x, v, e, seconds
