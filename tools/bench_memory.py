#!/usr/bin/env python3
"""Peak memory per particle of a pycollide run, and its cost per particle-step,
across N (the benchmark gas of tools/bench.py: area fraction 0.5, r = 0.5,
K = 1e3, dt = 1e-3, velocity Verlet, periodic box, deep initial overlaps).

    python tools/bench_memory.py [--n 1e3,1e4,1e5,1e6,1e7] [--threads 1]
                                 [--particle-steps 2e7] [--min-steps 20] [--warmup 0.2]

Each N runs in a fresh subprocess:

1. the initial state is generated (``pycollide.generate.gas``) and the Scene
   built -- the user's own arrays, 49 bytes per particle;
2. the kernel's peak-RSS counter is reset (``/proc/self/clear_refs`` = 5, so
   VmHWM restarts from the current RSS);
3. ``Simulation(scene)``; ``step(W)``, the warm-up: its first step builds the
   hash and the list from the random initial order (the particles are not
   yet sorted in memory) and the automatic skin starts its search;
   ``step(S)``, timed; ``energy()``;
4. VmHWM is read again.

Printed per N: the steps S (about --particle-steps / N, at least --min-steps;
W = --warmup x S, at least 5), the time per particle-step of the timed
``step(S)`` call -- the cost of a run once it is going, the figure whose
growth with N would show a cache cliff -- and its ratio to the smallest N's;
``first ns/p-step``: the warm-up call's, start-up included (at 1e7 the
first build from random order alone is some 400 ns per particle);
``sim B/p`` = (VmHWM after - RSS before Simulation) / N, what the simulator
itself needs on top of the user's scene; ``total B/p`` = VmHWM after / N, the
whole process (interpreter, numpy, the scene, the simulator).  Also the list
builds and the skin at the end: the scene's fastest disc, which sets how often
the list is rebuilt, is faster at larger N (more samples of the velocity
distribution), so the cost per step includes more rebuilds there; the last
columns split it: ``ns/p-build`` = list time (hash, search, reorder) per
build per particle, ``ns/p-step w/o list`` = force and integration time per
particle-step -- the two costs whose growth with N would show a cache cliff.

Linux only (reads /proc/self/status).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))   # an installed pycollide wins over the source tree


def _status_kib(key: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    raise KeyError(key)


def worker(n: int, steps: int, threads: int, warmup: int) -> dict:
    import pycollide as pc
    from pycollide.generate import gas

    scene = gas(n, seed=1, overlaps=True)
    Path("/proc/self/clear_refs").write_text("5")   # VmHWM := current RSS
    before = _status_kib("VmRSS")
    sim = pc.Simulation(scene, threads=threads)
    t0 = time.perf_counter()
    sim.step(warmup)
    first = time.perf_counter() - t0
    t_warm = sim.timers()
    t0 = time.perf_counter()
    sim.step(steps)
    seconds = time.perf_counter() - t0
    sim.energy()
    peak = _status_kib("VmHWM")
    t1 = sim.timers()
    # the timed call's share of the counters
    t = {k: t1[k] - t_warm[k] for k in ("list", "force", "integrate", "builds")}
    t["skin"] = t1["skin"]
    return {"n": n, "steps": steps, "warmup": warmup, "threads": threads, "seconds": seconds,
            "ns_per_particle_step": seconds / (n * steps) * 1e9,
            "first_ns_per_particle_step": first / (n * warmup) * 1e9,
            "sim_bytes_per_particle": (peak - before) * 1024 / n,
            "total_bytes_per_particle": peak * 1024 / n,
            "builds": t["builds"], "skin": t["skin"],
            # per list build (hash + search + reorder), and per step without the list
            "ns_per_particle_build": t["list"] / max(t["builds"], 1) / n * 1e9,
            "ns_per_particle_step_no_list": (t["force"] + t["integrate"]) / (n * steps) * 1e9}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", default="1e3,1e4,1e5,1e6,1e7")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--particle-steps", type=float, default=2e7)
    ap.add_argument("--min-steps", type=int, default=20)
    ap.add_argument("--warmup", type=float, default=0.2,
                    help="untimed steps before the timed call, as a fraction of them (at least 5)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--worker", nargs=4, type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(*args.worker)))
        return 0
    rows = []
    for tok in args.n.split(","):
        n = int(float(tok))
        steps = max(args.min_steps, int(args.particle_steps / n))
        warmup = max(5, int(args.warmup * steps))
        out = subprocess.run([sys.executable, __file__, "--worker", str(n), str(steps),
                              str(args.threads), str(warmup)], capture_output=True, text=True)
        if out.returncode != 0:
            print(out.stderr, file=sys.stderr)
            return 1
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"N = {n:.0e}: {r['ns_per_particle_step']:.1f} ns/particle-step, "
              f"{r['sim_bytes_per_particle']:.0f} B/particle", flush=True)
    base = rows[0]["ns_per_particle_step"]
    print(f"\nthreads = {args.threads}")
    base_b = rows[0]["ns_per_particle_build"]
    base_s = rows[0]["ns_per_particle_step_no_list"]
    print(f"{'N':>9} {'warmup':>6} {'steps':>6} {'first ns/p-step':>15} {'ns/p-step':>10} "
          f"{'x smallest':>10} {'sim B/p':>8} "
          f"{'total B/p':>9} {'builds':>6} {'skin':>6} {'ns/p-build':>10} {'x':>5} "
          f"{'ns/p-step w/o list':>18} {'x':>5}")
    for r in rows:
        print(f"{r['n']:9.0e} {r['warmup']:6d} {r['steps']:6d} "
              f"{r['first_ns_per_particle_step']:15.1f} {r['ns_per_particle_step']:10.1f} "
              f"{r['ns_per_particle_step'] / base:10.2f} {r['sim_bytes_per_particle']:8.0f} "
              f"{r['total_bytes_per_particle']:9.0f} {r['builds']:6d} {r['skin']:6.3f} "
              f"{r['ns_per_particle_build']:10.1f} {r['ns_per_particle_build'] / base_b:5.2f} "
              f"{r['ns_per_particle_step_no_list']:18.1f} "
              f"{r['ns_per_particle_step_no_list'] / base_s:5.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
