"""Measure the largest stable time step of each integrator against the contact stiffness K.

    python tools/stable_dt.py                 # the table in docs/check.md (about a minute)
    python tools/stable_dt.py --quick         # K = 1e2, 1e6, 1e10 only

Unit masses, radius 0.5, no damping, one thread.  Two scenes:

* ``pair``: two discs meeting head-on again and again in a periodic box
  (speeds +-1 m/s, so the overlap at impact is v_rel / omega; the free gap is
  scaled to 5 v_rel / omega so that every K sees the same number of collisions
  per contact time -- head-on in 1-D the force is exactly linear in the
  overlap, so only omega dt matters).  Predicted bound: 2 / omega with
  omega = sqrt(K / m_eff), m_eff = 1/2 (what ``pycollide check`` uses).
* ``stack``: a column of three discs squeezed between a floor and a ceiling
  (walls of the same K), every contact compressed by 0.01, random
  velocities of 0.1 x 0.01 x omega so that the contacts never open: a
  persistent linear chain whose fastest mode is omega_max = sqrt(K/m (2 + sqrt 2))
  = 1.31 omega; predicted bound 2 / omega_max;
* ``hex``: 16 discs in a periodic hexagonal packing, every contact compressed
  by 0.01, the same kind of velocities: each disc held by six contacts, the
  fastest mode ~ sqrt(3) omega.

For the persistent scenes omega_max is computed from the stiffness matrix of
the initial contact network (with the geometric term of the compressed
springs), and the predicted bound is 2 / omega_max.

"Stable" at a dt means the energy stays bounded:

* pair: over 200 collisions the total energy never exceeds 2 x its start.
  With a one-sided contact every collision changes the energy by an amount
  that depends on where in a step the contact begins; at a few steps per
  contact these changes are large and random, so the energy wanders (up and
  down) long before the linear limit 2 / omega;
* stack, hex: over 50 periods 2 pi / omega the oscillation energy (total minus the
  static compression) stays below 100 x its start, and its maximum over the
  last fifth of the run is below 1.5 x that over the first fifth (no
  sustained growth: this is what catches explicit Euler's slow gain).

The limit is found going up from omega dt = 0.1 in steps of x 1.1 to the first
failure, then by bisection to a relative 1e-3 (a scan first, because for the
pair the answer is not monotonic in dt near the limit); an integrator that
fails at 0.1 / omega is tried at 0.01 / omega too.  implicit-euler is tried at
a list of dt instead.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

# last: an installed pycollide wins over an unbuilt source tree
sys.path.append(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import pycollide as pc  # noqa: E402
from pycollide.simulation import InstabilityError  # noqa: E402


def pair_scene(K: float, dt: float, integrator: str, collisions: int = 200) -> pc.Scene:
    v = 1.0
    omega = math.sqrt(K / 0.5)
    gap = 5.0 * 2 * v / omega                 # total free length, both sides together
    L = 2.0 + gap
    x = np.array([[0.5, 1.0], [1.5 + gap / 2, 1.0]])
    cycle = gap / (2 * v) + math.pi / omega   # free flight + one contact
    steps = int(math.ceil(collisions * cycle / dt))
    return pc.Scene(positions=x, velocities=[[v, 0.0], [-v, 0.0]], masses=[1.0, 1.0],
                    radii=[0.5, 0.5], dt=dt, steps=steps, integrator=integrator,
                    contact=pc.Contact(K), periodic=pc.Box(0.0, 0.0, L, max(L, 2.0)))


def stack_scene(K: float, dt: float, integrator: str, periods: int = 50) -> pc.Scene:
    d0 = 0.01
    omega = math.sqrt(K / 0.5)
    y = 0.5 - d0 + np.arange(3) * (1.0 - d0)
    top = y[-1] + 0.5 - d0
    v = np.zeros((3, 2))
    v[:, 1] = np.random.default_rng(0).uniform(-1, 1, 3) * 0.1 * d0 * omega
    steps = int(math.ceil(periods * 2 * math.pi / omega / dt))
    return pc.Scene(positions=np.stack([np.zeros(3), y], 1), velocities=v, masses=np.ones(3),
                    radii=np.full(3, 0.5), dt=dt, steps=steps, integrator=integrator,
                    contact=pc.Contact(K), walls=pc.Walls(-1.0, 0.0, 1.0, top, K))


def hex_scene(K: float, dt: float, integrator: str, periods: int = 50) -> pc.Scene:
    d0 = 0.01
    omega = math.sqrt(K / 0.5)
    a = 1.0 - d0                                  # neighbours overlap by d0
    nx, ny = 4, 4
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    x = np.stack([(i + 0.5 * (j % 2)) * a, j * a * math.sqrt(3) / 2], -1).reshape(-1, 2) + 0.25
    n = len(x)
    v = np.random.default_rng(0).uniform(-1, 1, (n, 2)) * 0.1 * d0 * omega
    v -= v.mean(0)
    steps = int(math.ceil(periods * 2 * math.pi / omega / dt))
    return pc.Scene(positions=x, velocities=v, masses=np.ones(n), radii=np.full(n, 0.5), dt=dt,
                    steps=steps, integrator=integrator, contact=pc.Contact(K),
                    periodic=pc.Box(0.0, 0.0, nx * a, ny * a * math.sqrt(3) / 2))


SCENES = {"pair": pair_scene, "stack": stack_scene, "hex": hex_scene}
PERSISTENT = ("stack", "hex")       # contacts that never open


def static_energy(scene: pc.Scene) -> float:
    """Contact + wall energy of the initial positions (the compression, at rest)."""
    return pc.Simulation(scene.replace(velocities=np.zeros_like(scene.velocities)),
                         threads=1).energy().potential


def predicted_omega(kind: str, K: float) -> float:
    """The pair: sqrt(K / m_eff).  Persistent contacts: the largest eigenfrequency of the
    stiffness matrix of the initial contact network (with the geometric term of the
    compressed springs), sqrt(lambda_max / m) for unit masses."""
    if kind == "pair":
        return math.sqrt(K / 0.5)
    scene = SCENES[kind](K, 1.0, "velocity-verlet")
    x, r, n = scene.positions, scene.radii, scene.n
    Hm = np.zeros((2 * n, 2 * n))
    box = tuple(scene.periodic) if scene.periodic is not None else None
    for i, j in pc.find_pairs(x, r, box=box):
        d = x[i] - x[j]
        if box is not None:
            L = np.array(scene.periodic.lengths)
            d = d - L * np.rint(d / L)
        dist = float(np.hypot(*d))
        nn = np.outer(d, d) / dist ** 2
        blk = K * nn - K * (r[i] + r[j] - dist) / dist * (np.eye(2) - nn)
        for p, q, sgn in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            Hm[2 * p:2 * p + 2, 2 * q:2 * q + 2] += sgn * blk
    if scene.walls is not None:           # floor and ceiling only (the stack)
        Kw = scene.walls.stiffness
        for i in range(n):
            for plane, side in ((scene.walls.ymin, 1), (scene.walls.ymax, -1)):
                if r[i] - side * (x[i, 1] - plane) > 0:
                    Hm[2 * i + 1, 2 * i + 1] += Kw
    return math.sqrt(float(np.linalg.eigvalsh(Hm).max()))


def is_stable(kind: str, K: float, dt: float, integrator: str) -> bool:
    scene = SCENES[kind](K, dt, integrator)
    e_eq = static_energy(scene) if kind in PERSISTENT else 0.0
    try:
        sim = pc.Simulation(scene, threads=1)
        chunks = 200
        per = max(1, scene.steps // chunks)
        e = [sim.energy().total - e_eq]
        while sim.timestep < scene.steps:
            sim.step(min(per, scene.steps - sim.timestep))
            e.append(sim.energy().total - e_eq)
            if not math.isfinite(e[-1]) or e[-1] > GROWTH[kind] * e[0]:
                return False
    except (InstabilityError, FloatingPointError):
        return False
    if kind not in PERSISTENT:
        return True
    e = np.array(e)
    k = max(1, len(e) // 5)
    return bool(e[-k:].max() < 1.5 * e[:k].max())


# the energy may not exceed GROWTH x its start (for the stack: the oscillation energy)
GROWTH = {"pair": 2.0, "stack": 100.0, "hex": 100.0}


def limit(kind: str, K: float, integrator: str, start=0.1, factor=1.1, top=4.0, rel=1e-3):
    """Going up from omega*dt = start in steps of x factor: the last omega*dt stable before
    the first failure, refined by bisection (omega = the pair's).  0 when start already
    fails (explicit-euler is then also tried at start / 10), inf when all up to top pass."""
    omega = math.sqrt(K / 0.5)
    if not is_stable(kind, K, start / omega, integrator):
        return 0.0 if not is_stable(kind, K, start / 10 / omega, integrator) else start / 10
    lo = start
    while True:
        hi = lo * factor
        if hi > top:
            return math.inf
        if not is_stable(kind, K, hi / omega, integrator):
            break
        lo = hi
    while hi / lo > 1 + rel:
        mid = math.sqrt(lo * hi)
        if is_stable(kind, K, mid / omega, integrator):
            lo = mid
        else:
            hi = mid
    return lo


def energy_range(kind: str, K: float, dt: float, integrator: str):
    """[min, max] of E / E0 over the run, sampled 200 times (nan when it blew up)."""
    scene = SCENES[kind](K, dt, integrator)
    try:
        sim = pc.Simulation(scene, threads=1)
        per = max(1, scene.steps // 200)
        e0 = sim.energy().total
        e = []
        while sim.timestep < scene.steps:
            sim.step(min(per, scene.steps - sim.timestep))
            e.append(sim.energy().total / e0)
    except (InstabilityError, FloatingPointError):
        return math.nan, math.nan
    return float(min(e)), float(max(e))


def implicit_trials(kind: str, K: float):
    """omega*dt values tried and whether each was stable."""
    omega = math.sqrt(K / 0.5)
    tries = ([0.01, 0.1, 1.0, 10.0, 100.0, 1000.0] if kind in PERSISTENT
             else [0.01, 0.1, 1.0, 4.0])
    return [(s, is_stable(kind, K, s / omega, "implicit-euler")) for s in tries]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="K = 1e2, 1e6, 1e10 only")
    args = ap.parse_args(argv)
    from pycollide.core._integrate import INTEGRATOR_CODES

    Ks = [1e2, 1e6, 1e10] if args.quick else [10.0 ** p for p in range(2, 11)]
    explicit = ["explicit-euler", "symplectic-euler", "velocity-verlet"]
    have_implicit = "implicit-euler" in INTEGRATOR_CODES
    t0 = time.perf_counter()
    for kind in SCENES:
        print(f"\n{kind}: stable dt (measured; omega dt in brackets, omega = sqrt(K / m_eff) "
              "of the pair)\n")
        cols = ["K", "omega", "predicted 2/omega" if kind == "pair" else "predicted 2/omega_max"]
        cols += explicit + (["implicit-euler"] if have_implicit else [])
        print("| " + " | ".join(cols) + " |")
        print("|" + "---|" * len(cols))
        for K in Ks:
            omega = math.sqrt(K / 0.5)
            pred = 2.0 / predicted_omega(kind, K)
            row = [f"{K:.0e}", f"{omega:.4g}", f"{pred:.4g} [{pred * omega:.3f}]"]
            for integ in explicit:
                s = limit(kind, K, integ)
                if s == 0.0:
                    row.append("unstable at every dt tried (down to 0.01/omega)")
                elif math.isinf(s):
                    row.append("stable at every dt tried (up to 4/omega)")
                else:
                    row.append(f"{s / omega:.4g} [{s:.3f}]")
            if have_implicit:
                tr = implicit_trials(kind, K)
                if all(ok for _, ok in tr):
                    row.append(f"stable at every dt tried (up to {tr[-1][0]:g}/omega)")
                else:
                    bad = [s for s, ok in tr if not ok]
                    row.append("unstable at omega dt = " + ", ".join(f"{s:g}" for s in bad))
            print("| " + " | ".join(row) + " |", flush=True)
    if not have_implicit:
        print("\n(implicit-euler is not in this build: no column)")
    # how well collisions keep their energy at a given resolution (pycollide check's
    # thresholds: an error under 5 steps per contact, a warning under 20)
    integs = ["symplectic-euler", "velocity-verlet"] + (["implicit-euler"] if have_implicit else [])
    K = 1e6
    print(f"\npair, K = {K:.0e}: energy over 200 collisions, [min, max] of E / E0, at a given "
          "number of steps per contact (pi / omega / dt)\n")
    print("| steps per contact | omega dt | " + " | ".join(integs) + " |")
    print("|" + "---|" * (2 + len(integs)))
    omega = math.sqrt(K / 0.5)
    for n in (2, 3, 5, 10, 20, 50):
        row = [str(n), f"{math.pi / n:.3f}"]
        for integ in integs:
            lo_, hi_ = energy_range("pair", K, math.pi / n / omega, integ)
            row.append(f"[{lo_:.3g}, {hi_:.3g}]")
        print("| " + " | ".join(row) + " |", flush=True)
    print(f"\n({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
