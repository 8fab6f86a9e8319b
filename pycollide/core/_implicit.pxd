from libc.stdint cimport int64_t
from ._system cimport Grid, NList, System
from ._skin cimport SkinClimb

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
    int64_t solves       # CG solves (one per linearised step, one per Newton iteration)
    # the Newton solve of implicit-euler (implicit_newton_step); all (2n)
    double *xn           # positions at the start of the step
    double *vn           # velocities at the start of the step
    double *u            # the iterate's displacement x - x_n (unwrapped)
    double *ut           # a line-search trial displacement
    double newton_tol    # converged when max |Newton step| <= newton_tol (length units)
    int64_t newton_maxiter
    int64_t newton_last, newton_total, newton_max, newton_unconverged
    int64_t backtracks   # line-search halvings, all steps
    int64_t ls_failures  # steps whose line search found no decrease (stopped there)
    int64_t inner_builds # list rebuilds at Newton iterates or trials
    int64_t steps        # implicit steps taken
    int64_t step_cg      # CG iterations of the last step, all its solves
    int64_t step_cg_max  # the most CG iterations of one step
    double last_step     # max |Newton step| of the last iteration of the last step

cdef int implicit_init(ImplicitWork *w, int64_t n) noexcept nogil
cdef void implicit_free(ImplicitWork *w) noexcept nogil
cdef int implicit_euler_step(System *s, NList *nl, ImplicitWork *w, double h,
                             int nthreads) noexcept nogil
cdef int implicit_newton_step(System *s, NList *nl, Grid *g, SkinClimb *climb, ImplicitWork *w,
                              double h, int nthreads) noexcept nogil
