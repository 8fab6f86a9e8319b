"""How the kernels were built: OpenMP on or off, thread counts."""
from ._openmp_helpers cimport PYC_HAVE_OPENMP, omp_get_max_threads, omp_get_num_procs


def openmp_enabled():
    """True when the extension was compiled with OpenMP."""
    return bool(PYC_HAVE_OPENMP)


def max_threads():
    """Threads a parallel region uses by default (OMP_NUM_THREADS, else all cores)."""
    return int(omp_get_max_threads())


def num_procs():
    return int(omp_get_num_procs())
