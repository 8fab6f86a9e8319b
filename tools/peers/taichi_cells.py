"""Taichi peer (CPU backend, float64): cell list rebuilt every step + velocity Verlet.

Same algorithm as ``numba_cells``: cells of side >= 2r, counting sort into cells
(count with atomics, serial prefix sum, scatter with atomics), then one
gather-per-disc force kernel over the 9 surrounding cells (one writer per
disc).  Taichi parallelises each kernel's outermost loop over
``ti.init(cpu_max_num_threads=threads)`` threads.  The scatter order within a
cell depends on thread timing, so with threads > 1 the force sums are not
bitwise reproducible (energy agreement is unaffected at 1e-6).

Each step is six kernel launches from a Python loop.  Warm-up: the kernels
are compiled and run for 2 steps on the state (then the state is re-loaded)
before the clock starts.  ``ti.init`` can run once per process, so ``threads``
of the first call wins.
"""
from __future__ import annotations

import time

import numpy as np

from . import CUTOFF, DT, K, MASS, wrap

NAME = "taichi"

try:
    import taichi as ti
except ImportError as _err:
    raise ImportError(f"taichi is not installed ({_err})") from None

_INIT = None


def version() -> str:
    return "taichi " + ".".join(map(str, ti.__version__))


def init(threads: int) -> None:
    global _INIT
    if _INIT is None:
        ti.init(arch=ti.cpu, default_fp=ti.f64, default_ip=ti.i32,
                cpu_max_num_threads=int(threads), log_level=ti.WARN)
        _INIT = int(threads)


def _build(n, nc, L):
    x = ti.Vector.field(2, ti.f64, n)
    v = ti.Vector.field(2, ti.f64, n)
    f = ti.Vector.field(2, ti.f64, n)
    pe = ti.field(ti.f64, n)
    cell_of = ti.field(ti.i32, n)
    order = ti.field(ti.i32, n)
    count = ti.field(ti.i32, nc * nc)
    start = ti.field(ti.i32, nc * nc + 1)
    fill = ti.field(ti.i32, nc * nc)
    inv = nc / L
    half = 0.5 * L
    rc2 = CUTOFF * CUTOFF
    a = 0.5 * DT / MASS

    @ti.kernel
    def kick():
        for i in v:
            v[i] += a * f[i]

    @ti.kernel
    def drift():
        for i in x:
            y = x[i] + DT * v[i]
            y -= L * ti.floor(y / L)
            for d in ti.static(range(2)):
                if y[d] >= L:
                    y[d] = 0.0
            x[i] = y

    @ti.kernel
    def count_cells():
        for c in count:
            count[c] = 0
            fill[c] = 0
        for i in x:
            cx = ti.min(ti.cast(x[i][0] * inv, ti.i32), nc - 1)
            cy = ti.min(ti.cast(x[i][1] * inv, ti.i32), nc - 1)
            c = cx + nc * cy
            cell_of[i] = c
            ti.atomic_add(count[c], 1)

    @ti.kernel
    def prefix():
        start[0] = 0
        ti.loop_config(serialize=True)
        for c in range(nc * nc):
            start[c + 1] = start[c] + count[c]

    @ti.kernel
    def scatter():
        for i in x:
            c = cell_of[i]
            k = ti.atomic_add(fill[c], 1)
            order[start[c] + k] = i

    @ti.kernel
    def force():
        for i in x:
            xi = x[i]
            c = cell_of[i]
            cx = c % nc
            cy = c // nc
            fi = ti.Vector([0.0, 0.0])
            e = 0.0
            for oy in ti.static(range(-1, 2)):
                for ox in ti.static(range(-1, 2)):
                    nx = (cx + ox + nc) % nc
                    ny = (cy + oy + nc) % nc
                    cc = nx + nc * ny
                    for k in range(start[cc], start[cc + 1]):
                        j = order[k]
                        if j != i:
                            d = xi - x[j]
                            for q in ti.static(range(2)):
                                if d[q] > half:
                                    d[q] -= L
                                elif d[q] < -half:
                                    d[q] += L
                            r2 = d.dot(d)
                            if r2 < rc2:
                                r = ti.sqrt(r2)
                                delta = CUTOFF - r
                                fi += (K * delta / r) * d
                                e += 0.25 * K * delta * delta
            f[i] = fi
            pe[i] = e

    def forces():
        count_cells()
        prefix()
        scatter()
        force()

    def steps(m):
        forces()
        for _ in range(m):
            kick()
            drift()
            forces()
            kick()
        ti.sync()

    return x, v, pe, steps


def run(x0, v0, L, steps, threads=1):
    init(threads)
    n = len(x0)
    L = float(L)
    nc = int(L // CUTOFF)
    if nc < 3:
        raise ValueError(f"box side {L} is too small for the 3x3 cell stencil")
    x, v, pe, advance = _build(n, nc, L)
    xw = wrap(np.array(x0, dtype=np.float64), L)
    vv = np.ascontiguousarray(v0, dtype=np.float64)
    x.from_numpy(xw)
    v.from_numpy(vv)
    advance(2)                      # compile + warm up
    x.from_numpy(xw)
    v.from_numpy(vv)
    ti.sync()
    t0 = time.perf_counter()
    advance(int(steps))
    seconds = time.perf_counter() - t0
    xf, vf = x.to_numpy(), v.to_numpy()
    e = 0.5 * MASS * float(np.sum(vf * vf)) + float(np.sum(pe.to_numpy()))
    return xf, vf, e, seconds
