# Friction and spin (docs/format.md section 7): the tangential terms of one
# contact, the wall (static body) version of them, and the contact history
# that survives list rebuilds.  Inline nogil functions, compiled into the
# modules that cimport them (_forces for the terms, _integrate for the merge).
#
# The history is keyed by the user's numbering, never by memory slots: the
# pair history of user u is one row of (partner user id, xi) in ascending
# partner id; it is stored aligned with the neighbour list (entry k's xi at
# xi[2k]) so that the force pass reads it in order, and u's row is found by
# u's memory row (History.mstart) or, across a reorder, by u itself
# (History.ubeg, uend).  The wall slots are 4 per user; the segment slots
# sslots per user (segment index and xi, in file order: seg_history_*
# below).  A reorder moves discs in memory and changes no key, so the
# history needs only its rows indexed by user then (history_index_by_user;
# the rebuild that follows every reorder merges it); a list rebuild changes the rows, and
# history_merge carries every (u, partner) entry over by a merge of u's old
# row and its new one (both ascend by user id).  Each row of a pair keeps
# its own copy of xi; the two copies are bitwise opposites because every
# operation of the law is odd in (n, v_c, xi) (laws/tangential.h).
from cython.parallel cimport prange
from libc.math cimport fabs
from libc.stdint cimport int32_t, int64_t

from ._system cimport NList, System, PYC_OK, PYC_ENOMEM

cdef extern from "laws/tangential.h" nogil:
    void pyc_tangential_linear_history(double nx, double ny, double vcx, double vcy,
                                       double fscrit, double KT, double CT, double h,
                                       int update, double *xi, double *ft)
    void pyc_tangential_linear_history_k(double nx, double ny, double vcx, double vcy,
                                         double fscrit, double KT, double neg_inv_KT, double CT,
                                         double h, int update, double *xi, double *ft)
    double pyc_tangential_energy(double KT, const double *xi)

cdef extern from "_select.h" nogil:
    void pyc_prefetch(const void *p)

cdef extern from "_mem.h" nogil:
    void *pyc_malloc(size_t nbytes)
    void *pyc_calloc(size_t count, size_t size)
    void pyc_free(void *p)


cdef inline double pair_arm(const System *s, int64_t i, double delta) noexcept nogil:
    """Disc i's torque arm in a pair contact of overlap delta: the distance
    (r_i + H/2) - delta/2 from its centre to the contact point (the arms of
    a pair add up to d; _friction_terms.h forms the same with half_H)."""
    return (s.r[i] + 0.5 * s.H) - 0.5 * delta


cdef inline void pair_contact_velocity(const System *s, int64_t i, int64_t j, double nx,
                                       double ny, double delta, double *vc) noexcept nogil:
    """vc (2): the velocity of the contact point of disc i on disc j (unit
    normal n from j to i, overlap delta), v_c = (v_i - v_j) - (a_i w_i +
    a_j w_j) t with t = (-n_y, n_x) and the torque arms a = (r + H/2) -
    delta/2, formed as r_i w_i + r_j w_j + (H/2 - delta/2)(w_i + w_j) (the
    SIMD lanes' operations); with s.lammps_arms the full radii,
    (r_i w_i + r_j w_j), as LAMMPS's pair granular (2025.7.22).  What
    pair_friction feeds the law."""
    cdef double wsum = s.r[i] * s.w[i] + s.r[j] * s.w[j]
    if not s.lammps_arms:
        wsum = wsum + (0.5 * s.H - 0.5 * delta) * (s.w[i] + s.w[j])
    vc[0] = (s.v[2 * i] - s.v[2 * j]) + wsum * ny
    vc[1] = (s.v[2 * i + 1] - s.v[2 * j + 1]) - wsum * nx


cdef inline void static_contact_velocity(const System *s, int64_t i, double nx, double ny,
                                         double *vc) noexcept nogil:
    """vc (2): the velocity of disc i's contact point on a static body
    (unit normal n from the body), v_c = v_i - r_i w_i t: what
    static_friction feeds the law."""
    cdef double wa = s.r[i] * s.w[i]
    vc[0] = s.v[2 * i] + wa * ny
    vc[1] = s.v[2 * i + 1] - wa * nx


cdef inline double pair_friction(const System *s, int64_t i, int64_t j, double nx, double ny,
                                 double delta, double fn, double neg_inv_KT, double *slot,
                                 double *ft) noexcept nogil:
    """The tangential force ft (2) on disc i from disc j in contact (unit
    normal n from j to i, overlap delta, total normal force fn), advancing
    the history slot (2) when s.hupdate; returns the torque on i,
    -a_i (n x F_t) with a_i = (r_i + H/2) - delta/2, the distance from i's
    centre to the contact point (LAMMPS's r_i - delta/2 where H = 0, the bits
    too).  The arms add up to d, a_i + a_j = r_i + r_j + H - delta, so the
    torques keep the angular momentum for any thickness H.  The contact
    point moves at v_c = (v_i - v_j) - (a_i w_i + a_j w_j) t, t = (-n_y, n_x)
    (pair_contact_velocity), with the same arms, so the force's power on
    the discs is F_t . v_c and a sticking spring exchanges energy with them
    without gain; LAMMPS (s.lammps_arms) takes the full radii there.
    neg_inv_KT: -1.0 / s.KT, which the caller divides once per pass."""
    cdef double ai = pair_arm(s, i, delta)
    cdef double vc[2]
    cdef double xi[2]
    pair_contact_velocity(s, i, j, nx, ny, delta, vc)
    xi[0] = slot[0]
    xi[1] = slot[1]
    pyc_tangential_linear_history_k(nx, ny, vc[0], vc[1], s.mu * fabs(fn), s.KT, neg_inv_KT,
                                    s.CT, s.hstep, s.hupdate, xi, ft)
    if s.hupdate:
        slot[0] = xi[0]
        slot[1] = xi[1]
    return -ai * (nx * ft[1] - ny * ft[0])


cdef inline double static_friction(const System *s, int64_t i, double nx, double ny,
                                   double delta, double fn, double KT, double *slot,
                                   double *ft) noexcept nogil:
    """pair_friction against a static body (a box wall, a segment): infinite
    mass, no motion, no spin.  n: the unit normal from the body's closest
    point to the disc's centre; delta: the overlap; fn: the total normal
    force on the disc; KT: the body's tangential stiffness; slot (2): this
    (disc, body) contact's history.  Returns the torque on the disc,
    -r_i (n x F_t): for a wall LAMMPS's fix wall/gran takes the full radius
    both as the torque arm and in v_c = v_i - r_i w_i t."""
    cdef double xi[2]
    cdef double tq
    xi[0] = slot[0]
    xi[1] = slot[1]
    tq = static_friction_from(s, i, nx, ny, fn, KT, s.hupdate, xi, ft)
    if s.hupdate:
        slot[0] = xi[0]
        slot[1] = xi[1]
    return tq


cdef inline double static_friction_from(const System *s, int64_t i, double nx, double ny,
                                        double fn, double KT, int update, double *xi,
                                        double *ft) noexcept nogil:
    """static_friction's law from the history xi (2, in/out: advanced by
    one step when update, else only capped) to the force ft (2); returns
    the torque -r_i (n x F_t).  update 0: the overlay's evaluation
    (_forces.static_tangential_fill) on a copy of the slot."""
    cdef double vc[2]
    static_contact_velocity(s, i, nx, ny, vc)
    pyc_tangential_linear_history(nx, ny, vc[0], vc[1], s.mu * fabs(fn), KT, s.CT, s.hstep,
                                  update, xi, ft)
    return -s.r[i] * (nx * ft[1] - ny * ft[0])


ctypedef struct History:
    # the pair history, aligned with the neighbour list: entry k of the list
    # has its xi at xi[2k] and its partner's user id at pid[k] (so the force
    # pass reads it in the list's order); ubeg[u] .. uend[u] is user u's row
    # while same_order == 0 (below).  A spare set of buffers (pid2, xi2)
    # that the next merge writes; swapped after it.
    int64_t n
    int64_t *ubeg           # (n) by user id
    int64_t *uend           # (n)
    int32_t *pid            # (cap)
    double *xi              # (2 cap)
    int64_t cap
    int32_t *pid2
    double *xi2
    int64_t cap2
    # the list's row starts (by memory row) at the last merge, and whether
    # the memory order is still the one they index: then row i's entries
    # are mstart[i]..mstart[i+1], read in order.  Only a reorder changes the
    # order, and before it history_index_by_user writes ubeg/uend (the same
    # rows by user id, scattered) and clears same_order; the merge after it
    # reads those.  ubeg/uend are the rows only while same_order == 0.
    int64_t *mstart         # (n + 1)
    int same_order


cdef inline int history_init(History *h, int64_t n) noexcept nogil:
    """Empty rows for n users; PYC_ENOMEM when the offsets cannot be allocated."""
    h.n = n
    h.ubeg = <int64_t *>pyc_calloc(n + 1, sizeof(int64_t))
    h.uend = <int64_t *>pyc_calloc(n + 1, sizeof(int64_t))
    h.pid = NULL
    h.xi = NULL
    h.pid2 = NULL
    h.xi2 = NULL
    h.cap = 0
    h.cap2 = 0
    h.mstart = <int64_t *>pyc_calloc(n + 1, sizeof(int64_t))
    h.same_order = 0
    return PYC_OK if (h.ubeg != NULL and h.uend != NULL and h.mstart != NULL) else PYC_ENOMEM


cdef inline void history_free(History *h) noexcept nogil:
    pyc_free(h.ubeg)
    pyc_free(h.uend)
    pyc_free(h.pid)
    pyc_free(h.xi)
    pyc_free(h.pid2)
    pyc_free(h.xi2)
    pyc_free(h.mstart)
    h.mstart = NULL
    h.ubeg = h.uend = NULL
    h.pid = h.pid2 = NULL
    h.xi = h.xi2 = NULL
    h.cap = h.cap2 = 0


cdef inline void _merge_row(History *h, const NList *nl, const System *s, int64_t i) noexcept nogil:
    # the new row of memory row i (user u, partners in ascending user id)
    # from u's old row (also ascending): a partner in both keeps its xi
    cdef int64_t u = s.ids[i], k, o, o1
    cdef int32_t pj
    if h.same_order:
        o = h.mstart[i]
        o1 = h.mstart[i + 1]
    else:
        o = h.ubeg[u]
        o1 = h.uend[u]
    for k in range(nl.start[i], nl.start[i + 1]):
        pj = s.ids[nl.idx[k]]
        while o < o1 and h.pid[o] < pj:
            o += 1
        if o < o1 and h.pid[o] == pj:
            h.xi2[2 * k] = h.xi[2 * o]
            h.xi2[2 * k + 1] = h.xi[2 * o + 1]
            o += 1
        else:
            h.xi2[2 * k] = 0.0
            h.xi2[2 * k + 1] = 0.0
        h.pid2[k] = pj


cdef enum:
    MERGE_AHEAD = 16        # rows between a prefetch of old offsets and their use


cdef inline void _merge_prefetch(const History *h, const System *s, int64_t i) noexcept nogil:
    cdef int64_t u = s.ids[i]
    pyc_prefetch(&h.ubeg[u])
    pyc_prefetch(&h.uend[u])


cdef inline int history_merge(History *h, const NList *nl, System *s, int nt) noexcept nogil:
    """After a list build: the history for the new list's entries, carried
    over from the old rows by user ids, and s.hxi pointed at it.  Each row
    is its own work, so the result is the same for any thread count.
    Returns PYC_OK or PYC_ENOMEM (the old history intact)."""
    cdef int64_t n = s.n, i, total = nl.start[s.n], cap
    cdef int32_t *tpid
    cdef double *txi
    if total > h.cap2:
        cap = total + total // 4 + 16
        pyc_free(h.pid2)
        pyc_free(h.xi2)
        h.pid2 = <int32_t *>pyc_malloc(<size_t>cap * sizeof(int32_t))
        h.xi2 = <double *>pyc_malloc(<size_t>cap * 2 * sizeof(double))
        if h.pid2 == NULL or h.xi2 == NULL:
            pyc_free(h.pid2)
            pyc_free(h.xi2)
            h.pid2 = NULL
            h.xi2 = NULL
            h.cap2 = 0
            return PYC_ENOMEM
        h.cap2 = cap
    for i in prange(n, nogil=True, num_threads=nt, schedule='static'):
        # a row's old offsets are found by its user id, which memory order
        # scatters (a cache miss a row): asked for MERGE_AHEAD rows ahead
        if not h.same_order and i + MERGE_AHEAD < n:
            _merge_prefetch(h, s, i + MERGE_AHEAD)
        _merge_row(h, nl, s, i)
    tpid = h.pid
    h.pid = h.pid2
    h.pid2 = tpid
    txi = h.xi
    h.xi = h.xi2
    h.xi2 = txi
    cap = h.cap
    h.cap = h.cap2
    h.cap2 = cap
    for i in prange(n + 1, nogil=True, num_threads=nt, schedule='static'):
        h.mstart[i] = nl.start[i]
    h.same_order = 1
    s.hxi = h.xi
    return PYC_OK


cdef inline void history_index_by_user(History *h, const System *s, int nt) noexcept nogil:
    """Before a reorder: ubeg/uend by user id from the rows' starts by
    memory row (mstart and the ids of the order they index), so that the
    merge after it finds each user's old row; a no-op when they are so
    already (same_order == 0)."""
    cdef int64_t i, u
    if not h.same_order:
        return
    for i in prange(s.n, nogil=True, num_threads=nt, schedule='static'):
        u = s.ids[i]
        h.ubeg[u] = h.mstart[i]
        h.uend[u] = h.mstart[i + 1]
    h.same_order = 0


# -- the segment walls' histories (System.sn, sidx, sxi and their _w set) ----
# A disc can touch several segments at once (a hopper's corner, the joint of
# a polyline), so each user has sslots slots of (segment index, xi), its
# contacts in file order.  The advancing pass reads the current set and
# writes the spare one, each disc its own slots (no merge in place: a new
# contact may come before a kept one); segment_history_commit (_forces)
# swaps them, and grows sslots first when some disc found more contacts
# than slots (then that disc's slots are rewritten by the same
# computation: nothing is dropped).

cdef enum:
    SEG_SLOTS_START = 2     # slots per disc to begin with (a polyline's joint)


cdef inline int seg_history_init(System *s, int64_t slots) noexcept nogil:
    """Empty segment histories with slots per user (both sets zeroed);
    PYC_ENOMEM when they cannot be allocated (the caller frees)."""
    cdef int64_t n = s.n if s.n > 0 else 1
    s.sslots = slots
    s.sfull = 0
    s.sn = <int32_t *>pyc_calloc(n, sizeof(int32_t))
    s.sn_w = <int32_t *>pyc_calloc(n, sizeof(int32_t))
    s.sidx = <int32_t *>pyc_calloc(n * slots, sizeof(int32_t))
    s.sidx_w = <int32_t *>pyc_calloc(n * slots, sizeof(int32_t))
    s.sxi = <double *>pyc_calloc(2 * n * slots, sizeof(double))
    s.sxi_w = <double *>pyc_calloc(2 * n * slots, sizeof(double))
    return PYC_OK if (s.sn != NULL and s.sn_w != NULL and s.sidx != NULL and s.sidx_w != NULL
                      and s.sxi != NULL and s.sxi_w != NULL) else PYC_ENOMEM


cdef inline double *seg_history_find(const System *s, int64_t base, int64_t old, int64_t k,
                                     int64_t *o) noexcept nogil:
    """The xi (2) of a user's current contact with segment k, or NULL when
    it has none: its slots base .. base + old - 1 ascend by segment index,
    so the callers visit the segments in file order and merge forward from
    o[0], which this advances past k."""
    while o[0] < old and s.sidx[base + o[0]] < k:
        o[0] += 1
    if o[0] < old and s.sidx[base + o[0]] == k:
        o[0] += 1
        return &s.sxi[2 * (base + o[0] - 1)]
    return NULL


cdef inline void seg_history_free(System *s) noexcept nogil:
    pyc_free(s.sn)
    pyc_free(s.sn_w)
    pyc_free(s.sidx)
    pyc_free(s.sidx_w)
    pyc_free(s.sxi)
    pyc_free(s.sxi_w)
    s.sn = s.sn_w = s.sidx = s.sidx_w = NULL
    s.sxi = s.sxi_w = NULL
    s.sslots = 0


cdef inline void _seg_copy(int64_t u, int64_t cnt, int64_t old, int64_t slots,
                           const int32_t *idx, const double *xi, int32_t *nidx,
                           double *nxi) noexcept nogil:
    # user u's first cnt slots from stride old to stride slots
    cdef int64_t q
    for q in range(cnt):
        nidx[u * slots + q] = idx[u * old + q]
        nxi[2 * (u * slots + q)] = xi[2 * (u * old + q)]
        nxi[2 * (u * slots + q) + 1] = xi[2 * (u * old + q) + 1]


cdef inline int seg_history_restride(System *s, int64_t slots, int nt) noexcept nogil:
    """Both sets of slots at slots per user (> sslots), every user's entries
    kept (the spare set's first min(sn_w, sslots), which is what a pass that
    ran out of slots wrote).  PYC_ENOMEM leaves everything as it was."""
    cdef int64_t n = s.n if s.n > 0 else 1, old = s.sslots, u, cw
    cdef int32_t *a
    cdef int32_t *b
    cdef double *xa
    cdef double *xb
    if slots > (<int64_t>1 << 36) // n:
        return PYC_ENOMEM
    a = <int32_t *>pyc_malloc(<size_t>(n * slots) * sizeof(int32_t))
    b = <int32_t *>pyc_malloc(<size_t>(n * slots) * sizeof(int32_t))
    xa = <double *>pyc_malloc(<size_t>(2 * n * slots) * sizeof(double))
    xb = <double *>pyc_malloc(<size_t>(2 * n * slots) * sizeof(double))
    if a == NULL or b == NULL or xa == NULL or xb == NULL:
        pyc_free(a)
        pyc_free(b)
        pyc_free(xa)
        pyc_free(xb)
        return PYC_ENOMEM
    for u in prange(s.n, nogil=True, num_threads=nt, schedule='static'):
        _seg_copy(u, s.sn[u], old, slots, s.sidx, s.sxi, a, xa)
        cw = s.sn_w[u]
        _seg_copy(u, cw if cw < old else old, old, slots, s.sidx_w, s.sxi_w, b, xb)
    pyc_free(s.sidx)
    pyc_free(s.sidx_w)
    pyc_free(s.sxi)
    pyc_free(s.sxi_w)
    s.sidx = a
    s.sidx_w = b
    s.sxi = xa
    s.sxi_w = xb
    s.sslots = slots
    return PYC_OK


cdef inline void seg_history_swap(System *s) noexcept nogil:
    """The spare set, just written by an advancing pass, becomes the current one."""
    cdef int32_t *t
    cdef double *x
    t = s.sn
    s.sn = s.sn_w
    s.sn_w = t
    t = s.sidx
    s.sidx = s.sidx_w
    s.sidx_w = t
    x = s.sxi
    s.sxi = s.sxi_w
    s.sxi_w = x
