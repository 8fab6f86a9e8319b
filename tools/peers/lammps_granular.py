"""LAMMPS peer for frictional scenes (``lammps[mpi]``, GRANULAR package).

The law of docs/format.md section 7 as a LAMMPS input:

    units lj, dimension 2, atom_style sphere, comm_modify vel yes
    pair_style granular
    pair_coeff * * hooke K C tangential linear_history KT CT/C MU damping velocity
    fix wall/gran granular hooke KW C tangential linear_history KTW CT/C MU damping velocity
        xplane XMIN XMAX  and  yplane YMIN YMAX          (a walled box)
    fix nve/sphere disc (velocity Verlet with I = m r^2 / 2), fix enforce2d
    fix gravity G vector GX GY 0

``CT/C`` because LAMMPS's tangential damping is a multiple of the normal one
(``x_gamma,t``); a scene with C = 0 and CT > 0 has no LAMMPS equivalent and is
refused.  Fixed discs are left out of the integrating group.  One MPI rank, no
OpenMP (``pair_style granular`` has no ``/omp`` variant in the wheel).

Two diagnostics outside the law, for tools/repose.py's pours (``Simulation``
and ``_setup`` only): ``rotation=False`` integrates with ``fix nve``, so that
the discs never turn; ``rolling=(K_ROLL, GAMMA_ROLL, MU_ROLL)`` appends
``rolling sds K_ROLL GAMMA_ROLL MU_ROLL`` to the pair and wall laws, a
resistance to rolling.

``run(...)`` returns a dict with the final ``x`` (N, 2), ``v`` (N, 2),
``omega`` (N,) and ``seconds``, the wall time of ``run steps`` (includes
LAMMPS's setup: first neighbour build and force evaluation).

The wheel's liblammps links libmpi.so.12 from the ``mpich`` wheel in
``<venv>/lib``; it is preloaded here (as in ``lammps_gas``).
"""
from __future__ import annotations

import ctypes
import time

import numpy as np

NAME = "lammps-granular"
THREADS_KNOB = False     # pair_style granular has no /omp variant

from .lammps_gas import _lammps_pkg, _preload_mpi   # (ImportError without the wheel)


def version() -> str:
    _preload_mpi()
    lmp = _lammps_pkg.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    v = lmp.version()
    lmp.close()
    return f"LAMMPS {v}"


def _damping_ratio(C: float, CT: float) -> float:
    if C == 0.0:
        if CT != 0.0:
            raise ValueError("LAMMPS's tangential damping is CT/C times the normal one: "
                             "C = 0 with CT > 0 has no LAMMPS equivalent")
        return 0.0
    return CT / C


def _setup(x, v, omega, mass, radius, *, K, C, MU, KT, CT, dt, walls=None, KTW=None,
           gravity=(0.0, 0.0), fixed=None, skin=None, periodic=None, rotation=True,
           rolling=None):
    """An open LAMMPS instance holding the scene, ready to ``run``: (lmp, n).  The
    arguments are :func:`run`'s.  rotation False: ``fix nve`` instead of ``nve/sphere disc``,
    so that the discs never turn (omega stays as given, the torques act on nothing) -- not
    the law of docs/format.md, a diagnostic of what rolling does.  rolling (K_ROLL,
    GAMMA_ROLL, MU_ROLL): resistance to rolling on every contact, pairs and walls
    (LAMMPS's ``rolling sds``: a spring K_ROLL [N/m] and dashpot GAMMA_ROLL [N s/m] on the
    contact points' relative rolling displacement, its force capped at MU_ROLL |F_n|,
    torque arm the reduced radius) -- not the law of docs/format.md either, the
    diagnostic of what resisting rolling does."""
    if rolling is not None and not rotation:
        raise ValueError("resistance to rolling needs discs that turn (rotation=True)")
    if walls is not None and periodic is not None:
        raise ValueError("walls and a periodic box together are not supported")
    if walls is not None and not all(np.isfinite(float(c)) for c in
                                     (walls[0], walls[1], walls[2], walls[4])):
        raise ValueError("only a wall's YMAX may be inf (no top wall)")
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    v = np.asarray(v, dtype=np.float64)
    omega = np.asarray(omega, dtype=np.float64).reshape(n)
    mass = np.asarray(mass, dtype=np.float64).reshape(n)
    radius = np.asarray(radius, dtype=np.float64).reshape(n)
    fixed = np.zeros(n, bool) if fixed is None else np.asarray(fixed, bool).reshape(n)
    xgt = _damping_ratio(float(C), float(CT))
    rmax = float(radius.max())
    skin = 0.3 * 2.0 * rmax if skin is None else float(skin)
    open_top = False
    if periodic is not None:
        box = tuple(float(b) for b in (periodic[0], periodic[2], periodic[1], periodic[3]))
        boundary = "p p p"
    elif walls is not None:
        xmin, ymin, xmax, ymax, KW = (float(w) for w in walls)
        pad = 2.0 * rmax + skin
        open_top = not np.isfinite(ymax)
        top = float(x[:, 1].max()) + pad if open_top else ymax + pad
        box = (xmin - pad, xmax + pad, ymin - pad, top)
        boundary = "f fm p" if open_top else "f f p"
    else:
        lo = x.min(axis=0) - 50.0 * rmax
        hi = x.max(axis=0) + 50.0 * rmax
        box = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
        boundary = "m m p"

    _preload_mpi()
    lmp = _lammps_pkg.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    cmds = f"""
        units lj
        dimension 2
        boundary {boundary}
        atom_style sphere
        atom_modify map array
        comm_modify vel yes
        region box block {box[0]!r} {box[1]!r} {box[2]!r} {box[3]!r} -0.5 0.5
        create_box 1 box
        """
    for line in cmds.strip().splitlines():
        lmp.command(line.strip())
    xyz = np.zeros((n, 3))
    xyz[:, :2] = x
    vxyz = np.zeros((n, 3))
    vxyz[:, :2] = v
    made = lmp.create_atoms(n, np.arange(1, n + 1).tolist(), [1] * n, xyz.ravel().tolist(),
                            vxyz.ravel().tolist())
    if made != n:
        raise RuntimeError(f"LAMMPS created {made} of {n} atoms")
    lmp.scatter_atoms("radius", 1, 1, (ctypes.c_double * n)(*radius))
    lmp.scatter_atoms("rmass", 1, 1, (ctypes.c_double * n)(*mass))
    om = np.zeros((n, 3))
    om[:, 2] = omega
    lmp.scatter_atoms("omega", 1, 3, (ctypes.c_double * (3 * n))(*om.ravel()))

    roll = ("" if rolling is None else
            " rolling sds " + " ".join(repr(float(c)) for c in rolling))
    law = (f"hooke {float(K)!r} {float(C)!r} tangential linear_history {float(KT)!r} "
           f"{xgt!r} {float(MU)!r} damping velocity{roll}")
    lines = [
        "pair_style granular",
        f"pair_coeff * * {law}",
        f"neighbor {skin!r} bin",
        "neigh_modify every 1 delay 0 check yes",
        f"timestep {float(dt)!r}",
    ]
    mobile = np.flatnonzero(~fixed) + 1
    if len(mobile) == n:
        lines.append("group mobile union all")
    elif len(mobile):
        lines.append("group mobile id " + " ".join(str(i) for i in mobile))
    else:
        lines.append("group mobile empty")
    lines.append("fix move mobile " + ("nve/sphere disc" if rotation else "nve"))
    lines.append("fix flat all enforce2d")
    if walls is not None:
        ktw = 2.0 * KW / 7.0 if KTW is None else float(KTW)     # (pycollide's rounding)
        wlaw = (f"hooke {KW!r} {float(C)!r} tangential linear_history {ktw!r} {xgt!r} "
                f"{float(MU)!r} damping velocity{roll}")
        lines.append(f"fix wx mobile wall/gran granular {wlaw} xplane {xmin!r} {xmax!r}")
        lines.append(f"fix wy mobile wall/gran granular {wlaw} yplane {ymin!r} "
                     f"{'NULL' if open_top else repr(ymax)}")
    gx, gy = (float(c) for c in gravity)
    g = float(np.hypot(gx, gy))
    if g > 0:
        lines.append(f"fix grav mobile gravity {g!r} vector {gx / g!r} {gy / g!r} 0.0")
    for line in lines:
        lmp.command(line)
    return lmp, n


def _gather(lmp, n):
    """x (n, 2), v (n, 2), omega (n,) in user order (ids 1..n)."""
    xf = np.ctypeslib.as_array(lmp.gather_atoms("x", 1, 3)).reshape(n, 3)[:, :2].copy()
    vf = np.ctypeslib.as_array(lmp.gather_atoms("v", 1, 3)).reshape(n, 3)[:, :2].copy()
    wf = np.ctypeslib.as_array(lmp.gather_atoms("omega", 1, 3)).reshape(n, 3)[:, 2].copy()
    return xf, vf, wf


def _one_thread(threads) -> None:
    if int(threads) != 1:
        raise ValueError("pair_style granular runs on one thread (no /omp variant)")


def run(x, v, omega, mass, radius, *, K, C, MU, KT, CT, dt, steps,
        walls=None, KTW=None, gravity=(0.0, 0.0), fixed=None, skin=None,
        threads=1, periodic=None) -> dict:
    """Run the scene in LAMMPS.

    x, v: (N, 2) float64; omega, mass, radius: (N,) float64; fixed: (N,) bool
    or None.  walls: (XMIN, YMIN, XMAX, YMAX, KW) or None (open space); YMAX
    may be inf (no top wall: ``yplane YMIN NULL``, the box grows upwards with
    the discs).
    KTW: the walls' tangential stiffness (default 2/7 KW, as docs/format.md).
    periodic: (XMIN, YMIN, XMAX, YMAX) a periodic box (``boundary p p p``;
    not with walls), positions wrapped into it on return.
    skin: neighbour skin (default 0.3 x the largest diameter).
    threads: must be 1 (``pair_style granular`` has no OpenMP variant).
    """
    _one_thread(threads)
    lmp, n = _setup(x, v, omega, mass, radius, K=K, C=C, MU=MU, KT=KT, CT=CT, dt=dt,
                    walls=walls, KTW=KTW, gravity=gravity, fixed=fixed, skin=skin,
                    periodic=periodic)
    t0 = time.perf_counter()
    lmp.command(f"run {int(steps)}")
    seconds = time.perf_counter() - t0
    xf, vf, wf = _gather(lmp, n)
    lmp.close()
    return {"x": xf, "v": vf, "omega": wf, "seconds": seconds}


class Simulation:
    """A LAMMPS run kept open, stepped in chunks: the part of
    :class:`pycollide.Simulation` that tools/repose.py's pour uses (``step``,
    ``positions``, ``velocities``, ``spins``, ``translate``, ``kinetic``).  Arguments as
    :func:`run`'s, one thread.

    Each ``step(k)`` is a LAMMPS ``run k``; the runs after the first skip LAMMPS's setup
    (``pre no``) unless ``translate`` moved discs since the last one, so that a chunked
    run is one trajectory except at the moves (a setup re-evaluates the forces from the
    current histories, which changes the last bits of the step after it)."""

    def __init__(self, x, v, omega, mass, radius, threads=1, **law):
        _one_thread(threads)
        self._lmp, self._n = _setup(x, v, omega, mass, radius, **law)
        fixed = law.get("fixed")
        self._fixed = np.zeros(self._n, bool) if fixed is None else np.asarray(fixed, bool)
        if self._fixed.any() and not self._fixed.all():
            # (fixed discs never move: their pairs with each other are left out)
            self._lmp.command("group frozen subtract all mobile")
            self._lmp.command("neigh_modify exclude group frozen frozen")
        self._mass = np.asarray(mass, np.float64)
        self._inertia = 0.5 * self._mass * np.asarray(radius, np.float64) ** 2
        self._setup_needed = True
        self._state = None

    def step(self, k: int) -> None:
        self._lmp.command(f"run {int(k)}" + ("" if self._setup_needed else " pre no post no"))
        self._setup_needed = False
        self._state = None

    def _get(self):
        if self._state is None:
            self._state = _gather(self._lmp, self._n)
        return self._state

    @property
    def positions(self):
        return self._get()[0]

    @property
    def velocities(self):
        return self._get()[1]

    @property
    def spins(self):
        return self._get()[2]

    def kinetic(self) -> float:
        """The moving discs' kinetic energy, rotation included [J]."""
        _, v, w = self._get()
        m = ~self._fixed
        return float(0.5 * np.sum(self._mass[m] * np.sum(v[m] ** 2, axis=1))
                     + 0.5 * np.sum(self._inertia[m] * w[m] ** 2))

    def translate(self, indices, offset) -> None:
        """Move discs by ``offset`` (dx, dy) [m], keeping their velocities, spins and
        contact histories (``displace_atoms``).  ``indices``: the discs' numbers (int
        array-like (k,), each in 0..n-1) or a bool mask (n,), as
        :meth:`pycollide.Simulation.translate` takes them, checked by its own check
        (imported here, so that :func:`run` does not need pycollide)."""
        from pycollide.simulation import _disc_indices
        ids = _disc_indices(indices, self._n) + 1
        if len(ids) == 0:
            return
        self._lmp.command("group moved id " + " ".join(str(i) for i in ids))
        dx, dy = (float(c) for c in offset)
        self._lmp.command(f"displace_atoms moved move {dx!r} {dy!r} 0.0 units box")
        self._lmp.command("group moved delete")
        self._setup_needed = True
        self._state = None

    def close(self) -> None:
        self._lmp.close()
