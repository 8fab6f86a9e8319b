/* OpenMP shim: the package builds and runs (serially) without OpenMP.
 * PYCOLLIDE_OPENMP is defined by setup.py after a compile-and-link probe. */
#ifndef PYCOLLIDE_OMP_H
#define PYCOLLIDE_OMP_H
#include <stdint.h>
#if defined(_OPENMP) && PYCOLLIDE_OPENMP
#include <omp.h>
#define PYC_HAVE_OPENMP 1
#else
#include <time.h>
#define PYC_HAVE_OPENMP 0
static inline int omp_get_max_threads(void) { return 1; }
static inline int omp_get_num_procs(void) { return 1; }
static inline int omp_get_thread_num(void) { return 0; }
static inline void omp_set_num_threads(int n) { (void)n; }
static inline double omp_get_wtime(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
#endif
/* Integer atomics (used only where the *result* does not depend on the order,
 * e.g. bucket counts, or where the order is canonicalised afterwards). */
static inline int64_t pyc_atomic_fetch_add(int64_t *p, int64_t v) {
    return __atomic_fetch_add(p, v, __ATOMIC_RELAXED);
}
#endif
