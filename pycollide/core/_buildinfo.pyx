"""How the kernels were built: OpenMP on or off, SSE2 loops on or off, thread counts."""
from ._openmp_helpers cimport PYC_HAVE_OPENMP, omp_get_max_threads, omp_get_num_procs


def openmp_enabled():
    """True when the extension was compiled with OpenMP."""
    return bool(PYC_HAVE_OPENMP)


def max_threads():
    """Threads a parallel region uses by default (OMP_NUM_THREADS, else all cores)."""
    return int(omp_get_max_threads())


def num_procs():
    return int(omp_get_num_procs())


cdef extern from "_select.h":
    int PYC_SSE2


def simd_enabled():
    """True when the hand-written SSE2 loops were built (False: every loop is its
    scalar twin, e.g. a build with PYCOLLIDE_NO_SIMD=1)."""
    return bool(PYC_SSE2)
