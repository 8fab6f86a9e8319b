"""Cost of implicit-euler (Newton on the incremental potential) against
implicit-linear (one linearised step) on the three scenes of issue 19.

    PYTHONPATH=. python tools/bench_implicit.py [--steps 200] [--rounds 3] [--threads 1]
                                                [--gas-n 2000]

For each scene the two methods run interleaved, `rounds` times each, from the
scene's start for `steps` steps; printed: seconds per step (median of the
rounds), Newton and CG iterations per step, and the energy's largest rise
over its start and from one step to the next (relative to the start; the
energy is sampled every step).  The scenes are the tests' (tests/test_implicit.py:
column_scene, deep_gas_scene, drop_scene).
"""
import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

import pycollide as pc  # noqa: E402
from test_implicit import column_scene, deep_gas_scene, drop_scene  # noqa: E402

METHODS = ("implicit-euler", "implicit-linear")


def one_run(scene, steps, threads):
    sim = pc.Simulation(scene, threads=threads)
    e = np.empty(steps + 1)
    e[0] = sim.energy().total
    wall = 0.0
    for k in range(steps):
        t0 = time.perf_counter()
        sim.step(1)
        wall += time.perf_counter() - t0
        e[k + 1] = sim.energy().total
    return wall / steps, sim.cg_stats(), e


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--gas-n", type=int, default=2000)
    a = ap.parse_args(argv)
    scenes = {"column (30 discs, dt 1e-3)": column_scene,
              f"deep gas ({a.gas_n} discs, dt 1e-4)": lambda m: deep_gas_scene(m, n=a.gas_n),
              "drop (100 discs, 100x explicit bound)": drop_scene}
    print(f"{a.steps} steps from the start, {a.rounds} rounds interleaved, {a.threads} thread(s)")
    print(f"{'scene':40s} {'method':16s} {'ms/step':>9s} {'Newton/step':>11s} "
          f"{'CG/step':>9s} {'maxE/E0-1':>10s} {'max rise/E0':>11s}")
    for name, make in scenes.items():
        res = {m: [] for m in METHODS}
        for _ in range(a.rounds):
            for m in METHODS:
                res[m].append(one_run(make(m), a.steps, a.threads))
        base = None
        for m in METHODS:
            t = statistics.median(r[0] for r in res[m])
            cg, e = res[m][0][1], res[m][0][2]
            st = max(cg["steps"], 1)
            rise = np.diff(e).max() / abs(e[0])
            print(f"{name:40s} {m:16s} {1e3 * t:9.3f} {cg['newton_total'] / st:11.2f} "
                  f"{cg['total'] / st:9.1f} {e.max() / e[0] - 1:10.3e} {rise:11.3e}")
            base = t if base is None else base
        print(f"{'':40s} {'ratio':16s} {base / t:9.2f}  (implicit-euler / implicit-linear time)")


if __name__ == "__main__":
    main()
