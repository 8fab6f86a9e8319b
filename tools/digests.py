"""Bitwise fingerprints of trajectories on a fixed set of scenes.

    python tools/digests.py --save before.json      # on the commit before a change
    python tools/digests.py --check before.json     # after it: exit 1 on any difference

Each scene is stepped through the public API (``Simulation.step``) and the
positions, velocities and energies are hashed (SHA-256 of their float64
bytes) at a few checkpoints, on 1 and 3 threads; ``find_pairs`` is hashed on
uniform, polydisperse and periodic sets.  A refactor that claims "same bits"
shows it with this tool: the digests depend on every operation's rounding.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _h(*arrays) -> str:
    d = hashlib.sha256()
    for a in arrays:
        d.update(np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes())
    return d.hexdigest()[:24]


def _scenes():
    import pycollide as pc

    ex = lambda name: pc.load_scene(os.path.join(ROOT, "examples", name))  # noqa: E731
    out = {
        "gas-vv": (ex("gas.txt"), 600),
        "pile-vv": (ex("pile.txt"), 3000),
        "two-body": (ex("two-body.txt"), None),
        "rest": (ex("rest.txt"), None),
    }
    gas = ex("gas.txt")
    damped = gas.replace(contact=pc.Contact(gas.contact.stiffness, 2.0, 0.05))
    for name in pc.INTEGRATORS:
        out[f"gas-damped-{name}"] = (damped.replace(integrator=name), 300)
    rng = np.random.default_rng(7)
    n = 3000
    radii = np.where(rng.random(n) < 0.02, 2.0, 0.1 + 0.1 * rng.random(n))
    L = 120.0
    fixed = rng.random(n) < 0.05
    poly = pc.Scene(positions=rng.random((n, 2)) * L, velocities=rng.normal(size=(n, 2)),
                    masses=radii ** 2, radii=radii, fixed=fixed, dt=2e-4, steps=400,
                    contact=pc.Contact(1e4, 0.5, 0.01), periodic=pc.Box(0, 0, L, L),
                    gravity=(0.0, -1.0), integrator="velocity-verlet")
    out["poly-periodic-fixed"] = (poly, 400)
    walled = poly.replace(periodic=None, walls=pc.Walls(0, 0, L, L, 2e4), fixed=np.zeros(n, bool))
    out["poly-walled"] = (walled, 400)
    out["poly-walled-implicit"] = (walled.replace(integrator="implicit-euler", dt=1e-3), 60)
    ref = np.load(os.path.join(ROOT, "tests", "data", "lammps_gas_2000x200.npz"))
    L = float(ref["L"])
    out["lammps-gas"] = (pc.Scene(positions=ref["x0"], velocities=ref["v0"],
                                  masses=np.ones(len(ref["x0"])), radii=np.full(len(ref["x0"]), 0.5),
                                  dt=1e-3, steps=200, contact=pc.Contact(1e3),
                                  periodic=pc.Box(0, 0, L, L), integrator="velocity-verlet"), 200)
    return out


def digests(threads=(1, 3)) -> dict:
    import pycollide as pc

    result = {}
    for name, (scene, steps) in _scenes().items():
        steps = scene.steps if steps is None else steps
        for t in threads:
            sim = pc.Simulation(scene, threads=t)
            marks = []
            done = 0
            for stop in (steps // 3, steps):
                sim.step(stop - done)
                done = stop
                e = sim.energy()
                marks.append(_h(sim.positions, sim.velocities,
                                [e.kinetic, e.potential, e.total, e.contacts, e.max_overlap]))
            result[f"{name}/t{t}"] = marks
    rng = np.random.default_rng(3)
    x = rng.random((5000, 2)) * 60
    r = np.where(rng.random(5000) < 0.01, 3.0, 0.3)
    for t in threads:
        result[f"find_pairs/t{t}"] = [
            _h(pc.find_pairs(x, np.full(5000, 0.4))),
            _h(pc.find_pairs(x, r, thickness=0.05)),
            _h(pc.find_pairs(x, np.full(5000, 0.4), box=(0, 0, 60, 60))),
        ]
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", metavar="FILE")
    g.add_argument("--check", metavar="FILE")
    args = ap.parse_args(argv)
    now = digests()
    if args.save:
        with open(args.save, "w") as fh:
            json.dump(now, fh, indent=1, sort_keys=True)
        print(f"{len(now)} digests saved to {args.save}")
        return 0
    with open(args.check) as fh:
        before = json.load(fh)
    bad = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
    for k in bad:
        print(f"DIFFERENT {k}: {before.get(k)} -> {now.get(k)}")
    print(f"{len(now) - len(bad)} of {len(now)} IDENTICAL" if bad else f"all {len(now)} IDENTICAL")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
