"""LAMMPS peer (the ``lammps`` wheel, ``lammps[mpi]``): the same scene as a LAMMPS input.

    units lj, dimension 2, boundary p p p, atom_style atomic, fix enforce2d
    pair_style harmonic/cut, pair_coeff * * 500 1.0     # E = K/2 (1 - r)^2, F = K (1 - r)
    neighbor 0.3 bin, neigh_modify every 1 delay 0 check yes
    fix nve (velocity Verlet), timestep 1e-3

One MPI rank (no mpirun).  threads > 1 uses the OPENMP package
(``-sf omp -pk omp T``, styles ``harmonic/cut/omp``, ``nve/omp``) when the wheel
has it; threads == 1 runs the plain styles.  The atoms are created through the
library interface outside the clock; ``seconds`` is the wall time of
``run steps``, which includes LAMMPS's setup (first neighbour build and force
evaluation); warm-up: a ``run 0`` before it (no JIT; this starts the OpenMP
threads; no step is taken).  The energy is LAMMPS's own
(``compute ke`` + thermo ``pe`` with ``thermo_modify norm no``) at the last step.

The wheel's liblammps links libmpi.so.12 from the ``mpich`` wheel, which lives
in ``<venv>/lib``: that is put on the library path by preloading it here.
"""
from __future__ import annotations

import ctypes
import glob
import os
import sys
import time

import numpy as np

from . import DT, K, MASS, RADIUS, SKIN, wrap

NAME = "lammps"

try:
    import lammps as _lammps_pkg
except ImportError as _err:
    raise ImportError(f"lammps is not installed ({_err})") from None


def _preload_mpi() -> None:
    for d in (os.path.join(sys.prefix, "lib"), *os.environ.get("LD_LIBRARY_PATH", "").split(":")):
        for lib in sorted(glob.glob(os.path.join(d, "libmpi.so.12*"))):
            try:
                ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
                return
            except OSError:
                pass


def _new(threads: int):
    _preload_mpi()
    args = ["-screen", "none", "-log", "none", "-nocite"]
    if threads > 1 and has_openmp():
        args += ["-sf", "omp", "-pk", "omp", str(int(threads))]
    return _lammps_pkg.lammps(cmdargs=args)


_OPENMP = None


def has_openmp() -> bool:
    global _OPENMP
    if _OPENMP is None:
        _preload_mpi()
        lmp = _lammps_pkg.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
        _OPENMP = bool(lmp.has_package("OPENMP") and lmp.has_style("pair", "harmonic/cut/omp"))
        lmp.close()
    return _OPENMP


def version() -> str:
    _preload_mpi()
    lmp = _lammps_pkg.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    v = lmp.version()
    lmp.close()
    return f"LAMMPS {v}" + (" with OPENMP" if has_openmp() else " without OPENMP")


def init(threads: int) -> None:
    has_openmp()


def run(x0, v0, L, steps, threads=1):
    n = len(x0)
    L = float(L)
    lmp = _new(int(threads))
    for line in f"""
        units lj
        dimension 2
        boundary p p p
        atom_style atomic
        atom_modify map array
        region box block 0 {L!r} 0 {L!r} -0.5 0.5
        create_box 1 box
        mass 1 {MASS!r}
        """.strip().splitlines():
        lmp.command(line.strip())
    xyz = np.zeros((n, 3))
    xyz[:, :2] = wrap(np.array(x0, dtype=np.float64), L)
    vxyz = np.zeros((n, 3))
    vxyz[:, :2] = v0
    made = lmp.create_atoms(n, np.arange(1, n + 1).tolist(), [1] * n, xyz.ravel().tolist(),
                            vxyz.ravel().tolist())
    if made != n:
        raise RuntimeError(f"LAMMPS created {made} of {n} atoms")
    for line in f"""
        pair_style harmonic/cut
        pair_coeff * * {0.5 * K!r} {2.0 * RADIUS!r}
        neighbor {SKIN!r} bin
        neigh_modify every 1 delay 0 check yes
        fix 1 all nve
        fix 2 all enforce2d
        timestep {DT!r}
        compute myke all ke
        thermo_style custom step pe c_myke
        thermo_modify norm no
        thermo 0
        """.strip().splitlines():
        lmp.command(line.strip())
    lmp.command("run 0")            # warm-up: starts the OpenMP threads, builds the list once
    t0 = time.perf_counter()
    lmp.command(f"run {int(steps)}")
    seconds = time.perf_counter() - t0
    thermo = lmp.last_thermo()
    e = float(thermo["PotEng"]) + float(thermo["c_myke"])
    x = np.ctypeslib.as_array(lmp.gather_atoms("x", 1, 3)).reshape(n, 3)[:, :2].copy()
    v = np.ctypeslib.as_array(lmp.gather_atoms("v", 1, 3)).reshape(n, 3)[:, :2].copy()
    lmp.close()
    return wrap(x, L), v, e, seconds
