# cython: language_level=3
"""Backward Euler: the Newton solve of the incremental potential
(implicit-euler) and the linearised one-step method (implicit-linear, Baraff
& Witkin 1998), both with a matrix-free PCG.

implicit-euler (implicit_newton_step) takes x' as the minimiser of

    E(x) = 1/(2 h^2) |x - x~|_M^2 + U(x) + D(x),   x~ = x + h v + h^2 g,   v' = (x' - x) / h

U the springs of the overlapping pairs and of the walls (laws/laws.h), D the
dashpots' dissipation 1/(2h) C sum ((x' - x) . n)^2 with n at the iterate.
Newton iterations: the system (M + h C N + h^2 K N) dx = -h^2 grad E, N the
sum of the active contacts' n n^T (the Hessian of U projected onto PSD: the
linear spring's geometric term -K delta/d t t^T is negative and dropped), a
backtracking (Armijo) line search on E, the contact set recomputed at every
iterate and trial (the neighbour list checked, and rebuilt from the hash
without a reorder, whenever a disc moved more than skin/2 from where it was
built), until max |dx| <= newton_tol.  Each accepted iterate lowers E; with
no damping E' <= E wherever U is convex between x and x' (rounding and the
geometric term aside: tests/test_implicit.py measures it).

implicit-linear (implicit_euler_step), one Newton step per time step on the
velocity form:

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

cdef extern from "laws/laws.h" nogil:
    double pyc_law_energy(int law, double K, double delta)

from libc.math cimport fabs, floor
from ._system cimport (Grid, NList, System, min_image, pair_overlap, wall_overlaps, PYC_OK,
                       PYC_ENOMEM, PYC_INTERRUPTED)
from ._forces cimport compute_forces
from ._hash cimport nlist_build, nlist_needs_rebuild
from ._skin cimport SkinClimb, climb_add_build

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
    w.xn = <double*>pyc_malloc(m * sizeof(double))
    w.vn = <double*>pyc_malloc(m * sizeof(double))
    w.u = <double*>pyc_malloc(m * sizeof(double))
    w.ut = <double*>pyc_malloc(m * sizeof(double))
    w.nblocks = (n + BLOCK - 1) // BLOCK + 1
    w.partial = <double*>pyc_malloc(w.nblocks * sizeof(double))
    w.nrm = NULL
    w.ncap = 0
    w.last_iters = w.total_iters = w.max_iters = w.unconverged = 0
    w.last_residual = 0.0
    w.solves = 0
    w.newton_tol = 0.0
    w.newton_maxiter = 100
    w.newton_last = w.newton_total = w.newton_max = w.newton_unconverged = 0
    w.backtracks = w.ls_failures = w.inner_builds = w.steps = 0
    w.step_cg = w.step_cg_max = 0
    w.last_step = 0.0
    if (w.b == NULL or w.r == NULL or w.z == NULL or w.p == NULL or w.ap == NULL
            or w.dv == NULL or w.wdiag == NULL or w.pre == NULL or w.partial == NULL
            or w.xn == NULL or w.vn == NULL or w.u == NULL or w.ut == NULL):
        return PYC_ENOMEM
    return PYC_OK


cdef void implicit_free(ImplicitWork *w) noexcept nogil:
    pyc_free(w.b); pyc_free(w.r); pyc_free(w.z); pyc_free(w.p); pyc_free(w.ap); pyc_free(w.dv)
    pyc_free(w.wdiag); pyc_free(w.pre); pyc_free(w.partial); pyc_free(w.nrm)
    pyc_free(w.xn); pyc_free(w.vn); pyc_free(w.u); pyc_free(w.ut)
    w.b = w.r = w.z = w.p = w.ap = w.dv = w.wdiag = w.pre = w.partial = w.nrm = NULL
    w.xn = w.vn = w.u = w.ut = NULL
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


cdef int _normals_room(System *s, NList *nl, ImplicitWork *w) noexcept nogil:
    """w.nrm holds one normal per neighbour entry of nl (without contacts the
    rows are all empty)."""
    cdef int64_t ncap
    cdef void *q
    if s.has_contact:
        ncap = nl.start[s.n]
        if ncap > w.ncap:
            q = pyc_realloc(w.nrm, (2 * ncap + 2) * sizeof(double))
            if q == NULL:
                return PYC_ENOMEM
            w.nrm = <double*>q
            w.ncap = ncap
    return PYC_OK


cdef int64_t _pcg(System *s, NList *nl, ImplicitWork *w, double ck, double cw,
                  int nt) noexcept nogil:
    """w.dv = the PCG solution of (M + ck N + cw walls) dv = w.b from dv = 0, the
    normals (_normals) and the preconditioner (_precond_setup) set up.  Counts
    the solve in w's statistics; returns the iterations."""
    cdef int64_t n = s.n, i, k, m = 2 * n, it
    cdef double rz, rz_new, alpha, beta, pap, bnorm2, rnorm2, tol2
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
    w.solves += 1
    return it


cdef int implicit_euler_step(System *s, NList *nl, ImplicitWork *w, double h,
                             int nthreads) noexcept nogil:
    """Velocities and positions after one linearised backward-Euler step.

    s.f must hold F(x, v) and nl must be valid for x.  Positions are not
    wrapped here (the caller does it)."""
    cdef int64_t n = s.n, i, k
    cdef double ck, cw, kk, kw
    cdef void *q
    cdef int nt = nthreads
    if _normals_room(s, nl, w) != PYC_OK:
        return PYC_ENOMEM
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
    _pcg(s, nl, w, ck, cw, nt)
    w.step_cg = w.last_iters
    if w.step_cg > w.step_cg_max:
        w.step_cg_max = w.step_cg
    w.steps += 1
    for k in prange(s.nmovable, nogil=True, num_threads=nt, schedule='static'):
        _finish(s, w, s.movable[k], h)
    return PYC_OK


# -- implicit-euler: Newton on the incremental potential -----------------------

cdef enum:
    LS_MAX_HALVINGS = 40     # the line search's step goes down to 2^-40 of Newton's


# the Armijo condition's slope fraction, and the rise of E (relative) taken
# for rounding in its sum
cdef double ARMIJO_C = 1e-4
cdef double ROUNDING_SLACK = 1e-13
# the loosest relative residual of a Newton system's CG solve
cdef double FORCING = 1e-2


cdef inline double _into(double x, double lo, double hi, double L) noexcept nogil:
    """x wrapped into [lo, hi) however far out it is (an iterate may be far
    off: the hash takes only positions in the box); NaN stays NaN."""
    if lo <= x < hi:
        return x
    x = x - L * floor((x - lo) / L)
    if x >= hi or x < lo:     # rounding at the edges
        x = lo
    return x


cdef inline void _place(System *s, ImplicitWork *w, int64_t i, const double *u,
                        double inv_h) noexcept nogil:
    """x_i = x_n + u_i (wrapped into a periodic box; the image counters are
    left to the step's end) and v_i = u_i / h, the velocity the dashpots
    see at the iterate.  Fixed discs stay."""
    cdef double x, y
    if s.fixed[i]:
        return
    x = w.xn[2 * i] + u[2 * i]
    y = w.xn[2 * i + 1] + u[2 * i + 1]
    if s.periodic:
        x = _into(x, s.bxmin, s.bxmax, s.Lx)
        y = _into(y, s.bymin, s.bymax, s.Ly)
    s.x[2 * i] = x
    s.x[2 * i + 1] = y
    s.v[2 * i] = u[2 * i] * inv_h
    s.v[2 * i + 1] = u[2 * i + 1] * inv_h


cdef inline int _normal_at(const System *s, const ImplicitWork *w, int64_t i, int64_t j,
                           double *nx, double *ny) noexcept nogil:
    """Whether the pair (i, j) touches at the Newton iterate x_n + w.u, and its
    unit normal there (the dashpot's), by pair_overlap's formula."""
    cdef double dx = (w.xn[2 * i] + w.u[2 * i]) - (w.xn[2 * j] + w.u[2 * j])
    cdef double dy = (w.xn[2 * i + 1] + w.u[2 * i + 1]) - (w.xn[2 * j + 1] + w.u[2 * j + 1])
    cdef double d
    if s.periodic:
        dx = min_image(dx, s.Lx)
        dy = min_image(dy, s.Ly)
    d = sqrt(dx * dx + dy * dy)
    if d > 0.0:
        nx[0] = dx * (1.0 / d)
        ny[0] = dy * (1.0 / d)
    else:
        nx[0] = 1.0 if s.ids[i] > s.ids[j] else -1.0
        ny[0] = 0.0
    return d < s.r[i] + s.r[j] + s.H


cdef inline void _wall_overlaps_at(const System *s, const ImplicitWork *w, int64_t i,
                                   double *d) noexcept nogil:
    # wall_overlaps at the Newton iterate x_n + w.u
    cdef double reach = s.r[i] + s.H
    cdef double x = w.xn[2 * i] + w.u[2 * i], y = w.xn[2 * i + 1] + w.u[2 * i + 1]
    d[0] = reach - (x - s.wxmin)
    d[1] = reach - (s.wxmax - x)
    d[2] = reach - (y - s.wymin)
    d[3] = reach - (s.wymax - y)


cdef inline double _objective_of(const System *s, const NList *nl, const ImplicitWork *w,
                                 int64_t i, const double *u, double h) noexcept nogil:
    """Disc i's share of h^2 E_k at the placed trial u: 1/2 m |u - h v_n - h^2 g|^2,
    half of each of its pairs' h^2 (K delta^2 / 2 + C ((u_i - u_j) . n_k)^2 / (2h)),
    its walls' h^2 (K_w delta^2 / 2 + C (u_i . n)^2 / (2h)).  The energies are the
    law's (pyc_law_energy), the contact test the force kernel's (pair_overlap);
    the dashpots are those of the contacts at the iterate w.u, with their
    normals n_k there (_normal_at), so that the gradient of E_k there is the
    force kernel's, and E_k is smooth along the step (the dashpot force is
    not the gradient of anything: n turns, and it jumps where a contact
    starts)."""
    cdef int64_t k, j
    cdef double e = 0.0, ax, ay, nx = 0.0, ny = 0.0, delta, un, h2 = h * h
    cdef double dw[4]
    cdef int q
    if not s.fixed[i]:
        ax = u[2 * i] - h * w.vn[2 * i] - h2 * s.gx
        ay = u[2 * i + 1] - h * w.vn[2 * i + 1] - h2 * s.gy
        e = 0.5 * s.m[i] * (ax * ax + ay * ay)
    if s.has_contact:
        for k in range(nl.start[i], nl.start[i + 1]):
            j = nl.idx[k]
            delta = pair_overlap(s, i, j, &nx, &ny)
            if delta > 0.0:
                e = e + 0.5 * h2 * pyc_law_energy(s.law, s.K, delta)
            if s.C != 0.0 and _normal_at(s, w, i, j, &nx, &ny):
                un = (u[2 * i] - u[2 * j]) * nx + (u[2 * i + 1] - u[2 * j + 1]) * ny
                e = e + 0.25 * h * s.C * un * un
    if s.has_walls and not s.fixed[i]:
        wall_overlaps(s, i, dw)
        for q in range(4):
            if dw[q] > 0.0:
                e = e + h2 * pyc_law_energy(s.law, s.wK, dw[q])
        if s.C != 0.0:
            _wall_overlaps_at(s, w, i, dw)
            for q in range(4):
                if dw[q] > 0.0:
                    un = u[2 * i + q // 2]
                    e = e + 0.5 * h * s.C * un * un
    return e


cdef double _block_objective(const System *s, const NList *nl, const ImplicitWork *w,
                            const double *u, double h, int64_t lo, int64_t hi) noexcept nogil:
    # users lo..hi-1 in their order
    cdef double acc = 0.0
    cdef int64_t uu
    for uu in range(lo, hi):
        acc = acc + _objective_of(s, nl, w, s.inv[uu], u, h)
    return acc


cdef double _objective(System *s, NList *nl, ImplicitWork *w, const double *u, double h,
                       int nt) noexcept nogil:
    """h^2 E at the placed iterate u, summed as _dot sums: fixed blocks of the
    user's numbering, then the blocks in order."""
    cdef int64_t n = s.n, nb = (n + BLOCK - 1) // BLOCK, blk
    cdef double acc = 0.0
    for blk in prange(nb, nogil=True, num_threads=nt, schedule='static'):
        w.partial[blk] = _block_objective(s, nl, w, u, h, blk * BLOCK, min((blk + 1) * BLOCK, n))
    for blk in range(nb):
        acc = acc + w.partial[blk]
    return acc


cdef int _at(System *s, NList *nl, Grid *g, SkinClimb *climb, ImplicitWork *w,
             const double *u, double h, int nt) noexcept nogil:
    """Place the iterate u and make the list valid for it: rebuilt from the
    hash (no reorder: the step's buffers are in memory order) when a disc
    moved more than skin/2 since its build."""
    cdef int64_t i
    cdef int err = PYC_OK
    cdef double inv_h = 1.0 / h
    for i in prange(s.n, nogil=True, num_threads=nt, schedule='static'):
        _place(s, w, i, u, inv_h)
    if s.has_contact and nlist_needs_rebuild(nl, s, nt):
        err = nlist_build(nl, g, s, nt, 0)
        if err == PYC_OK:
            climb_add_build(climb, nl.start[s.n], nl.work)
            w.inner_builds += 1
    return err


cdef inline void _newton_rhs(const System *s, ImplicitWork *w, int64_t i, double h) noexcept nogil:
    # b = -h^2 grad E = h^2 F(x, u/h) - M (u - h v_n)   (F holds gravity and the dashpots)
    if s.fixed[i]:
        w.b[2 * i] = 0.0
        w.b[2 * i + 1] = 0.0
        return
    w.b[2 * i] = h * h * s.f[2 * i] - s.m[i] * (w.u[2 * i] - h * w.vn[2 * i])
    w.b[2 * i + 1] = h * h * s.f[2 * i + 1] - s.m[i] * (w.u[2 * i + 1] - h * w.vn[2 * i + 1])


cdef inline void _start(const System *s, ImplicitWork *w, int64_t i, double h) noexcept nogil:
    # x_n, v_n, and the first iterate u = h v_n + h^2 g (x~: exact in free flight)
    w.xn[2 * i] = s.x[2 * i]
    w.xn[2 * i + 1] = s.x[2 * i + 1]
    w.vn[2 * i] = s.v[2 * i]
    w.vn[2 * i + 1] = s.v[2 * i + 1]
    if s.fixed[i]:
        w.u[2 * i] = 0.0
        w.u[2 * i + 1] = 0.0
    else:
        w.u[2 * i] = h * s.v[2 * i] + h * h * s.gx
        w.u[2 * i + 1] = h * s.v[2 * i + 1] + h * h * s.gy


cdef inline double _step_max(const ImplicitWork *w, int64_t lo, int64_t hi) noexcept nogil:
    cdef int64_t k
    cdef double a = 0.0, d
    for k in range(lo, hi):
        d = fabs(w.dv[k])
        if not (d <= a):       # a NaN step is the largest
            a = d
    return a


cdef int implicit_newton_step(System *s, NList *nl, Grid *g, SkinClimb *climb, ImplicitWork *w,
                              double h, int nthreads) noexcept nogil:
    """One backward-Euler step by Newton's method on the incremental potential
    (the module's docstring).  nl must be valid for x; s.f is used as scratch.
    On return x = x_n + u (not wrapped: the caller does it) and v = u / h.
    Interrupted (Ctrl-C in a list rebuild at an iterate), the step is undone:
    x and v are those of its start, so the state is the last completed step."""
    cdef int err = _newton_step(s, nl, g, climb, w, h, nthreads)
    cdef int64_t i
    if err == PYC_INTERRUPTED:
        for i in prange(s.n, nogil=True, num_threads=nthreads, schedule='static'):
            if not s.fixed[i]:
                s.x[2 * i] = w.xn[2 * i]
                s.x[2 * i + 1] = w.xn[2 * i + 1]
                s.v[2 * i] = w.vn[2 * i]
                s.v[2 * i + 1] = w.vn[2 * i + 1]
    return err


cdef int _newton_step(System *s, NList *nl, Grid *g, SkinClimb *climb, ImplicitWork *w,
                      double h, int nthreads) noexcept nogil:
    # implicit_newton_step's work
    cdef int64_t n = s.n, m = 2 * n, i, k, it, halvings, cg_step = 0, nb, blk
    cdef int nt = nthreads, err, accepted, converged = 0
    cdef double kk, kw, ck, cw, e_cur, e_try, lam2, alpha, step, inv_h = 1.0 / h
    cdef double *tmp
    cdef double g2, g2_first = 0.0, cg_tol = w.tol
    kk = pyc_law_stiffness(s.law, s.K, 0.0)
    kw = pyc_law_stiffness(s.law, s.wK, 0.0)
    ck = h * s.C + h * h * kk
    cw = h * s.C + h * h * kw
    for i in prange(n, nogil=True, num_threads=nt, schedule='static'):
        _start(s, w, i, h)
    err = _at(s, nl, g, climb, w, w.u, h, nt)
    if err != PYC_OK:
        return err
    it = 0
    e_cur = 0.0
    while it < w.newton_maxiter:
        if it == 0 or s.C != 0.0:
            # E_k at the iterate (without damping E_k is E, already known)
            e_cur = _objective(s, nl, w, w.u, h, nt)
        # the gradient and the projected Hessian at the iterate
        compute_forces(s, nl, nt)
        if _normals_room(s, nl, w) != PYC_OK:
            return PYC_ENOMEM
        for i in prange(n, nogil=True, num_threads=nt, schedule='static'):
            _normals(s, nl, w, i)
        for i in prange(n, nogil=True, num_threads=nt, schedule='static'):
            _newton_rhs(s, w, i, h)
            _precond_setup(s, nl, w, i, ck, cw)
        # inexact Newton: CG to a residual of min(FORCING, |b| / |b_0|) of |b|
        # (Eisenstat & Walker's choice 2 without the square), never looser than
        # the first solve's, never tighter than cg_tol
        g2 = _dot(w, w.b, w.b, s.inv, nt)
        if it == 0:
            g2_first = g2
        w.tol = FORCING
        if g2_first > 0.0 and sqrt(g2 / g2_first) < w.tol:
            w.tol = sqrt(g2 / g2_first)
        if w.tol < cg_tol:
            w.tol = cg_tol
        cg_step += _pcg(s, nl, w, ck, cw, nt)
        w.tol = cg_tol
        it += 1
        lam2 = _dot(w, w.b, w.dv, s.inv, nt)        # the Newton decrement, h^2 E units
        # max |dx| over fixed blocks (a max does not depend on the order)
        nb = (n + BLOCK - 1) // BLOCK
        for blk in prange(nb, nogil=True, num_threads=nt, schedule='static'):
            w.partial[blk] = _step_max(w, 2 * blk * BLOCK, 2 * min((blk + 1) * BLOCK, n))
        step = 0.0
        for blk in range(nb):
            if not (w.partial[blk] <= step):
                step = w.partial[blk]
        w.last_step = step
        if step <= w.newton_tol:
            # converged: the last (tiny) step is taken whole
            for k in prange(m, nogil=True, num_threads=nt, schedule='static'):
                w.u[k] = w.u[k] + w.dv[k]
            err = _at(s, nl, g, climb, w, w.u, h, nt)
            if err != PYC_OK:
                return err
            converged = 1
            break
        # backtracking line search on E, each trial with its own contact set
        alpha = 1.0
        accepted = 0
        halvings = 0
        while halvings <= LS_MAX_HALVINGS:
            for k in prange(m, nogil=True, num_threads=nt, schedule='static'):
                w.ut[k] = w.u[k] + alpha * w.dv[k]
            err = _at(s, nl, g, climb, w, w.ut, h, nt)
            if err != PYC_OK:
                return err
            e_try = _objective(s, nl, w, w.ut, h, nt)
            if e_try <= e_cur - ARMIJO_C * alpha * lam2 + ROUNDING_SLACK * fabs(e_cur):
                accepted = 1
                break
            alpha = 0.5 * alpha
            halvings += 1
            w.backtracks += 1
        if not accepted:
            # no decrease along the step (it is at rounding level): stop at the iterate
            w.ls_failures += 1
            err = _at(s, nl, g, climb, w, w.u, h, nt)
            if err != PYC_OK:
                return err
            break
        tmp = w.u
        w.u = w.ut
        w.ut = tmp
        e_cur = e_try
    w.newton_last = it
    w.newton_total += it
    if it > w.newton_max:
        w.newton_max = it
    if not converged:
        w.newton_unconverged += 1
    w.step_cg = cg_step
    if cg_step > w.step_cg_max:
        w.step_cg_max = cg_step
    w.steps += 1
    # x' = x_n + u, unwrapped (the caller wraps and counts images), v' = u / h
    for k in prange(s.nmovable, nogil=True, num_threads=nt, schedule='static'):
        i = s.movable[k]
        s.x[2 * i] = w.xn[2 * i] + w.u[2 * i]
        s.x[2 * i + 1] = w.xn[2 * i + 1] + w.u[2 * i + 1]
        s.v[2 * i] = w.u[2 * i] * inv_h
        s.v[2 * i + 1] = w.u[2 * i + 1] * inv_h
    return PYC_OK
