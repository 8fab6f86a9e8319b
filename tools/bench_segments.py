#!/usr/bin/env python3
"""Cost per disc and step with 10 segment walls against 10,000 (interleaved).

    PYTHONPATH=. python tools/bench_segments.py [--n 20000] [--steps 200] [--rounds 5]
                                                [--threads 1]

The discs are a gas (area fraction 0.4, random velocities, no gravity) in a
walled box with ten short segments among them.  Scenes:

* ``none``   -- the gas without segments (the cost of the walls alone);
* ``10``     -- the gas and its ten segments;
* ``10000``  -- the same ten plus 9,990 more, tiled in a field beside the box
                (as many segments as a large scene has, none near these discs);
* ``10000-spread`` -- 10,000 short segments spread over the box itself, the
                same number per area as ``10`` has in a box 1000 times smaller
                (checked with ``--spread``, off by default: its discs meet
                more segments, so it measures the contacts too).

Each round steps every scene once, in turn (interleaved, so the host's load
hits them alike); the medians over the rounds are printed per disc and step,
with the ratio 10000 / 10.  The per-disc work is one grid lookup and the
segments listed in the disc's cell, so the ratio should be 1 within noise.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

import pycollide as pc


def gas(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    r = 0.5
    side = math.sqrt(n * math.pi * r * r / 0.4)
    m = math.ceil(math.sqrt(n))
    g = (np.arange(m) + 0.5) * (side / m)
    sites = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)[:n]
    return side, sites, rng.normal(0.0, 1.0, size=(n, 2))


def short_segments(rng, count, lo, hi, length=1.5, k=1e4):
    a = rng.uniform(lo, hi, size=(count, 2))
    ang = rng.uniform(0.0, 2.0 * math.pi, size=count)
    b = a + length * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return np.column_stack([a, b, np.full(count, k)])


def scenes(n: int, spread: bool):
    side, pos, vel = gas(n)
    rng = np.random.default_rng(1)
    few = short_segments(rng, 10, 0.1 * side, 0.9 * side)
    # a field of 9,990 segments beside the box, 3 apart
    k = np.arange(9990)
    cols = 100
    fx = side + 10.0 + 3.0 * (k % cols)
    fy = 3.0 * (k // cols)
    field = np.column_stack([fx, fy, fx + 1.5, fy + 1.0, np.full(len(k), 1e4)])
    base = dict(positions=pos, velocities=vel, masses=np.ones(n), radii=np.full(n, 0.5),
                dt=5e-4, steps=0, integrator="velocity-verlet", contact=pc.Contact(1e4),
                walls=pc.Walls(0.0, 0.0, side, side, 1e4))
    out = {"none": pc.Scene(**base),
           "10": pc.Scene(**base, segments=few),
           "10000": pc.Scene(**base, segments=np.concatenate([few, field]))}
    if spread:
        out["10000-spread"] = pc.Scene(**base, segments=short_segments(
            np.random.default_rng(2), 10000, 0.0, side, length=0.3))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--spread", action="store_true")
    args = ap.parse_args()
    sims = {}
    for name, scene in scenes(args.n, args.spread).items():
        t0 = time.perf_counter()
        sims[name] = pc.Simulation(scene, threads=args.threads)
        setup = time.perf_counter() - t0
        info = sims[name]._engine.segment_grid_info()
        sims[name].step(args.steps)          # warm up: list, skin, caches
        grid = (f"grid {info[1]} x {info[2]} cells of {info[0]:.3g}, {info[3]} entries"
                if info else "no segments")
        print(f"{name:>13}: {scene.segments.shape[0] if scene.segments is not None else 0:5d} "
              f"segments, setup {setup * 1e3:.1f} ms, {grid}")
    times = {name: [] for name in sims}
    for _ in range(args.rounds):
        for name, sim in sims.items():
            t0 = time.perf_counter()
            sim.step(args.steps)
            times[name].append((time.perf_counter() - t0) / (args.steps * args.n))
    med = {name: statistics.median(t) for name, t in times.items()}
    print(f"N = {args.n}, {args.steps} steps x {args.rounds} rounds, {args.threads} thread(s); "
          "median ns per disc and step (min-max):")
    for name, t in times.items():
        print(f"  {name:>13}: {med[name] * 1e9:8.1f}  ({min(t) * 1e9:.1f}-{max(t) * 1e9:.1f})")
    print(f"ratio 10000 / 10 segments: {med['10000'] / med['10']:.3f}")
    print(f"ratio 10 segments / none:  {med['10'] / med['none']:.3f}")
    if "10000-spread" in med:
        print(f"ratio 10000-spread / 10:   {med['10000-spread'] / med['10']:.3f}")


if __name__ == "__main__":
    main()
