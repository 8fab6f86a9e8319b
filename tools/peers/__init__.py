"""Other implementations of the benchmark scene, one module per peer.

Every module here has

    run(x0, v0, L, steps, threads) -> (final_x, final_v, total_energy, seconds)

for the periodic gas of ``tools/bench.py``: discs of radius ``RADIUS`` and mass
``MASS`` in the periodic box [0, L)^2, penalty contact F = K delta n (docs/format.md
section 2 with C = H = 0), velocity Verlet with time step ``DT``.  ``x0``,
``v0`` are float64 (N, 2) and are not modified; ``final_x`` is wrapped into
[0, L); ``total_energy`` is the peer's own sum(m v^2 / 2) + sum(K delta^2 / 2)
of the final state; ``seconds`` is the wall time of the ``steps`` steps alone,
from the initial state, including the first neighbour-list build and force
evaluation.  Imports, allocation, copying the state in and out and JIT
compilation (on a throw-away copy of the state) are outside ``seconds``.

Optional module attributes: ``init(threads)`` starts the peer's runtime before
the memory baseline is read; ``version()``; ``THREADS_KNOB = False`` for a peer
that cannot use more than one thread on the CPU (the bench runs it once);
``NAME`` (display name).
"""
from __future__ import annotations

import numpy as np

RADIUS = 0.5
MASS = 1.0
K = 1.0e3
DT = 1.0e-3
SKIN = 0.3            # Verlet-list buffer where a peer has one (pycollide's default 0.3 x 2r)
CUTOFF = 2.0 * RADIUS  # contact distance


def wrap(x: np.ndarray, L: float) -> np.ndarray:
    """Positions into [0, L) (x == L after rounding goes to 0)."""
    x = np.mod(x, L)
    x[x >= L] = 0.0
    return x


def min_image(d: np.ndarray, L: float) -> np.ndarray:
    return d - L * np.rint(d / L)


def energy(x: np.ndarray, v: np.ndarray, L: float) -> float:
    """Total energy of a state, computed independently of every peer (cKDTree pairs)."""
    from scipy.spatial import cKDTree

    x = wrap(np.array(x, dtype=np.float64), L)
    v = np.asarray(v, dtype=np.float64)
    pairs = cKDTree(x, boxsize=L).query_pairs(CUTOFF, output_type="ndarray")
    d = min_image(x[pairs[:, 0]] - x[pairs[:, 1]], L)
    r = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    delta = CUTOFF - r[r < CUTOFF]
    return float(0.5 * MASS * np.sum(v * v) + 0.5 * K * np.sum(delta * delta))
