# Sorting the particles in memory by cell (row-major), so that neighbours
# are near in memory: cell_order finds the permutation, apply_order applies
# it to every per-particle array of a System.  Inline nogil functions,
# compiled into the module that cimports them (the engine, _integrate).
#
# The sort is invisible from outside: ids / inv map between memory order
# and the user's numbering, and every order-sensitive choice (row order,
# tie-breaks, sums) uses the user's.
from cython.parallel cimport prange
from libc.math cimport sqrt
from libc.stdint cimport int32_t, int64_t
from libc.string cimport memcpy

from ._system cimport Grid, Hash, System, PYC_OK
from ._hash cimport bounding_box, grid_build, hash_build

cdef enum:
    PERMUTE_CHUNKS = 64     # chunks of permute's copy back


ctypedef fused elem_t:
    double
    int64_t
    int32_t


cdef inline void permute(elem_t *a, const int32_t *p, elem_t *tmp, int64_t n, int width,
                         int nt) noexcept nogil:
    """a[k] = a[p[k]] for rows of `width` elements, through tmp (n * width).
    The copy back is by chunks in parallel too: a serial memcpy of 16 MB
    was most of a reorder's time on two threads at N = 1e6."""
    cdef int64_t k, c, chunk = (n + PERMUTE_CHUNKS - 1) // PERMUTE_CHUNKS
    cdef int w
    for k in prange(n, nogil=True, num_threads=nt, schedule='static'):
        for w in range(width):
            tmp[width * k + w] = a[width * p[k] + w]
    for c in prange(PERMUTE_CHUNKS, nogil=True, num_threads=nt, schedule='static'):
        if c * chunk < n:
            memcpy(a + width * c * chunk, tmp + width * c * chunk,
                   width * (min((c + 1) * chunk, n) - c * chunk) * sizeof(elem_t))


cdef inline int cell_order(System *s, Grid *g, Hash *hsort, double skin, int nt,
                           int32_t **order) noexcept nogil:
    """The permutation that sorts s's n >= 2 particles by cell: order[0] =
    the new order (new index k is old index order[0][k]), or NULL when there
    is nothing to sort (every particle at one point).  With one radius class
    the contact hash g is built at the list's skin, and when its buckets are
    the row-major cells (any dense scene) its own counting sort is the order
    (order[0] == g.lev[0].order): no second hash to keep.  Else a coarse
    dense hash, hsort, of about two particles per cell sorts them.  Returns
    PYC_OK or the hash's error."""
    cdef int64_t n = s.n
    cdef int err
    cdef double ox = 0.0, oy = 0.0, side
    cdef double ext[3]
    order[0] = NULL
    if s.nlev == 1:
        err = grid_build(g, s.x, s.r, s.lvl, s.nlev, n, s.H, skin, s.periodic,
                         s.bxmin, s.bymin, s.Lx, s.Ly, nt, s.r0 if s.uniform_r else 0.0)
        if err != PYC_OK:
            return err
        if g.lev[0].linear:
            order[0] = g.lev[0].order
            return PYC_OK
    err = bounding_box(s.x, n, &ox, &oy, ext, nt)
    if err != PYC_OK:
        return err
    if s.periodic:
        ext[0] = s.Lx if s.Lx > s.Ly else s.Ly
    # about two particles per coarse cell of the larger side's square
    # (at most n/2 cells whatever the shape)
    side = ext[0] * sqrt(2.0 / n)
    if not (side > 0.0):
        return PYC_OK
    err = hash_build(hsort, s.x, s.r, NULL, n, side, 1, ox, oy, ext, s.periodic,
                     s.bxmin, s.bymin, s.Lx, s.Ly, nt)
    if err != PYC_OK:
        return err
    order[0] = hsort.order
    return PYC_OK


cdef inline void apply_order(System *s, const int32_t *p, int32_t *scratch, int permute_m,
                             int nt) noexcept nogil:
    """Permute every per-particle array of s by p (new index k is old index
    p[k]): x, v, img, ids, fixed, lvl, and m (when permute_m), 1/m and r
    (unless uniform), and the spin's w, th and 1/I with friction; inv follows ids,
    movable is listed again.  scratch: n
    int32.  The force buffer f is the scratch space for the rest (2n
    doubles): forces are computed again before they are next used (F(x, v)
    of the same state gives the same bits), so there is no buffer of its own
    to keep -- f holds nothing afterwards."""
    cdef int64_t n = s.n, k, nm
    permute(s.x, p, s.f, n, 2, nt)
    permute(s.v, p, s.f, n, 2, nt)
    # (arrays of one value need no permuting)
    if permute_m:
        permute(s.m, p, s.f, n, 1, nt)
    if not s.uniform_m:
        permute(s.invm, p, s.f, n, 1, nt)
    if not s.uniform_r:
        permute(s.r, p, s.f, n, 1, nt)
    permute(s.img, p, <int64_t*>s.f, n, 2, nt)
    if s.has_friction:
        # (the torque is the caller's: like f, it is kept or recomputed there)
        permute(s.w, p, s.f, n, 1, nt)
        permute(s.th, p, s.f, n, 1, nt)
        permute(s.invI, p, s.f, n, 1, nt)
    permute(s.ids, p, scratch, n, 1, nt)
    for k in prange(n, nogil=True, num_threads=nt, schedule='static'):
        scratch[k] = s.fixed[p[k]] | (s.lvl[p[k]] << 1)
    for k in prange(n, nogil=True, num_threads=nt, schedule='static'):
        s.fixed[k] = <unsigned char>(scratch[k] & 1)
        s.lvl[k] = <unsigned char>(scratch[k] >> 1)
        s.inv[s.ids[k]] = <int32_t>k
    if s.nmovable < n:
        # (every disc movable: the list is 0..n-1 before and after)
        nm = 0
        for k in range(n):
            if not s.fixed[k]:
                s.movable[nm] = <int32_t>k
                nm += 1
