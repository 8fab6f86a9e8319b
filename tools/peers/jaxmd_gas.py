"""JAX MD peer (``jax-md`` on the CPU backend of jaxlib, float64).

``energy.soft_sphere_neighbor_list(sigma=2r, epsilon=K, alpha=2)`` is
U = epsilon/alpha (1 - d/sigma)^alpha = K/2 (1 - d)^2 for 2r = 1, exactly our
penalty contact K delta^2 / 2; ``space.periodic(L)``; neighbour list from jax-md's own cell list with
``dr_threshold`` = skin 0.3 (pairs within 2r + skin, rebuilt when a disc moved
more than skin/2, as pycollide and LAMMPS).  Velocity Verlet is written out
here (kick, drift, list update, force = -grad U by autodiff, kick) so that the
list is checked after the drift and before the force, and the whole run is one
jitted ``lax.fori_loop``.

Threads: XLA's CPU backend has no thread-count setting of its own; the bench
sets ``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false
intra_op_parallelism_threads=1`` for one thread, and ``init`` pins the process
to ``threads`` cores (``os.sched_setaffinity``) before JAX starts.

Timed: the list allocation (``neighbor_fn.allocate``) and the jitted run until
``block_until_ready``; warm-up (tracing + XLA compilation, then one full run
of 2 steps) is outside.  A list that overflowed its capacity is an error.
"""
from __future__ import annotations

import os
import time

import numpy as np

from . import CUTOFF, DT, K, MASS, SKIN, wrap

NAME = "jax-md"


def init(threads: int) -> None:
    try:
        cpus = sorted(os.sched_getaffinity(0))
        if int(threads) < len(cpus):
            os.sched_setaffinity(0, set(cpus[: int(threads)]))
    except (AttributeError, OSError):
        pass
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_platforms", "cpu")


try:
    import jax_md  # noqa: F401  (imports jax; the backend starts on first use)
except ImportError as _err:
    raise ImportError(f"jax-md is not installed ({_err})") from None


def version() -> str:
    from importlib.metadata import version as v

    return f"jax-md {v('jax-md')}, jax {v('jax')}, jaxlib {v('jaxlib')}"


def run(x0, v0, L, steps, threads=1):
    init(threads)
    import jax
    import jax.numpy as jnp
    from jax import lax
    from jax_md import energy, quantity, space

    L = float(L)
    disp, shift = space.periodic(L)
    neighbor_fn, energy_fn = energy.soft_sphere_neighbor_list(
        disp, L, sigma=CUTOFF, epsilon=K, alpha=2.0, dr_threshold=SKIN)
    force_fn = quantity.force(energy_fn)
    h = DT
    a = 0.5 * DT / MASS

    @jax.jit
    def advance(x, v, nbrs, m):
        f = force_fn(x, neighbor=nbrs)

        def body(_, c):
            x, v, f, nbrs = c
            v = v + a * f
            x = shift(x, h * v)
            nbrs = nbrs.update(x)
            f = force_fn(x, neighbor=nbrs)
            v = v + a * f
            return x, v, f, nbrs

        x, v, f, nbrs = lax.fori_loop(0, m, body, (x, v, f, nbrs))
        e = energy_fn(x, neighbor=nbrs) + 0.5 * MASS * jnp.sum(v * v)
        return x, v, e, nbrs

    x = jnp.asarray(wrap(np.array(x0, dtype=np.float64), L))
    v = jnp.asarray(np.asarray(v0, dtype=np.float64))
    nbrs = neighbor_fn.allocate(x)                      # warm-up: compile and run 2 steps
    jax.block_until_ready(advance(x, v, nbrs, 2))
    t0 = time.perf_counter()
    nbrs = neighbor_fn.allocate(x)
    xf, vf, e, nbrs = jax.block_until_ready(advance(x, v, nbrs, int(steps)))
    seconds = time.perf_counter() - t0
    if bool(nbrs.did_buffer_overflow):
        raise RuntimeError("jax-md neighbour list overflowed its capacity")
    return np.asarray(xf), np.asarray(vf), float(e), seconds
