# One OpenMP shim for every kernel module (after scikit-learn's _openmp_helpers):
# without OpenMP the same names exist and report a single thread.
from libc.stdint cimport int64_t

cdef extern from "_omp.h" nogil:
    int PYC_HAVE_OPENMP
    int omp_get_max_threads()
    int omp_get_num_procs()
    int omp_get_thread_num()
    void omp_set_num_threads(int n)
    double omp_get_wtime()
    int64_t pyc_atomic_fetch_add(int64_t *p, int64_t v)
