#!/usr/bin/env python3
"""The cost of friction on segment walls, in one build, interleaved.

    PYTHONPATH=. python tools/bench_segment_friction.py [--n 4000] [--steps 300] [--rounds 3] [--threads 1]

Two scenes, each with and without ``friction 0.5`` (velocity Verlet):

* ``shelves``: N discs on a lattice 3 radii apart, each resting on a short
  horizontal segment of its own under gravity (N segments, every disc in
  one segment contact, no disc-disc contact): the per-contact cost of the
  segment term, frictionless against frictional.
* ``pile``: generate.pile(N) after 2000 steps of settling (with friction),
  its floor either the box wall or a segment on the wall's line (the same
  K), with and without friction: the segment floor against the wall floor
  where only the bottom layer touches.

Each variant is a fresh Simulation, 20 steps of warm-up, then
``step(steps)``; the best of the rounds in milliseconds per step is printed
(CPU time on one thread, wall time on more) and the ratios.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import pycollide as pc
from pycollide import generate


def shelves(n: int) -> pc.Scene:
    r, K, m, g = 0.5, 1e5, 1.0, 9.81
    side = int(np.ceil(np.sqrt(n)))
    ij = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n]
    base = ij * 3.0 * r
    pos = base + [0.0, r - m * g / K]
    segs = np.column_stack([base[:, 0] - r, base[:, 1], base[:, 0] + r, base[:, 1],
                            np.full(n, K)])
    rng = np.random.default_rng(0)
    return pc.Scene(positions=pos, velocities=rng.normal(0, 0.3, (n, 2)) * [1, 0],
                    masses=np.full(n, m), radii=np.full(n, r), dt=2e-4, steps=0,
                    integrator="velocity-verlet", contact=pc.Contact(K, 10.0),
                    gravity=(0.0, -g), segments=segs)


def piles(n: int, threads: int) -> dict:
    scene = generate.pile(n, seed=0).replace(friction=pc.Friction(0.5))
    sim = pc.Simulation(scene, threads=threads)
    sim.step(2000)
    settled = scene.replace(positions=sim.positions, velocities=sim.velocities,
                            angular_velocities=sim.angular_velocities)
    w = scene.walls
    seg_floor = settled.replace(walls=pc.Walls(w.xmin, -np.inf, w.xmax, w.ymax, w.stiffness),
                                segments=[[w.xmin, w.ymin, w.xmax, w.ymin, w.stiffness]])
    return {"pile wall floor, friction": settled, "pile segment floor, friction": seg_floor,
            "pile wall floor": settled.replace(friction=None, angular_velocities=None),
            "pile segment floor": seg_floor.replace(friction=None, angular_velocities=None)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=float, default=4000)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    n = int(a.n)
    sh = shelves(n)
    variants = {"shelves": sh, "shelves, friction": sh.replace(friction=pc.Friction(0.5))}
    variants.update(piles(n, a.threads))
    best = {k: float("inf") for k in variants}
    clock = time.process_time if a.threads == 1 else time.perf_counter
    for r in range(a.rounds):
        items = list(variants.items())
        for name, scene in (items if r % 2 == 0 else items[::-1]):
            sim = pc.Simulation(scene, threads=a.threads)
            sim.step(20)
            t0 = clock()
            sim.step(a.steps)
            best[name] = min(best[name], (clock() - t0) / a.steps * 1e3)
    for name, ms in best.items():
        print(f"{name:32s} {ms:8.3f} ms/step")
    print(f"shelves friction / frictionless: {best['shelves, friction'] / best['shelves']:.3f}")
    print(f"pile segment floor / wall floor: with friction "
          f"{best['pile segment floor, friction'] / best['pile wall floor, friction']:.3f}, "
          f"without {best['pile segment floor'] / best['pile wall floor']:.3f}")


if __name__ == "__main__":
    main()
