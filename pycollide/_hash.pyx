# cython: language_level=3
"""Spatial hash (cells -> buckets), candidate search over the 3x3 block, and
the Verlet neighbour list built from it.

Design (see README "How contacts are found"):

* every disc is hashed by its integer grid cell (cell side >= the largest
  contact reach, plus a rounding margin) into a table of ~n buckets with the
  Teschner hash; no dense grid, so empty space costs nothing;
* buckets are built by a counting sort: parallel histogram (integer atomics:
  the counts do not depend on the order), a scan, a parallel scatter, then each
  bucket is sorted by particle index -- so the layout is identical for every
  thread count;
* candidates of particle i come from the buckets of the 3x3 block of cells
  around i's cell; entries whose cell differs from the searched cell are hash
  aliases and are skipped, which also removes duplicates when two searched
  cells share a bucket;
* every neighbour row is sorted by j, which is the fixed order in which forces
  are later summed: results never depend on the hash layout, the cell size,
  the skin or when the list was rebuilt.
"""
from cython.parallel cimport prange
from libc.math cimport floor, sqrt, isfinite, fabs
from libc.stdint cimport int32_t, int64_t, uint64_t
from libc.stdlib cimport malloc, calloc, realloc, free, qsort
from libc.string cimport memcpy

import numpy as np

from ._openmp_helpers cimport pyc_atomic_fetch_add
from ._system cimport (Hash, NList, System, cell_hash, min_image,
                       PYC_OK, PYC_ENOMEM, PYC_EXTENT, PYC_NONFINITE)

# Cells are (1 + CELL_MARGIN) larger than the reach, plus a term that grows with
# the extent, so that rounding in (x - origin) / side can never put two touching
# discs two cells apart.
cdef double CELL_MARGIN = 1e-12
cdef double EXTENT_MARGIN = 8e-16
cdef double MAX_CELL_COORD = 4.0e18   # well inside int64

cdef enum:
    NCHUNK = 64


cdef int hash_init(Hash *h) noexcept nogil:
    h.n = 0
    h.nbuckets = 0
    h.capacity = 0
    h.bcapacity = 0
    h.cx = NULL; h.cy = NULL; h.pb = NULL; h.order = NULL
    h.scx = NULL; h.scy = NULL; h.start = NULL; h.cursor = NULL
    return PYC_OK


cdef void hash_free(Hash *h) noexcept nogil:
    free(h.cx); free(h.cy); free(h.pb); free(h.order)
    free(h.scx); free(h.scy); free(h.start); free(h.cursor)
    hash_init(h)


cdef int _hash_reserve(Hash *h, int64_t n, int64_t nb) noexcept nogil:
    cdef void *p
    if n > h.capacity:
        p = realloc(h.cx, n * sizeof(int64_t))
        if p == NULL: return PYC_ENOMEM
        h.cx = <int64_t*>p
        p = realloc(h.cy, n * sizeof(int64_t))
        if p == NULL: return PYC_ENOMEM
        h.cy = <int64_t*>p
        p = realloc(h.pb, n * sizeof(int64_t))
        if p == NULL: return PYC_ENOMEM
        h.pb = <int64_t*>p
        p = realloc(h.order, n * sizeof(int32_t))
        if p == NULL: return PYC_ENOMEM
        h.order = <int32_t*>p
        p = realloc(h.scx, n * sizeof(int64_t))
        if p == NULL: return PYC_ENOMEM
        h.scx = <int64_t*>p
        p = realloc(h.scy, n * sizeof(int64_t))
        if p == NULL: return PYC_ENOMEM
        h.scy = <int64_t*>p
        h.capacity = n
    if nb > h.bcapacity:
        p = realloc(h.start, (nb + 1) * sizeof(int64_t))
        if p == NULL: return PYC_ENOMEM
        h.start = <int64_t*>p
        p = realloc(h.cursor, nb * sizeof(int64_t))
        if p == NULL: return PYC_ENOMEM
        h.cursor = <int64_t*>p
        h.bcapacity = nb
    return PYC_OK


cdef inline void _sort_i32(int32_t *a, int64_t n) noexcept nogil:
    # Rows are short (a handful of neighbours): insertion sort; long rows
    # (thousands of coincident discs) go to qsort.  Keys are unique, so the
    # result is the same whatever the algorithm.
    cdef int64_t i, j
    cdef int32_t key
    if n > 48:
        qsort(a, n, sizeof(int32_t), _cmp_i32)
        return
    for i in range(1, n):
        key = a[i]
        j = i - 1
        while j >= 0 and a[j] > key:
            a[j + 1] = a[j]
            j -= 1
        a[j + 1] = key


cdef int _cmp_i32(const void *a, const void *b) noexcept nogil:
    cdef int32_t x = (<const int32_t*>a)[0]
    cdef int32_t y = (<const int32_t*>b)[0]
    return (x > y) - (x < y)


cdef inline void _bucket_sort(Hash *h, int64_t b) noexcept nogil:
    _sort_i32(h.order + h.start[b], h.start[b + 1] - h.start[b])


cdef int hash_build(Hash *h, const double *x, int64_t n, double cell,
                    int periodic, double bxmin, double bymin, double Lx, double Ly,
                    int nthreads) noexcept nogil:
    """Hash the n points x (n, 2) into cells of side >= cell.

    Open space: the origin is the lower-left corner of the points' bounding box,
    so cell coordinates stay small even for points far from (0, 0).  Periodic
    box: the box is split into ncx x ncy equal cells, each side >= cell.
    """
    cdef int64_t nb = 1, i, b, k
    cdef double xmin, xmax, ymin, ymax, ext, side, t
    cdef double cmin[4 * NCHUNK]
    cdef int64_t c, lo, hi, chunk
    cdef int err
    cdef int bad = 0
    while nb < n:
        nb *= 2
    err = _hash_reserve(h, n, nb)
    if err != PYC_OK:
        return err
    h.n = n
    h.nbuckets = nb
    h.mask = <uint64_t>(nb - 1)
    h.periodic = periodic
    if n == 0:
        h.start[0] = 0
        h.ncx = h.ncy = 0
        h.ox = h.oy = 0.0
        h.sx = h.sy = cell
        return PYC_OK
    if periodic:
        h.ox = bxmin
        h.oy = bymin
        h.ncx = <int64_t>floor(Lx / (cell * (1.0 + CELL_MARGIN) + EXTENT_MARGIN * Lx))
        h.ncy = <int64_t>floor(Ly / (cell * (1.0 + CELL_MARGIN) + EXTENT_MARGIN * Ly))
        if h.ncx < 1: h.ncx = 1
        if h.ncy < 1: h.ncy = 1
        h.sx = Lx / h.ncx
        h.sy = Ly / h.ncy
    else:
        # Bounding box by fixed chunks (min/max are exact, so any split gives
        # the same answer); also catches NaN/inf before they become cells.
        chunk = (n + NCHUNK - 1) // NCHUNK
        for c in prange(NCHUNK, nogil=True, num_threads=nthreads, schedule='static'):
            _chunk_bounds(x, c * chunk, min((c + 1) * chunk, n), &cmin[4 * c])
        xmin = cmin[0]; xmax = cmin[1]; ymin = cmin[2]; ymax = cmin[3]
        for c in range(1, NCHUNK):
            if c * chunk >= n:
                break
            if cmin[4 * c] < xmin: xmin = cmin[4 * c]
            if cmin[4 * c + 1] > xmax: xmax = cmin[4 * c + 1]
            if cmin[4 * c + 2] < ymin: ymin = cmin[4 * c + 2]
            if cmin[4 * c + 3] > ymax: ymax = cmin[4 * c + 3]
        if not (isfinite(xmin) and isfinite(xmax) and isfinite(ymin) and isfinite(ymax)):
            return PYC_NONFINITE
        ext = max(xmax - xmin, ymax - ymin)
        if not isfinite(ext):
            return PYC_EXTENT
        side = cell * (1.0 + CELL_MARGIN) + EXTENT_MARGIN * ext
        if ext / side > MAX_CELL_COORD:
            return PYC_EXTENT
        h.ox = xmin
        h.oy = ymin
        h.sx = side
        h.sy = side
        h.ncx = h.ncy = 0
    h.isx = 1.0 / h.sx
    h.isy = 1.0 / h.sy

    for b in prange(nb, nogil=True, num_threads=nthreads, schedule='static'):
        h.cursor[b] = 0
    for i in prange(n, nogil=True, num_threads=nthreads, schedule='static'):
        _hash_point(h, x, i)
        pyc_atomic_fetch_add(&h.cursor[h.pb[i]], 1)
    # exclusive scan of the counts (integers: exact in any order)
    h.start[0] = 0
    for b in range(nb):
        h.start[b + 1] = h.start[b] + h.cursor[b]
        h.cursor[b] = h.start[b]
    for i in prange(n, nogil=True, num_threads=nthreads, schedule='static'):
        k = pyc_atomic_fetch_add(&h.cursor[h.pb[i]], 1)
        h.order[k] = <int32_t>i
    # the scatter's order inside a bucket depends on the threads: make it canonical
    for b in prange(nb, nogil=True, num_threads=nthreads, schedule='static'):
        _bucket_sort(h, b)
    for k in prange(n, nogil=True, num_threads=nthreads, schedule='static'):
        h.scx[k] = h.cx[h.order[k]]
        h.scy[k] = h.cy[h.order[k]]
    return PYC_OK


cdef inline void _chunk_bounds(const double *x, int64_t lo, int64_t hi, double *out) noexcept nogil:
    cdef int64_t i
    cdef double xmin = 0.0, xmax = 0.0, ymin = 0.0, ymax = 0.0, a, b
    if lo < hi:
        xmin = xmax = x[2 * lo]
        ymin = ymax = x[2 * lo + 1]
    for i in range(lo, hi):
        a = x[2 * i]
        b = x[2 * i + 1]
        # written so that a NaN makes the bound NaN (comparisons with NaN are false)
        if not (a >= xmin): xmin = a
        if not (a <= xmax): xmax = a
        if not (b >= ymin): ymin = b
        if not (b <= ymax): ymax = b
    out[0] = xmin; out[1] = xmax; out[2] = ymin; out[3] = ymax


cdef inline void _hash_point(Hash *h, const double *x, int64_t i) noexcept nogil:
    cdef int64_t cx = <int64_t>floor((x[2 * i] - h.ox) * h.isx)
    cdef int64_t cy = <int64_t>floor((x[2 * i + 1] - h.oy) * h.isy)
    if h.periodic:
        # a point a rounding error below the upper edge belongs to the last cell
        if cx >= h.ncx: cx = h.ncx - 1
        if cx < 0: cx = 0
        if cy >= h.ncy: cy = h.ncy - 1
        if cy < 0: cy = 0
    h.cx[i] = cx
    h.cy[i] = cy
    h.pb[i] = <int64_t>cell_hash(cx, cy, h.mask)


cdef inline int _neighbour_cells(const Hash *h, int64_t cx, int64_t cy,
                                 int64_t *ncx, int64_t *ncy) noexcept nogil:
    """The 3x3 block around (cx, cy); in a periodic box with fewer than three
    cells per side the block wraps onto itself, so duplicates are dropped."""
    cdef int k = 0, q, dup
    cdef int64_t dx, dy, ax, ay
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            ax = cx + dx
            ay = cy + dy
            if h.periodic:
                ax = (ax % h.ncx + h.ncx) % h.ncx
                ay = (ay % h.ncy + h.ncy) % h.ncy
                dup = 0
                for q in range(k):
                    if ncx[q] == ax and ncy[q] == ay:
                        dup = 1
                if dup:
                    continue
            ncx[k] = ax
            ncy[k] = ay
            k += 1
    return k


# mode of _search_row
cdef enum:
    MODE_CUTOFF = 0     # d^2 <= (reach + extra)^2 (with a margin): a superset of contacts
    MODE_EXACT = 1      # d < r_i + r_j + H exactly as the force kernel decides contact


cdef inline int64_t _search_row(const Hash *h, const double *x, const double *r, int64_t i,
                                double H, double extra, int mode, int half,
                                int periodic, double Lx, double Ly,
                                const unsigned char *fixed, int32_t *out) noexcept nogil:
    """Candidates j of particle i from the 3x3 block; writes them to out (if not
    NULL) in search order and returns how many.  half: only j > i.  fixed (may
    be NULL): skip pairs of two fixed particles (they never interact)."""
    cdef int64_t ncx[9]
    cdef int64_t ncy[9]
    cdef int nc = _neighbour_cells(h, h.cx[i], h.cy[i], ncx, ncy)
    cdef int q
    cdef int64_t k, kend, cnt = 0, j, b
    cdef double xi = x[2 * i], yi = x[2 * i + 1], ri = r[i], dx, dy, d2, reach, cut
    for q in range(nc):
        b = <int64_t>cell_hash(ncx[q], ncy[q], h.mask)
        kend = h.start[b + 1]
        for k in range(h.start[b], kend):
            if h.scx[k] != ncx[q] or h.scy[k] != ncy[q]:
                continue            # hash alias: another cell in the same bucket
            j = h.order[k]
            if j == i or (half and j < i):
                continue
            if fixed != NULL and fixed[i] and fixed[j]:
                continue
            dx = xi - x[2 * j]
            dy = yi - x[2 * j + 1]
            if periodic:
                dx = min_image(dx, Lx)
                dy = min_image(dy, Ly)
            d2 = dx * dx + dy * dy
            reach = ri + r[j] + H
            if mode == MODE_EXACT:
                if not (sqrt(d2) < reach):
                    continue
            else:
                cut = (reach + extra) * (1.0 + 1e-12)
                if not (d2 <= cut * cut):
                    continue
            if out != NULL:
                out[cnt] = <int32_t>j
            cnt += 1
    return cnt


cdef int nlist_init(NList *nl, int64_t n) noexcept nogil:
    nl.n = n
    nl.capacity = 0
    nl.idx = NULL
    nl.valid = 0
    nl.builds = 0
    nl.skin = 0.0
    # zeroed: a list that was never built has empty rows (used when there are no contacts)
    nl.start = <int64_t*>calloc(n + 1, sizeof(int64_t))
    nl.xref = <double*>malloc((2 * n + 1) * sizeof(double))
    if nl.start == NULL or nl.xref == NULL:
        return PYC_ENOMEM
    nl.start[0] = 0
    return PYC_OK


cdef void nlist_free(NList *nl) noexcept nogil:
    free(nl.start); free(nl.idx); free(nl.xref)
    nl.start = NULL; nl.idx = NULL; nl.xref = NULL
    nl.capacity = 0
    nl.valid = 0


cdef int nlist_build(NList *nl, Hash *h, System *s, int nthreads) noexcept nogil:
    """Rebuild the full neighbour list of s from its positions (hash first)."""
    cdef int64_t n = s.n, i, total
    cdef int64_t newcap
    cdef void *p
    cdef int err = hash_build(h, s.x, n, 2.0 * s.rmax + s.H + nl.skin, s.periodic,
                              s.bxmin, s.bymin, s.Lx, s.Ly, nthreads)
    if err != PYC_OK:
        return err
    for i in prange(n, nogil=True, num_threads=nthreads, schedule='static'):
        nl.start[i + 1] = _search_row(h, s.x, s.r, i, s.H, nl.skin, MODE_CUTOFF, 0,
                                      s.periodic, s.Lx, s.Ly, s.fixed, NULL)
    nl.start[0] = 0
    for i in range(n):
        nl.start[i + 1] += nl.start[i]
    total = nl.start[n]
    if total > nl.capacity:
        newcap = total + total // 4 + 64
        p = realloc(nl.idx, newcap * sizeof(int32_t))
        if p == NULL:
            return PYC_ENOMEM
        nl.idx = <int32_t*>p
        nl.capacity = newcap
    for i in prange(n, nogil=True, num_threads=nthreads, schedule='static'):
        _search_row(h, s.x, s.r, i, s.H, nl.skin, MODE_CUTOFF, 0,
                    s.periodic, s.Lx, s.Ly, s.fixed, nl.idx + nl.start[i])
        _sort_i32(nl.idx + nl.start[i], nl.start[i + 1] - nl.start[i])
    if n > 0:
        memcpy(nl.xref, s.x, 2 * n * sizeof(double))
    nl.valid = 1
    nl.builds += 1
    return PYC_OK


cdef inline int _moved_too_far(const double *x, const double *xref, int64_t i, double lim2,
                               int periodic, double Lx, double Ly) noexcept nogil:
    cdef double dx = x[2 * i] - xref[2 * i]
    cdef double dy = x[2 * i + 1] - xref[2 * i + 1]
    if periodic:
        dx = min_image(dx, Lx)
        dy = min_image(dy, Ly)
    # "not <=" so that a NaN position also forces a rebuild (which reports it)
    return not (dx * dx + dy * dy <= lim2)


cdef int nlist_needs_rebuild(NList *nl, System *s, int nthreads) noexcept nogil:
    """True when some particle moved more than skin/2 since the last build
    (LAMMPS `neigh_modify check yes`): then a pair now in contact may be missing."""
    cdef int64_t i
    cdef int flag = 0
    cdef double half
    if not nl.valid:
        return 1
    # a slightly smaller trigger than skin/2 absorbs rounding in the distances
    half = 0.5 * nl.skin * (1.0 - 1e-9)
    if half <= 0.0:
        half = 0.0
    for i in prange(s.n, nogil=True, num_threads=nthreads, schedule='static'):
        flag |= _moved_too_far(s.x, nl.xref, i, half * half, s.periodic, s.Lx, s.Ly)
    return flag != 0


def _error_message(int code):
    return {
        PYC_ENOMEM: "out of memory while growing a neighbour buffer",
        PYC_EXTENT: "particle positions span too many cells for 64-bit cell coordinates "
                    "(positions are too far apart for the contact reach)",
        PYC_NONFINITE: "a particle position is NaN or infinite",
    }.get(code, f"kernel error {code}")


def _check(int code):
    if code == PYC_ENOMEM:
        raise MemoryError(_error_message(code))
    if code != PYC_OK:
        raise FloatingPointError(_error_message(code))


def find_pairs_kernel(const double[:, ::1] positions, const double[::1] radii, double thickness,
                      box, int nthreads):
    """All pairs i < j with d < r_i + r_j + thickness, rows sorted (int64 (P, 2)).

    box: None (open space) or (xmin, ymin, xmax, ymax) periodic, positions inside.
    """
    cdef Hash h
    cdef int64_t n = positions.shape[0], i, total
    cdef int periodic = box is not None
    cdef double bxmin = 0, bymin = 0, Lx = 0, Ly = 0, rmax = 0, cell
    cdef int err
    cdef int64_t[::1] start
    cdef int32_t[::1] idx
    if n == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if periodic:
        bxmin, bymin = float(box[0]), float(box[1])
        Lx, Ly = float(box[2]) - bxmin, float(box[3]) - bymin
    rmax = float(np.max(radii))
    cell = 2.0 * rmax + thickness
    start_arr = np.zeros(n + 1, dtype=np.int64)
    start = start_arr
    hash_init(&h)
    try:
        with nogil:
            err = hash_build(&h, &positions[0, 0], n, cell, periodic, bxmin, bymin, Lx, Ly, nthreads)
        _check(err)
        with nogil:
            for i in prange(n, num_threads=nthreads, schedule='static'):
                start[i + 1] = _search_row(&h, &positions[0, 0], &radii[0], i, thickness, 0.0,
                                           MODE_EXACT, 1, periodic, Lx, Ly, NULL, NULL)
            for i in range(n):
                start[i + 1] += start[i]
        total = start[n]
        idx_arr = np.empty(total + 1, dtype=np.int32)
        idx = idx_arr
        with nogil:
            for i in prange(n, num_threads=nthreads, schedule='static'):
                _search_row(&h, &positions[0, 0], &radii[0], i, thickness, 0.0,
                            MODE_EXACT, 1, periodic, Lx, Ly, NULL, &idx[start[i]])
                _sort_i32(&idx[start[i]], start[i + 1] - start[i])
    finally:
        hash_free(&h)
    out = np.empty((total, 2), dtype=np.int64)
    out[:, 0] = np.repeat(np.arange(n, dtype=np.int64), np.diff(start_arr))
    out[:, 1] = idx_arr[:total]
    return out


def hash_cells(const double[:, ::1] positions, double cell, box, int nthreads):
    """The hash of positions as find_pairs builds it (for tests and overlays).

    Returns dict: cx, cy (int64 (n,)), bucket (int64 (n,)), origin, size, nbuckets.
    """
    cdef Hash h
    cdef int64_t n = positions.shape[0]
    cdef int periodic = box is not None
    cdef double bxmin = 0, bymin = 0, Lx = 0, Ly = 0
    cdef int err
    if periodic:
        bxmin, bymin = float(box[0]), float(box[1])
        Lx, Ly = float(box[2]) - bxmin, float(box[3]) - bymin
    hash_init(&h)
    try:
        with nogil:
            err = hash_build(&h, &positions[0, 0] if n > 0 else NULL, n, cell, periodic,
                             bxmin, bymin, Lx, Ly, nthreads)
        _check(err)
        return hash_snapshot(&h)
    finally:
        hash_free(&h)


cdef object hash_snapshot(Hash *h):
    cdef int64_t n = h.n
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    pb = np.empty(n, dtype=np.int64)
    cdef int64_t[::1] a = cx, b = cy, c = pb
    cdef int64_t i
    for i in range(n):
        a[i] = h.cx[i]
        b[i] = h.cy[i]
        c[i] = h.pb[i]
    return {"cx": cx, "cy": cy, "bucket": pb, "origin": (h.ox, h.oy), "size": (h.sx, h.sy),
            "nbuckets": h.nbuckets}
