"""Cost of a radius ratio (default 1:100) against a monodisperse scene with the same N.

    python tools/bench_polydisperse.py [--n 100000] [--steps 50] [--threads 1]
        [--ratio 100] [--big-fraction 0.005] [--rounds 1]

Both scenes: random placement at area fraction 0.3 in a periodic box,
velocity-verlet, K = 1e3; the polydisperse one has 0.5 % discs (--big-fraction)
of radius 5 (0.05 x --ratio) and the rest 0.05, the monodisperse one the
radius giving the same area fraction.  Issue 19's scene, 1 % of the discs
1000x larger: --ratio 1000 --big-fraction 0.01.  --rounds k measures the two
scenes k times, interleaved, and reports the median of each.  --separate
redraws the small discs placed inside a large one (else, at a large ratio,
they are shot out at once and the list is rebuilt every step: physics, not
hashing).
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


def separate(x, r, L, tries=50):
    """x with every small disc that overlaps a large one redrawn uniformly
    (until none does, or tries rounds)."""
    x = x.copy()
    small = r < r.max()
    rng = np.random.default_rng(11)
    for _ in range(tries):
        p = pc.find_pairs(x, r, box=(0, 0, L, L))
        mixed = small[p[:, 0]] != small[p[:, 1]]
        bad = np.unique(np.where(small[p[mixed, 0]], p[mixed, 0], p[mixed, 1]))
        if len(bad) == 0:
            break
        x[bad] = rng.uniform(0, L, (len(bad), 2))
    return x


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--ratio", type=float, default=100.0, help="large / small radius")
    ap.add_argument("--big-fraction", type=float, default=0.005, help="share of large discs")
    ap.add_argument("--rounds", type=int, default=1, help="interleaved repeats (median reported)")
    ap.add_argument("--separate", action="store_true",
                    help="no small disc starts overlapping a large one")
    a = ap.parse_args()
    x, r, mono, L = bidisperse(n=a.n, ratio=a.ratio, big_fraction=a.big_fraction)
    xp = separate(x, r, L) if a.separate else x
    tag = f"1:{a.ratio:g} ({100 * a.big_fraction:g} %)"
    print(f"N = {a.n}, threads {a.threads}, {a.steps} steps, {a.rounds} interleaved round(s)")
    for skin, label in ((0.0, "list rebuilt every step (skin 0)"), (None, "default skin")):
        print(label)
        rows = []
        runs = {"monodisperse": [], tag: []}
        for _ in range(a.rounds):
            for name, rr in (("monodisperse", mono), (tag, r)):
                runs[name].append(measure(x if rr is mono else xp, rr, L, a.steps, a.threads,
                                          skin))
        for name in runs:
            per_step = float(np.median([m[0] for m in runs[name]]))
            builds, work = runs[name][0][1], runs[name][0][2]
            rows.append((name, per_step, builds, work))
            print(f"  {name:>18}: {per_step * 1e3:8.2f} ms/step  {a.n / per_step:10.3g} particle-steps/s"
                  f"  list builds {builds:4d}  search work/disc {work:7.1f}")
        print(f"  ratio {tag} / mono: time {rows[1][1] / rows[0][1]:.2f}x, "
              f"search work {rows[1][3] / rows[0][3]:.2f}x")


if __name__ == "__main__":
    main()
