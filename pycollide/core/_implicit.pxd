from libc.stdint cimport int64_t
from ._system cimport NList, System

ctypedef struct ImplicitWork:
    # buffers of the linearised backward-Euler step; all (2n) unless noted
    int64_t n
    double *b
    double *r
    double *z
    double *p
    double *ap
    double *dv
    double *pre          # (3n) inverse of the 2x2 diagonal block per particle: a, b, c
    double *wdiag        # (2n) wall stiffness on the xx and yy diagonal
    double *nrm          # (2 * capacity) contact normal per neighbour entry, 0 when not touching
    int64_t ncap
    double *partial      # (nblocks) dot-product partial sums, fixed blocks
    int64_t nblocks
    double tol
    int64_t maxiter
    int64_t last_iters
    int64_t total_iters
    int64_t max_iters
    int64_t unconverged
    double last_residual

cdef int implicit_init(ImplicitWork *w, int64_t n) noexcept nogil
cdef void implicit_free(ImplicitWork *w) noexcept nogil
cdef int implicit_euler_step(System *s, NList *nl, ImplicitWork *w, double h,
                             int nthreads) noexcept nogil
