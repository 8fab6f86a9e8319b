# cython: language_level=3
"""Linearised backward Euler (Baraff & Witkin 1998), matrix-free PCG.

One Newton step per time step:

    (M - h dF/dv - h^2 dF/dx) dv = h (F + h dF/dx v),   v' = v + dv,   x' = x + h v'

The contact Jacobian keeps only the normal part of each pair (K n n^T for the
stiffness, C n n^T for the damping) and drops the geometric term
K delta/d (I - n n^T): what is left is a sum of positive semi-definite blocks,
so the system matrix is symmetric positive definite (M > 0) and conjugate
gradients always converge.  Walls contribute K_w n n^T and C n n^T on the
diagonal.  Fixed particles are rows of the identity with a zero right-hand
side: their dv stays exactly 0.

Determinism: the matrix-vector product is a per-particle gather in neighbour
order; dot products are summed in fixed blocks of BLOCK entries (in parallel)
and then the block sums in order, over the user's particle numbering -- the
same result for every thread count and every memory order.
The preconditioner is the inverse of each particle's 2x2 diagonal block.
"""
from cython.parallel cimport prange
from libc.math cimport sqrt
from libc.stdint cimport int32_t, int64_t
from libc.string cimport memset

cdef extern from "laws/laws.h" nogil:
    double pyc_law_stiffness(int law, double K, double delta)

cdef extern from "_mem.h" nogil:
    # malloc / realloc / free: big buffers mapped with advice for transparent huge pages
    void *pyc_malloc(size_t nbytes)
    void *pyc_realloc(void *p, size_t nbytes)
    void pyc_free(void *p)

from ._system cimport NList, System, min_image, pair_overlap, wall_overlaps, PYC_OK, PYC_ENOMEM
from ._forces cimport compute_forces

cdef enum:
    BLOCK = 2048


cdef int implicit_init(ImplicitWork *w, int64_t n) noexcept nogil:
    cdef int64_t m = 2 * n + 2
    w.n = n
    w.b = <double*>pyc_malloc(m * sizeof(double))
    w.r = <double*>pyc_malloc(m * sizeof(double))
    w.z = <double*>pyc_malloc(m * sizeof(double))
    w.p = <double*>pyc_malloc(m * sizeof(double))
    w.ap = <double*>pyc_malloc(m * sizeof(double))
    w.dv = <double*>pyc_malloc(m * sizeof(double))
    w.wdiag = <double*>pyc_malloc(m * sizeof(double))
    w.pre = <double*>pyc_malloc((3 * n + 3) * sizeof(double))
    w.nblocks = (n + BLOCK - 1) // BLOCK + 1
    w.partial = <double*>pyc_malloc(w.nblocks * sizeof(double))
    w.nrm = NULL
    w.ncap = 0
    w.last_iters = w.total_iters = w.max_iters = w.unconverged = 0
    w.last_residual = 0.0
    if (w.b == NULL or w.r == NULL or w.z == NULL or w.p == NULL or w.ap == NULL
            or w.dv == NULL or w.wdiag == NULL or w.pre == NULL or w.partial == NULL):
        return PYC_ENOMEM
    return PYC_OK


cdef void implicit_free(ImplicitWork *w) noexcept nogil:
    pyc_free(w.b); pyc_free(w.r); pyc_free(w.z); pyc_free(w.p); pyc_free(w.ap); pyc_free(w.dv)
    pyc_free(w.wdiag); pyc_free(w.pre); pyc_free(w.partial); pyc_free(w.nrm)
    w.b = w.r = w.z = w.p = w.ap = w.dv = w.wdiag = w.pre = w.partial = w.nrm = NULL
    w.ncap = 0


cdef inline double _block_dot(const double *a, const double *b, const int32_t *inv,
                              int64_t lo, int64_t hi) noexcept nogil:
    # particles lo..hi-1 in the USER's numbering: the sum does not depend on
    # where the particles sit in memory (they are reordered by cell)
    cdef double acc = 0.0
    cdef int64_t u, i
    for u in range(lo, hi):
        i = inv[u]
        acc = acc + a[2 * i] * b[2 * i]
        acc = acc + a[2 * i + 1] * b[2 * i + 1]
    return acc


cdef double _dot(ImplicitWork *w, const double *a, const double *b, const int32_t *inv,
                 int nthreads) noexcept nogil:
    cdef int64_t n = w.n, nb = (n + BLOCK - 1) // BLOCK, blk
    cdef double acc = 0.0
    for blk in prange(nb, nogil=True, num_threads=nthreads, schedule='static'):
        w.partial[blk] = _block_dot(a, b, inv, blk * BLOCK, min((blk + 1) * BLOCK, n))
    for blk in range(nb):
        acc = acc + w.partial[blk]
    return acc


cdef inline void _normals(System *s, NList *nl, ImplicitWork *w, int64_t i) noexcept nogil:
    """Contact normal of each neighbour entry of i (0, 0 when not touching) and
    i's wall terms; the same test as the force kernel."""
    cdef int64_t k, j
    cdef double nx, ny, wxx = 0.0, wyy = 0.0
    cdef double dw[4]
    cdef int q
    for k in range(nl.start[i], nl.start[i + 1]):
        j = nl.idx[k]
        nx = ny = 0.0
        # the force kernel's contact test and normal (pycollide._system.pair_overlap)
        if not (pair_overlap(s, i, j, &nx, &ny) > 0.0):
            nx = ny = 0.0
        w.nrm[2 * k] = nx
        w.nrm[2 * k + 1] = ny
    if s.has_walls:
        wall_overlaps(s, i, dw)      # the force kernel's wall contacts
        for q in range(4):
            if dw[q] > 0.0:
                if q < 2:
                    wxx = wxx + 1.0
                else:
                    wyy = wyy + 1.0
    w.wdiag[2 * i] = wxx
    w.wdiag[2 * i + 1] = wyy


cdef inline void _apply(const System *s, const NList *nl, const ImplicitWork *w, int64_t i,
                        const double *p, double *y, double ck, double cw,
                        double scale_m) noexcept nogil:
    """y_i = (scale_m M + ck sum_j n n^T (p_i - p_j) + cw walls) for particle i.

    With scale_m = 1: the system matrix times p.  Fixed particles: identity."""
    cdef int64_t k, j
    cdef double nx, ny, proj, ax, ay
    if s.fixed[i]:
        y[2 * i] = p[2 * i]
        y[2 * i + 1] = p[2 * i + 1]
        return
    ax = 0.0
    ay = 0.0
    for k in range(nl.start[i], nl.start[i + 1]):
        nx = w.nrm[2 * k]
        ny = w.nrm[2 * k + 1]
        if nx == 0.0 and ny == 0.0:
            continue
        j = nl.idx[k]
        proj = nx * (p[2 * i] - p[2 * j]) + ny * (p[2 * i + 1] - p[2 * j + 1])
        ax = ax + proj * nx
        ay = ay + proj * ny
    y[2 * i] = scale_m * s.m[i] * p[2 * i] + ck * ax + cw * w.wdiag[2 * i] * p[2 * i]
    y[2 * i + 1] = scale_m * s.m[i] * p[2 * i + 1] + ck * ay + cw * w.wdiag[2 * i + 1] * p[2 * i + 1]


cdef inline void _rhs(System *s, NList *nl, ImplicitWork *w, int64_t i, double h,
                      double kk, double kw) noexcept nogil:
    # b_i = h (F_i + h (dF/dx v)_i); dF/dx v = -(K sum n n^T (v_i - v_j) + K_w walls v_i)
    cdef double jx, jy
    if s.fixed[i]:
        w.b[2 * i] = 0.0
        w.b[2 * i + 1] = 0.0
        return
    _apply(s, nl, w, i, s.v, w.ap, kk, kw, 0.0)      # ap used as scratch: -dF/dx v
    jx = w.ap[2 * i]
    jy = w.ap[2 * i + 1]
    w.b[2 * i] = h * (s.f[2 * i] - h * jx)
    w.b[2 * i + 1] = h * (s.f[2 * i + 1] - h * jy)


cdef inline void _precond_setup(System *s, NList *nl, ImplicitWork *w, int64_t i,
                                double ck, double cw) noexcept nogil:
    cdef int64_t k
    cdef double a, b, c, nx, ny, det
    if s.fixed[i]:
        w.pre[3 * i] = 1.0; w.pre[3 * i + 1] = 0.0; w.pre[3 * i + 2] = 1.0
        return
    a = s.m[i] + cw * w.wdiag[2 * i]
    c = s.m[i] + cw * w.wdiag[2 * i + 1]
    b = 0.0
    for k in range(nl.start[i], nl.start[i + 1]):
        nx = w.nrm[2 * k]
        ny = w.nrm[2 * k + 1]
        a = a + ck * nx * nx
        b = b + ck * nx * ny
        c = c + ck * ny * ny
    det = a * c - b * b
    w.pre[3 * i] = c / det
    w.pre[3 * i + 1] = -b / det
    w.pre[3 * i + 2] = a / det


cdef inline void _precond(const ImplicitWork *w, int64_t i) noexcept nogil:
    w.z[2 * i] = w.pre[3 * i] * w.r[2 * i] + w.pre[3 * i + 1] * w.r[2 * i + 1]
    w.z[2 * i + 1] = w.pre[3 * i + 1] * w.r[2 * i] + w.pre[3 * i + 2] * w.r[2 * i + 1]


cdef inline void _update_x_r(ImplicitWork *w, int64_t k, double alpha) noexcept nogil:
    w.dv[k] = w.dv[k] + alpha * w.p[k]
    w.r[k] = w.r[k] - alpha * w.ap[k]


cdef inline void _update_p(ImplicitWork *w, int64_t k, double beta) noexcept nogil:
    w.p[k] = w.z[k] + beta * w.p[k]


cdef inline void _finish(System *s, ImplicitWork *w, int64_t i, double h) noexcept nogil:
    s.v[2 * i] = s.v[2 * i] + w.dv[2 * i]
    s.v[2 * i + 1] = s.v[2 * i + 1] + w.dv[2 * i + 1]
    s.x[2 * i] = s.x[2 * i] + h * s.v[2 * i]
    s.x[2 * i + 1] = s.x[2 * i + 1] + h * s.v[2 * i + 1]


cdef int implicit_euler_step(System *s, NList *nl, ImplicitWork *w, double h,
                             int nthreads) noexcept nogil:
    """Velocities and positions after one linearised backward-Euler step.

    s.f must hold F(x, v) and nl must be valid for x.  Positions are not
    wrapped here (the caller does it)."""
    cdef int64_t n = s.n, i, k, m = 2 * n, it, ncap
    cdef double ck, cw, kk, kw, rz, rz_new, alpha, beta, pap, bnorm2, rnorm2, tol2
    cdef void *q
    cdef int nt = nthreads
    if s.has_contact:
        ncap = nl.start[n]
        if ncap > w.ncap:
            q = pyc_realloc(w.nrm, (2 * ncap + 2) * sizeof(double))
            if q == NULL:
                return PYC_ENOMEM
            w.nrm = <double*>q
            w.ncap = ncap
    else:
        # no contacts: an empty neighbour structure (rows all empty)
        pass
    # the law's stiffness dF/d delta, the same for every contact of the linear
    # law (a law whose stiffness depends on delta needs it per contact here)
    kk = pyc_law_stiffness(s.law, s.K, 0.0)
    kw = pyc_law_stiffness(s.law, s.wK, 0.0)
    ck = h * s.C + h * h * kk
    cw = h * s.C + h * h * kw
    for i in prange(n, nogil=True, num_threads=nt, schedule='static'):
        _normals(s, nl, w, i)
    for i in prange(n, nogil=True, num_threads=nt, schedule='static'):
        _rhs(s, nl, w, i, h, kk, kw)
        _precond_setup(s, nl, w, i, ck, cw)
    # PCG from dv = 0
    for k in prange(m, nogil=True, num_threads=nt, schedule='static'):
        w.dv[k] = 0.0
        w.r[k] = w.b[k]
    for i in prange(n, nogil=True, num_threads=nt, schedule='static'):
        _precond(w, i)
    for k in prange(m, nogil=True, num_threads=nt, schedule='static'):
        w.p[k] = w.z[k]
    bnorm2 = _dot(w, w.b, w.b, s.inv, nt)
    rz = _dot(w, w.r, w.z, s.inv, nt)
    tol2 = w.tol * w.tol * bnorm2
    rnorm2 = bnorm2
    it = 0
    while rnorm2 > tol2 and it < w.maxiter:
        for i in prange(n, nogil=True, num_threads=nt, schedule='static'):
            _apply(s, nl, w, i, w.p, w.ap, ck, cw, 1.0)
        pap = _dot(w, w.p, w.ap, s.inv, nt)
        if not (pap > 0.0):
            break
        alpha = rz / pap
        for k in prange(m, nogil=True, num_threads=nt, schedule='static'):
            _update_x_r(w, k, alpha)
        rnorm2 = _dot(w, w.r, w.r, s.inv, nt)
        it = it + 1
        if rnorm2 <= tol2:
            break
        for i in prange(n, nogil=True, num_threads=nt, schedule='static'):
            _precond(w, i)
        rz_new = _dot(w, w.r, w.z, s.inv, nt)
        beta = rz_new / rz
        rz = rz_new
        for k in prange(m, nogil=True, num_threads=nt, schedule='static'):
            _update_p(w, k, beta)
    w.last_iters = it
    w.total_iters += it
    if it > w.max_iters:
        w.max_iters = it
    if rnorm2 > tol2:
        w.unconverged += 1
    w.last_residual = sqrt(rnorm2 / bnorm2) if bnorm2 > 0.0 else 0.0
    for k in prange(s.nmovable, nogil=True, num_threads=nt, schedule='static'):
        _finish(s, w, s.movable[k], h)
    return PYC_OK
