"""Cost of a 1:100 radius ratio against a monodisperse scene with the same N.

    python tools/bench_polydisperse.py [--n 100000] [--steps 50] [--threads 1]

Both scenes: random placement at area fraction 0.3 in a periodic box,
velocity-verlet, K = 1e3; the polydisperse one has 0.5 % discs of radius 5 and
the rest 0.05, the monodisperse one the radius giving the same area fraction.
Prints seconds per step (list builds included), particle-steps per second,
search work per disc (bucket entries examined) and the ratio -- once with the
list rebuilt on every step (the search machinery compared like for like) and
once with the default skin (the light small discs knocked about by the big
ones move fast, so they rebuild more often: that part is physics, not hashing).
"""
import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
sys.path.append(os.path.join(os.path.dirname(__file__), ".."))  # run from a source tree built in place

import pycollide as pc  # noqa: E402
from pycollide.core import _hash  # noqa: E402
from test_extreme import bidisperse  # noqa: E402


def measure(x, r, L, steps, threads, skin):
    n = len(x)
    rng = np.random.default_rng(7)
    m = np.pi * r ** 2
    scene = pc.Scene(positions=x, velocities=rng.normal(size=(n, 2)) * 0.1, masses=m, radii=r,
                     dt=1e-4, steps=steps, integrator="velocity-verlet", contact=pc.Contact(1e3),
                     periodic=pc.Box(0, 0, L, L))
    sim = pc.Simulation(scene, threads=threads, skin=skin)
    sim.step(2)
    t0 = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - t0
    work = _hash.search_work(np.ascontiguousarray(x), r, 0.0, (0, 0, L, L), threads).mean()
    return wall / steps, sim.neighbour_builds, work


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    x, r, mono, L = bidisperse(n=a.n)
    rows = []
    for skin, label in ((0.0, "list rebuilt every step (skin 0)"), (None, "default skin")):
        print(label)
        rows = []
        for name, rr in (("monodisperse", mono), ("1:100", r)):
            per_step, builds, work = measure(x, rr, L, a.steps, a.threads, skin)
            rows.append((name, per_step, builds, work))
            print(f"  {name:>13}: {per_step * 1e3:8.2f} ms/step  {a.n / per_step:10.3g} particle-steps/s"
                  f"  list builds {builds:4d}  search work/disc {work:7.1f}")
        print(f"  ratio 1:100 / mono: time {rows[1][1] / rows[0][1]:.2f}x, "
              f"search work {rows[1][3] / rows[0][3]:.2f}x")


if __name__ == "__main__":
    main()
