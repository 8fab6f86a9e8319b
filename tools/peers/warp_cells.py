"""NVIDIA Warp peer (``warp-lang``, device "cpu", float64): cell list rebuilt every step.

Same algorithm as ``numba_cells``: cells of side >= 2r, counting sort (count
with ``wp.atomic_add``, exclusive ``wp.utils.array_scan``, scatter with
``wp.atomic_add``), one gather-per-disc force kernel over the 9 surrounding
cells, velocity Verlet kicks and drift as kernels; seven launches per step from
a Python loop.  Warp's CPU backend runs a launch's threads one after another
(it has no CPU thread-count knob), so ``threads`` is ignored and the bench runs
it once per N.  Warm-up: the module is compiled (kernel cache under
~/.cache/warp) and run for 2 steps before the clock starts.
"""
from __future__ import annotations

import time

import numpy as np

from . import CUTOFF, DT, K, MASS, wrap

NAME = "warp"
THREADS_KNOB = False

try:
    import warp as wp
except ImportError as _err:
    raise ImportError(f"warp-lang is not installed ({_err})") from None

wp.config.quiet = True


def version() -> str:
    return f"warp {wp.__version__}"


def init(threads: int) -> None:
    wp.init()


@wp.kernel
def _kick(v: wp.array(dtype=wp.vec2d), f: wp.array(dtype=wp.vec2d), a: wp.float64):
    i = wp.tid()
    v[i] = v[i] + a * f[i]


@wp.kernel
def _drift(x: wp.array(dtype=wp.vec2d), v: wp.array(dtype=wp.vec2d), h: wp.float64, L: wp.float64):
    i = wp.tid()
    y = x[i] + h * v[i]
    y0 = y[0] - L * wp.floor(y[0] / L)
    y1 = y[1] - L * wp.floor(y[1] / L)
    if y0 >= L:
        y0 = wp.float64(0.0)
    if y1 >= L:
        y1 = wp.float64(0.0)
    x[i] = wp.vec2d(y0, y1)


@wp.kernel
def _zero(count: wp.array(dtype=wp.int32), fill: wp.array(dtype=wp.int32)):
    c = wp.tid()
    count[c] = 0
    fill[c] = 0


@wp.kernel
def _count(x: wp.array(dtype=wp.vec2d), inv: wp.float64, nc: int,
           cell_of: wp.array(dtype=wp.int32), count: wp.array(dtype=wp.int32)):
    i = wp.tid()
    cx = wp.min(int(x[i][0] * inv), nc - 1)
    cy = wp.min(int(x[i][1] * inv), nc - 1)
    c = cx + nc * cy
    cell_of[i] = c
    wp.atomic_add(count, c, 1)


@wp.kernel
def _scatter(cell_of: wp.array(dtype=wp.int32), start: wp.array(dtype=wp.int32),
             fill: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32)):
    i = wp.tid()
    c = cell_of[i]
    k = wp.atomic_add(fill, c, 1)
    order[start[c] + k] = i


@wp.kernel
def _force(x: wp.array(dtype=wp.vec2d), L: wp.float64, nc: int, cell_of: wp.array(dtype=wp.int32),
           start: wp.array(dtype=wp.int32), count: wp.array(dtype=wp.int32),
           order: wp.array(dtype=wp.int32), kk: wp.float64, rc: wp.float64,
           f: wp.array(dtype=wp.vec2d), pe: wp.array(dtype=wp.float64)):
    i = wp.tid()
    xi = x[i]
    c = cell_of[i]
    cx = c % nc
    cy = c // nc
    half = wp.float64(0.5) * L
    fi = wp.vec2d(wp.float64(0.0), wp.float64(0.0))
    e = wp.float64(0.0)
    for oy in range(-1, 2):
        for ox in range(-1, 2):
            nx = (cx + ox + nc) % nc
            ny = (cy + oy + nc) % nc
            cc = nx + nc * ny
            s0 = start[cc]
            for k in range(s0, s0 + count[cc]):
                j = order[k]
                if j != i:
                    d = xi - x[j]
                    dx = d[0]
                    dy = d[1]
                    if dx > half:
                        dx = dx - L
                    elif dx < -half:
                        dx = dx + L
                    if dy > half:
                        dy = dy - L
                    elif dy < -half:
                        dy = dy + L
                    r2 = dx * dx + dy * dy
                    if r2 < rc * rc:
                        r = wp.sqrt(r2)
                        delta = rc - r
                        s = kk * delta / r
                        fi = fi + wp.vec2d(s * dx, s * dy)
                        e = e + wp.float64(0.25) * kk * delta * delta
    f[i] = fi
    pe[i] = e


def run(x0, v0, L, steps, threads=1):
    init(threads)
    dev = "cpu"
    n = len(x0)
    L = float(L)
    nc = int(L // CUTOFF)
    if nc < 3:
        raise ValueError(f"box side {L} is too small for the 3x3 cell stencil")
    ncell = nc * nc
    xw = wrap(np.array(x0, dtype=np.float64), L)
    vv = np.ascontiguousarray(v0, dtype=np.float64)
    x = wp.array(xw, dtype=wp.vec2d, device=dev)
    v = wp.array(vv, dtype=wp.vec2d, device=dev)
    f = wp.zeros(n, dtype=wp.vec2d, device=dev)
    pe = wp.zeros(n, dtype=wp.float64, device=dev)
    cell_of = wp.zeros(n, dtype=wp.int32, device=dev)
    order = wp.zeros(n, dtype=wp.int32, device=dev)
    count = wp.zeros(ncell, dtype=wp.int32, device=dev)
    start = wp.zeros(ncell, dtype=wp.int32, device=dev)
    fill = wp.zeros(ncell, dtype=wp.int32, device=dev)
    Lw, inv, h, a = wp.float64(L), wp.float64(nc / L), wp.float64(DT), wp.float64(0.5 * DT / MASS)
    kk, rc = wp.float64(K), wp.float64(CUTOFF)

    def forces():
        wp.launch(_zero, dim=ncell, inputs=[count, fill], device=dev)
        wp.launch(_count, dim=n, inputs=[x, inv, nc, cell_of, count], device=dev)
        wp.utils.array_scan(count, start, inclusive=False)
        wp.launch(_scatter, dim=n, inputs=[cell_of, start, fill, order], device=dev)
        wp.launch(_force, dim=n, inputs=[x, Lw, nc, cell_of, start, count, order, kk, rc, f, pe],
                  device=dev)

    def advance(m):
        forces()
        for _ in range(m):
            wp.launch(_kick, dim=n, inputs=[v, f, a], device=dev)
            wp.launch(_drift, dim=n, inputs=[x, v, h, Lw], device=dev)
            forces()
            wp.launch(_kick, dim=n, inputs=[v, f, a], device=dev)
        wp.synchronize_device(dev)

    advance(2)                     # compile + warm up
    x.assign(wp.array(xw, dtype=wp.vec2d, device=dev))
    v.assign(wp.array(vv, dtype=wp.vec2d, device=dev))
    wp.synchronize_device(dev)
    t0 = time.perf_counter()
    advance(int(steps))
    seconds = time.perf_counter() - t0
    xf, vf = x.numpy().copy(), v.numpy().copy()
    e = 0.5 * MASS * float(np.sum(vf * vf)) + float(np.sum(pe.numpy()))
    return xf, vf, e, seconds
