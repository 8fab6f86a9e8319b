#!/usr/bin/env python3
"""The cost of friction: the benchmark gas with and without ``friction 0.5``
(and both with normal damping C = 5, so CT = 2.5), in one build, interleaved.

    PYTHONPATH=. python tools/bench_friction.py [--n 1e4] [--steps 300] [--rounds 3] [--threads 1]

The gas is tools/bench.py's (``generate.gas(N, seed=0, overlaps=True)``:
K = 1e3, velocity Verlet, dt = 1e-3).  Each variant is a fresh Simulation,
20 steps of warm-up, then ``step(steps)``; the best of the rounds in
milliseconds per step is printed (CPU time on one thread, which a busy host
disturbs less than wall time; wall time on more), and the ratios friction /
frictionless (issue 20's target: at most 1.6).
"""
from __future__ import annotations

import argparse
import time

import pycollide as pc
from pycollide import generate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=float, default=1e4)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    n = int(a.n)
    base = generate.gas(n, seed=0, overlaps=True)
    damped = base.replace(contact=pc.Contact(base.contact.stiffness, 5.0, 0.0))
    variants = {"plain": base, "friction": base.replace(friction=pc.Friction(0.5)),
                "plain+damping": damped, "friction+damping": damped.replace(friction=pc.Friction(0.5))}
    best = {k: float("inf") for k in variants}
    for r in range(a.rounds):
        items = list(variants.items())
        for name, scene in (items if r % 2 == 0 else items[::-1]):
            sim = pc.Simulation(scene, threads=a.threads)
            sim.step(20)
            c0, w0 = time.process_time(), time.perf_counter()
            sim.step(a.steps)
            t = time.process_time() - c0 if a.threads == 1 else time.perf_counter() - w0
            best[name] = min(best[name], t / a.steps)
    for name, t in best.items():
        print(f"N={n} threads={a.threads} {name:17s} {t * 1e3:8.3f} ms/step  {n / t / 1e6:6.2f} Mps/s")
    print(f"friction / plain {best['friction'] / best['plain']:.2f}; with damping "
          f"{best['friction+damping'] / best['plain+damping']:.2f}")


if __name__ == "__main__":
    main()
