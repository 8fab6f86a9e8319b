#!/usr/bin/env python3
"""What recording a run costs: seconds and bytes per recorded step.

    python tools/bench_recording.py [--sizes 1000,10000,100000] [--frames 200] [--no-sim]

Part 1, the recorder alone, for each N: a ``pycollide.generate`` gas with fresh
random positions and velocities every frame (made off the clock; overlays: a
ring of 8 made-up pair lists and hash-cell sets), logged with

* ``log``     : one ``rr.log`` per entity and frame (``Recorder(mode="log")``),
* ``columns`` : frames buffered and sent with ``rr.send_columns`` in batches
  of at most 4 MiB / 256 frames (``Recorder(mode="columns")``, the default),

each with no overlay and with all three overlays.  "s/step" is the wall time of
all ``log_frame`` calls plus ``close()`` (which waits until everything is
encoded and on disk) divided by the frames; "call" the part spent inside
``log_frame`` alone; "bytes/step" the file size divided by the frames.

Part 2, with the simulator (when its kernels are built): ``pycollide.generate``
gas of N discs, ``Simulation.run(steps, every=1)`` without and with a recorder
(no overlay) as writer, so the recorder's background threads compete with the
kernels as they do in a real run; the recorder's ``close()`` is on the clock,
its construction is not.

Usage analytics of Rerun are switched off for this process's files by running
``rerun analytics disable`` first (it writes the user's Rerun config).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.append(str(ROOT))  # last: an installed pycollide wins over an unbuilt source tree

import pycollide as pc  # noqa: E402
from pycollide.frames import CellInfo, Frame  # noqa: E402
from pycollide.io.recording import Recorder  # noqa: E402
from pycollide.io.viewer import find_rerun  # noqa: E402


def gas_scene(n: int, seed: int = 1) -> pc.Scene:
    """pycollide.generate's gas (no overlaps) at area fraction 0.4."""
    from pycollide import generate

    return generate.gas(n=n, seed=seed, area_fraction=0.4)


def overlay_ring(scene: pc.Scene, k: int = 8, seed: int = 1):
    """k (pairs, cells) of the scene's discs: ~1.5 touching pairs per disc as in a dense gas,
    the occupied cells of side 2 r_max + skin."""
    rng = np.random.default_rng(seed)
    out = []
    size = 2.2 * float(scene.radii.max())
    for _ in range(k):
        p = rng.integers(0, scene.n, size=(int(1.5 * scene.n), 2))
        p = np.sort(p[p[:, 0] != p[:, 1]], axis=1)
        pos = scene.positions + rng.normal(scale=0.1, size=scene.positions.shape)
        c = np.unique(np.floor(pos / size).astype(np.int64), axis=0)
        b = (c[:, 0] * 73856093 ^ c[:, 1] * 19349663) % (2 * len(c))
        cnt = np.bincount(b)
        out.append((p, CellInfo(cells=c, aliased=cnt[b] > 1, buckets=b, origin=(0.0, 0.0),
                                size=(size, size))))
    return out


def bench_recorder(n: int, nframes: int, mode: str, overlays, tmp: str):
    """(s/step incl. close, s/step inside log_frame, bytes/step); fresh random frames."""
    scene = gas_scene(n)
    rng = np.random.default_rng(2)
    ring = overlay_ring(scene) if overlays else None
    path = os.path.join(tmp, f"bench_{mode}_{n}.rrd")
    rec = Recorder(scene, path, overlays=overlays, mode=mode)
    t_call = 0.0
    t_make = 0.0
    t0 = time.perf_counter()
    for i in range(nframes):
        a = time.perf_counter()
        pos = scene.positions + rng.normal(scale=0.01, size=scene.positions.shape)
        vel = scene.velocities + rng.normal(scale=0.01, size=scene.velocities.shape)
        pairs, cells = ring[i % len(ring)] if ring else (None, None)
        f = Frame(step=i, time=i * scene.dt, positions=pos, velocities=vel, kinetic=1.0,
                  potential=0.5, total=1.5, contacts=0 if pairs is None else len(pairs),
                  max_overlap=0.01, wall_per_step=1e-3 if i else 0.0, pairs=pairs, cells=cells)
        b = time.perf_counter()
        rec.log_frame(f)
        t_call += time.perf_counter() - b
        t_make += b - a
    rec.close()
    total = time.perf_counter() - t0 - t_make
    size = os.path.getsize(path)
    os.unlink(path)
    return total / nframes, t_call / nframes, size / nframes


def bench_simulation(n: int, steps: int, tmp: str, repeat: int = 3, threads=None):
    """(sim s/step, sim+recorder s/step, threads): best of ``repeat`` interleaved runs."""
    from pycollide.simulation import Simulation

    scene = gas_scene(n)
    plain, recorded = [], []
    path = os.path.join(tmp, f"sim_{n}.rrd")
    for _ in range(repeat):
        sim = Simulation(scene, threads=threads)
        sim.step(5)  # warm up (neighbour structures, threads)
        t = time.perf_counter()
        sim.run(steps, every=1, writers=[])
        plain.append((time.perf_counter() - t) / steps)
        sim = Simulation(scene, threads=threads)
        sim.step(5)
        rec = Recorder(scene, path)   # one-off set-up (~15 ms once rerun is imported): off the clock
        t = time.perf_counter()
        try:
            sim.run(steps, every=1, writers=[rec])
        finally:
            rec.close()
        recorded.append((time.perf_counter() - t) / steps)
        os.unlink(path)
    return min(plain), min(recorded), sim.threads


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--frames", type=int, default=200, help="frames per measurement at N=1e4 "
                    "(scaled as 1e4/N, at least 20)")
    ap.add_argument("--repeat", type=int, default=2, help="best of this many runs (2)")
    ap.add_argument("--no-sim", action="store_true", help="skip part 2")
    ap.add_argument("--threads", type=int, default=1,
                    help="OpenMP threads of the simulator in part 2 (1: on a shared or loaded "
                         "machine, spinning OpenMP barriers make multi-threaded timings erratic)")
    ap.add_argument("--only-sim", action="store_true", help="skip part 1")
    args = ap.parse_args(argv)
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    rerun = find_rerun()
    if rerun:
        subprocess.run([rerun, "analytics", "disable"], stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=30, check=False)
    import rerun as rr

    load = " ".join(f"{v:.1f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    print(f"rerun-sdk {rr.__version__}, {os.cpu_count()} CPUs, numpy {np.__version__}, "
          f"load average {load}")
    with tempfile.TemporaryDirectory() as tmp:
        if not args.only_sim:
            print("part 1: the recorder alone (synthetic frames)")
            print(f"{'N':>8} {'overlays':>10} {'mode':>8} {'s/step':>10} {'call':>10} {'bytes/step':>12}")
        for n in sizes if not args.only_sim else ():
            nframes = max(20, int(args.frames * 1e4 / n))
            for ov_name, ov in (("none", frozenset()), ("all", frozenset({"cells", "contacts", "velocities"}))):
                for mode in ("log", "columns"):
                    s, call, b = min(bench_recorder(n, nframes, mode, ov, tmp)
                                     for _ in range(max(1, args.repeat)))
                    print(f"{n:>8} {ov_name:>10} {mode:>8} {s:>10.2e} {call:>10.2e} {b:>12.0f}",
                          flush=True)
        if not args.no_sim:
            try:
                import pycollide.simulation  # noqa: F401
            except Exception as err:  # kernels not built
                print(f"part 2 skipped: {err}")
                return 0
            print("part 2: with the simulator (gas, every step recorded, no overlay)")
            print(f"{'N':>8} {'threads':>8} {'sim s/step':>12} {'sim+rec':>12} {'rec/sim':>10}")
            for n in sizes:
                steps = max(20, int(args.frames * 1e4 / n))
                plain, recorded, threads = bench_simulation(n, steps, tmp, max(1, args.repeat),
                                                            threads=args.threads)
                print(f"{n:>8} {threads:>8} {plain:>12.2e} {recorded:>12.2e} "
                      f"{(recorded - plain) / plain:>10.0%}", flush=True)
    print("(s/step: best of --repeat runs; rec/sim: the recorder's extra time over the simulation's)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
