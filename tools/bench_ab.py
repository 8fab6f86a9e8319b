#!/usr/bin/env python3
"""Interleaved A/B timing of two builds of pycollide on the benchmark gas.

    python tools/bench_ab.py --a /path/to/tree-A --b /path/to/tree-B \
        [--n 1e4,1e5,1e6] [--threads 1,2] [--rounds 5] [--target 2.0] [--damping C]

Each tree is a source checkout with its extensions built in place (``python
setup.py build_ext --inplace``); run this from an interpreter where
pycollide is *not* installed, so that ``PYTHONPATH=tree`` decides which
build a worker imports.  The scene is tools/bench.py's: ``generate.gas(N,
seed=0, overlaps=True)`` (area fraction 0.5, radius 0.5, K = 1e3, velocity
Verlet, dt = 1e-3; ``--damping C``: its contacts damped with C, which
makes the forces velocity-dependent, so velocity Verlet evaluates them
twice a step), generated once per N by tree A and handed to both as the
same arrays.  Every measurement is a fresh process that times one
``Simulation.step(S)`` from the initial state (the first list build
included, as in tools/bench.py); S is chosen per N for about ``--target``
seconds of tree A on the smallest thread count.  The rounds alternate the
order A B, B A, ... so that a slow spell of this shared host falls on both.
Printed: million particle-steps per second, best and median of the rounds,
and the ratio B / A of the bests and of the medians (> 1: B is faster), and
whether both ended in the same state (a hash of the final positions).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

WORKER = r"""
import hashlib, json, sys, time
import numpy as np
import pycollide as pc
d = np.load(sys.argv[1])
steps, threads, damping = int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
L = float(d["L"])
n = len(d["x"])
scene = pc.Scene(positions=d["x"], velocities=d["v"], masses=np.ones(n), radii=np.full(n, 0.5),
                 dt=1e-3, steps=steps, contact=pc.Contact(1e3, damping),
                 periodic=pc.Box(0.0, 0.0, L, L),
                 integrator="velocity-verlet")
sim = pc.Simulation(scene, threads=threads)
t0 = time.perf_counter()
sim.step(steps)
wall = time.perf_counter() - t0
print(json.dumps({"wall": wall, "digest": hashlib.sha256(sim.positions.tobytes()).hexdigest()[:16],
                  "file": pc.__file__}))
"""

GEN = r"""
import sys
import numpy as np
from pycollide import generate
s = generate.gas(int(sys.argv[2]), seed=0, overlaps=True)
np.savez(sys.argv[1], x=s.positions, v=s.velocities, L=s.periodic.xmax - s.periodic.xmin)
"""


def _run(tree: str, code: str, *args) -> str:
    env = dict(os.environ, PYTHONPATH=os.path.abspath(tree))
    env.pop("OMP_NUM_THREADS", None)
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], env=env, check=True,
                         capture_output=True, text=True, cwd=tempfile.gettempdir())
    lines = out.stdout.strip().splitlines()
    return lines[-1] if lines else ""


def measure(tree: str, npz: str, steps: int, threads: int, damping: float = 0.0) -> dict:
    r = json.loads(_run(tree, WORKER, npz, steps, threads, damping))
    if not r["file"].startswith(os.path.abspath(tree)):
        raise SystemExit(f"the worker imported {r['file']}, not the build in {tree}: run this "
                         "with an interpreter where pycollide is not installed")
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--a", required=True, help="tree A (the baseline)")
    ap.add_argument("--b", required=True, help="tree B (the change)")
    ap.add_argument("--n", default="1e4,1e5,1e6")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--target", type=float, default=2.0, help="seconds per run of A (2)")
    ap.add_argument("--damping", type=float, default=0.0,
                    help="the contacts' damping C [N s/m] (default 0: the benchmark gas)")
    args = ap.parse_args(argv)
    ns = [int(float(x)) for x in args.n.split(",")]
    ts = [int(x) for x in args.threads.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in ns:
            npz = os.path.join(tmp, f"gas{n}.npz")
            _run(args.a, GEN, npz, n)
            # steps for about --target seconds: two calibration runs of A
            s1 = max(10, int(1e6 / n))
            w1 = measure(args.a, npz, s1, ts[0], args.damping)["wall"]
            w2 = measure(args.a, npz, 4 * s1, ts[0], args.damping)["wall"]
            per_step = max((w2 - w1) / (3 * s1), 1e-9)
            steps = max(10, int(args.target / per_step))
            for t in ts:
                walls = {"A": [], "B": []}
                digests = {}
                for k in range(args.rounds):
                    order = ("A", "B") if k % 2 == 0 else ("B", "A")
                    for which in order:
                        r = measure(args.a if which == "A" else args.b, npz, steps, t,
                                    args.damping)
                        walls[which].append(r["wall"])
                        digests.setdefault(which, r["digest"])
                mps = {w: [n * steps / x / 1e6 for x in v] for w, v in walls.items()}
                row = dict(n=n, threads=t, steps=steps,
                           a_best=max(mps["A"]), b_best=max(mps["B"]),
                           a_median=statistics.median(mps["A"]),
                           b_median=statistics.median(mps["B"]),
                           same_state=digests["A"] == digests["B"])
                row["ratio_best"] = row["b_best"] / row["a_best"]
                row["ratio_median"] = row["b_median"] / row["a_median"]
                rows.append(row)
                print(f"N={n:>8} T={t} steps={steps:>5}  A best {row['a_best']:6.2f} median "
                      f"{row['a_median']:6.2f}  B best {row['b_best']:6.2f} median "
                      f"{row['b_median']:6.2f}  B/A best {row['ratio_best']:.3f} median "
                      f"{row['ratio_median']:.3f}  same state: {row['same_state']}", flush=True)
    print("| N | threads | steps | A best | B best | B/A best | A median | B median | B/A median | same bits |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']:.0e} | {r['threads']} | {r['steps']} | {r['a_best']:.2f} | {r['b_best']:.2f} "
              f"| {r['ratio_best']:.3f} | {r['a_median']:.2f} | {r['b_median']:.2f} "
              f"| {r['ratio_median']:.3f} | {'yes' if r['same_state'] else 'NO'} |")
    return 0 if all(r["same_state"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
