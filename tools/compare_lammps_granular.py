#!/usr/bin/env python3
"""pycollide's frictional velocity Verlet against LAMMPS ``pair_style granular``.

    PYTHONPATH=. python tools/compare_lammps_granular.py [--scenes all|one-disc,two-disc,pile-undamped,pile]
        [--lammps-python /work/venv-lmp/bin/python] [--threads 1] [--write-reference tests/data/...npz]

The same scene runs in pycollide (this interpreter) and in LAMMPS
(``tools/peers/lammps_granular.py``, in ``--lammps-python``: by default this
interpreter; the two exchange .npz files, so LAMMPS and pycollide need not
share a virtual environment).  For each scene the largest difference of the
positions |x_pycollide - x_lammps| (max over discs and components), of the
velocities and of the angular velocities is printed after 1, 10, 50, 100 and
200 steps, twice: pycollide with LAMMPS's lever arms in a pair's contact
velocity (the full radii, ``Engine.use_lammps_lever_arms``: what remains is
rounding), and with section 7's (the torque arms a = r - delta/2, pycollide's
law: the difference is the law's, of order delta / r in every spinning pair
contact).  LAMMPS's state after k steps comes from a fresh ``run k`` from the
initial state (one run per checkpoint: a second ``run`` would re-run LAMMPS's
setup force evaluation and change the trajectory).

Scenes (all velocity Verlet, friction MU = 0.5, KT = 2K/7, the walls' KT
passed explicitly so both codes take the same float):

* ``one-disc``: a disc pressed into the floor of a box, sliding and spinning
  against it, damped (C > 0, CT = C/2), gravity;
* ``two-disc``: two overlapping discs, oblique relative velocity and spin, in
  open space, damped;
* ``pile-undamped``: the pile below with C = CT = 0;
* ``pile``: 200 polydisperse discs (``generate.pile(200, seed=0,
  closed_top=True)``, K = 1e5, C for restitution 0.5, CT = C/2, MU = 0.5)
  first settled by pycollide for 10000 steps (2 s) with friction, so that
  the comparison starts from a pile in contact and still moving; the
  comparison's histories start at zero in both codes.

``--write-reference PATH`` writes the ``pile`` scene and LAMMPS's state after
200 steps to PATH (tests/data/lammps_granular_pile_200x200.npz, which
tests/test_lammps_granular.py compares against).

Exit status 0; 1 when the lammps module cannot be imported by --lammps-python.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CHECKPOINTS = (1, 10, 50, 100, 200)
SCENES = ("one-disc", "two-disc", "pile-undamped", "pile")
PILE_N, PILE_SEED, PILE_SETTLE = 200, 0, 10000


# --------------------------------------------------------------------------- scenes

def _scene_dict(x, v, omega, m, r, K, C, MU, KT, CT, dt, walls=None, KTW=None,
                gravity=(0.0, 0.0)) -> dict:
    """The arrays and constants both codes take (what the .npz holds)."""
    d = dict(x=np.asarray(x, np.float64), v=np.asarray(v, np.float64),
             omega=np.asarray(omega, np.float64), mass=np.asarray(m, np.float64),
             radius=np.asarray(r, np.float64), K=float(K), C=float(C), MU=float(MU),
             KT=float(KT), CT=float(CT), dt=float(dt), gravity=np.asarray(gravity, np.float64))
    if walls is not None:
        d["walls"] = np.asarray(walls, np.float64)
        d["KTW"] = float(KTW)
    return d


def make_scene(name: str) -> dict:
    """The comparison scene ``name`` as a dict of arrays and constants."""
    if name == "one-disc":
        K, m, r = 1e4, 2.0, 0.2
        C = 20.0
        return _scene_dict([[5.0, r - 0.002]], [[0.7, -0.2]], [-3.0], [m], [r], K, C, 0.5,
                           2.0 * K / 7.0, 0.5 * C, 1e-4, walls=(0.0, 0.0, 10.0, 10.0, K),
                           KTW=2.0 * K / 7.0, gravity=(0.0, -9.81))
    if name == "two-disc":
        K, C = 1e4, 10.0
        return _scene_dict([[0.0, 0.0], [0.95, 0.2]], [[0.5, 0.3], [-0.4, -0.6]], [2.0, -5.0],
                           [1.0, 1.5], [0.5, 0.55], K, C, 0.5, 2.0 * K / 7.0, 0.5 * C, 1e-4)
    if name in ("pile", "pile-undamped"):
        d = settled_pile()
        if name == "pile-undamped":
            d["C"] = 0.0
            d["CT"] = 0.0
        return d
    raise ValueError(f"unknown scene {name!r} (known: {', '.join(SCENES)})")


def settled_pile() -> dict:
    """generate.pile(200, seed=0, closed_top=True) with friction 0.5, settled by
    pycollide for PILE_SETTLE steps: the comparison's initial state (seeded and
    bitwise reproducible for a given build, on any thread count)."""
    import pycollide as pc
    from pycollide import generate

    base = generate.pile(PILE_N, seed=PILE_SEED, closed_top=True, steps=0)
    scene = base.replace(friction=pc.Friction(0.5))
    mu, kt, ct, wkt = scene.friction.resolved(scene.contact, scene.walls.stiffness)
    sim = pc.Simulation(scene, threads=1)
    sim.step(PILE_SETTLE)
    w = scene.walls
    return _scene_dict(sim.positions, sim.velocities, sim.angular_velocities, scene.masses,
                       scene.radii, scene.contact.stiffness, scene.contact.damping, mu, kt, ct,
                       scene.dt, walls=(w.xmin, w.ymin, w.xmax, w.ymax, w.stiffness), KTW=wkt,
                       gravity=scene.gravity)


def pycollide_scene(d: dict):
    """The dict as a pycollide.Scene (velocity Verlet)."""
    import pycollide as pc

    walls = None
    if "walls" in d:
        xmin, ymin, xmax, ymax, kw = (float(c) for c in d["walls"])
        walls = pc.Walls(xmin, ymin, xmax, ymax, kw)
        if float(d["KTW"]) != float(d["KT"]) and float(d["KTW"]) != 2.0 * kw / 7.0:
            raise ValueError("pycollide's walls take KT = 2 K_wall / 7 or the pairs' KT")
    g = tuple(float(c) for c in d["gravity"])
    friction = pc.Friction(float(d["MU"]), float(d["KT"]), float(d["CT"]))
    if walls is not None and float(d["KTW"]) == 2.0 * walls.stiffness / 7.0 \
            and float(d["KT"]) == 2.0 * float(d["K"]) / 7.0:
        # the default (KT None) gives the walls 2/7 of their own K
        friction = pc.Friction(float(d["MU"]), None, float(d["CT"]))
    scene = pc.Scene(positions=d["x"], velocities=d["v"], masses=d["mass"], radii=d["radius"],
                     dt=float(d["dt"]), steps=0, integrator="velocity-verlet",
                     contact=pc.Contact(float(d["K"]), float(d["C"])), walls=walls,
                     gravity=g if any(g) else None, friction=friction,
                     angular_velocities=d["omega"])
    mu, kt, ct, wkt = scene.friction.resolved(scene.contact, walls.stiffness if walls else None)
    assert (mu, kt, ct) == (float(d["MU"]), float(d["KT"]), float(d["CT"]))
    assert walls is None or wkt == float(d["KTW"])
    return scene


def run_pycollide(d: dict, checkpoints=CHECKPOINTS, threads=1, lammps_arms=True) -> dict:
    """{k: (x, v, omega)} after k steps, one Simulation stepped from one
    checkpoint to the next; ``lammps_arms``: a pair's v_c with the full radii,
    as LAMMPS (``Engine.use_lammps_lever_arms``), else section 7's arms."""
    import pycollide as pc

    sim = pc.Simulation(pycollide_scene(d), threads=threads)
    if lammps_arms:
        sim._engine.use_lammps_lever_arms()
    out, done = {}, 0
    for k in checkpoints:
        sim.step(k - done)
        done = k
        out[k] = (sim.positions.copy(), sim.velocities.copy(), sim.angular_velocities.copy())
    return out


# --------------------------------------------------------------------------- LAMMPS side

def _peer_main(inp: str, outp: str) -> None:
    """In --lammps-python: run the scene of inp for each checkpoint, write outp."""
    sys.path.insert(0, str(ROOT / "tools"))
    from peers import lammps_granular as lg

    d = dict(np.load(inp))
    res = {}
    for k in (int(s) for s in d["checkpoints"]):
        walls = tuple(float(c) for c in d["walls"]) if "walls" in d else None
        r = lg.run(d["x"], d["v"], d["omega"], d["mass"], d["radius"], K=float(d["K"]),
                   C=float(d["C"]), MU=float(d["MU"]), KT=float(d["KT"]), CT=float(d["CT"]),
                   dt=float(d["dt"]), steps=k, walls=walls,
                   KTW=float(d["KTW"]) if "KTW" in d else None,
                   gravity=tuple(float(c) for c in d["gravity"]))
        for key in ("x", "v", "omega"):
            res[f"{key}_{k}"] = r[key]
    res["version"] = np.array(lg.version())
    np.savez(outp, **res)


def run_lammps(d: dict, checkpoints=CHECKPOINTS, python=None) -> tuple[dict, str]:
    """({k: (x, v, omega)}, LAMMPS's version) from a subprocess in ``python``."""
    python = python or sys.executable
    with tempfile.TemporaryDirectory(prefix="cmp-lmp-") as tmp:
        inp, outp = os.path.join(tmp, "in.npz"), os.path.join(tmp, "out.npz")
        np.savez(inp, checkpoints=np.asarray(checkpoints), **d)
        env = dict(os.environ)
        lib = str(Path(python).resolve().parent.parent / "lib")
        env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"]
                                        if env.get("LD_LIBRARY_PATH") else "")
        proc = subprocess.run([python, str(Path(__file__).resolve()), "--peer", inp, outp],
                              env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"the LAMMPS run failed:\n{proc.stdout}{proc.stderr}")
        r = np.load(outp)
        return ({k: (r[f"x_{k}"], r[f"v_{k}"], r[f"omega_{k}"]) for k in checkpoints},
                str(r["version"]))


# --------------------------------------------------------------------------- driver

def compare(name: str, python=None, threads=1) -> list[tuple]:
    """Rows (step, then max |dx|, |dv|, |dw| against LAMMPS with LAMMPS's lever
    arms, then the same with section 7's), LAMMPS's version, the scene dict."""
    d = make_scene(name)
    pyc = run_pycollide(d, threads=threads, lammps_arms=True)
    own = run_pycollide(d, threads=threads, lammps_arms=False)
    lmp, version = run_lammps(d, python=python)
    rows = []
    for k in CHECKPOINTS:
        row = [k]
        for run in (pyc, own):
            (xa, va, wa), (xb, vb, wb) = run[k], lmp[k]
            row += [float(np.max(np.abs(xa - xb))), float(np.max(np.abs(va - vb))),
                    float(np.max(np.abs(wa - wb)))]
        rows.append(tuple(row))
    return rows, version, d


def write_reference(path: str, python=None) -> None:
    """The pile scene and LAMMPS's state after 200 steps, for the tests."""
    d = make_scene("pile")
    lmp, version = run_lammps(d, checkpoints=(200,), python=python)
    x, v, w = lmp[200]
    np.savez_compressed(path, x0=d["x"], v0=d["v"], omega0=d["omega"], mass=d["mass"],
                        radius=d["radius"], K=d["K"], C=d["C"], MU=d["MU"], KT=d["KT"],
                        CT=d["CT"], KTW=d["KTW"], dt=d["dt"], walls=d["walls"],
                        gravity=d["gravity"], steps=200, x=x, v=v, omega=w,
                        lammps=np.array(version))
    print(f"wrote {path} ({version})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="all")
    ap.add_argument("--lammps-python", default=None,
                    help="the interpreter that has the lammps module (default: this one)")
    ap.add_argument("--threads", type=int, default=1, help="pycollide's threads (1)")
    ap.add_argument("--write-reference", default=None, metavar="NPZ")
    ap.add_argument("--peer", nargs=2, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.peer:
        _peer_main(*a.peer)
        return 0
    if a.write_reference:
        write_reference(a.write_reference, a.lammps_python)
        return 0
    names = SCENES if a.scenes == "all" else [s.strip() for s in a.scenes.split(",")]
    for name in names:
        rows, version, d = compare(name, a.lammps_python, a.threads)
        size = float(np.ptp(d["walls"][[0, 2]])) if "walls" in d else float(np.ptp(d["x"]))
        print(f"{name}: N = {len(d['x'])}, dt = {d['dt']:g}, K = {d['K']:g}, C = {d['C']:g}, "
              f"MU = {d['MU']:g}, KT = {d['KT']:g}, CT = {d['CT']:g} (against {version}; "
              f"box width {size:g})")
        print("         LAMMPS's lever arms in v_c          section 7's lever arms in v_c")
        print("   step   max|dx|     max|dv|     max|dw|     max|dx|     max|dv|     max|dw|")
        for k, *diffs in rows:
            print(f"  {k:5d}" + "".join(f"   {e:.3e}" for e in diffs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
