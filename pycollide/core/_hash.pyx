# cython: language_level=3
"""Spatial hash (cells -> buckets), candidate search over the 3x3 block, and
the Verlet neighbour list built from it.

Design (see ARCHITECTURE.md "How contacts are found"):

* every disc is hashed by its integer grid cell (cell side >= the largest
  contact reach, plus a rounding margin) into a table of ~n buckets: the
  row-major cell index when the cells spanned fit the table (a perfect hash,
  no aliases: any reasonably dense scene), else Teschner's hash of the cell's
  block of up to 32x32 cells; no dense grid, so empty space costs nothing;
* buckets are built by a stable counting sort without atomics (each thread
  owns a range of buckets), so every bucket holds its particles in index
  order and the layout is identical for every thread count;
* candidates of particle i come from the buckets of the 3x3 block of cells
  around i's cell; in a Teschner table, entries whose cell differs from the
  searched cell are hash aliases and are skipped, which also removes
  duplicates when two searched cells share a bucket;
* discs are split into radius classes (factor 4 apart), one hash each, with
  cells sized for that class: a disc searches the 3x3 block of its own class
  and of larger ones, and a block as wide as its reach in smaller ones -- so a
  1:100 radius ratio does not put everyone into one huge cell;
* every neighbour row is sorted by j, which is the fixed order in which forces
  are later summed: results never depend on the hash layout, the cell size,
  the skin or when the list was rebuilt.
"""
from cython.parallel cimport prange
from libc.math cimport floor, ceil, sqrt, isfinite, fabs, frexp, ldexp
from cpython.exc cimport PyErr_Occurred
from libc.stdint cimport int32_t, int64_t, uint64_t, INT64_MAX
from libc.stdlib cimport qsort
from libc.string cimport memcpy, memmove

cdef extern from "_select.h" nogil:
    void pyc_prefetch(const void *p)
    void pyc_prefetch_w(const void *p)

cdef extern from "_rowscan.h" nogil:
    int64_t pyc_run_cutoff(const void *entries, int64_t k0, int64_t k1, int64_t i, double xi,
                           double yi, double ri, double H, double extra, int periodic,
                           double Lx, double Ly, int uniform, double cut2, int32_t *out,
                           int64_t cnt)
    int64_t pyc_run_cutoff_scalar(const void *entries, int64_t k0, int64_t k1, int64_t i,
                                  double xi, double yi, double ri, double H, double extra,
                                  int periodic, double Lx, double Ly, int uniform, double cut2,
                                  int32_t *out, int64_t cnt)
    int PYC_ROWSCAN_SSE2

cdef extern from "_interrupt.h" nogil:
    int pyc_interrupt_poll()
    int pyc_interrupt_stopped()
    void pyc_interrupt_arm(int use_hook)
    void pyc_interrupt_disarm()
    long pyc_poll_countdown
    int (*pyc_stop_hook)()

cdef extern from "_mem.h" nogil:
    # malloc / calloc / realloc / free: big buffers mapped with advice for transparent huge pages
    void *pyc_malloc(size_t nbytes)
    void *pyc_calloc(size_t count, size_t size)
    void *pyc_realloc(void *p, size_t nbytes)
    void pyc_free(void *p)

cdef enum:
    HASH_AHEAD = 64     # points ahead that the hashing passes prefetch
    MAXWIN = 32         # threads up to which the counting sort scans windows (else all points)

import numpy as np

from ._openmp_helpers cimport omp_get_wtime
from ._system cimport (Entry, Hash, Grid, NList, System, MAXLEV, cell_hash, cutoff2, min_image,
                       moved_too_far, rebuild_lim2, PYC_OK, PYC_ENOMEM, PYC_EXTENT,
                       PYC_NONFINITE, PYC_INTERRUPTED, PREFETCH_MIN)

# Cells are (1 + CELL_MARGIN) larger than the reach, plus a term that grows with
# the extent, so that rounding in (x - origin) / side can never put two touching
# discs two cells apart.
cdef double CELL_MARGIN = 1e-12
cdef double EXTENT_MARGIN = 8e-16
cdef double MAX_CELL_COORD = 4.0e18   # well inside int64

cdef enum:
    NCHUNK = 64
    BSHIFT_MAX = 5


# -- Ctrl-C in the kernels (_interrupt.h) ------------------------------------

cdef int interrupt_poll() noexcept nogil:
    """1 when the running kernel must stop: a signal handler raised (its
    exception is pending on the caller's thread).  Cheap; the handlers run at
    most every 0.05 s, on the thread that armed the poll."""
    return pyc_interrupt_poll()


cdef int interrupt_stopped() noexcept nogil:
    return pyc_interrupt_stopped()


cdef void interrupt_arm(int use_hook=0) noexcept:
    """With the GIL, before a kernel call that polls: this thread runs the
    handlers.  use_hook: the call also asks set_stop_check's function
    (Engine.step only: the CLI's writers may still query the engine while
    they close, after the signal)."""
    pyc_interrupt_arm(use_hook)


cdef void interrupt_disarm() noexcept:
    pyc_interrupt_disarm()


cdef int raise_pending(int err) except -1:
    """err == PYC_INTERRUPTED: propagate the exception a signal handler
    raised during the kernel call (KeyboardInterrupt if none is set).  Call it
    straight after the nogil block, before any other Python call."""
    if err != PYC_INTERRUPTED:
        return 0
    if PyErr_Occurred() != NULL:
        return -1
    raise KeyboardInterrupt()


def _interrupt_at_poll(long k):
    """For tests: the k-th interrupt poll from now (0: the next) of the
    calling thread stops its kernel as Ctrl-C would (KeyboardInterrupt);
    k < 0 switches it off."""
    global pyc_poll_countdown
    pyc_poll_countdown = k


_stop_check = None


cdef int _call_stop_check() noexcept nogil:
    # (called by the poll, which holds the GIL: taking it again is a no-op)
    with gil:
        try:
            return 1 if _stop_check is not None and _stop_check() else 0
        except BaseException:
            return 1


def set_stop_check(fn):
    """fn() -> bool, or None: asked by the kernels' interrupt polls (with
    the GIL, at most every 0.05 s) after the signal handlers ran; True stops
    the running kernel call with KeyboardInterrupt.  For signal handlers that
    only record the signal (the CLI's _Signals): the kernel then stops
    instead of running to its end."""
    global _stop_check, pyc_stop_hook
    _stop_check = fn
    if fn is not None:
        pyc_stop_hook = _call_stop_check
    else:
        pyc_stop_hook = NULL


cdef enum:
    POLL_ROWS = 64      # rows searched between two interrupt polls


# -- the exact contact test at any magnitude ----------------------------------

cdef double D2_LO = ldexp(1.0, -960)
cdef double D2_HI = ldexp(1.0, 960)


cdef inline int _closer_than(double dx, double dy, double reach) noexcept nogil:
    """sqrt(dx^2 + dy^2) < reach, with the sum and the root rounded as in
    float64 arithmetic of unbounded exponent range.  Where no square
    overflows or underflows (d^2 in [2^-960, 2^960]) that is the plain
    expression, bit for bit (the smaller square, if subnormal, is below half
    an ulp of the larger either way).  Elsewhere everything is scaled by the
    power of two 2^-e that brings max(|dx|, |dy|) into [0.5, 1): exact, so
    the rounding is the same, and a reach that over- or underflows in the
    scaling is far from d anyway."""
    cdef double d2 = dx * dx + dy * dy, m
    cdef int e
    if d2 >= D2_LO and d2 <= D2_HI:
        return sqrt(d2) < reach
    m = fabs(dx) if fabs(dx) > fabs(dy) else fabs(dy)
    if m == 0.0 or m != m:
        return sqrt(d2) < reach
    frexp(m, &e)
    dx = ldexp(dx, -e)
    dy = ldexp(dy, -e)
    return sqrt(dx * dx + dy * dy) < ldexp(reach, -e)


def closer_than(double dx, double dy, double reach):
    """_closer_than for tests: the kernels' exact contact test d < reach."""
    return bool(_closer_than(dx, dy, reach))


cdef int hash_init(Hash *h) noexcept nogil:
    h.n = 0
    h.nbuckets = 0
    h.capacity = 0
    h.ecapacity = 0
    h.bcapacity = 0
    h.members = NULL
    h.dense = 0
    h.bshift = 2
    h.rmax = 0.0
    h.pb = NULL; h.order = NULL
    h.ent = NULL; h.start = NULL
    return PYC_OK


cdef void hash_free(Hash *h) noexcept nogil:
    pyc_free(h.pb); pyc_free(h.order)
    pyc_free(h.ent); pyc_free(h.start)
    hash_init(h)


cdef inline int _grow_buffer(void **buf, size_t nbytes) noexcept nogil:
    """realloc *buf to nbytes; on failure *buf is left as it was (still owned)."""
    cdef void *p = pyc_realloc(buf[0], nbytes)
    if p == NULL:
        return PYC_ENOMEM
    buf[0] = p
    return PYC_OK


cdef int _hash_reserve(Hash *h, int64_t n, int64_t nb) noexcept nogil:
    # per point: its bucket, its place in bucket order and (not in dense mode,
    # which only sorts) its packed entry; per bucket: one offset
    if n > h.capacity:
        if (_grow_buffer(<void**>&h.pb, n * sizeof(int32_t))
                or _grow_buffer(<void**>&h.order, n * sizeof(int32_t))):
            return PYC_ENOMEM
        h.capacity = n
    if not h.dense and n > h.ecapacity:
        if _grow_buffer(<void**>&h.ent, n * sizeof(Entry)):
            return PYC_ENOMEM
        h.ecapacity = n
    if nb > h.bcapacity:
        if _grow_buffer(<void**>&h.start, (nb + 1) * sizeof(int32_t)):
            return PYC_ENOMEM
        h.bcapacity = nb
    return PYC_OK


cdef inline void _sort_i32(int32_t *a, int64_t n) noexcept nogil:
    # Buckets are short: insertion sort; long ones (thousands of coincident
    # discs) go to qsort.  Keys are unique, so any algorithm gives one answer.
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


cdef int _cmp_i64(const void *a, const void *b) noexcept nogil:
    cdef int64_t x = (<const int64_t*>a)[0]
    cdef int64_t y = (<const int64_t*>b)[0]
    return (x > y) - (x < y)


cdef inline void sort_row_by_ids(int32_t *a, int64_t n, const int32_t *ids) noexcept nogil:
    """Sort neighbour indices a[0:n] by their user id ids[a[k]] (ids NULL: by value).

    The fixed order of a row -- the order forces are summed in -- must not
    depend on where the particles sit in memory, so rows are keyed on the
    user's particle numbering."""
    cdef int64_t i, j
    cdef int32_t key
    cdef int32_t kid
    cdef int64_t *scratch
    cdef int64_t low = 4294967295   # 0xffffffff
    if ids == NULL:
        _sort_i32(a, n)
        return
    scratch = <int64_t*>pyc_malloc(n * sizeof(int64_t)) if n > 48 else NULL
    if scratch != NULL:
        # pack (id << 32 | index) and sort the 64-bit keys
        for i in range(n):
            scratch[i] = ((<int64_t>ids[a[i]]) << 32) | ((<int64_t>a[i]) & low)
        qsort(scratch, n, sizeof(int64_t), _cmp_i64)
        for i in range(n):
            a[i] = <int32_t>(scratch[i] & low)
        pyc_free(scratch)
        return
    cdef int32_t keys[48]
    if n > 48:
        # no memory for the scratch keys: sort in place, looking the keys up
        for i in range(1, n):
            key = a[i]
            kid = ids[key]
            j = i - 1
            while j >= 0 and ids[a[j]] > kid:
                a[j + 1] = a[j]
                j -= 1
            a[j + 1] = key
        return
    # short rows: the keys into a local array first (independent loads), then
    # an insertion sort of (key, index) pairs with no load in its inner loop
    for i in range(n):
        keys[i] = ids[a[i]]
    for i in range(1, n):
        key = a[i]
        kid = keys[i]
        j = i - 1
        while j >= 0 and keys[j] > kid:
            a[j + 1] = a[j]
            keys[j + 1] = keys[j]
            j -= 1
        a[j + 1] = key
        keys[j + 1] = kid


cdef int hash_build(Hash *h, const double *x, const double *r, int32_t *members, int64_t n, double cell,
                    int dense, double ox, double oy, const double *ext,
                    int periodic, double bxmin, double bymin, double Lx, double Ly,
                    int nthreads) noexcept nogil:
    """Hash the n points x[members[k]] (k < n; members NULL: x[k]) into cells of side >= cell.

    Open space: (ox, oy) is the lower-left corner of the bounding box of all
    points and ext[0:3] its sides (see bounding_box), so cell coordinates stay
    small even far from (0, 0).  Periodic box: the box is split into
    ncx x ncy equal cells, each side >= cell.

    The bucket of a cell: when the cells spanned by the box (periodic) or the
    bounding box (open space) are no more than the table's buckets (a power of
    two >= n), the row-major cell index -- a perfect hash: no aliases, and a
    row of cells is one run of buckets; otherwise cell_hash (Teschner), whose
    aliases the search filters.  dense: always row-major, and no entries (a
    counting sort of the points by cell, for memory order).
    """
    cdef int64_t nb = 16, i, b, k
    cdef int t, nt = 1
    # (the scan windows of the counting sort, see below)
    cdef int64_t wlo[MAXWIN * MAXWIN]
    cdef int64_t whi[MAXWIN * MAXWIN]
    # (each thread's list of its points in other owners' buckets, see below)
    cdef int64_t nfor[MAXWIN]
    cdef int32_t *fl = NULL
    cdef int64_t flcap = 0
    cdef double side
    cdef int err
    h.members = members
    h.dense = dense
    h.periodic = periodic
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
        side = cell * (1.0 + CELL_MARGIN) + EXTENT_MARGIN * ext[0]
        if ext[0] / side > MAX_CELL_COORD:
            return PYC_EXTENT
        h.ox = ox
        h.oy = oy
        h.sx = side
        h.sy = side
        h.ncx = <int64_t>floor(ext[1] / side) + 1
        h.ncy = <int64_t>floor(ext[2] / side) + 1
    h.isx = 1.0 / h.sx
    h.isy = 1.0 / h.sy
    while nb < n:
        nb *= 2
    # the product in floating point: ncx * ncy may overflow int64
    h.linear = dense or <double>h.ncx * <double>h.ncy <= <double>nb
    if h.linear:
        nb = h.ncx * h.ncy
    err = _hash_reserve(h, n, nb)
    if err != PYC_OK:
        return err
    h.n = n
    h.nbuckets = nb
    h.mask = <uint64_t>(nb - 1)
    # blocks as large as 32 x 32 cells while the table holds at least 4 of them
    h.bshift = 2
    while h.bshift < BSHIFT_MAX and (<int64_t>4) << (2 * (h.bshift + 1)) <= nb:
        h.bshift += 1
    if n == 0:
        for b in range(nb + 1):
            h.start[b] = 0
        return PYC_OK

    for b in prange(nb, nogil=True, num_threads=nthreads, schedule='static'):
        h.start[b] = 0
    # A stable counting sort without atomics: thread t owns the buckets of one
    # contiguous range and reads every point's bucket, keeping its own.  Points
    # are scattered in index order, so each bucket comes out sorted by index --
    # the same layout for any number of threads, and no sort afterwards.
    # (Points are stored roughly in bucket order, so the range test predicts well.)
    if nthreads == 1:
        for i in range(n):
            _hash_point(h, x, i)
            h.start[h.pb[i]] += 1
    else:
        # Each thread t hashes its n/T points (chunk t) and owns the buckets
        # of band t.  Its points in other bands ("foreign") go, in index
        # order, on a list of its own; owner u then counts and scatters chunk
        # 0's foreign points, ..., its own chunk (those in its band), ...,
        # chunk T-1's foreign points: every point of its band in index order,
        # so the same layout as one thread, and about n/T + (foreign) points
        # read instead of n.  After a reorder the foreign points are the few
        # near band edges or wrapped across the box, so this scales where
        # windows did not: one wrapped point stretched an owner's window over
        # the whole array (every build of the benchmark gas at N = 1e5 on two
        # threads).  The lists live in the entry array, unused until
        # _fill_entry and eight int32 per point: every chunk fits.  Dense
        # mode has no entries, and many threads on few points no room: there,
        # each thread notes per owner the first and last of its points in the
        # owner's band, and the owner scans from the first to the last over
        # all threads (in index order still).
        nt = nthreads if nthreads <= MAXWIN else 1
        if nt > 1 and not dense and n >= 64 * nt:
            fl = <int32_t*>h.ent
            flcap = ((n + nt - 1) // nt + 16) & ~(<int64_t>15)
        for t in prange(nthreads, nogil=True, num_threads=nthreads, schedule='static'):
            _hash_chunk(h, x, (n * t) // nthreads, (n * (t + 1)) // nthreads, nb, nt, t,
                        &wlo[t * MAXWIN] if nt > 1 else NULL,
                        &whi[t * MAXWIN] if nt > 1 else NULL,
                        &fl[t * flcap] if fl != NULL else NULL,
                        &nfor[t] if fl != NULL else NULL)
        for t in prange(nthreads, nogil=True, num_threads=nthreads, schedule='static'):
            if fl != NULL:
                _band_pass(h, 0, t, nt, n, nb, fl, flcap, nfor)
            else:
                _count_range(h, _win_lo(wlo, nt, t, n), _win_hi(whi, nt, t, n),
                             (nb * t) // nthreads, (nb * (t + 1)) // nthreads)
    # counts -> starts; the scatter then moves each start to its bucket's end,
    # and a shift by one bucket puts the starts back (no cursor array)
    exclusive_scan(h.start, nb, nthreads)
    if nthreads == 1:
        _scatter_range(h, 0, n, 0, nb)
    else:
        for t in prange(nthreads, nogil=True, num_threads=nthreads, schedule='static'):
            if fl != NULL:
                _band_pass(h, 1, t, nt, n, nb, fl, flcap, nfor)
            else:
                _scatter_range(h, _win_lo(wlo, nt, t, n), _win_hi(whi, nt, t, n),
                               (nb * t) // nthreads, (nb * (t + 1)) // nthreads)
    _shift_right(h.start, nb, nthreads)
    if not dense:
        for k in prange(n, nogil=True, num_threads=nthreads, schedule='static'):
            _fill_entry(h, x, r, k)
    return PYC_OK


cdef inline void _hash_chunk(Hash *h, const double *x, int64_t ilo, int64_t ihi, int64_t nb,
                             int nt, int me, int64_t *wlo, int64_t *whi, int32_t *fl,
                             int64_t *nfor) noexcept nogil:
    """Buckets of points ilo..ihi-1 (chunk `me`).  With nt > 1 owners (owner
    u: buckets nb*u//nt .. nb*(u+1)//nt - 1, nt <= MAXWIN): fl != NULL, the
    points not in band `me`, ascending, to fl[0:nfor[0]]; else wlo[u] /
    whi[u] = the first point / one past the last point here in u's band
    (h.n / 0: none)."""
    cdef int64_t i, b, blo, bhi, nf = 0
    cdef int64_t bnd[MAXWIN + 1]
    cdef int u
    if nt <= 1:
        for i in range(ilo, ihi):
            _hash_point(h, x, i)
        return
    for u in range(nt + 1):
        bnd[u] = (nb * u) // nt
    if fl != NULL:
        blo = bnd[me]
        bhi = bnd[me + 1]
        for i in range(ilo, ihi):
            _hash_point(h, x, i)
            b = h.pb[i]
            if b < blo or b >= bhi:
                fl[nf] = <int32_t>i
                nf += 1
        nfor[0] = nf
        return
    for u in range(nt):
        wlo[u] = h.n
        whi[u] = 0
    u = 0
    blo = bnd[0]
    bhi = bnd[1]
    for i in range(ilo, ihi):
        _hash_point(h, x, i)
        b = h.pb[i]
        if b < blo or b >= bhi:
            # another owner: the largest u with bnd[u] <= b (one division;
            # points stored by bucket seldom get here, random ones always)
            u = <int>(((b + 1) * nt - 1) // nb)
            if u > nt - 1: u = nt - 1
            if u < 0: u = 0
            while b >= bnd[u + 1]:
                u += 1
            while b < bnd[u]:
                u -= 1
            blo = bnd[u]
            bhi = bnd[u + 1]
        if wlo[u] > i:
            wlo[u] = i
        whi[u] = i + 1


cdef inline void _band_pass(Hash *h, int scatter, int u, int nt, int64_t n, int64_t nb,
                            const int32_t *fl, int64_t flcap, const int64_t *nfor) noexcept nogil:
    """Owner u's count (scatter = 0) or scatter (1) over the points of its
    band, in index order: chunk c's foreign list (c != u) or chunk u itself."""
    cdef int64_t lo = (nb * u) // nt, hi = (nb * (u + 1)) // nt
    cdef int c
    for c in range(nt):
        if c == u:
            if scatter:
                _scatter_range(h, (n * c) // nt, (n * (c + 1)) // nt, lo, hi)
            else:
                _count_range(h, (n * c) // nt, (n * (c + 1)) // nt, lo, hi)
        elif scatter:
            _scatter_list(h, &fl[c * flcap], nfor[c], lo, hi)
        else:
            _count_list(h, &fl[c * flcap], nfor[c], lo, hi)


cdef inline void _count_list(Hash *h, const int32_t *pts, int64_t m, int64_t lo,
                             int64_t hi) noexcept nogil:
    """Count the points pts[0:m] whose bucket is in lo..hi-1."""
    cdef int64_t k, b
    for k in range(m):
        b = h.pb[pts[k]]
        if b >= lo and b < hi:
            h.start[b] += 1


cdef inline void _scatter_list(Hash *h, const int32_t *pts, int64_t m, int64_t lo,
                               int64_t hi) noexcept nogil:
    cdef int64_t k, b, i, q
    for k in range(m):
        i = pts[k]
        b = h.pb[i]
        if b >= lo and b < hi:
            q = h.start[b]
            h.start[b] = <int32_t>(q + 1)
            h.order[q] = h.members[i] if h.members != NULL else <int32_t>i


cdef inline int64_t _win_lo(const int64_t *wlo, int nt, int u, int64_t n) noexcept nogil:
    """First point in owner u's buckets, over every thread's notes (nt > 1), else 0."""
    cdef int64_t lo = n if nt > 1 else 0
    cdef int t
    if nt > 1:
        for t in range(nt):
            if wlo[t * MAXWIN + u] < lo:
                lo = wlo[t * MAXWIN + u]
    return lo


cdef inline int64_t _win_hi(const int64_t *whi, int nt, int u, int64_t n) noexcept nogil:
    """One past the last point in owner u's buckets (nt > 1), else n."""
    cdef int64_t hi = 0 if nt > 1 else n
    cdef int t
    if nt > 1:
        for t in range(nt):
            if whi[t * MAXWIN + u] > hi:
                hi = whi[t * MAXWIN + u]
    return hi


cdef inline void _count_range(Hash *h, int64_t ilo, int64_t ihi, int64_t lo,
                              int64_t hi) noexcept nogil:
    """Count the points ilo..ihi-1 whose bucket is in lo..hi-1."""
    cdef int64_t i, b
    for i in range(ilo, ihi):
        b = h.pb[i]
        if b >= lo and b < hi:
            h.start[b] += 1


cdef inline void _scatter_range(Hash *h, int64_t ilo, int64_t ihi, int64_t lo,
                                int64_t hi) noexcept nogil:
    cdef int64_t i, b, k
    for i in range(ilo, ihi):
        b = h.pb[i]
        if b >= lo and b < hi:
            k = h.start[b]
            h.start[b] = <int32_t>(k + 1)
            h.order[k] = h.members[i] if h.members != NULL else <int32_t>i


cdef void exclusive_scan(int32_t *a, int64_t n, int nthreads) noexcept nogil:
    """In place: a[0:n] counts -> a[0:n+1] exclusive prefix sums (a[n] = total,
    below 2**31: the points hashed).  In NCHUNK fixed chunks, in parallel:
    integer sums are exact, so the result is the same for any split."""
    cdef int64_t sums[NCHUNK]
    cdef int64_t chunk, c, run = 0, t
    if n <= 4096 or nthreads == 1:
        a[n] = <int32_t>_chunk_scan(a, 0, n, 0)
        return
    chunk = (n + NCHUNK - 1) // NCHUNK
    for c in prange(NCHUNK, nogil=True, num_threads=nthreads, schedule='static'):
        sums[c] = _chunk_sum(a, c * chunk, min((c + 1) * chunk, n))
    for c in range(NCHUNK):             # the chunks' offsets
        t = sums[c]
        sums[c] = run
        run += t
    a[n] = <int32_t>run
    for c in prange(NCHUNK, nogil=True, num_threads=nthreads, schedule='static'):
        _chunk_scan(a, c * chunk, min((c + 1) * chunk, n), sums[c])


cdef inline int64_t _chunk_sum(const int32_t *a, int64_t lo, int64_t hi) noexcept nogil:
    cdef int64_t b, t = 0
    for b in range(lo, hi):
        t += a[b]
    return t


cdef inline int64_t _chunk_scan(int32_t *a, int64_t lo, int64_t hi, int64_t run) noexcept nogil:
    """a[lo:hi] counts -> exclusive prefix sums starting at run; returns the end."""
    cdef int64_t b, t
    for b in range(lo, hi):
        t = a[b]
        a[b] = <int32_t>run
        run += t
    return run


cdef void _shift_right(int32_t *a, int64_t n, int nthreads) noexcept nogil:
    """a[1:n] = a[0:n-1], a[0] = 0 (a[n] is kept), by chunks in parallel: each
    chunk's incoming value is read before any chunk moves."""
    cdef int32_t first[NCHUNK]
    cdef int64_t chunk, c, lo
    if n <= 4096 or nthreads == 1:
        _chunk_shift(a, 0, n, 0)
        return
    chunk = (n + NCHUNK - 1) // NCHUNK
    for c in range(NCHUNK):
        lo = c * chunk
        first[c] = a[lo - 1] if (lo > 0 and lo < n) else 0
    for c in prange(NCHUNK, nogil=True, num_threads=nthreads, schedule='static'):
        _chunk_shift(a, c * chunk, min((c + 1) * chunk, n), first[c])


cdef inline void _chunk_shift(int32_t *a, int64_t lo, int64_t hi, int32_t first) noexcept nogil:
    if hi <= lo:
        return
    if hi - lo > 1:
        memmove(a + lo + 1, a + lo, (hi - lo - 1) * sizeof(int32_t))
    a[lo] = first


cdef inline void _fill_entry(Hash *h, const double *x, const double *r, int64_t k) noexcept nogil:
    cdef int32_t g = h.order[k]
    cdef Entry *e = &h.ent[k]
    cdef int32_t ga
    # (prefetch: see _hash_point)
    if k + HASH_AHEAD < h.n and h.n >= PREFETCH_MIN:
        ga = h.order[k + HASH_AHEAD]
        pyc_prefetch(&x[2 * ga])
        pyc_prefetch(&r[ga])
        pyc_prefetch_w(&h.ent[k + HASH_AHEAD])
    e.x = x[2 * g]
    e.y = x[2 * g + 1]
    e.r = r[g]
    e.j = g
    e.pad = 0


cdef int bounding_box(const double *x, int64_t n, double *ox, double *oy, double *ext,
                      int nthreads) noexcept nogil:
    """Lower-left corner and sides of the points' bounding box: ext[0] the
    larger side, ext[1] and ext[2] the x and y sides.

    By fixed chunks (min/max are exact, so any split gives the same answer);
    also catches NaN/inf before they become cells."""
    cdef double cmin[5 * NCHUNK]
    cdef double xmin, xmax, ymin, ymax
    cdef int64_t c, chunk
    if n == 0:
        ox[0] = oy[0] = ext[0] = ext[1] = ext[2] = 0.0
        return PYC_OK
    chunk = (n + NCHUNK - 1) // NCHUNK
    for c in prange(NCHUNK, nogil=True, num_threads=nthreads, schedule='static'):
        _chunk_bounds(x, c * chunk, min((c + 1) * chunk, n), &cmin[5 * c])
    xmin = cmin[0]; xmax = cmin[1]; ymin = cmin[2]; ymax = cmin[3]
    for c in range(NCHUNK):
        if c * chunk >= n:
            break
        if cmin[5 * c + 4] != 0.0:
            return PYC_NONFINITE
        if cmin[5 * c] < xmin: xmin = cmin[5 * c]
        if cmin[5 * c + 1] > xmax: xmax = cmin[5 * c + 1]
        if cmin[5 * c + 2] < ymin: ymin = cmin[5 * c + 2]
        if cmin[5 * c + 3] > ymax: ymax = cmin[5 * c + 3]
    ox[0] = xmin
    oy[0] = ymin
    ext[1] = xmax - xmin
    ext[2] = ymax - ymin
    ext[0] = max(ext[1], ext[2])
    if not isfinite(ext[0]):
        return PYC_EXTENT
    return PYC_OK


cdef inline void _chunk_bounds(const double *x, int64_t lo, int64_t hi, double *out) noexcept nogil:
    """out[0:4] = xmin, xmax, ymin, ymax of points lo..hi-1; out[4] = 1 if any is NaN/inf."""
    cdef int64_t i
    cdef double xmin = 0.0, xmax = 0.0, ymin = 0.0, ymax = 0.0, a, b
    cdef int bad = 0
    if lo < hi:
        xmin = xmax = x[2 * lo]
        ymin = ymax = x[2 * lo + 1]
    cdef int pf = hi - lo >= PREFETCH_MIN // NCHUNK
    for i in range(lo, hi):
        if pf and i + HASH_AHEAD < hi:
            pyc_prefetch(&x[2 * (i + HASH_AHEAD)])
        a = x[2 * i]
        b = x[2 * i + 1]
        if not (isfinite(a) and isfinite(b)):
            bad = 1
        if a < xmin: xmin = a
        if a > xmax: xmax = a
        if b < ymin: ymin = b
        if b > ymax: ymax = b
    out[0] = xmin; out[1] = xmax; out[2] = ymin; out[3] = ymax
    out[4] = 1.0 if bad else 0.0


cdef inline int64_t _ifloor(double v) noexcept nogil:
    # floor() for |v| < 2**63 without a libm call (baseline x86-64 has no
    # roundsd): the cast truncates towards zero, one step down for negatives
    cdef int64_t a = <int64_t>v
    return a - 1 if v < <double>a else a


cdef inline void _cell_of(const Hash *h, const double *x, int64_t g,
                         int64_t *cx, int64_t *cy) noexcept nogil:
    """Cell of point x[g] in this hash (the same formula for hashing and querying)."""
    cdef int64_t a = _ifloor((x[2 * g] - h.ox) * h.isx)
    cdef int64_t b = _ifloor((x[2 * g + 1] - h.oy) * h.isy)
    if h.periodic or h.linear:
        # a point a rounding error below the upper edge belongs to the last cell
        if a >= h.ncx: a = h.ncx - 1
        if a < 0: a = 0
        if b >= h.ncy: b = h.ncy - 1
        if b < 0: b = 0
    cx[0] = a
    cy[0] = b


cdef inline int _alias(const Hash *h, const Entry *e, int64_t ax0, int64_t ax1,
                       int64_t ay) noexcept nogil:
    """The entry's disc is not in cells ax0..ax1 of row ay (a hash alias).
    Its cell is _cell_of's, computed from the same coordinates."""
    cdef int64_t cx, cy
    _cell_of(h, &e.x, 0, &cx, &cy)
    return cy != ay or cx < ax0 or cx > ax1


cdef inline void _hash_point(Hash *h, const double *x, int64_t k) noexcept nogil:
    cdef int64_t g = h.members[k] if h.members != NULL else k
    cdef int64_t cx, cy
    # this host's hardware prefetch does not keep up with this stream at large
    # N (1e6: 12.5 -> 4.4 ns per point with it)
    if k + HASH_AHEAD < h.n and h.n >= PREFETCH_MIN:
        pyc_prefetch(&x[2 * (h.members[k + HASH_AHEAD] if h.members != NULL
                             else k + HASH_AHEAD)])
        pyc_prefetch_w(&h.pb[k + HASH_AHEAD])
    _cell_of(h, x, g, &cx, &cy)
    h.pb[k] = <int32_t>_bucket(h, cx, cy)


cdef inline int64_t _bucket(const Hash *h, int64_t cx, int64_t cy) noexcept nogil:
    if h.linear:
        return cy * h.ncx + cx
    return <int64_t>cell_hash(cx, cy, h.mask, h.bshift)


cdef enum:
    NLCHUNKS = 64       # row chunks of the list build (dynamic schedule balances them)

# mode of _search_row
cdef enum:
    MODE_CUTOFF = 0     # d^2 <= (reach + extra)^2 (with a margin): a superset of contacts
    MODE_EXACT = 1      # d < r_i + r_j + H exactly as the force kernel decides contact


cdef inline int _accept(const Entry *e, int64_t i, double xi, double yi, double ri,
                            double H, double extra, int mode, int half,
                            int periodic, double Lx, double Ly,
                            const unsigned char *fixed) noexcept nogil:
    """The candidate test for one hashed disc: 1 (a neighbour) or 0.  Evaluated
    without early exits, as comparisons turned into integers, so that it
    compiles without a branch (accepting is a coin toss to the predictor)."""
    cdef int64_t j = e.j
    cdef double dx, dy, d2, reach
    cdef int ok
    dx = xi - e.x
    dy = yi - e.y
    if periodic:
        dx = min_image(dx, Lx)
        dy = min_image(dy, Ly)
    d2 = dx * dx + dy * dy
    reach = ri + e.r + H
    if mode == MODE_EXACT:
        ok = _closer_than(dx, dy, reach)
    else:
        ok = d2 <= cutoff2(ri, e.r, H, extra)
    ok = ok & (j != i)
    if half:
        ok = ok & (j > i)
    if fixed != NULL:
        # two fixed discs never interact (fixed is NULL when none is fixed)
        ok = ok & ((fixed[i] & fixed[j]) == 0)
    return ok


cdef inline int64_t _scan_run(const Hash *h, int64_t ax0, int64_t ax1, int64_t ay,
                              int64_t i, double xi, double yi, double ri,
                              double H, double extra, int mode, int half,
                              int periodic, double Lx, double Ly, const unsigned char *fixed,
                              int32_t *out, int64_t cnt, int64_t room,
                              int64_t *visits) noexcept nogil:
    """Cells ax0..ax1 of row ay, all in one block of cell_hash (or any run of
    a row-major table): their buckets are consecutive, so their entries are
    one contiguous range.
    Entries of other cells in those buckets are aliases.  Returns the new count."""
    cdef int64_t b0 = _bucket(h, ax0, ay)
    cdef int64_t k, kend = h.start[b0 + (ax1 - ax0) + 1]
    cdef const Entry *e
    if visits != NULL:
        visits[0] += kend - h.start[b0] + (ax1 - ax0 + 1)
    if out != NULL and cnt + (kend - h.start[b0]) <= room:
        # room for every entry of the run: write each candidate, count the
        # accepted ones (no branch on the accept test, a coin toss to the predictor)
        for k in range(h.start[b0], kend):
            e = &h.ent[k]
            # a hash alias (another cell in the same buckets); row-major
            # buckets hold exactly their cells, so the test is skipped there
            if not h.linear and _alias(h, e, ax0, ax1, ay):
                continue
            out[cnt] = e.j
            cnt += _accept(e, i, xi, yi, ri, H, extra, mode, half, periodic, Lx, Ly, fixed)
        return cnt
    for k in range(h.start[b0], kend):
        e = &h.ent[k]
        if not h.linear and _alias(h, e, ax0, ax1, ay):
            continue
        if not _accept(e, i, xi, yi, ri, H, extra, mode, half, periodic, Lx, Ly, fixed):
            continue
        if out != NULL and cnt < room:
            out[cnt] = e.j
        cnt += 1
    return cnt


cdef inline int64_t _wrap_cell(int64_t a, int64_t nc, int periodic) noexcept nogil:
    if periodic:
        if a < 0:
            return a + nc
        if a >= nc:
            return a - nc
    return a


cdef inline int64_t _search_level(const Hash *h, const double *x, const double *r, int64_t i,
                                  double H, double extra, int mode, int half,
                                  int periodic, double Lx, double Ly,
                                  const unsigned char *fixed, int32_t *out,
                                  int64_t room, int64_t *visits) noexcept nogil:
    """Candidates of particle i among the points of one level (see _search_row).
    visits (may be NULL): add the bucket entries examined, plus one per cell
    looked up -- the search's work."""
    cdef int64_t qx, qy, ax, ay, bx, by, xlo, xhi, ylo, yhi, cnt = 0
    cdef int64_t a0, a1, run0, run1, c
    cdef int64_t hwx = 1, hwy = 1
    cdef double xi = x[2 * i], yi = x[2 * i + 1], ri = r[i], span, wx, wy
    if h.n == 0:
        return 0
    if ri > h.rmax:
        # a disc larger than this class: search as far as its reach, per axis
        # (the cells of a periodic box need not be square).  In floating
        # point, clamped to the cells there are (plus one: see below) before
        # the conversion: a reach of 1e20 in cells of 1 does not fit int64.
        span = (ri + h.rmax + H + extra) * (1.0 + 1e-12)
        wx = ceil(span * h.isx)
        wy = ceil(span * h.isy)
        if not (wx <= <double>(h.ncx + 1)): wx = <double>(h.ncx + 1)
        if not (wy <= <double>(h.ncy + 1)): wy = <double>(h.ncy + 1)
        hwx = <int64_t>wx
        hwy = <int64_t>wy
        if hwx < 1: hwx = 1
        if hwy < 1: hwy = 1
    _cell_of(h, x, i, &qx, &qy)
    xlo = qx - hwx; xhi = qx + hwx
    ylo = qy - hwy; yhi = qy + hwy
    if not periodic and not h.linear and (hwx > 1 or hwy > 1):
        # A wide block in a Teschner table: its cells outside the bounding
        # box of all discs are empty.  Cells are counted from the box's
        # corner, so they are >= 0, and one a rounding error past the far
        # edge is ncx at most (the 3x3 blocks keep their old bounds).
        if xlo < 0: xlo = 0
        if ylo < 0: ylo = 0
        if xhi > h.ncx: xhi = h.ncx
        if yhi > h.ncy: yhi = h.ncy
    if periodic:
        # a block as wide as the box visits every column once
        if 2 * hwx + 1 >= h.ncx:
            xlo = 0; xhi = h.ncx - 1
        if 2 * hwy + 1 >= h.ncy:
            ylo = 0; yhi = h.ncy - 1
    elif h.linear:
        # a row-major table covers just the cells of the bounding box
        if xlo < 0: xlo = 0
        if ylo < 0: ylo = 0
        if xhi >= h.ncx: xhi = h.ncx - 1
        if yhi >= h.ncy: yhi = h.ncy - 1
    for by in range(ylo, yhi + 1):
        ay = _wrap_cell(by, h.ncy, periodic)
        # the row's cells in runs of consecutive cells of one block
        run0 = _wrap_cell(xlo, h.ncx, periodic)
        run1 = run0
        for bx in range(xlo + 1, xhi + 2):
            if bx <= xhi:
                ax = _wrap_cell(bx, h.ncx, periodic)
                if ax == run1 + 1 and (h.linear or (ax >> h.bshift) == (run0 >> h.bshift)):
                    run1 = ax
                    continue
            cnt = _scan_run(h, run0, run1, ay, i, xi, yi, ri, H, extra, mode, half, periodic,
                            Lx, Ly, fixed, out, cnt, room, visits)
            if bx <= xhi:
                run0 = ax
                run1 = ax
    return cnt


cdef inline int64_t _search_row(const Grid *g, const double *x, const double *r, int64_t i,
                                double H, double extra, int mode, int half,
                                int periodic, double Lx, double Ly,
                                const unsigned char *fixed, int32_t *out,
                                int64_t room=INT64_MAX, int64_t *visits=NULL) noexcept nogil:
    """Candidates j of particle i over every level; writes them to out (if not
    NULL) in search order and returns how many.  MODE_CUTOFF: d <= reach + extra
    (a superset of the contacts, for the Verlet list); MODE_EXACT: d < reach, the
    force kernel's contact test.  half: only j > i.  fixed (may be NULL): skip
    pairs of two fixed particles (they never interact).  Writes stay below
    out[room] (a rejected candidate may be written past the last accepted one,
    never past room); the count returned is the full one (so the caller can grow).

    Which j are returned depends only on the distances, never on the cells, so
    the rows are the same for any cell size, skin or level split."""
    cdef int l, l0 = 0
    cdef int64_t cnt = 0
    if g.nlev > 1 and g.lvl != NULL and g.uses_up[g.lvl[i]]:
        # a large disc among small ones: levels 0..lvl[i] in one hash (grid_build)
        l0 = g.lvl[i]
        cnt = _search_level(&g.up[l0], x, r, i, H, extra, mode, half, periodic, Lx, Ly, fixed,
                            out, room, visits)
        l0 += 1
    for l in range(l0, g.nlev):
        cnt += _search_level(&g.lev[l], x, r, i, H, extra, mode, half, periodic, Lx, Ly, fixed,
                             out + cnt if (out != NULL and cnt < room) else NULL,
                             room - cnt if room > cnt else 0, visits)
    return cnt


cdef inline int _row_fast_ok(const Grid *g, const unsigned char *fixed) noexcept nogil:
    """_search_row_linear applies: one radius class in a row-major table (no
    aliases, every block 3x3), no fixed discs, and a periodic box at least 3
    cells wide each way (the 3 columns and rows of a block are distinct)."""
    cdef const Hash *h = &g.lev[0]
    return (g.nlev == 1 and h.linear and not h.dense and fixed == NULL
            and (not h.periodic or (h.ncx >= 3 and h.ncy >= 3)))


cdef inline int64_t _search_row_linear(const Grid *g, const double *x, const double *r,
                                       int64_t i, double H, double extra, int periodic,
                                       double Lx, double Ly, int uniform, double cut2,
                                       int32_t *out, int64_t room,
                                       int64_t *visits) noexcept nogil:
    """_search_row(MODE_CUTOFF, not half, no fixed discs) where _row_fast_ok:
    the same candidates (in another order: rows are sorted afterwards), with
    the 3x3 block read as at most six runs of buckets and nothing else
    tested; each run by pyc_run_cutoff (_rowscan.h: SSE2, _accept's bits).
    uniform: every radius is the same, and cut2 = cutoff2(r0, r0, H,
    extra) is every pair's squared cutoff.  A run that might not fit in room goes to _search_row, which
    honours room and returns the full count."""
    cdef const Hash *h = &g.lev[0]
    cdef const int32_t *start = h.start
    cdef int64_t qx, qy, by, ay, base, b0, b1, b2, b3, cnt = 0, wrow = 0
    cdef int64_t ncx = h.ncx, ncy = h.ncy
    cdef double xi = x[2 * i], yi = x[2 * i + 1], ri = r[i]
    if h.n == 0:
        return 0
    _cell_of(h, x, i, &qx, &qy)
    for by in range(qy - 1, qy + 2):
        if periodic:
            ay = _wrap_cell(by, ncy, 1)
        elif by < 0 or by >= ncy:
            continue
        else:
            ay = by
        base = ay * ncx
        # buckets [b0, b1) and [b2, b3): one run, or two across the periodic seam
        b2 = b3 = 0
        if qx == 0:
            b0 = base
            b1 = base + 2
            if periodic:
                b2 = base + ncx - 1
                b3 = base + ncx
        elif qx == ncx - 1:
            b0 = base + qx - 1
            b1 = base + ncx
            if periodic:
                b2 = base
                b3 = base + 1
        else:
            b0 = base + qx - 1
            b1 = base + qx + 2
        if b1 > base + ncx:
            b1 = base + ncx      # (open space, one column: qx == 0 == ncx - 1)
        if cnt + (start[b1] - start[b0]) + (start[b3] - start[b2]) > room:
            return _search_row(g, x, r, i, H, extra, MODE_CUTOFF, 0, periodic, Lx, Ly, NULL,
                               out, room, visits)
        # (the work as _scan_run counts it: entries examined, plus the cells)
        wrow += (start[b1] - start[b0]) + (start[b3] - start[b2]) + (b1 - b0) + (b3 - b2)
        cnt = pyc_run_cutoff(h.ent, start[b0], start[b1], i, xi, yi, ri, H, extra, periodic,
                             Lx, Ly, uniform, cut2, out, cnt)
        cnt = pyc_run_cutoff(h.ent, start[b2], start[b3], i, xi, yi, ri, H, extra, periodic,
                             Lx, Ly, uniform, cut2, out, cnt)
    visits[0] += wrow
    return cnt


cdef int grid_init(Grid *g) noexcept nogil:
    cdef int l
    g.nlev = 0
    g.mem = NULL
    g.capacity = 0
    g.lvl = NULL
    for l in range(MAXLEV):
        hash_init(&g.lev[l])
        hash_init(&g.up[l])
        g.uses_up[l] = 0
    return PYC_OK


cdef void grid_free(Grid *g) noexcept nogil:
    cdef int l
    for l in range(MAXLEV):
        hash_free(&g.lev[l])
        hash_free(&g.up[l])
        g.uses_up[l] = 0
    pyc_free(g.mem)
    g.mem = NULL
    g.capacity = 0
    g.nlev = 0


cdef double _max_of(const double *a, int64_t n, int nthreads) noexcept nogil:
    """max(0, a[0:n]) by NCHUNK fixed chunks in parallel (a max is exact: the
    same for any split), so a list build has no serial pass over the radii."""
    cdef double cm[NCHUNK]
    cdef double m = 0.0
    cdef int64_t c, chunk = (n + NCHUNK - 1) // NCHUNK
    if n <= 0:
        return 0.0
    for c in prange(NCHUNK, nogil=True, num_threads=nthreads, schedule='static'):
        cm[c] = _chunk_max(a, c * chunk, min((c + 1) * chunk, n))
    for c in range(NCHUNK):
        if cm[c] > m:
            m = cm[c]
    return m


cdef inline double _chunk_max(const double *a, int64_t lo, int64_t hi) noexcept nogil:
    cdef int64_t i
    cdef double m = 0.0
    for i in range(lo, hi):
        if a[i] > m:
            m = a[i]
    return m


cdef int grid_build(Grid *g, const double *x, const double *r, const unsigned char *lvl,
                    int nlev, int64_t n, double H, double extra,
                    int periodic, double bxmin, double bymin, double Lx, double Ly,
                    int nthreads, double r_all=0.0) noexcept nogil:
    """Hash every level: level l holds the particles with lvl[i] == l, in cells
    of side 2 * rmax_l + H + extra.  lvl NULL: one level.  r_all > 0: every
    radius is r_all (no pass over r for the largest)."""
    cdef int64_t i, k
    cdef int64_t cnt[MAXLEV]
    cdef int64_t off[MAXLEV]
    cdef int l, err
    cdef double ox = 0.0, oy = 0.0
    cdef double ext[3]
    cdef double rmax[MAXLEV]
    cdef void *p
    if nlev < 1: nlev = 1
    if nlev > MAXLEV: nlev = MAXLEV
    g.nlev = nlev
    g.lvl = lvl
    for l in range(MAXLEV):
        g.uses_up[l] = 0
    if not periodic:
        err = bounding_box(x, n, &ox, &oy, ext, nthreads)
        if err != PYC_OK:
            return err
    else:
        # NaN/inf check in a periodic box (the bounding box does it in open space)
        err = bounding_box(x, n, &ox, &oy, ext, nthreads)
        if err == PYC_NONFINITE:
            return err
    if nlev == 1:
        rmax[0] = r_all if (r_all > 0.0 and n > 0) else _max_of(r, n, nthreads)
        g.lev[0].rmax = rmax[0]
        return hash_build(&g.lev[0], x, r, NULL, n, 2.0 * rmax[0] + H + extra, 0, ox, oy, ext,
                          periodic, bxmin, bymin, Lx, Ly, nthreads)
    if n > g.capacity:
        p = pyc_realloc(g.mem, n * sizeof(int32_t))
        if p == NULL:
            return PYC_ENOMEM
        g.mem = <int32_t*>p
        g.capacity = n
    for l in range(nlev):
        cnt[l] = 0
        rmax[l] = 0.0
    for i in range(n):
        cnt[lvl[i]] += 1
        if r[i] > rmax[lvl[i]]: rmax[lvl[i]] = r[i]
    off[0] = 0
    for l in range(1, nlev):
        off[l] = off[l - 1] + cnt[l - 1]
    for i in range(n):
        g.mem[off[lvl[i]]] = <int32_t>i
        off[lvl[i]] += 1
    k = 0
    for l in range(nlev):
        g.lev[l].rmax = rmax[l]
        err = hash_build(&g.lev[l], x, r, g.mem + k, cnt[l], 2.0 * rmax[l] + H + extra, 0,
                         ox, oy, ext, periodic, bxmin, bymin, Lx, Ly, nthreads)
        if err != PYC_OK:
            return err
        k += cnt[l]
        if interrupt_poll():
            return PYC_INTERRUPTED
    # Large discs among small ones.  A disc of level l searches a smaller
    # class through a block as wide as its reach in that class's cells: at a
    # radius ratio R/r that is (R/r)^2 cells, nearly all empty when the big
    # discs are few.  Where that costs more than twice one 3x3 block of
    # level l's cells over the discs of levels 0..l together, those levels
    # are hashed again as one, in level l's cells (g.mem holds them level by
    # level: a prefix), and level l's discs search that hash instead.  The
    # candidates tested are then about 9 cells' worth of the smaller discs
    # (their density times (6 R)^2), whatever the ratio.  Which way is taken
    # changes no pair: both find every disc within reach.
    k = cnt[0]
    for l in range(1, nlev):
        k += cnt[l]
        if cnt[l] == 0 or not (_fine_cost(g, l, rmax, cnt, H, extra)
                               > 2.0 * _union_cost(&g.lev[l], k)):
            continue
        g.up[l].rmax = rmax[l]
        err = hash_build(&g.up[l], x, r, g.mem, k, 2.0 * rmax[l] + H + extra, 0,
                         ox, oy, ext, periodic, bxmin, bymin, Lx, Ly, nthreads)
        if err != PYC_OK:
            return err
        g.uses_up[l] = 1
        if interrupt_poll():
            return PYC_INTERRUPTED
    return PYC_OK


cdef inline double _block_cells(const Hash *h, double span, double *wx, double *wy) noexcept nogil:
    """The columns wx and rows wy of the block that a disc of reach span
    searches in h (as _search_level clamps it), in floating point (no
    overflow)."""
    wx[0] = 2.0 * ceil(span * h.isx) + 1.0
    wy[0] = 2.0 * ceil(span * h.isy) + 1.0
    if not (wx[0] <= <double>(h.ncx + 1)): wx[0] = <double>(h.ncx + 1)
    if not (wy[0] <= <double>(h.ncy + 1)): wy[0] = <double>(h.ncy + 1)
    return wx[0] * wy[0]


cdef inline double _block_work(const Hash *h, double wx, double wy) noexcept nogil:
    """The expected work of searching a wx x wy block of h: its runs of
    buckets (one per row of a row-major table, one per block of cells of a
    Teschner table) plus the entries in it, at h's mean density over the
    cells it spans."""
    cdef double runs, frac
    if h.linear:
        runs = wy
    else:
        runs = wy * (wx / <double>((<int64_t>1) << h.bshift) + 1.0)
    frac = (wx * wy) / (<double>h.ncx * <double>h.ncy)
    if frac > 1.0: frac = 1.0
    return runs + <double>h.n * frac


cdef double _fine_cost(const Grid *g, int L, const double *rmax, const int64_t *cnt, double H,
                       double extra) noexcept nogil:
    """The expected work of a largest disc of level L searching levels 0..L
    class by class (its own: one 3x3 block)."""
    cdef double wx, wy, work = 0.0, span
    cdef int l
    for l in range(L):
        if cnt[l] == 0:
            continue
        span = (rmax[L] + rmax[l] + H + extra) * (1.0 + 1e-12)
        _block_cells(&g.lev[l], span, &wx, &wy)
        work += _block_work(&g.lev[l], wx, wy)
    return work + _block_work(&g.lev[L], 3.0, 3.0)


cdef double _union_cost(const Hash *h, int64_t m) noexcept nogil:
    """The expected work of one 3x3 block of h's cells over m discs (the
    union of levels 0..L in level L's cells, of which h is the level-L hash)."""
    cdef double frac = 9.0 / (<double>h.ncx * <double>h.ncy)
    if frac > 1.0: frac = 1.0
    return 3.0 + <double>m * frac


cdef int nlist_init(NList *nl, int64_t n) noexcept nogil:
    nl.n = n
    nl.capacity = 0
    nl.idx = NULL
    nl.valid = 0
    nl.builds = 0
    nl.kept = 0
    nl.work = 0
    nl.skin = 0.0
    nl.t_hash = nl.t_search = nl.t_check = 0.0
    # zeroed: a list that was never built has empty rows (used when there are no contacts)
    nl.start = <int64_t*>pyc_calloc(n + 1, sizeof(int64_t))
    nl.xref = <double*>pyc_malloc((2 * n + 1) * sizeof(double))
    nl.nchunks = NLCHUNKS
    nl.cbuf = <int32_t**>pyc_calloc(NLCHUNKS, sizeof(int32_t*))
    nl.ccap = <int64_t*>pyc_calloc(NLCHUNKS, sizeof(int64_t))
    nl.rbeg = <int64_t*>pyc_calloc(NLCHUNKS + 1, sizeof(int64_t))   # no room yet: all overflow
    if (nl.start == NULL or nl.xref == NULL or nl.cbuf == NULL or nl.ccap == NULL
            or nl.rbeg == NULL):
        return PYC_ENOMEM
    nl.start[0] = 0
    return PYC_OK


cdef void nlist_free(NList *nl) noexcept nogil:
    cdef int c
    if nl.cbuf != NULL:
        for c in range(nl.nchunks):
            pyc_free(nl.cbuf[c])
    pyc_free(nl.cbuf); pyc_free(nl.ccap); pyc_free(nl.rbeg)
    nl.cbuf = NULL; nl.ccap = NULL; nl.rbeg = NULL
    pyc_free(nl.start); pyc_free(nl.idx); pyc_free(nl.xref)
    nl.start = NULL; nl.idx = NULL; nl.xref = NULL
    nl.capacity = 0
    nl.valid = 0


cdef int _grow(NList *nl, int c, int64_t need) noexcept nogil:
    cdef void *p
    if need <= nl.ccap[c]:
        return PYC_OK
    need = need + need // 2 + 1024
    p = pyc_realloc(nl.cbuf[c], need * sizeof(int32_t))
    if p == NULL:
        return PYC_ENOMEM
    nl.cbuf[c] = <int32_t*>p
    nl.ccap[c] = need
    return PYC_OK


cdef int _build_chunk(NList *nl, Grid *g, System *s, int c, int64_t lo, int64_t hi,
                      int64_t *inreg, int64_t *total, int64_t *work) noexcept nogil:
    """Rows lo..hi-1, one search per row, into chunk c's region of idx; once a
    row does not fit there, it and the rows after it go to the chunk's overflow
    buffer (which grows; a row that does not fit is searched again).  Row
    lengths go to nl.start[i + 1]; the rows kept in the region to inreg, all of
    them to total, the search's work (entries examined + cells) to work."""
    cdef int64_t i, used = 0, over = 0, cnt, room, w = 0
    cdef int32_t *out
    cdef int32_t *reg = nl.idx + nl.rbeg[c] if nl.idx != NULL else NULL
    cdef int64_t regcap = nl.rbeg[c + 1] - nl.rbeg[c]
    cdef int in_region = reg != NULL
    # no fixed disc: no test for pairs of them
    cdef const unsigned char *fixed = s.fixed if s.nmovable < s.n else NULL
    cdef int fast = _row_fast_ok(g, fixed) and not s.general
    cdef double cut2 = cutoff2(s.r0, s.r0, s.H, nl.skin) if s.uniform_r else 0.0
    for i in range(lo, hi):
        if (i - lo) % POLL_ROWS == 0 and interrupt_poll():
            return PYC_INTERRUPTED
        if in_region:
            out = reg + used
            room = regcap - used
        else:
            if _grow(nl, c, over + 64) != PYC_OK:
                return PYC_ENOMEM
            out = nl.cbuf[c] + over
            room = nl.ccap[c] - over
        if fast:
            cnt = _search_row_linear(g, s.x, s.r, i, s.H, nl.skin, s.periodic, s.Lx, s.Ly,
                                     s.uniform_r, cut2, out, room, &w)
        else:
            cnt = _search_row(g, s.x, s.r, i, s.H, nl.skin, MODE_CUTOFF, 0, s.periodic,
                              s.Lx, s.Ly, fixed, out, room, &w)
        if cnt > room:
            in_region = 0           # this row and the rest of the chunk: overflow
            if _grow(nl, c, over + cnt) != PYC_OK:
                return PYC_ENOMEM
            out = nl.cbuf[c] + over
            _search_row(g, s.x, s.r, i, s.H, nl.skin, MODE_CUTOFF, 0, s.periodic, s.Lx, s.Ly,
                        fixed, out, cnt)
        sort_row_by_ids(out, cnt, s.ids)
        nl.start[i + 1] = cnt
        if in_region:
            used += cnt
        else:
            over += cnt
    inreg[0] = used
    total[0] = used + over
    work[0] = w
    return PYC_OK


cdef void grid_renumbered(Grid *g, int32_t *scratch, int nthreads) noexcept nogil:
    """The particles were just permuted into level 0's own bucket order
    (Engine._reorder, one level, linear buckets): new index k is old index
    order[k].  Makes the hash that grid_build would build from the permuted
    positions, without hashing again: the same cells and bucket starts; the
    order becomes the identity (the counting sort keeps indices ascending in
    a bucket, and the permutation kept each bucket's points in that order);
    each point's bucket is permuted like the particles (through scratch, n
    int32); the packed entries keep their coordinates and point at
    themselves."""
    cdef Hash *h = &g.lev[0]
    cdef int64_t k, n = h.n
    for k in prange(n, nogil=True, num_threads=nthreads, schedule='static'):
        scratch[k] = h.pb[h.order[k]]
    for k in prange(n, nogil=True, num_threads=nthreads, schedule='static'):
        h.pb[k] = scratch[k]
        h.order[k] = <int32_t>k
        h.ent[k].j = <int32_t>k


cdef int nlist_build(NList *nl, Grid *g, System *s, int nthreads, int hashed=0) noexcept nogil:
    """Rebuild the full neighbour list of s from its positions (hash first,
    unless hashed: g already is the hash of these positions at this skin).

    One search per candidate: chunks of consecutive rows are searched in
    parallel into their regions of idx (see NList), which are then slid down
    into place, in order (each moves towards the front: no overlap is lost);
    a scan of the row lengths gives the CSR offsets.  When a chunk overflowed,
    the list moves into a new array whose regions are re-planned from this
    build's chunk sizes (buffers grow, never truncate)."""
    cdef int64_t n = s.n, total, per
    cdef int c, err
    cdef int bad = 0, overflow = 0
    cdef int nch = nl.nchunks
    cdef int64_t ctot[NLCHUNKS]
    cdef int64_t creg[NLCHUNKS]
    cdef int64_t coff[NLCHUNKS]
    cdef int64_t cwork[NLCHUNKS]
    cdef double t0 = omp_get_wtime(), t1
    # invalid until complete: a failure half way must not leave a list in use
    nl.valid = 0
    if not hashed:
        err = grid_build(g, s.x, s.r, s.lvl, s.nlev, n, s.H, nl.skin, s.periodic,
                         s.bxmin, s.bymin, s.Lx, s.Ly, nthreads, s.r0 if s.uniform_r else 0.0)
        if err != PYC_OK:
            return err
    t1 = omp_get_wtime()
    nl.t_hash += t1 - t0
    per = (n + nch - 1) // nch
    for c in prange(nch, nogil=True, num_threads=nthreads, schedule='dynamic'):
        # an OR-reduction: a failure in any chunk, on any thread, is seen
        bad |= _build_chunk(nl, g, s, c, min(c * per, n), min((c + 1) * per, n),
                            &creg[c], &ctot[c], &cwork[c]) != PYC_OK
    if interrupt_stopped():
        return PYC_INTERRUPTED
    if bad:
        return PYC_ENOMEM
    # chunk offsets (serial, nch of them); rows are scanned within each chunk below
    total = 0
    nl.work = 0
    for c in range(nch):
        coff[c] = total
        total += ctot[c]
        nl.work += cwork[c]         # (integers: the same sum for any split)
        overflow = overflow or ctot[c] > creg[c]
    if overflow:
        err = _replan(nl, creg, ctot, coff, nthreads)
        if err != PYC_OK:
            return err
    else:
        for c in range(nch):
            if coff[c] < nl.rbeg[c] and ctot[c] > 0:
                memmove(nl.idx + coff[c], nl.idx + nl.rbeg[c], ctot[c] * sizeof(int32_t))
    nl.start[0] = 0
    for c in prange(nch, nogil=True, num_threads=nthreads, schedule='static'):
        _place_chunk(nl, s, min(c * per, n), min((c + 1) * per, n), coff[c])
    nl.valid = 1
    nl.builds += 1
    nl.t_search += omp_get_wtime() - t1
    return PYC_OK


cdef int _replan(NList *nl, const int64_t *creg, const int64_t *ctot, const int64_t *coff,
                 int nthreads) noexcept nogil:
    """A chunk outgrew its region: copy every chunk (region part, then overflow
    part) to coff[c] of a new array, free the overflow buffers, and give each
    chunk a region of its size now plus 1/8 and 64 (the list changes a little
    from build to build; a larger automatic skin makes it longer)."""
    cdef int nch = nl.nchunks
    cdef int c
    cdef int64_t newcap = 0, pos = 0
    cdef int64_t room[NLCHUNKS]
    cdef int32_t *idx
    for c in range(nch):
        room[c] = ctot[c] + ctot[c] // 8 + 64
        newcap += room[c]
    if newcap < nl.capacity:
        room[nch - 1] += nl.capacity - newcap   # never shrink: the rest to the last chunk
        newcap = nl.capacity
    idx = <int32_t*>pyc_malloc(newcap * sizeof(int32_t))
    if idx == NULL:
        return PYC_ENOMEM
    for c in prange(nch, nogil=True, num_threads=nthreads, schedule='static'):
        if creg[c] > 0:
            memcpy(idx + coff[c], nl.idx + nl.rbeg[c], creg[c] * sizeof(int32_t))
        if ctot[c] > creg[c]:
            memcpy(idx + coff[c] + creg[c], nl.cbuf[c], (ctot[c] - creg[c]) * sizeof(int32_t))
    pyc_free(nl.idx)
    nl.idx = idx
    nl.capacity = newcap
    for c in range(nch):
        pyc_free(nl.cbuf[c])
        nl.cbuf[c] = NULL
        nl.ccap[c] = 0
        nl.rbeg[c] = pos
        pos += room[c]
    nl.rbeg[nch] = pos
    return PYC_OK


cdef inline void _place_chunk(NList *nl, const System *s, int64_t lo, int64_t hi,
                              int64_t off) noexcept nogil:
    """Chunk c's row lengths -> CSR offsets from off (integer sums: the same
    for any split), and its reference positions."""
    cdef int64_t i, run = off
    if hi <= lo:
        return
    for i in range(lo, hi):
        run += nl.start[i + 1]
        nl.start[i + 1] = run
    memcpy(nl.xref + 2 * lo, s.x + 2 * lo, 2 * (hi - lo) * sizeof(double))


cdef int nlist_needs_rebuild(NList *nl, System *s, int nthreads) noexcept nogil:
    """True when some particle moved more than skin/2 since the last build
    (LAMMPS `neigh_modify check yes`): then a pair now in contact may be missing."""
    cdef int64_t i
    cdef int flag = 0
    cdef double lim2, t0
    if not nl.valid:
        return 1
    t0 = omp_get_wtime()
    lim2 = rebuild_lim2(nl.skin)
    for i in prange(s.n, nogil=True, num_threads=nthreads, schedule='static'):
        flag |= moved_too_far(s.x, nl.xref, i, lim2, s.periodic, s.Lx, s.Ly)
    nl.t_check += omp_get_wtime() - t0
    return flag != 0


cdef enum:
    MOVER_ROOM = 512    # candidates of one mover checked on the stack (more: rebuild)


cdef inline int _row_has(const NList *nl, int64_t i, int64_t j) noexcept nogil:
    cdef int64_t k
    for k in range(nl.start[i], nl.start[i + 1]):
        if nl.idx[k] == j:
            return 1
    return 0


cdef inline int _mover_uncovered(const NList *nl, const Grid *g, const System *s, int64_t i,
                                 const unsigned char *fixed) noexcept nogil:
    """1 when mover i may have a partner in reach that its row lacks (then
    the list must be rebuilt); 0 when every disc now in reach of i is in its row.

    Candidates are searched in the list's own grid (positions at the build)
    around where i is now, with the build's margin (reach + skin): a disc j
    within reach of i now is within reach + d_j <= reach + skin of i of its
    build position when d_j <= skin (the caller has checked that for every j), so the
    search finds it.  Each candidate within reach now (a hair more, to be safe)
    must be in row i."""
    cdef int32_t buf[MOVER_ROOM]
    cdef int64_t cnt, k, j
    cdef double dx, dy, reach
    cnt = _search_row(g, s.x, s.r, i, s.H, nl.skin, MODE_CUTOFF, 0, s.periodic, s.Lx, s.Ly,
                      fixed, buf, MOVER_ROOM)
    if cnt > MOVER_ROOM:
        return 1
    for k in range(cnt):
        j = buf[k]
        dx = s.x[2 * i] - s.x[2 * j]
        dy = s.x[2 * i + 1] - s.x[2 * j + 1]
        if s.periodic:
            dx = min_image(dx, s.Lx)
            dy = min_image(dy, s.Ly)
        reach = s.r[i] + s.r[j] + s.H
        if not (dx * dx + dy * dy > reach * reach * (1.0 + 1e-9)) and not _row_has(nl, i, j):
            return 1
    return 0


cdef int nlist_check_movers(NList *nl, Grid *g, System *s, const int32_t *movers,
                            int64_t nmov, int nthreads) noexcept nogil:
    """Some particle moved more than skin/2 since the build (the Verlet
    trigger), yet the list may still be complete: a pair can only be missing if
    one of its discs moved more than skin/2 (a "mover").  The drift pass has
    listed the movers (movers[0:nmov]) and found none past skin; returns 1 (no
    rebuild needed) when every mover's row holds every disc now in its reach.

    Only the movers are visited, and they are few when the trigger has just
    fired (the fastest tail of the velocity distribution); the caller rebuilds
    instead once they are many.  The answer is an OR over movers: the same for
    any thread count and order.  It decides only when the list is rebuilt,
    never what the forces are (rows hold every pair in reach either way), so
    results stay bitwise those of a list rebuilt every step."""
    cdef int64_t k
    cdef int bad = 0
    cdef double t0
    cdef const unsigned char *fixed = s.fixed if s.nmovable < s.n else NULL
    if not nl.valid or not (nl.skin > 0.0):
        return 0
    t0 = omp_get_wtime()
    for k in prange(nmov, nogil=True, num_threads=nthreads, schedule='dynamic', chunksize=16):
        bad |= _mover_uncovered(nl, g, s, movers[k], fixed)
    nl.t_check += omp_get_wtime() - t0
    nl.kept += bad == 0
    return bad == 0


def _error_message(int code):
    return {
        PYC_ENOMEM: "out of memory while growing a neighbour buffer",
        PYC_EXTENT: "particle positions span too many cells for 64-bit cell coordinates "
                    "(positions are too far apart for the contact reach)",
        PYC_NONFINITE: "a particle position is NaN or infinite",
        PYC_INTERRUPTED: "interrupted",
    }.get(code, f"kernel error {code}")


MAX_PARTICLES = 2 ** 31 - 1


def _realloc_keeps_contents(sizes):
    """For tests of _mem.h: one block reallocated through `sizes` (bytes) in
    turn, each time filled with a pattern that the next size must keep (up to
    the smaller size).  Returns the index of the first size whose block lost
    contents, or -1.  Sizes on both sides of PYC_HUGE_MIN exercise the malloc
    and mapped kinds and the moves between them."""
    cdef unsigned char *p = NULL
    cdef unsigned char *q
    cdef size_t prev = 0, nb, k, keep
    cdef Py_ssize_t t
    try:
        for t, size in enumerate(sizes):
            nb = size
            q = <unsigned char*>pyc_realloc(p, nb)
            if q == NULL:
                raise MemoryError(f"pyc_realloc({nb})")
            p = q
            keep = prev if prev < nb else nb
            for k in range(keep):
                if p[k] != <unsigned char>((k * 7 + prev) & 0xff):
                    return t
            for k in range(nb):
                p[k] = <unsigned char>((k * 7 + nb) & 0xff)
            prev = nb
        return -1
    finally:
        pyc_free(p)


def check_particle_count(n):
    """Disc indices, bucket offsets and list entries' partners are int32: more
    discs than that is refused, never wrapped round."""
    if n > MAX_PARTICLES:
        raise ValueError(f"{n} particles: at most {MAX_PARTICLES} are supported "
                         "(indices are 32-bit)")


def _check(int code):
    if code == PYC_ENOMEM:
        raise MemoryError(_error_message(code))
    if code != PYC_OK:
        raise FloatingPointError(_error_message(code))


def _box_origin_lengths(box):
    """(xmin, ymin, Lx, Ly) of a periodic box given as (xmin, ymin, xmax, ymax)."""
    xmin, ymin = float(box[0]), float(box[1])
    return xmin, ymin, float(box[2]) - xmin, float(box[3]) - ymin


def radius_levels(radii, double factor=4.0):
    """Split discs into radius classes a factor apart (at most MAXLEV).

    Returns (lvl uint8 (n,), nlev).  One class when r_max <= factor * r_min."""
    r = np.asarray(radii, dtype=np.float64)
    if len(r) == 0:
        return np.zeros(0, dtype=np.uint8), 1
    with np.errstate(over="ignore"):
        ratio = r / r.min()
    # (a ratio past float64, 1e300 / 1e-300: the difference of the logs)
    logr = np.where(np.isfinite(ratio), np.log(ratio), np.log(r) - np.log(r.min()))
    raw = np.maximum(np.floor(logr / np.log(factor)), 0).astype(np.int64)
    used, lvl = np.unique(raw, return_inverse=True)
    if len(used) > MAXLEV:
        # more classes than hashes: merge neighbours, keeping the MAXLEV - 1
        # widest gaps between the classes used as the boundaries (a disc of
        # 1e3 and one of 1e20 stay apart; the first of them kept on ties)
        gaps = np.diff(used)
        cut = np.sort(np.argsort(-gaps, kind="stable")[:MAXLEV - 1])
        group = np.zeros(len(used), dtype=np.int64)
        group[cut + 1] = 1
        lvl = np.cumsum(group)[lvl]
        return lvl.astype(np.uint8).reshape(-1), MAXLEV
    return lvl.astype(np.uint8).reshape(-1), int(len(used))


cdef tuple _grid_for(Grid *g, const double[:, ::1] positions, const double[::1] radii,
                     double thickness, box, int nthreads, bint classes=True):
    """Build g (grid_init'ed by the caller, who frees it) as find_pairs does:
    radius classes (or one class), cells of 2 r_max + thickness, open space or a
    periodic box.  Returns (Lx, Ly, lvl): the box's sides (0 in open space)
    and the level array g points to (keep it while g is used); raises on a
    kernel error."""
    cdef int64_t n = positions.shape[0]
    cdef int periodic = box is not None
    cdef double bxmin = 0, bymin = 0, Lx = 0, Ly = 0
    cdef int err, nlev
    cdef unsigned char[::1] lv
    check_particle_count(n)
    if periodic:
        bxmin, bymin, Lx, Ly = _box_origin_lengths(box)
    lvl_arr, nlev = radius_levels(radii) if classes else (np.zeros(n, dtype=np.uint8), 1)
    lv = lvl_arr if n > 0 else np.zeros(1, dtype=np.uint8)
    with nogil:
        err = grid_build(g, &positions[0, 0] if n > 0 else NULL,
                         &radii[0] if n > 0 else NULL, &lv[0], nlev, n, thickness, 0.0,
                         periodic, bxmin, bymin, Lx, Ly, nthreads)
    raise_pending(err)
    _check(err)
    return Lx, Ly, lv


cdef void _pairs_rows(const Grid *g, const double *x, const double *r, int64_t lo, int64_t hi,
                      double H, int periodic, double Lx, double Ly, int64_t *start,
                      int32_t *idx) noexcept nogil:
    """find_pairs' rows lo..hi-1: idx NULL, their lengths to start[i + 1];
    else the rows themselves, sorted, into idx[start[i]:start[i + 1]] (the
    row's exact room: rows are adjacent, and the search writes rejected
    candidates too, never past the room it is given)."""
    cdef int64_t i
    for i in range(lo, hi):
        if idx == NULL:
            start[i + 1] = _search_row(g, x, r, i, H, 0.0, MODE_EXACT, 1, periodic, Lx, Ly,
                                       NULL, NULL)
        else:
            _search_row(g, x, r, i, H, 0.0, MODE_EXACT, 1, periodic, Lx, Ly, NULL,
                        &idx[start[i]], start[i + 1] - start[i])
            _sort_i32(&idx[start[i]], start[i + 1] - start[i])


def find_pairs_kernel(const double[:, ::1] positions, const double[::1] radii, double thickness,
                      box, int nthreads):
    """All pairs i < j with d < r_i + r_j + thickness, rows sorted (int64 (P, 2)).

    box: None (open space) or (xmin, ymin, xmax, ymax) periodic, positions inside.
    """
    cdef Grid g
    cdef int64_t n = positions.shape[0], i, total
    cdef int periodic = box is not None
    cdef double Lx, Ly
    cdef int64_t[::1] start
    cdef int32_t[::1] idx
    if n == 0:
        return np.zeros((0, 2), dtype=np.int64)
    cdef int64_t c, nchunk = (n + POLL_ROWS - 1) // POLL_ROWS
    cdef int err = PYC_OK
    start_arr = np.zeros(n + 1, dtype=np.int64)
    start = start_arr
    grid_init(&g)
    interrupt_arm()
    try:
        Lx, Ly, lvl_keep = _grid_for(&g, positions, radii, thickness, box, nthreads)
        with nogil:
            # rows in chunks of POLL_ROWS, each after a poll for Ctrl-C
            for c in prange(nchunk, num_threads=nthreads, schedule='static'):
                if not interrupt_poll():
                    _pairs_rows(&g, &positions[0, 0], &radii[0], c * POLL_ROWS,
                                min((c + 1) * POLL_ROWS, n), thickness, periodic, Lx, Ly,
                                &start[0], NULL)
            err = PYC_INTERRUPTED if interrupt_stopped() else PYC_OK
            if err == PYC_OK:
                for i in range(n):
                    start[i + 1] += start[i]
        raise_pending(err)
        total = start[n]
        idx_arr = np.empty(total + 1, dtype=np.int32)
        idx = idx_arr
        with nogil:
            for c in prange(nchunk, num_threads=nthreads, schedule='static'):
                if not interrupt_poll():
                    _pairs_rows(&g, &positions[0, 0], &radii[0], c * POLL_ROWS,
                                min((c + 1) * POLL_ROWS, n), thickness, periodic, Lx, Ly,
                                &start[0], &idx[0])
            err = PYC_INTERRUPTED if interrupt_stopped() else PYC_OK
        raise_pending(err)
    finally:
        interrupt_disarm()
        grid_free(&g)
    out = np.empty((total, 2), dtype=np.int64)
    out[:, 0] = np.repeat(np.arange(n, dtype=np.int64), np.diff(start_arr))
    out[:, 1] = idx_arr[:total]
    return out


def hash_cells(const double[:, ::1] positions, radii, double thickness, box, int nthreads):
    """The hash of positions as find_pairs builds it (for tests, overlays, checks).

    Returns a list with one dict per radius class (see hash_snapshot)."""
    cdef Grid g
    cdef int64_t n = positions.shape[0]
    r_arr = np.ascontiguousarray(np.broadcast_to(np.asarray(radii, dtype=np.float64), (n,)))
    grid_init(&g)
    try:
        lvl_keep = _grid_for(&g, positions, r_arr, thickness, box, nthreads)
        return grid_snapshot(&g, &positions[0, 0] if n > 0 else NULL)
    finally:
        grid_free(&g)


cdef object hash_snapshot(Hash *h, const double *x):
    """One level as numpy: the cell and bucket of each hashed particle (by global
    index).  x: the positions the hash was built from (cells are not stored)."""
    cdef int64_t n = h.n, k
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    pb = np.empty(n, dtype=np.int64)
    members = np.empty(n, dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    cdef int64_t[::1] a = cx, b = cy, c = pb, m = members, o = order
    for k in range(n):
        o[k] = h.order[k]
        _cell_of(h, x, h.members[k] if h.members != NULL else k, &a[k], &b[k])
        c[k] = h.pb[k]
        m[k] = h.members[k] if h.members != NULL else k
    # cx/cy/pb are per hashed point k; members[k] is its global index
    # order: the global indices by bucket (bucket b: order[start[b]:start[b + 1]])
    return {"members": members, "cx": cx, "cy": cy, "bucket": pb, "order": order,
            "origin": (h.ox, h.oy),
            "size": (h.sx, h.sy), "nbuckets": h.nbuckets, "rmax": h.rmax,
            "linear": bool(h.linear)}


cdef object grid_snapshot(Grid *g, const double *x):
    return [hash_snapshot(&g.lev[l], x) for l in range(g.nlev)]


def search_work(const double[:, ::1] positions, const double[::1] radii, double thickness,
                box, int nthreads, bint classes=True):
    """The work of the contact search, not its time: int64 (n,) bucket entries
    (plus one per cell looked up) that find_pairs examines for each disc.

    A deterministic cost measure for tests (e.g. polydisperse vs monodisperse).
    classes=False hashes everybody in one class (what a single-level hash costs)."""
    cdef Grid g
    cdef int64_t n = positions.shape[0], i
    cdef int periodic = box is not None
    cdef double Lx, Ly
    work_arr = np.zeros(max(n, 1), dtype=np.int64)
    cdef int64_t[::1] work = work_arr
    if n == 0:
        return work_arr[:0]
    grid_init(&g)
    try:
        Lx, Ly, lvl_keep = _grid_for(&g, positions, radii, thickness, box, nthreads, classes)
        with nogil:
            for i in prange(n, num_threads=nthreads, schedule='static'):
                _search_row(&g, &positions[0, 0], &radii[0], i, thickness, 0.0, MODE_EXACT, 1,
                            periodic, Lx, Ly, NULL, NULL, INT64_MAX, &work[i])
    finally:
        grid_free(&g)
    return work_arr


def union_classes(const double[:, ::1] positions, radii, double thickness, box, int nthreads):
    """For tests: the radius classes whose discs search the union hash of
    every class up to theirs (Grid.uses_up), as find_pairs builds the grid."""
    cdef Grid g
    cdef int64_t n = positions.shape[0]
    cdef int l
    r_arr = np.ascontiguousarray(np.broadcast_to(np.asarray(radii, dtype=np.float64), (n,)))
    grid_init(&g)
    try:
        lvl_keep = _grid_for(&g, positions, r_arr, thickness, box, nthreads)
        return [l for l in range(g.nlev) if g.uses_up[l]]
    finally:
        grid_free(&g)


def rowscan_paths_agree(const double[::1] ex, const double[::1] ey, const double[::1] er,
                        const int32_t[::1] ej, int64_t i, double xi, double yi, double ri,
                        double H, double extra, int periodic, double Lx, double Ly,
                        int uniform):
    """For tests of _rowscan.h: the row search's run test over hash entries
    (x, y, r: float64 (m,); j: int32 (m,)) for disc i at (xi, yi) of radius
    ri, with SSE2 (where built with it) and with the scalar loop.  Returns
    (same, count, sse2): whether both wrote the same indices and counted
    the same, the count, and whether SSE2 ran."""
    cdef int64_t m = ex.shape[0], k, c1, c2
    if ey.shape[0] != m or er.shape[0] != m or ej.shape[0] != m or m < 1:
        raise ValueError("need four arrays of one length >= 1")
    ent_arr = np.zeros(m * sizeof(Entry), dtype=np.uint8)
    out_arr = np.full(2 * m, -1, dtype=np.int32)
    cdef unsigned char[::1] eb = ent_arr
    cdef int32_t[::1] out = out_arr
    cdef Entry *ent = <Entry*>&eb[0]
    for k in range(m):
        ent[k].x = ex[k]
        ent[k].y = ey[k]
        ent[k].r = er[k]
        ent[k].j = ej[k]
    cdef double cut2 = cutoff2(ri, ri, H, extra)
    c1 = pyc_run_cutoff(ent, 0, m, i, xi, yi, ri, H, extra, periodic, Lx, Ly, uniform, cut2,
                        &out[0], 0)
    c2 = pyc_run_cutoff_scalar(ent, 0, m, i, xi, yi, ri, H, extra, periodic, Lx, Ly, uniform,
                               cut2, &out[m], 0)
    return (c1 == c2 and bool((out_arr[:m] == out_arr[m:]).all()), int(c1),
            bool(PYC_ROWSCAN_SSE2))
