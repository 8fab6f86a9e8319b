# cython: language_level=3
"""Forces and energies (docs/format.md section 2), gathered per particle.

Each particle sums the forces on itself, over its neighbour row in ascending j,
then walls (left, right, bottom, top), then segment walls (in file order), then
gravity.  Nothing is scattered, so
there is no race and no floating-point reduction whose order depends on the
thread count; the price is that every pair is evaluated from both sides.  The
pair force is antisymmetric bitwise (a - b == -(b - a) in IEEE arithmetic), so
momentum is exchanged exactly.

Only what the scene names runs: the System flags skip contacts, walls and
gravity entirely when absent.
"""
from cython.parallel cimport prange
from libc.math cimport sqrt, isfinite, fabs
from libc.stdint cimport int32_t, int64_t

cdef extern from "_select.h" nogil:
    double pyc_positive_part(double a)
    double pyc_select_keep(double a, int keep)
    void pyc_prefetch(const void *p)
    void pyc_prefetch_w(const void *p)

cdef extern from "laws/laws.h" nogil:
    double pyc_law_spring(int law, double K, double delta)
    double pyc_law_dashpot(int law, double fs, double C, double vn)
    double pyc_law_energy(int law, double K, double delta)

cdef extern from "_screen.h" nogil:
    ctypedef struct pyc_screen_geom:
        int periodic
        double Lx, Ly
        int uniform
        double reach0
        double H
    int PYC_SCREEN_SSE2
    pyc_screen_geom pyc_screen_geom_make(int periodic, double Lx, double Ly, int uniform,
                                         double reach0, double H)
    int64_t pyc_screen(int64_t m, const int32_t *ti, const int32_t *idx, const int32_t *pf,
                       int64_t npf, const double *x, const double *r, const pyc_screen_geom *g,
                       int32_t *ci, int32_t *cj, double *sx, double *sy, double *s2, double *sr)
    int64_t pyc_screen_paths_differ(int64_t m, const int32_t *ti, const int32_t *idx,
                                    const double *x, const double *r, const pyc_screen_geom *g,
                                    int32_t *ci, int32_t *cj, double *sx, double *sy,
                                    double *s2, double *sr, int32_t *ci2, int32_t *cj2,
                                    double *sx2, double *sy2, double *s22, double *sr2,
                                    int64_t *c_out)
    int64_t pyc_screen_friction(int64_t m, const int32_t *ti, const int32_t *idx, int64_t k0,
                                const int32_t *pf, int64_t npf, const double *x,
                                const double *r, const double *v, const double *w,
                                const double *hxi, int upd,
                                const pyc_screen_geom *g, int64_t *ck, int32_t *cr,
                                int32_t *cj, double *sx, double *sy, double *s2, double *sr)
    int64_t pyc_screen_friction_paths_differ(int64_t m, const int32_t *ti, const int32_t *idx,
                                             const double *x, const double *r,
                                             const double *hxi, int upd,
                                             const pyc_screen_geom *g, int64_t *ck,
                                             int32_t *cr, int32_t *cj, double *sv,
                                             int64_t *ck2, int32_t *cr2, int32_t *cj2,
                                             double *sv2, int64_t *c_out)

cdef extern from "_damped_terms.h" nogil:
    void pyc_damped_terms(int law, double K, double C, double *sx, double *sy, const double *s2,
                          const double *sr, double reach0, const double *dvx, const double *dvy,
                          int64_t c)
    int64_t pyc_damped_terms_differ(int law, double K, double C, double *ax, double *ay,
                                    double *bx, double *by, const double *s2, const double *sr,
                                    double reach0, const double *dvx, const double *dvy,
                                    int64_t c)
    int PYC_DAMPED_TERMS_SSE2


cdef extern from "_friction_terms.h" nogil:
    ctypedef struct pyc_friction_consts:
        int law
        double K, C
        double mu, KT, neg_inv_KT, CT
        double h
        int update
        int uniform
        double r0
        double half_H
        int lammps_arms
    int pyc_friction_width()
    int64_t pyc_friction_terms(int64_t c, const int32_t *ci, const int32_t *cj,
                               const int64_t *ck, const double *sx, const double *sy,
                               const double *s2, const double *sr, const double *v,
                               const double *w, const double *r, const double *hxi,
                               const pyc_friction_consts *k, double *tx, double *ty,
                               double *tq, double *xa, double *xb)
    int64_t pyc_friction_paths_differ(int width, int64_t c, const int32_t *ci, const int32_t *cj,
                                      const int64_t *ck, const double *sx, const double *sy,
                                      const double *s2, const double *sr, const double *v,
                                      const double *w, const double *r, const double *hxi,
                                      const pyc_friction_consts *k, double *o1, double *o2)

from ._system cimport (NList, System, PREFETCH_MIN, kick_velocity, min_image, may_touch,
                       pair_overlap, thread_span_start, span_claim, wall_overlaps,
                       segment_cell, segment_overlap,
                       CLAIM_PAD, MAXCLAIM, PYC_OK, pyc_fetch_add)
from ._friction cimport (pair_friction, static_friction, pyc_tangential_energy,
                         pair_arm, pair_contact_velocity, static_friction_from,
                         pyc_tangential_linear_history_k,
                         seg_history_restride, seg_history_swap, seg_history_find)


cdef inline void _pair_term(const System *s, int64_t i, int64_t j, double dx, double dy,
                            double d2, double reach, double K, double C, double vxi,
                            double vyi, double *tx, double *ty) noexcept nogil:
    """The force on disc i from j (both gathers' one definition): (dx, dy) =
    x_i - x_j (minimum image), d2 its square, reach = (r_i + r_j) + H, (vxi,
    vyi) = v_i.  No branch on contact (a coin toss for the predictor): out of
    reach it is an exact zero (reach - d > 0 exactly when d < reach: gradual
    underflow, no fast-math).  (A neighbour out of reach whose position is not
    finite would give 0 * inf = NaN; states are checked finite after every
    drift.)"""
    cdef double d = sqrt(d2), inv, nx, ny, fn, vn
    cdef double delta = pyc_positive_part(reach - d)
    if d > 0.0:
        inv = 1.0 / d
        nx = dx * inv
        ny = dy * inv
    else:
        nx = 1.0 if s.ids[i] > s.ids[j] else -1.0
        ny = 0.0
    fn = pyc_law_spring(s.law, K, delta)
    if C != 0.0:
        vn = (vxi - s.v[2 * j]) * nx + (vyi - s.v[2 * j + 1]) * ny
        fn = pyc_law_dashpot(s.law, fn, C, vn) * <double>(delta > 0.0)
    tx[0] = fn * nx
    ty[0] = fn * ny


cdef inline void _contact_gather(const System *s, const NList *nl, int64_t i,
                                 double *fx, double *fy) noexcept nogil:
    # pair_overlap's arithmetic, written out with i's data held in locals (the
    # compiler cannot prove that the force writes do not alias the positions)
    cdef int64_t k, j, kend = nl.start[i + 1]
    cdef const int32_t *idx = nl.idx
    cdef const double *x = s.x
    cdef const double *r = s.r
    cdef double xi = x[2 * i], yi = x[2 * i + 1], ri = s.r[i], H = s.H
    cdef double vxi = s.v[2 * i], vyi = s.v[2 * i + 1]
    cdef double K = s.K, C = s.C, Lx = s.Lx, Ly = s.Ly
    cdef int periodic = s.periodic
    cdef double dx, dy, d2, reach, tx, ty, ax = 0.0, ay = 0.0
    for k in range(nl.start[i], kend):
        j = idx[k]
        dx = xi - x[2 * j]
        dy = yi - x[2 * j + 1]
        if periodic:
            dx = min_image(dx, Lx)
            dy = min_image(dy, Ly)
        d2 = dx * dx + dy * dy
        reach = ri + r[j] + H          # (r_i + r_j) + H, as everywhere
        # (a neighbour out of reach adds an exact zero: ax is never -0.0)
        _pair_term(s, i, j, dx, dy, d2, reach, K, C, vxi, vyi, &tx, &ty)
        ax = ax + tx
        ay = ay + ty
    fx[0] = ax
    fy[0] = ay


cdef inline double _wall_sign(int k) noexcept nogil:
    # box wall k's normal (0..3: left, right, bottom, top, the order of
    # wall_overlaps) is sign * e_x for k < 2, sign * e_y else
    return 1.0 if k % 2 == 0 else -1.0


cdef inline double _wall_normal(const System *s, int64_t i, int k, double delta) noexcept nogil:
    """The total normal force (spring plus damping, along the wall's normal
    _wall_sign(k) e) of box wall k on disc i at overlap delta > 0:
    K_w delta - C (v . n)."""
    return pyc_law_dashpot(s.law, pyc_law_spring(s.law, s.wK, delta), s.C,
                           _wall_sign(k) * s.v[2 * i + k // 2])


cdef inline void _wall_force(const System *s, int64_t i, double *fx, double *fy) noexcept nogil:
    # F = K_w delta n - C (v . n) n for each wall whose plane is nearer than r + H,
    # n = +x, -x, +y, -y (the order of wall_overlaps)
    cdef double d[4]
    cdef double *f
    cdef double sign, fn
    cdef int k
    wall_overlaps(s, i, d)
    for k in range(4):
        if d[k] > 0.0:
            sign = _wall_sign(k)
            fn = _wall_normal(s, i, k, d[k])
            f = fx if k < 2 else fy
            f[0] = f[0] + sign * fn


cdef inline double _segment_normal(const System *s, int64_t i, int64_t k, double delta,
                                   double nx, double ny) noexcept nogil:
    """The total normal force (spring plus damping, along n) of segment k on
    disc i in contact (delta > 0, n from segment_overlap): the box walls' law,
    K_k delta - C (v_i . n) -- the segment is a body of infinite mass at rest.
    A tangential term takes this fn, delta and n (a static body's friction)."""
    cdef double vn = s.v[2 * i] * nx + s.v[2 * i + 1] * ny
    return pyc_law_dashpot(s.law, pyc_law_spring(s.law, s.seg[5 * k + 4], delta), s.C, vn)


cdef inline void _segment_force(const System *s, int64_t i, double *fx, double *fy) noexcept nogil:
    # the segments listed in the disc's cell of the segment grid, in file order
    cdef int64_t c = segment_cell(s, i), q, k
    cdef double delta, fn, nx = 0.0, ny = 0.0
    if c < 0:
        return
    for q in range(s.sg_start[c], s.sg_start[c + 1]):
        k = s.sg_idx[q]
        delta = segment_overlap(s, i, k, &nx, &ny)
        if delta > 0.0:
            fn = _segment_normal(s, i, k, delta, nx, ny)
            fx[0] = fx[0] + fn * nx
            fy[0] = fy[0] + fn * ny


cdef inline void _particle_rest(const System *s, int64_t i, double fx, double fy) noexcept nogil:
    # after the contacts (fx, fy): walls, segments, gravity, store
    if s.has_walls:
        _wall_force(s, i, &fx, &fy)
    if s.has_segments:
        _segment_force(s, i, &fx, &fy)
    if s.has_gravity:
        fx = fx + s.m[i] * s.gx
        fy = fy + s.m[i] * s.gy
    s.f[2 * i] = fx
    s.f[2 * i + 1] = fy


cdef inline void _particle_force(const System *s, const NList *nl, int64_t i) noexcept nogil:
    cdef double fx = 0.0, fy = 0.0
    if s.has_contact:
        _contact_gather(s, nl, i, &fx, &fy)
    _particle_rest(s, i, fx, fy)


# -- friction (docs/format.md section 7; _friction.pxd) -------------------
# A scene with `friction` takes these row-by-row gathers instead of the
# flat ones: each disc sums, per neighbour in ascending user id, the normal
# term (the very operations of _pair_term) plus the tangential one, and its
# torque; then its walls, then its segments (file order), then gravity.
# The tangential term is computed from both sides, each row advancing its
# own copy of the contact's history; the copies and the forces are bitwise
# opposites (the law is odd in n, v_c and xi), so momentum is exchanged
# exactly and no pass over pairs is needed.

cdef inline int _friction_term(const System *s, int64_t i, int64_t j, double dx, double dy,
                               double d2, double reach, double neg_inv_KT, double *slot,
                               double *tx, double *ty, double *tq) noexcept nogil:
    """The force (tx, ty) and torque tq on disc i from j, (dx, dy) = x_i - x_j
    (minimum image), d2 its square, reach = (r_i + r_j) + H, slot the
    contact's history (2), neg_inv_KT = -1.0 / s.KT (divided once per row
    or flush, not per contact); 0 when they do not touch (nothing to add: a pair
    out of reach would add an exact zero, and the sums are never -0.0; the
    history ends).  The normal part is _pair_term's operations in its order
    (the same bits), the tangential part pair_friction's."""
    cdef double d = 0.0, delta = 0.0, inv, nx, ny, fn, vn
    cdef double ft[2]
    if may_touch(d2, reach):
        d = sqrt(d2)
        delta = pyc_positive_part(reach - d)
    if not (delta > 0.0):
        # (written only when it held something: most entries stay zero)
        if s.hupdate and (slot[0] != 0.0 or slot[1] != 0.0):
            slot[0] = 0.0
            slot[1] = 0.0
        return 0
    if d > 0.0:
        inv = 1.0 / d
        nx = dx * inv
        ny = dy * inv
    else:
        nx = 1.0 if s.ids[i] > s.ids[j] else -1.0
        ny = 0.0
    fn = pyc_law_spring(s.law, s.K, delta)
    if s.C != 0.0:
        vn = (s.v[2 * i] - s.v[2 * j]) * nx + (s.v[2 * i + 1] - s.v[2 * j + 1]) * ny
        fn = pyc_law_dashpot(s.law, fn, s.C, vn) * <double>(delta > 0.0)
    tx[0] = fn * nx
    ty[0] = fn * ny
    tq[0] = pair_friction(s, i, j, nx, ny, delta, fn, neg_inv_KT, slot, ft)
    if ft[0] != 0.0 or ft[1] != 0.0:
        # (MU = 0: nothing added, the frictionless bits)
        tx[0] = tx[0] + ft[0]
        ty[0] = ty[0] + ft[1]
    return 1


cdef inline void _separation(const System *s, int64_t i, int64_t j, double *dx, double *dy,
                             double *d2, double *reach) noexcept nogil:
    # x_i - x_j (minimum image), its square and the reach (r_i + r_j) + H
    dx[0] = s.x[2 * i] - s.x[2 * j]
    dy[0] = s.x[2 * i + 1] - s.x[2 * j + 1]
    if s.periodic:
        dx[0] = min_image(dx[0], s.Lx)
        dy[0] = min_image(dy[0], s.Ly)
    d2[0] = dx[0] * dx[0] + dy[0] * dy[0]
    reach[0] = s.r[i] + s.r[j] + s.H


cdef inline void _contact_gather_friction(const System *s, const NList *nl, int64_t i,
                                          double *fx, double *fy, double *tq) noexcept nogil:
    # row by row: the sums _friction_rows forms from its screened pairs
    cdef int64_t k, j
    cdef double dx, dy, d2, reach, tx, ty, t
    cdef double ax = 0.0, ay = 0.0, at = 0.0, neg_inv_KT = -1.0 / s.KT
    for k in range(nl.start[i], nl.start[i + 1]):
        j = nl.idx[k]
        _separation(s, i, j, &dx, &dy, &d2, &reach)
        if _friction_term(s, i, j, dx, dy, d2, reach, neg_inv_KT, &s.hxi[2 * k], &tx, &ty, &t):
            ax = ax + tx
            ay = ay + ty
            at = at + t
    fx[0] = ax
    fy[0] = ay
    tq[0] = at


cdef inline void _wall_force_friction(const System *s, int64_t i, double *fx, double *fy,
                                      double *tq) noexcept nogil:
    # _wall_force's normal terms, then each wall's tangential one
    # (static_friction) with its history slot and the walls' KT
    cdef double d[4]
    cdef double ft[2]
    cdef double *f
    cdef double *slots = &s.wxi[8 * <int64_t>s.ids[i]]
    cdef double sign, fn
    cdef int k
    wall_overlaps(s, i, d)
    for k in range(4):
        if d[k] > 0.0:
            sign = _wall_sign(k)
            fn = _wall_normal(s, i, k, d[k])
            f = fx if k < 2 else fy
            f[0] = f[0] + sign * fn
            if k < 2:
                tq[0] = tq[0] + static_friction(s, i, sign, 0.0, d[k], fn, s.wKT,
                                                &slots[2 * k], ft)
            else:
                tq[0] = tq[0] + static_friction(s, i, 0.0, sign, d[k], fn, s.wKT,
                                                &slots[2 * k], ft)
            if ft[0] != 0.0 or ft[1] != 0.0:
                fx[0] = fx[0] + ft[0]
                fy[0] = fy[0] + ft[1]
        elif s.hupdate:
            slots[2 * k] = 0.0
            slots[2 * k + 1] = 0.0


cdef inline void _segment_force_friction(System *s, int64_t i, double *fx, double *fy,
                                         double *tq) noexcept nogil:
    """_segment_force's normal terms, then each segment's tangential one
    (static_friction with the segment's KT), in file order.  The xi of a
    contact is read from the user's current slots (s.sidx, s.sxi: ascending
    segment index, so one forward merge finds them; a new contact starts at
    zero); an advancing pass writes the contacts it found, in file order, to
    the user's spare slots (s.sidx_w, s.sxi_w), so a contact that ended is
    gone.  More contacts than slots: the forces are still every contact's,
    the slots hold the first sslots, sn_w the true count, and s.sfull says
    so (segment_history_commit grows the slots and calls this again)."""
    cdef int64_t c = segment_cell(s, i), q, k
    cdef int64_t u = s.ids[i], nslot = s.sslots, base = u * nslot
    cdef int64_t o = 0, old = 0, cnt = 0
    cdef double delta, fn, nx = 0.0, ny = 0.0
    cdef double xi[2]
    cdef double ft[2]
    cdef const double *held
    if c >= 0 and s.sg_start[c] < s.sg_start[c + 1]:
        old = s.sn[u]
        for q in range(s.sg_start[c], s.sg_start[c + 1]):
            k = s.sg_idx[q]
            delta = segment_overlap(s, i, k, &nx, &ny)
            if not (delta > 0.0):
                continue
            fn = _segment_normal(s, i, k, delta, nx, ny)
            fx[0] = fx[0] + fn * nx
            fy[0] = fy[0] + fn * ny
            held = seg_history_find(s, base, old, k, &o)
            if held != NULL:
                xi[0] = held[0]
                xi[1] = held[1]
            else:
                xi[0] = 0.0
                xi[1] = 0.0
            tq[0] = tq[0] + static_friction(s, i, nx, ny, delta, fn, s.sKT[k], xi, ft)
            if ft[0] != 0.0 or ft[1] != 0.0:
                fx[0] = fx[0] + ft[0]
                fy[0] = fy[0] + ft[1]
            if s.hupdate:
                if cnt < nslot:
                    s.sidx_w[base + cnt] = <int32_t>k
                    s.sxi_w[2 * (base + cnt)] = xi[0]
                    s.sxi_w[2 * (base + cnt) + 1] = xi[1]
                cnt += 1
    if s.hupdate:
        s.sn_w[u] = <int32_t>cnt
        if cnt > nslot:
            pyc_fetch_add(&s.sfull, 1)


cdef int segment_history_commit(System *s, int nthreads) noexcept nogil:
    """After a force pass that advanced the histories of a scene with
    segments and friction: when some disc ran out of segment slots, grow
    them (to the largest count found, at least doubled) and redo those
    discs' segment terms (the same inputs: the same xi, now all stored);
    then the spare slots become the current ones.  PYC_OK, or PYC_ENOMEM
    with the current slots as they were before the pass."""
    cdef int64_t u, i, need = 0, old = s.sslots
    cdef double fx, fy, t
    cdef int err
    if s.sfull:
        for u in range(s.n):
            if s.sn_w[u] > need:
                need = s.sn_w[u]
        err = seg_history_restride(s, max(need, 2 * old), nthreads)
        if err != PYC_OK:
            return err
        for i in prange(s.n, nogil=True, num_threads=nthreads, schedule='static'):
            if not s.fixed[i] and s.sn_w[s.ids[i]] > old:
                fx = 0.0
                fy = 0.0
                t = 0.0
                _segment_force_friction(s, i, &fx, &fy, &t)
        s.sfull = 0
    seg_history_swap(s)
    return PYC_OK


cdef inline void _friction_rest(System *s, int64_t i, double fx, double fy, double t) noexcept nogil:
    # after the contacts (fx, fy, torque t): walls, segments, gravity, store.
    # A fixed disc's row only advanced its copies of the histories (its
    # partners' rows are their own): it feels no force, no wall, no segment
    if s.fixed[i]:
        return
    if s.has_walls:
        _wall_force_friction(s, i, &fx, &fy, &t)
    if s.has_segments:
        # (a call of its own, by value: the sums here stay in registers)
        _friction_rest_segments(s, i, fx, fy, t)
        return
    if s.has_gravity:
        fx = fx + s.m[i] * s.gx
        fy = fy + s.m[i] * s.gy
    s.f[2 * i] = fx
    s.f[2 * i + 1] = fy
    s.tq[i] = t


cdef void _friction_rest_segments(System *s, int64_t i, double fx, double fy,
                                  double t) noexcept nogil:
    # _friction_rest's tail with segments: segments, gravity, store
    _segment_force_friction(s, i, &fx, &fy, &t)
    if s.has_gravity:
        fx = fx + s.m[i] * s.gx
        fy = fy + s.m[i] * s.gy
    s.f[2 * i] = fx
    s.f[2 * i + 1] = fy
    s.tq[i] = t


cdef enum:
    FRICTION_ROOM = 1024    # screened entries per flush of _friction_rows, on the stack


cdef inline void _friction_flush(const System *s, const NList *nl, int64_t c,
                                 const int64_t *ck, const int32_t *cr, const int32_t *cj,
                                 const double *sx, const double *sy, const double *s2,
                                 const double *sr, int64_t lo, double *ax_, double *ay_,
                                 double *at_) noexcept nogil:
    # the terms of c screened entries (entry ck, row cr, neighbour cj) by
    # _friction_terms.h, an entry at zero separation redone by
    # _friction_term, then summed into their rows in entry order, each row
    # from 0.0 (an entry not in contact adds +0.0: the sums are never -0.0,
    # so that changes no bit), and the histories stored: _contact_gather_friction's values
    cdef double tx[FRICTION_ROOM]
    cdef double ty[FRICTION_ROOM]
    cdef double tq[FRICTION_ROOM]
    cdef double xa[FRICTION_ROOM]
    cdef double xb[FRICTION_ROOM]
    cdef double slot[2]
    cdef int64_t t, i, prev
    cdef double ax, ay, at
    cdef double *hxi = s.hxi
    cdef pyc_friction_consts kc
    if c == 0:
        return
    kc.law = s.law
    kc.K = s.K
    kc.C = s.C
    kc.mu = s.mu
    kc.KT = s.KT
    kc.neg_inv_KT = -1.0 / s.KT
    kc.CT = s.CT
    kc.h = s.hstep
    kc.update = s.hupdate
    kc.uniform = s.uniform_r
    kc.r0 = s.r0
    kc.half_H = 0.5 * s.H
    kc.lammps_arms = s.lammps_arms
    if pyc_friction_terms(c, cr, cj, ck, sx, sy, s2, sr, s.v, s.w, s.r, hxi, &kc,
                          tx, ty, tq, xa, xb):
        for t in range(c):
            if s2[t] == 0.0:
                slot[0] = hxi[2 * ck[t]]
                slot[1] = hxi[2 * ck[t] + 1]
                if not _friction_term(s, cr[t], cj[t], sx[t], sy[t], s2[t], sr[t],
                                      kc.neg_inv_KT, slot, &tx[t], &ty[t], &tq[t]):
                    tx[t] = 0.0
                    ty[t] = 0.0
                    tq[t] = 0.0
                xa[t] = slot[0]
                xb[t] = slot[1]
    # rows ascend and each row's entries are together: a running sum, which
    # a new row restarts from its own sum so far (a select, no branch)
    ax = 0.0
    ay = 0.0
    at = 0.0
    prev = -1
    for t in range(c):
        i = cr[t]
        ax = pyc_select_keep(ax, i == prev) + tx[t]
        ay = pyc_select_keep(ay, i == prev) + ty[t]
        at = pyc_select_keep(at, i == prev) + tq[t]
        ax_[i - lo] = ax
        ay_[i - lo] = ay
        at_[i - lo] = at
        prev = i
    if kc.update:
        for t in range(c):
            hxi[2 * ck[t]] = xa[t]
            hxi[2 * ck[t] + 1] = xb[t]


cdef inline int _friction_rows(System *s, const NList *nl, int64_t lo, int64_t hi, double half,
                               int check) noexcept nogil:
    """f, the torque and the histories of discs lo..hi-1 (at most
    GATHER_ROWS): the bits of _contact_gather_friction row by row (which the
    general paths take, and a row too long for the buffers).  About half the
    list entries are in the skin, not in contact, and a branch on that is a
    coin toss (so is a short row's end): runs of whole rows with at most
    FRICTION_ROOM entries go through a flat, branch-free screen
    (_screen.h's pyc_screen_friction) that lists the entries that may touch
    or hold a history to end, then their terms are computed two at a time
    (_friction_flush) and summed into their rows in entry order.  An entry
    screened out holds no history (or keeps it: an evaluation that does not
    advance), so nothing of it is written.  Each row starts from 0.0."""
    cdef int64_t ck[FRICTION_ROOM]
    cdef int32_t ti[FRICTION_ROOM]
    cdef int32_t cr[FRICTION_ROOM]
    cdef int32_t cj[FRICTION_ROOM]
    cdef double sx[FRICTION_ROOM]
    cdef double sy[FRICTION_ROOM]
    cdef double s2[FRICTION_ROOM]
    cdef double sr[FRICTION_ROOM]
    cdef double ax_[GATHER_ROWS]
    cdef double ay_[GATHER_ROWS]
    cdef double at_[GATHER_ROWS]
    cdef const int64_t *start = nl.start
    cdef const int32_t *idx = nl.idx
    cdef int64_t i, e, t, c, m, k0, k1, npf
    cdef int64_t nn = s.n
    # the entries whose neighbours the screen may prefetch (0: none)
    cdef int64_t kpf = start[nn] if nn >= PREFETCH_MIN else 0
    cdef int bad = 0
    cdef pyc_screen_geom g = pyc_screen_geom_make(s.periodic, s.Lx, s.Ly, s.uniform_r,
                                                  (s.r0 + s.r0) + s.H, s.H)
    for i in range(lo, hi):
        ax_[i - lo] = 0.0
        ay_[i - lo] = 0.0
        at_[i - lo] = 0.0
    if s.has_contact and s.general:
        for i in range(lo, hi):
            _contact_gather_friction(s, nl, i, &ax_[i - lo], &ay_[i - lo], &at_[i - lo])
    elif s.has_contact:
        i = lo
        while i < hi:
            k0 = start[i]
            if start[i + 1] - k0 > FRICTION_ROOM:
                _contact_gather_friction(s, nl, i, &ax_[i - lo], &ay_[i - lo], &at_[i - lo])
                i += 1
                continue
            # rows i..e-1: as many whole rows as fit
            e = i + 1
            while e < hi and start[e + 1] - k0 <= FRICTION_ROOM:
                e += 1
            k1 = start[e]
            m = k1 - k0
            if m == 0:
                i = e
                continue
            # the row of each entry: the last row starting at its position
            # (an empty row is overwritten by the next), carried forward
            for t in range(m):
                ti[t] = -1
            for t in range(i, e):
                if start[t] - k0 < m:
                    ti[start[t] - k0] = <int32_t>t
            npf = min(max(kpf - k1, 0), m)
            c = pyc_screen_friction(m, ti, &idx[k0], k0, &idx[k1], npf, s.x, s.r, s.v, s.w,
                                    &s.hxi[2 * k0], s.hupdate, &g, ck, cr, cj, sx, sy, s2, sr)
            _friction_flush(s, nl, c, ck, cr, cj, sx, sy, s2, sr, lo, ax_, ay_, at_)
            i = e
    if s.nmovable == nn and not s.has_walls and not s.has_segments and not s.general:
        return _friction_store(s, lo, hi, ax_, ay_, at_, half, check)
    for i in range(lo, hi):
        _friction_rest(s, i, ax_[i - lo], ay_[i - lo], at_[i - lo])
        if check and not s.fixed[i]:
            bad |= not _kick_is_finite(s, i, half)
    return bad


cdef inline int _friction_store(System *s, int64_t lo, int64_t hi, const double *ax_,
                                const double *ay_, const double *at_, double half,
                                int check) noexcept nogil:
    # _friction_rest and the kick check of discs lo..hi-1 when every disc
    # moves and there is neither a wall nor a segment: gravity and the store,
    # the same operations, over pointers held in locals (a store through
    # s.f would otherwise make the compiler reload every field of s); the
    # check is _kick_is_finite itself, the one definition of a kick
    cdef double *f = s.f
    cdef double *tq = s.tq
    cdef const double *m = s.m
    cdef double gx = s.gx, gy = s.gy, fx, fy
    cdef int grav = s.has_gravity, bad = 0
    cdef int64_t i
    for i in range(lo, hi):
        fx = ax_[i - lo]
        fy = ay_[i - lo]
        if grav:
            fx = fx + m[i] * gx
            fy = fy + m[i] * gy
        f[2 * i] = fx
        f[2 * i + 1] = fy
        tq[i] = at_[i - lo]
        if check:
            bad |= not _kick_is_finite(s, i, half)
    return bad


# (_gather_span and _gather_claims with _friction_rows: a copy of their own,
# since one span loop calling either kind of block slows the frictionless
# gather by half -- its blocks are no longer inlined where they run)
cdef inline int _friction_span(System *s, const NList *nl, int64_t lo, int64_t hi, double half,
                               int check) noexcept nogil:
    """_friction_rows over discs lo..hi-1, GATHER_ROWS at a time."""
    cdef int64_t b = lo
    cdef int bad = 0
    while b < hi:
        bad |= _friction_rows(s, nl, b, min(b + GATHER_ROWS, hi), half, check)
        b += GATHER_ROWS
    return bad


cdef inline int _friction_claims(System *s, const NList *nl, long long *q, int t, int nthreads,
                                 double half, int check) noexcept nogil:
    """_friction_span over the blocks thread t claims (span_claim)."""
    cdef int k = 0, bad = 0
    cdef int64_t lo, hi
    while span_claim(q, t, nthreads, s.n, CLAIM_DISCS, &k, &lo, &hi):
        bad |= _friction_span(s, nl, lo, hi, half, check)
    return bad


cdef int _friction_pass(System *s, NList *nl, double half, int check, int nthreads) noexcept nogil:
    """f and the torque of every movable disc, and the histories of every
    disc's rows (fixed ones too: their copies are read by the energy), in
    blocks of GATHER_ROWS over memory order (each disc's values are its
    own: who computes them changes no bit).  As _force_pass's flat gather:
    thread t its own span first (the discs the velocity-Verlet pass just
    moved on its core), then blocks claimed from the far end of the others'."""
    cdef int64_t b, nb = (s.n + GATHER_ROWS - 1) // GATHER_ROWS
    cdef int t
    cdef int bad = 0
    cdef long long q[MAXCLAIM * CLAIM_PAD]
    if nthreads <= MAXCLAIM:
        for t in range(nthreads):
            q[t * CLAIM_PAD] = 0
        for t in prange(nthreads, nogil=True, num_threads=nthreads, schedule='static'):
            bad |= _friction_claims(s, nl, &q[0], t, nthreads, half, check)
        return bad
    for b in prange(nb, nogil=True, num_threads=nthreads, schedule='guided'):
        bad |= _friction_rows(s, nl, b * GATHER_ROWS, min((b + 1) * GATHER_ROWS, s.n), half,
                              check)
    return bad


cdef enum:
    GATHER_ROWS = 64        # rows per parallel work item
    CLAIM_DISCS = 1024      # rows per block a thread claims (span_claim)
    GATHER_ROOM = 1024      # pair terms per block, on the stack


cdef void _undamped_terms(int law, double K, double *sx, double *sy, const double *s2,
                          const double *sr, double reach0, int64_t c) noexcept nogil:
    """_pair_term with C == 0 for c pairs at once: (sx, sy) = x_i - x_j in,
    the force on i out; s2 their squares, sr the reaches.  The same
    operations in the same order as _pair_term, in a loop with no branch and
    no call, which the compiler turns into SIMD (sqrt and division by two
    lanes with SSE2: correctly rounded, so the same bits).  d == 0 gives
    garbage here; the caller redoes those pairs with _pair_term.  sr NULL:
    every reach is reach0 (a loop of its own, so both are SIMD)."""
    cdef int64_t t
    cdef double d, delta, inv, fn
    if sr == NULL:
        for t in range(c):
            d = sqrt(s2[t])
            delta = reach0 - d
            delta = delta if delta > 0.0 else 0.0
            inv = 1.0 / d
            fn = pyc_law_spring(law, K, delta)
            sx[t] = fn * (sx[t] * inv)
            sy[t] = fn * (sy[t] * inv)
        return
    for t in range(c):
        d = sqrt(s2[t])
        delta = sr[t] - d
        # pyc_positive_part's value (delta if delta > 0 else +0.0, NaN -> 0),
        # as a select the vectoriser knows
        delta = delta if delta > 0.0 else 0.0
        inv = 1.0 / d
        fn = pyc_law_spring(law, K, delta)
        sx[t] = fn * (sx[t] * inv)
        sy[t] = fn * (sy[t] * inv)


cdef inline int _gather_rows(System *s, const NList *nl, int64_t lo, int64_t hi, double half,
                             int check) noexcept nogil:
    """f of discs lo..hi-1 (all movable: movable[i] == i) and, if check, 1 when
    some half kick with it is not finite.  The same bits as _particle_force.

    A row is a few pairs long, and about half of them are in the skin, not in
    contact.  Row by row, the short loop's exit is mispredicted with a sqrt and
    a division in flight for each pair; here the block's pairs go through flat
    loops instead: a cheap screen (pair_overlap's pre-test: a superset of the
    contacts) lists the pairs that may touch, then their terms are computed
    exactly as _contact_gather computes them (all at once, in SIMD, by
    _undamped_terms or _damped_terms.h) and summed into their rows in
    row order, each row from 0.0 (the row changes without a branch).  A pair
    screened out would have added an exact zero (rows never sum to -0.0), so
    skipping it changes no bit.  A block of more than GATHER_ROOM pairs goes
    row by row through _contact_gather."""
    cdef int32_t ti[GATHER_ROOM]
    cdef int32_t ci[GATHER_ROOM]
    cdef int32_t cj[GATHER_ROOM]
    # the screened pairs' separations, squares and reaches; then their terms
    # (in place of the separations)
    cdef double sx[GATHER_ROOM]
    cdef double sy[GATHER_ROOM]
    cdef double s2[GATHER_ROOM]
    cdef double sr[GATHER_ROOM]
    # (damped: v_i - v_j of the screened pairs)
    cdef double dvx[GATHER_ROOM]
    cdef double dvy[GATHER_ROOM]
    cdef double ax_[GATHER_ROWS]
    cdef double ay_[GATHER_ROWS]
    cdef const int64_t *start = nl.start
    cdef const int32_t *idx = nl.idx
    cdef int64_t k0 = start[lo], m = start[hi] - start[lo], t, i, j, prev, c, npf
    cdef const double *x = s.x
    cdef const double *r = s.r
    cdef const double *v = s.v
    cdef double H = s.H, K = s.K, C = s.C, Lx = s.Lx, Ly = s.Ly
    cdef int periodic = s.periodic, ur = s.uniform_r
    cdef double reach0 = (s.r0 + s.r0) + H     # (r_i + r_j) + H when all radii are r0
    cdef double ax, ay
    cdef pyc_screen_geom g
    cdef int bad = 0
    cdef int64_t nn = s.n, k1 = start[hi]
    cdef int pf = nn >= PREFETCH_MIN
    # the pair entries whose neighbours the screen may prefetch (0: none)
    cdef int64_t kpf = start[nn] if pf else 0
    if m > GATHER_ROOM:
        return _gather_each(s, nl, lo, hi, NULL, half, check)
    # ask for the next block's rows: its x, f, offsets, and the pair indices of
    # the next two blocks (this host's hardware prefetch does not keep up at
    # large N; the screen below asks for the next block's neighbours' x)
    if pf:
        for t in range(hi, min(hi + GATHER_ROWS, nn), 4):
            pyc_prefetch(&x[2 * t])
            pyc_prefetch_w(&s.f[2 * t])
        for t in range(hi, min(hi + GATHER_ROWS, nn), 8):
            pyc_prefetch(&start[t])
        for t in range(k1 + m, min(k1 + 2 * m, kpf), 16):
            pyc_prefetch(&idx[t])
    # the row of each pair: the last row starting at a pair's position (rows
    # ascend, so an empty row is overwritten by the next), carried forward
    for t in range(m):
        ti[t] = -1
    for i in range(lo, hi):
        ax_[i - lo] = 0.0
        ay_[i - lo] = 0.0
        if start[i] - k0 < m:
            ti[start[i] - k0] = <int32_t>i
    # screen: the pairs that may touch (a superset: pair_overlap's pre-test),
    # with their separations, squares and reaches (only when the radii
    # differ: else reach0), in C with SSE2 (_screen.h).  It prefetches the
    # x of the next block's neighbours: entries k1 .. kpf-1
    g = pyc_screen_geom_make(periodic, Lx, Ly, ur, reach0, H)
    npf = min(max(kpf - k1, 0), m)
    c = pyc_screen(m, &ti[0], &idx[k0], &idx[k1], npf, x, r, &g,
                   &ci[0], &cj[0], &sx[0], &sy[0], &s2[0], &sr[0])
    # the terms, into sx, sy
    if C == 0.0:
        # (coincident centres, where it divided by zero, are redone below)
        _undamped_terms(s.law, K, sx, sy, s2, NULL if ur else sr, reach0, c)
    else:
        for t in range(c):
            i = ci[t]
            j = cj[t]
            dvx[t] = v[2 * i] - v[2 * j]
            dvy[t] = v[2 * i + 1] - v[2 * j + 1]
        pyc_damped_terms(s.law, K, C, sx, sy, s2, NULL if ur else sr, reach0, dvx, dvy, c)
    # summed into their rows, in row order
    ax = 0.0
    ay = 0.0
    prev = -1
    for t in range(c):
        i = ci[t]
        if s2[t] == 0.0:
            # coincident centres: _pair_term itself
            _pair_term(s, i, cj[t], 0.0, 0.0, 0.0, reach0 if ur else sr[t], K, C, v[2 * i],
                       v[2 * i + 1], &sx[t], &sy[t])
        # a new row starts from 0.0 (a select: the same bits as a fresh sum)
        ax = pyc_select_keep(ax, i == prev) + sx[t]
        ay = pyc_select_keep(ay, i == prev) + sy[t]
        ax_[i - lo] = ax
        ay_[i - lo] = ay
        prev = i
    for i in range(lo, hi):
        _particle_rest(s, i, ax_[i - lo], ay_[i - lo])
        if check:
            bad |= not _kick_is_finite(s, i, half)
    return bad


cdef inline int _gather_each(System *s, const NList *nl, int64_t lo, int64_t hi,
                             const int32_t *which, double half, int check) noexcept nogil:
    """Row by row: discs which[lo:hi] (which NULL: discs lo..hi-1)."""
    cdef int64_t ii, i
    cdef int bad = 0
    for ii in range(lo, hi):
        i = which[ii] if which != NULL else ii
        _particle_force(s, nl, i)
        if check:
            bad |= not _kick_is_finite(s, i, half)
    return bad


cdef inline int _gather_movable(System *s, const NList *nl, int64_t lo, int64_t hi, double half,
                                int check) noexcept nogil:
    # some discs fixed (or the general paths asked for): movable[lo:hi], row by row
    return _gather_each(s, nl, lo, hi, s.movable, half, check)


cdef inline int _kick_is_finite(const System *s, int64_t i, double half) noexcept nogil:
    cdef double vx, vy
    kick_velocity(s, i, half, s.v[2 * i], s.v[2 * i + 1], &vx, &vy)
    return isfinite(vx) and isfinite(vy)


cdef int _force_pass(System *s, NList *nl, double half, int check, int nthreads) noexcept nogil:
    """f of every movable disc, in blocks of GATHER_ROWS; with check, 1 when
    some half kick with it is not finite.  The flat gather when every disc is
    movable (and the specialised paths are on), else row by row."""
    cdef int64_t b, nb = (s.nmovable + GATHER_ROWS - 1) // GATHER_ROWS
    cdef int t
    cdef int bad = 0
    cdef int flat = s.has_contact and s.nmovable == s.n and not s.general
    cdef long long q[MAXCLAIM * CLAIM_PAD]
    if s.has_friction:
        return _friction_pass(s, nl, half, check, nthreads)
    if flat:
        # thread t gathers its own span (thread_span_start): the discs whose
        # x and v the velocity-Verlet pass just wrote on this core, and whose
        # f it will read here next -- then, if it is done first, blocks from
        # the far end of the others' (span_claim)
        if nthreads <= MAXCLAIM:
            for t in range(nthreads):
                q[t * CLAIM_PAD] = 0
            for t in prange(nthreads, nogil=True, num_threads=nthreads, schedule='static'):
                bad |= _gather_claims(s, nl, &q[0], t, nthreads, half, check)
        else:
            for t in prange(nthreads, nogil=True, num_threads=nthreads, schedule='static'):
                bad |= _gather_span(s, nl, thread_span_start(s.n, t, nthreads),
                                    thread_span_start(s.n, t + 1, nthreads), half, check)
        return bad
    # guided: a thread whose core the host slows for a while does less,
    # instead of everyone waiting for it (each disc's force is its own, so who
    # computes it changes no bit)
    for b in prange(nb, nogil=True, num_threads=nthreads, schedule='guided'):
        bad |= _gather_movable(s, nl, b * GATHER_ROWS,
                               min((b + 1) * GATHER_ROWS, s.nmovable), half, check)
    return bad


cdef inline int _gather_span(System *s, const NList *nl, int64_t lo, int64_t hi, double half,
                             int check) noexcept nogil:
    """_gather_rows over discs lo..hi-1, GATHER_ROWS at a time."""
    cdef int64_t b
    cdef int bad = 0
    b = lo
    while b < hi:
        bad |= _gather_rows(s, nl, b, min(b + GATHER_ROWS, hi), half, check)
        b += GATHER_ROWS
    return bad


cdef inline int _gather_claims(System *s, const NList *nl, long long *q, int t, int nthreads,
                               double half, int check) noexcept nogil:
    """_gather_span over the blocks thread t claims (span_claim)."""
    cdef int k = 0, bad = 0
    cdef int64_t lo, hi
    while span_claim(q, t, nthreads, s.n, CLAIM_DISCS, &k, &lo, &hi):
        bad |= _gather_span(s, nl, lo, hi, half, check)
    return bad


cdef void compute_forces(System *s, NList *nl, int nthreads) noexcept nogil:
    """f[i] for every movable i from the current x, v (neighbour list must be valid)."""
    _force_pass(s, nl, 0.0, 0, nthreads)


cdef int compute_forces_kick_ok(System *s, NList *nl, double half, int nthreads) noexcept nogil:
    """compute_forces, and whether every movable particle's half kick v + half * f / m
    will be finite (1) -- so that a fused pass after it cannot fail half way."""
    return _force_pass(s, nl, half, 1, nthreads) == 0


cdef inline double _wall_energy(const System *s, int64_t i, double *maxov) noexcept nogil:
    cdef double d[4]
    cdef double e = 0.0
    cdef int k
    wall_overlaps(s, i, d)
    for k in range(4):
        if d[k] > 0.0:
            e = e + pyc_law_energy(s.law, s.wK, d[k])
            if d[k] > maxov[0]:
                maxov[0] = d[k]
    return e


cdef inline double _segment_energy(const System *s, int64_t i, double *maxov) noexcept nogil:
    # K_k delta^2 / 2 of every segment touching disc i, in file order
    cdef int64_t c = segment_cell(s, i), q, k
    cdef double delta, nx = 0.0, ny = 0.0, e = 0.0
    if c < 0:
        return 0.0
    for q in range(s.sg_start[c], s.sg_start[c + 1]):
        k = s.sg_idx[q]
        delta = segment_overlap(s, i, k, &nx, &ny)
        if delta > 0.0:
            e = e + pyc_law_energy(s.law, s.seg[5 * k + 4], delta)
            if delta > maxov[0]:
                maxov[0] = delta
    return e


cdef inline void _particle_energy(const System *s, const NList *nl, int64_t i, double *ekin,
                                  double *epot, int64_t *ncont, double *maxov) noexcept nogil:
    # the energies of particle i go to ekin[0], epot[0], ncont[0], maxov[0]
    cdef int64_t k, j, cnt = 0
    cdef double nx = 0.0, ny = 0.0, delta, e = 0.0, mo = 0.0
    cdef double vx = s.v[2 * i], vy = s.v[2 * i + 1]
    if s.has_contact:
        for k in range(nl.start[i], nl.start[i + 1]):
            j = nl.idx[k]
            delta = pair_overlap(s, i, j, &nx, &ny)
            if delta > 0.0:
                # each side carries half of the pair's K delta^2 / 2
                e = e + 0.5 * pyc_law_energy(s.law, s.K, delta)
                if s.ids[j] > s.ids[i]:
                    cnt += 1
                if delta > mo:
                    mo = delta
    if not s.fixed[i]:
        if s.has_walls:
            e = e + _wall_energy(s, i, &mo)
        if s.has_segments:
            e = e + _segment_energy(s, i, &mo)
        if s.has_gravity:
            # unwrapped height in a periodic box: the potential does not jump at a wrap
            if s.periodic:
                e = e - s.m[i] * (s.gx * (s.x[2 * i] + s.img[2 * i] * s.Lx)
                                  + s.gy * (s.x[2 * i + 1] + s.img[2 * i + 1] * s.Ly))
            else:
                e = e - s.m[i] * (s.gx * s.x[2 * i] + s.gy * s.x[2 * i + 1])
    ekin[0] = 0.5 * s.m[i] * (vx * vx + vy * vy)
    epot[0] = e
    ncont[0] = cnt
    maxov[0] = mo


cdef inline void _energy_chunk(const System *s, const NList *nl, int64_t lo, int64_t hi,
                               double *ekin, double *epot, int64_t *ncont,
                               double *maxov) noexcept nogil:
    # users lo..hi-1 in their order, summed one after the other
    cdef int64_t u, i, nc = 0, c
    cdef double ek = 0.0, ep = 0.0, mo = 0.0, a, b, d
    for u in range(lo, hi):
        i = s.inv[u]
        _particle_energy(s, nl, i, &a, &b, &c, &d)
        ek = ek + a
        ep = ep + b
        nc += c
        if d > mo:
            mo = d
    ekin[0] = ek
    epot[0] = ep
    ncont[0] = nc
    maxov[0] = mo


cdef void compute_energy(System *s, NList *nl, int64_t nchunks, double *ekin, double *epot,
                         int64_t *ncont, double *maxov, int nthreads) noexcept nogil:
    """Kinetic and potential energy, contacts (j > i) and deepest overlap of
    the particles with user ids in each of nchunks fixed chunks (chunk c:
    ekin[c], ...), each summed in user order.  The caller adds the chunks in
    order: a fixed order that depends on neither the threads nor the memory
    order, and no per-particle buffers."""
    cdef int64_t c, chunk = (s.n + nchunks - 1) // nchunks
    for c in prange(nchunks, nogil=True, num_threads=nthreads, schedule='static'):
        _energy_chunk(s, nl, min(c * chunk, s.n), min((c + 1) * chunk, s.n),
                      &ekin[c], &epot[c], &ncont[c], &maxov[c])


cdef inline double _segment_tangential_energy(const System *s, int64_t i) noexcept nogil:
    # KT_k |xi|^2 / 2 of each segment k touching disc i now, in file order,
    # xi from the user's current slots (as _segment_force_friction reads them)
    cdef int64_t c = segment_cell(s, i), q, k
    cdef int64_t u = s.ids[i], base = u * s.sslots, o = 0, old = s.sn[u]
    cdef double nx = 0.0, ny = 0.0, e = 0.0
    cdef const double *held
    if c < 0:
        return 0.0
    for q in range(s.sg_start[c], s.sg_start[c + 1]):
        k = s.sg_idx[q]
        if not (segment_overlap(s, i, k, &nx, &ny) > 0.0):
            continue
        held = seg_history_find(s, base, old, k, &o)
        if held != NULL:
            e = e + pyc_tangential_energy(s.sKT[k], held)
    return e


cdef inline void _friction_energy(const System *s, const NList *nl, int64_t i, double *erot,
                                  double *etan) noexcept nogil:
    # disc i's I w^2 / 2 (I = m r^2 / 2) and its share of the tangential
    # springs: half of each pair's (both rows hold a copy of the same
    # length), all of its walls'
    cdef int64_t k, j
    cdef double nx = 0.0, ny = 0.0, e = 0.0
    cdef double d[4]
    cdef int w
    if s.has_contact:
        for k in range(nl.start[i], nl.start[i + 1]):
            j = nl.idx[k]
            if pair_overlap(s, i, j, &nx, &ny) > 0.0:
                e = e + 0.5 * pyc_tangential_energy(s.KT, &s.hxi[2 * k])
    if s.has_walls and not s.fixed[i]:
        wall_overlaps(s, i, d)
        for w in range(4):
            if d[w] > 0.0:
                e = e + pyc_tangential_energy(s.wKT, &s.wxi[8 * <int64_t>s.ids[i] + 2 * w])
    if s.has_segments and not s.fixed[i]:
        e = e + _segment_tangential_energy(s, i)
    erot[0] = 0.5 * (0.5 * s.m[i] * s.r[i] * s.r[i]) * (s.w[i] * s.w[i])
    etan[0] = e


cdef inline void _friction_energy_chunk(const System *s, const NList *nl, int64_t lo, int64_t hi,
                                        double *erot, double *etan) noexcept nogil:
    cdef int64_t u
    cdef double er = 0.0, et = 0.0, a, b
    for u in range(lo, hi):
        _friction_energy(s, nl, s.inv[u], &a, &b)
        er = er + a
        et = et + b
    erot[0] = er
    etan[0] = et


cdef void compute_friction_energy(System *s, NList *nl, int64_t nchunks, double *erot,
                                  double *etan, int nthreads) noexcept nogil:
    """The rotational kinetic energy and the tangential springs' energy of
    the users in each of nchunks fixed chunks (as compute_energy), each
    summed in user order; the caller adds the chunks in order."""
    cdef int64_t c, chunk = (s.n + nchunks - 1) // nchunks
    for c in prange(nchunks, nogil=True, num_threads=nthreads, schedule='static'):
        _friction_energy_chunk(s, nl, min(c * chunk, s.n), min((c + 1) * chunk, s.n),
                               &erot[c], &etan[c])


cdef inline int64_t _contact_row(const System *s, const NList *nl, int64_t i,
                                 int64_t *pairs) noexcept nogil:
    # each pair once, from the side with the smaller user id; written as user ids
    cdef int64_t k, j, cnt = 0
    cdef double nx = 0.0, ny = 0.0
    for k in range(nl.start[i], nl.start[i + 1]):
        j = nl.idx[k]
        if s.ids[j] > s.ids[i] and pair_overlap(s, i, j, &nx, &ny) > 0.0:
            if pairs != NULL:
                pairs[2 * cnt] = s.ids[i]
                pairs[2 * cnt + 1] = s.ids[j]
            cnt += 1
    return cnt


cdef void contact_counts(System *s, NList *nl, int64_t *cnt, int nthreads) noexcept nogil:
    """cnt[i] = number of j > i in contact with i."""
    cdef int64_t i
    for i in prange(s.n, nogil=True, num_threads=nthreads, schedule='static'):
        cnt[i] = _contact_row(s, nl, i, NULL)


cdef void contact_fill(System *s, NList *nl, const int64_t *start, int64_t *pairs,
                       int nthreads) noexcept nogil:
    """Write the contact pairs of row i at pairs[2*start[i]:...] (start = exclusive scan)."""
    cdef int64_t i
    for i in prange(s.n, nogil=True, num_threads=nthreads, schedule='static'):
        _contact_row(s, nl, i, pairs + 2 * start[i])


cdef inline void _tangential_row(const System *s, const NList *nl, int64_t i, int64_t *pairs,
                                 double *out) noexcept nogil:
    # _contact_row's pairs, each with the tangential force on its first disc
    # (out[4c], out[4c+1]) and its contact point (out[4c+2], out[4c+3]):
    # pair_friction's force from the stored history, evaluated, not advanced
    cdef int64_t k, j, cnt = 0
    cdef double nx = 0.0, ny = 0.0, delta, fn, vn, ai
    cdef double vc[2]
    cdef double xi[2]
    cdef double ft[2]
    for k in range(nl.start[i], nl.start[i + 1]):
        j = nl.idx[k]
        if s.ids[j] <= s.ids[i]:
            continue
        delta = pair_overlap(s, i, j, &nx, &ny)
        if not (delta > 0.0):
            continue
        fn = pyc_law_spring(s.law, s.K, delta)
        if s.C != 0.0:
            vn = (s.v[2 * i] - s.v[2 * j]) * nx + (s.v[2 * i + 1] - s.v[2 * j + 1]) * ny
            fn = pyc_law_dashpot(s.law, fn, s.C, vn)
        ai = pair_arm(s, i, delta)
        pair_contact_velocity(s, i, j, nx, ny, delta, vc)
        xi[0] = s.hxi[2 * k]
        xi[1] = s.hxi[2 * k + 1]
        pyc_tangential_linear_history_k(nx, ny, vc[0], vc[1], s.mu * fabs(fn), s.KT, -1.0 / s.KT,
                                        s.CT, 0.0, 0, xi, ft)
        pairs[2 * cnt] = s.ids[i]
        pairs[2 * cnt + 1] = s.ids[j]
        out[4 * cnt] = ft[0]
        out[4 * cnt + 1] = ft[1]
        out[4 * cnt + 2] = s.x[2 * i] - ai * nx
        out[4 * cnt + 3] = s.x[2 * i + 1] - ai * ny
        cnt += 1


cdef void tangential_fill(System *s, NList *nl, const int64_t *start, int64_t *pairs,
                          double *out, int nthreads) noexcept nogil:
    """contact_fill's pairs with their tangential forces and contact points
    (out: 4 doubles a pair: F_t on the first disc [N], the contact point [m]);
    friction only, after a force pass (the histories it stored)."""
    cdef int64_t i
    for i in prange(s.n, nogil=True, num_threads=nthreads, schedule='static'):
        _tangential_row(s, nl, i, pairs + 2 * start[i], out + 4 * start[i])


cdef inline void _static_tangential_one(const System *s, int64_t i, double nx, double ny,
                                        double fn, double KT, const double *slot,
                                        double *out) noexcept nogil:
    # static_friction's force from the history slot (2), evaluated, not
    # advanced (out: F_t [N], the contact point x_i - r_i n [m])
    cdef double xi[2]
    xi[0] = slot[0]
    xi[1] = slot[1]
    static_friction_from(s, i, nx, ny, fn, KT, 0, xi, out)
    out[2] = s.x[2 * i] - s.r[i] * nx
    out[3] = s.x[2 * i + 1] - s.r[i] * ny


cdef int64_t _static_tangential_row(const System *s, int64_t i, int64_t *body,
                                    double *out) noexcept nogil:
    # disc i's contacts with the box walls (bodies -1 left, -2 right, -3
    # bottom, -4 top) and then the segments (their file index), each with
    # its tangential force and contact point (out, 4 doubles) as
    # _wall_force_friction and _segment_force_friction compute them from
    # the stored histories; writes only when body != NULL; returns the count
    cdef int64_t cnt = 0, c, q, k, u, base, o = 0, old
    cdef double d[4]
    cdef double zero[2]
    cdef double sign, fn, delta, nx = 0.0, ny = 0.0
    cdef const double *slot
    if s.fixed[i]:
        return 0
    u = s.ids[i]
    if s.has_walls:
        wall_overlaps(s, i, d)
        for k in range(4):
            if d[k] > 0.0:
                if body != NULL:
                    sign = _wall_sign(k)
                    fn = _wall_normal(s, i, k, d[k])
                    slot = &s.wxi[8 * u + 2 * k]
                    if k < 2:
                        _static_tangential_one(s, i, sign, 0.0, fn, s.wKT, slot, &out[4 * cnt])
                    else:
                        _static_tangential_one(s, i, 0.0, sign, fn, s.wKT, slot, &out[4 * cnt])
                    body[cnt] = -1 - k
                cnt += 1
    if s.has_segments:
        c = segment_cell(s, i)
        if c >= 0 and s.sg_start[c] < s.sg_start[c + 1]:
            base = u * s.sslots
            old = s.sn[u] if s.sn != NULL else 0
            zero[0] = 0.0
            zero[1] = 0.0
            for q in range(s.sg_start[c], s.sg_start[c + 1]):
                k = s.sg_idx[q]
                delta = segment_overlap(s, i, k, &nx, &ny)
                if not (delta > 0.0):
                    continue
                if body != NULL:
                    fn = _segment_normal(s, i, k, delta, nx, ny)
                    slot = seg_history_find(s, base, old, k, &o)
                    if slot == NULL:
                        slot = zero
                    _static_tangential_one(s, i, nx, ny, fn, s.sKT[k], slot, &out[4 * cnt])
                    body[cnt] = k
                cnt += 1
    return cnt


cdef void static_tangential_counts(System *s, int64_t *cnt, int nthreads) noexcept nogil:
    """cnt[i] (n): how many walls and segments movable disc i touches now
    (friction only)."""
    cdef int64_t i
    for i in prange(s.n, nogil=True, num_threads=nthreads, schedule='static'):
        cnt[i] = _static_tangential_row(s, i, NULL, NULL)


cdef void static_tangential_fill(System *s, const int64_t *start, int64_t *body, double *out,
                                 int nthreads) noexcept nogil:
    """Each movable disc's wall and segment contacts at start[i] (memory
    row i): body (-1 .. -4 the box walls left, right, bottom, top; >= 0 a
    segment's file index) and out, 4 doubles each: the tangential force on
    the disc [N] from the contact's stored history (evaluated, not
    advanced) and the contact point x_i - r_i n [m], n the unit normal from
    the body to the disc's centre."""
    cdef int64_t i
    for i in prange(s.n, nogil=True, num_threads=nthreads, schedule='static'):
        _static_tangential_row(s, i, body + start[i], out + 4 * start[i])


def claimed_blocks(int64_t n, int nthreads, int64_t blk, int64_t stall=0):
    """For tests of span_claim: int32 (n,) how many times each of discs
    0..n-1 was claimed, and int32 (n,) by which thread (the last), when
    nthreads threads claim blocks of blk as the passes do.  stall > 0: thread
    0 spins that many iterations per block it claims (a slow core), so the
    others take blocks from the back of its span."""
    import numpy as np
    if not (0 < nthreads <= MAXCLAIM) or blk < 1 or n < 0:
        raise ValueError("need 0 < nthreads <= MAXCLAIM, blk >= 1, n >= 0")
    times_arr = np.zeros(max(n, 1), dtype=np.int32)
    who_arr = np.full(max(n, 1), -1, dtype=np.int32)
    cdef int32_t[::1] times = times_arr, who = who_arr
    cdef long long q[MAXCLAIM * CLAIM_PAD]
    cdef int t
    for t in range(nthreads):
        q[t * CLAIM_PAD] = 0
    for t in prange(nthreads, nogil=True, num_threads=nthreads, schedule='static'):
        _claim_all(&q[0], t, nthreads, n, blk, stall, &times[0], &who[0])
    return times_arr[:n], who_arr[:n]


cdef void _claim_all(long long *q, int t, int nthreads, int64_t n, int64_t blk, int64_t stall,
                     int32_t *times, int32_t *who) noexcept nogil:
    cdef int k = 0
    cdef int64_t lo, hi, i
    cdef volatile double spin = 0.0
    while span_claim(q, t, nthreads, n, blk, &k, &lo, &hi):
        if t == 0:
            for i in range(stall):
                spin = spin + 1.0
        for i in range(lo, hi):
            # (each disc is claimed by one thread only: these are not races)
            times[i] += 1
            who[i] = t


def screen_paths_agree(const int32_t[::1] ti, const int32_t[::1] idx, const double[::1] x,
                       const double[::1] r, int periodic, double Lx, double Ly, int uniform,
                       double reach0, double H):
    """For tests of _screen.h: run the force pass's screen with SSE2 (where
    built with it) and with the scalar loop over one block of m = len(idx)
    pair entries (ti: int32 (m,), the row starting at each entry or -1; idx:
    int32 (m,) neighbours; x: float64 (2n,); r: float64 (n,)), prefetching
    for half of them.  Returns (same, c, sse2): whether both kept the same
    pairs with the same bits, how many they kept, and whether SSE2 ran."""
    import numpy as np
    cdef int64_t m = idx.shape[0], k
    if ti.shape[0] != m or m < 1:
        raise ValueError("need len(ti) == len(idx) >= 1")
    for k in range(m):
        if not (0 <= idx[k] < r.shape[0] and -1 <= ti[k] < r.shape[0]) or 2 * r.shape[0] != x.shape[0]:
            raise ValueError("indices out of range")
    if ti[0] < 0:
        raise ValueError("ti[0] must name a row")
    cdef pyc_screen_geom g = pyc_screen_geom_make(periodic, Lx, Ly, uniform, reach0, H)
    i32 = [np.zeros(m, dtype=np.int32) for _ in range(4)]
    f64 = [np.full(m, np.nan) for _ in range(8)]
    cdef int32_t[::1] ci = i32[0], cj = i32[1], ci2 = i32[2], cj2 = i32[3]
    cdef double[::1] sx = f64[0], sy = f64[1], s2 = f64[2], sr = f64[3]
    cdef double[::1] sx2 = f64[4], sy2 = f64[5], s22 = f64[6], sr2 = f64[7]
    cdef int64_t c = 0, res
    res = pyc_screen_paths_differ(m, &ti[0], &idx[0], &x[0], &r[0], &g, &ci[0], &cj[0],
                                  &sx[0], &sy[0], &s2[0], &sr[0], &ci2[0], &cj2[0], &sx2[0],
                                  &sy2[0], &s22[0], &sr2[0], &c)
    return res == 0, int(c), bool(PYC_SCREEN_SSE2)


def damped_paths_agree(const double[::1] sx, const double[::1] sy, const double[::1] s2,
                       const double[::1] sr, const double[::1] dvx, const double[::1] dvy,
                       double K, double C, double reach0=0.0, bint uniform=False):
    """For tests of _damped_terms.h: the damped normal terms of c = len(sx)
    screened pairs (sx, sy: float64 (c,) x_i - x_j; s2 their squares; sr
    the reaches, or every reach reach0 when uniform; dvx, dvy: v_i - v_j)
    by the SSE2 loop (where built with it) and by its scalar twin.  Returns
    (same, fx, fy, simd): whether both gave the same bits for every pair
    with s2 != 0, the SIMD path's forces on i (float64 (c,) each) and
    whether the SSE2 loop ran."""
    import numpy as np
    cdef int64_t c = sx.shape[0]
    if not (sy.shape[0] == s2.shape[0] == sr.shape[0] == dvx.shape[0] == dvy.shape[0] == c):
        raise ValueError("need len(sx) == len(sy) == ... == len(dvy)")
    ax = np.array(sx, dtype=np.float64)
    ay = np.array(sy, dtype=np.float64)
    bx = ax.copy()
    by = ay.copy()
    if c == 0:
        return True, ax, ay, bool(PYC_DAMPED_TERMS_SSE2)
    cdef double[::1] a_x = ax, a_y = ay, b_x = bx, b_y = by
    cdef int64_t res = pyc_damped_terms_differ(0, K, C, &a_x[0], &a_y[0], &b_x[0], &b_y[0],
                                               &s2[0], NULL if uniform else &sr[0], reach0,
                                               &dvx[0], &dvy[0], c)
    return res == 0, ax, ay, bool(PYC_DAMPED_TERMS_SSE2)


def friction_paths_agree(const int32_t[::1] ci, const int32_t[::1] cj, const int64_t[::1] ck,
                         const double[::1] sx, const double[::1] sy, const double[::1] s2,
                         const double[::1] sr, const double[::1] v, const double[::1] w,
                         const double[::1] r, const double[::1] hxi, double K, double C,
                         double mu, double KT, double CT, double h, int update, int width=0,
                         double H=0.0, int lammps_arms=0):
    """For tests of _friction_terms.h: the terms of c = len(ci) screened
    entries by a SIMD path and by the scalar loop (ci,
    cj: int32 (c,) row and neighbour discs; ck: int64 (c,) entries; sx, sy,
    s2, sr: float64 (c,) separation, its square, reach; v: float64 (2n,);
    w, r: float64 (n,); hxi: float64 (2 entries,)).  Returns (same, terms,
    width): whether both gave the same bits for every entry with s2 != 0
    (radii all equal take the gather that reads no radius, as in the force pass),
    the terms (float64 (5, c): tx, ty, tq, xa, xb; xa, xb NaN unless
    update) and the width that ran: 4 (AVX), 2 (SSE2) or 1 (scalar).  width
    picks the path that is compared with the scalar loop (0: the widest this
    build and CPU have, the one the force pass takes; a width they lack:
    the scalar loop).  H [m]: the contact thickness (sr holds it already);
    it moves the torque arms to (r + H/2) - delta/2.  lammps_arms: v_c with
    the full radii (else with the torque arms)."""
    import numpy as np
    cdef int64_t c = ci.shape[0], t, n = r.shape[0]
    if not (cj.shape[0] == ck.shape[0] == sx.shape[0] == sy.shape[0] == s2.shape[0]
            == sr.shape[0] == c) or c < 1:
        raise ValueError("need len(ci) == len(cj) == ... == len(sr) >= 1")
    if v.shape[0] != 2 * n or w.shape[0] != n:
        raise ValueError("need len(v) == 2 len(r) == 2 len(w)")
    for t in range(c):
        if not (0 <= ci[t] < n and 0 <= cj[t] < n and 0 <= 2 * ck[t] < hxi.shape[0] - 1):
            raise ValueError("indices out of range")
    cdef pyc_friction_consts kc
    kc.law = 0
    kc.K = K
    kc.C = C
    kc.mu = mu
    kc.KT = KT
    kc.neg_inv_KT = -1.0 / KT if KT != 0.0 else -float("inf")
    kc.CT = CT
    kc.h = h
    kc.update = update
    # (uniform radii take the gather that reads none, as in the force pass)
    kc.uniform = n > 0 and bool(np.all(np.asarray(r) == r[0]))
    kc.r0 = r[0] if n > 0 else 0.0
    kc.half_H = 0.5 * H
    kc.lammps_arms = lammps_arms
    a1 = np.full(5 * c, np.nan)
    a2 = np.full(5 * c, np.nan)
    cdef double[::1] o1 = a1, o2 = a2
    cdef int ran = pyc_friction_width() if width == 0 else width
    if ran not in (1, 2, 4) or ran > pyc_friction_width():
        ran = 1
    cdef int64_t res = pyc_friction_paths_differ(ran, c, &ci[0], &cj[0], &ck[0], &sx[0], &sy[0],
                                                 &s2[0], &sr[0], &v[0], &w[0], &r[0], &hxi[0],
                                                 &kc, &o1[0], &o2[0])
    return res == 0, a1.reshape(5, c), ran


def screen_friction_paths_agree(const int32_t[::1] ti, const int32_t[::1] idx,
                                const double[::1] x, const double[::1] r,
                                const double[::1] hxi, int upd, int periodic, double Lx,
                                double Ly, int uniform, double reach0, double H):
    """For tests of _screen.h's frictional screen: pyc_screen_friction with
    SSE2 (where built with it) and its scalar twin over one block of
    m = len(idx) entries (ti: int32 (m,), the row starting at each entry or
    -1; idx: int32 (m,); x: float64 (2n,); r: float64 (n,); hxi: float64
    (2m,), the entries' histories; upd: whether they are read).  Returns
    (same, c): whether both kept the same entries with the same bits, and
    how many they kept."""
    import numpy as np
    cdef int64_t m = idx.shape[0], k
    if ti.shape[0] != m or m < 1 or hxi.shape[0] != 2 * m:
        raise ValueError("need len(ti) == len(idx) == len(hxi) / 2 >= 1")
    for k in range(m):
        if not (0 <= idx[k] < r.shape[0] and -1 <= ti[k] < r.shape[0]) or 2 * r.shape[0] != x.shape[0]:
            raise ValueError("indices out of range")
    if ti[0] < 0:
        raise ValueError("ti[0] must name a row")
    cdef pyc_screen_geom g = pyc_screen_geom_make(periodic, Lx, Ly, uniform, reach0, H)
    a64 = [np.zeros(m, dtype=np.int64) for _ in range(2)]
    a32 = [np.zeros(m, dtype=np.int32) for _ in range(4)]
    f64 = [np.full(4 * m, np.nan) for _ in range(2)]
    cdef int64_t[::1] ck = a64[0], ck2 = a64[1]
    cdef int32_t[::1] cr = a32[0], cj = a32[1], cr2 = a32[2], cj2 = a32[3]
    cdef double[::1] sv = f64[0], sv2 = f64[1]
    cdef int64_t c = 0, res
    res = pyc_screen_friction_paths_differ(m, &ti[0], &idx[0], &x[0], &r[0], &hxi[0], upd, &g,
                                           &ck[0], &cr[0], &cj[0], &sv[0], &ck2[0], &cr2[0],
                                           &cj2[0], &sv2[0], &c)
    return res == 0, int(c)


def friction_width():
    """The lanes the frictional force pass computes its contacts in: 4 (AVX,
    where the CPU has it), 2 (SSE2) or 1 (the scalar loop: a build without
    SIMD)."""
    return int(pyc_friction_width())
