"""numba peer: hand-written cell list, rebuilt every step, and velocity Verlet.

Cells of side >= 2r (the contact distance) in an nc x nc periodic grid; each
step the discs are counting-sorted into cells (serial, O(N)), then every disc
gathers its force from the 9 surrounding cells in a ``prange`` loop (one
writer per disc: no atomics, and the sum order does not depend on the thread
count).  Kicks and drift are ``prange`` loops too.  The whole run is one
compiled call (no Python per step).  ``numba.set_num_threads(threads)``
(and NUMBA_NUM_THREADS, set by the bench) picks the threads.

Warm-up: the kernels are compiled (``cache=True``, NUMBA_CACHE_DIR) and run
for 2 steps on a copy of the state before the clock starts.
"""
from __future__ import annotations

import math
import time

import numpy as np

from . import CUTOFF, DT, K, MASS, wrap

NAME = "numba"

try:
    import numba
    from numba import njit, prange
except ImportError as _err:  # the bench reports the peer as not installed
    raise ImportError(f"numba is not installed ({_err})") from None


def version() -> str:
    return f"numba {numba.__version__}"


def init(threads: int) -> None:
    numba.set_num_threads(int(threads))


@njit(cache=True)
def _bin(x, L, nc, cell_of, start, order, fill):
    n = x.shape[0]
    inv = nc / L
    ncell = nc * nc
    for c in range(ncell + 1):
        start[c] = 0
    for i in range(n):
        cx = int(x[i, 0] * inv)
        cy = int(x[i, 1] * inv)
        if cx >= nc:
            cx = nc - 1
        if cy >= nc:
            cy = nc - 1
        c = cx + nc * cy
        cell_of[i] = c
        start[c + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
        fill[c] = start[c]
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1


@njit(parallel=True, cache=True)
def _force(x, L, nc, cell_of, start, order, f, pe):
    n = x.shape[0]
    half = 0.5 * L
    rc2 = CUTOFF * CUTOFF
    for i in prange(n):
        xi = x[i, 0]
        yi = x[i, 1]
        c = cell_of[i]
        cx = c % nc
        cy = c // nc
        fx = 0.0
        fy = 0.0
        e = 0.0
        for oy in range(-1, 2):
            ny = cy + oy
            if ny < 0:
                ny += nc
            elif ny >= nc:
                ny -= nc
            for ox in range(-1, 2):
                nx = cx + ox
                if nx < 0:
                    nx += nc
                elif nx >= nc:
                    nx -= nc
                cc = nx + nc * ny
                for k in range(start[cc], start[cc + 1]):
                    j = order[k]
                    if j == i:
                        continue
                    dx = xi - x[j, 0]
                    dy = yi - x[j, 1]
                    if dx > half:
                        dx -= L
                    elif dx < -half:
                        dx += L
                    if dy > half:
                        dy -= L
                    elif dy < -half:
                        dy += L
                    r2 = dx * dx + dy * dy
                    if r2 < rc2:
                        r = math.sqrt(r2)
                        delta = CUTOFF - r
                        s = K * delta / r
                        fx += s * dx
                        fy += s * dy
                        e += 0.25 * K * delta * delta   # half of K delta^2 / 2: each pair is seen twice
        f[i, 0] = fx
        f[i, 1] = fy
        pe[i] = e


@njit(parallel=True, cache=True)
def _kick(v, f, a):
    for i in prange(v.shape[0]):
        v[i, 0] += a * f[i, 0]
        v[i, 1] += a * f[i, 1]


@njit(parallel=True, cache=True)
def _drift(x, v, h, L):
    for i in prange(x.shape[0]):
        for d in range(2):
            y = x[i, d] + h * v[i, d]
            if y >= L:
                y -= L
            elif y < 0.0:
                y += L
            if y >= L or y < 0.0:      # a very fast disc: fall back to a full modulo
                y = y - L * math.floor(y / L)
                if y >= L:
                    y = 0.0
            x[i, d] = y


@njit(cache=True)
def _steps(x, v, f, pe, L, nc, steps, h, cell_of, start, order, fill):
    _bin(x, L, nc, cell_of, start, order, fill)
    _force(x, L, nc, cell_of, start, order, f, pe)
    a = 0.5 * h / MASS
    for _ in range(steps):
        _kick(v, f, a)
        _drift(x, v, h, L)
        _bin(x, L, nc, cell_of, start, order, fill)
        _force(x, L, nc, cell_of, start, order, f, pe)
        _kick(v, f, a)


def _arrays(x0, v0, L):
    n = len(x0)
    nc = int(L // CUTOFF)
    if nc < 3:
        raise ValueError(f"box side {L} is too small for the 3x3 cell stencil")
    x = wrap(np.array(x0, dtype=np.float64), L)
    v = np.array(v0, dtype=np.float64)
    work = (np.zeros((n, 2)), np.zeros(n), np.zeros(n, np.int64), np.zeros(nc * nc + 1, np.int64),
            np.zeros(n, np.int64), np.zeros(nc * nc, np.int64))
    return x, v, nc, work


def run(x0, v0, L, steps, threads=1):
    init(threads)
    L = float(L)
    # warm-up: compile and run 2 steps on a copy
    x, v, nc, (f, pe, cell_of, start, order, fill) = _arrays(x0, v0, L)
    _steps(x, v, f, pe, L, nc, 2, DT, cell_of, start, order, fill)
    x, v, nc, (f, pe, cell_of, start, order, fill) = _arrays(x0, v0, L)
    t0 = time.perf_counter()
    _steps(x, v, f, pe, L, nc, int(steps), DT, cell_of, start, order, fill)
    seconds = time.perf_counter() - t0
    e = 0.5 * MASS * float(np.sum(v * v)) + float(np.sum(pe))
    return x, v, e, seconds
