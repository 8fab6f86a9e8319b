# Plain C structs shared by the kernel modules, and the small inline helpers
# (cell hash, kicks, overlaps) that every inner loop needs; the geometry
# (minimum image, margins, list cutoff, entry layout) is _geometry.h's.  Arrays are raw
# pointers into buffers owned by Python objects (numpy arrays) or allocated
# (pyc_malloc, _mem.h) by the owning cdef class; the kernels never allocate
# per step.
from libc.stdint cimport int32_t, int64_t, uint64_t
from libc.math cimport floor, rint, sqrt

# Status codes returned by nogil kernels (0 = fine).  Python turns them into
# exceptions: nothing is ever truncated silently.
cdef enum:
    PYC_OK = 0
    PYC_ENOMEM = 1          # malloc/realloc failed
    PYC_EXTENT = 2          # positions span more cells than int64 cell coordinates allow
    PYC_NONFINITE = 3       # a NaN/inf position showed up while hashing
    PYC_TUNNEL = 4          # the state went bad in a step (Engine.bad says how: a particle
                            # moved more than a periodic box length, or NaN/inf)
    PYC_INTERRUPTED = 5     # a signal handler raised (Ctrl-C) while a kernel ran (_interrupt.h)


ctypedef struct System:
    # particles (n of them); x, v, f are (n, 2) row-major
    int64_t n
    double *x
    double *v
    double *f
    double *m
    double *invm            # 1/m, 0 for fixed particles
    double *r
    unsigned char *fixed
    int32_t *movable        # indices of the non-fixed particles, ascending
    int64_t nmovable
    int32_t *inv            # internal index of each user particle (the inverse of ids)
    int32_t *ids            # user index of each internal particle (particles are reordered
                            # in memory by cell; every order-sensitive choice uses ids)
    unsigned char *lvl      # hash level of each particle (radius class)
    int64_t *img            # (n, 2) periodic images crossed (unwrapped x = x + img * L)
    int nlev                # number of levels (1: one hash for everyone)
    int nthreads
    # contact (particle-particle): the law (laws/laws.h: PYC_LAW_*), its K and C
    # (walls: wK and C), the thickness H
    int has_contact
    int law
    double K, C, H
    # walls; a side at +-inf has no wall
    int has_walls
    double wxmin, wymin, wxmax, wymax, wK
    # periodic box
    int periodic
    double bxmin, bymin, bxmax, bymax, Lx, Ly
    # gravity
    int has_gravity
    double gx, gy
    double rmax
    # every disc the same radius r0 / every disc movable with the same 1/m
    # (invm0): the hot loops then read no per-disc radius or mass (the same
    # values, so the same bits), and at large N that is bandwidth saved
    int uniform_r, uniform_m
    double r0, invm0
    int general             # 1: none of the specialised paths (tests compare the two)
    # segment walls (core/segments.py builds the grid): seg is (nseg, 5), rows
    # x1 y1 x2 y2 K in file order; a uniform grid of their own, sg_ncx x sg_ncy
    # cells of side sg_side from the corner (sg_ox, sg_oy), cell c = cy * sg_ncx
    # + cx listing sg_idx[sg_start[c]:sg_start[c + 1]] (ascending): every
    # segment that a disc centred in the cell can touch.  NULL without segments.
    int has_segments
    int64_t nseg
    const double *seg
    double sg_ox, sg_oy, sg_side, sg_iside
    int64_t sg_ncx, sg_ncy
    const int64_t *sg_start
    const int32_t *sg_idx
    # friction and spin (docs/format.md section 7; _friction.pxd): all NULL / 0
    # unless the scene names `friction`.  w, th, tq, invI are per disc in
    # memory order (reordered with the rest); the pair history is one (x, y)
    # per neighbour-list entry, hxi[2k] for entry k (kept by user ids across
    # rebuilds: _friction.pxd), the wall slots by user id, wxi[8 u ... 8 u +
    # 7] (left, right, bottom, top)
    int has_friction
    double mu, KT, CT, wKT  # Coulomb coefficient, tangential stiffness and damping, walls' KT
    int lammps_arms         # 1: a pair's v_c with the full radii, as LAMMPS (0: the torque arms)
    double *w               # (n) angular velocity [rad/s], counter-clockwise
    double *th              # (n) angle [rad]
    double *tq              # (n) torque [N m]
    double *invI            # (n) 1/I = 2 / (m r^2), 0 for fixed discs
    double *hxi             # (2 * list entries) tangential displacement of each entry
    double *wxi             # (8 n) by user id
    # segment walls with friction (_friction.pxd, segment_history_commit in
    # _forces): user u's contacts with segments, sn[u] of them in file order,
    # at slots u * sslots ...: the segment's index sidx[.] and its xi sxi[2 .].
    # A pass that advances the histories reads this set and writes the _w set
    # (its own user's slots only), which is swapped in after the pass; sslots
    # grows when a disc finds more contacts than it (sfull counts them)
    const double *sKT       # (nseg) each segment's tangential stiffness
    int64_t sslots
    int32_t *sn             # (n) by user id
    int32_t *sidx           # (n * sslots)
    double *sxi             # (2 * n * sslots)
    int32_t *sn_w
    int32_t *sidx_w
    double *sxi_w
    long long sfull
    double hstep            # the force pass's history advance: the step h, or 0 (evaluate only)
    int hupdate             # 1: the force pass advances and stores the histories


cdef extern from "_geometry.h" nogil:
    # one hashed disc (_geometry.h's pyc_entry: the C loops read the same struct)
    ctypedef struct Entry "pyc_entry":
        double x, y, r
        int32_t j               # global (memory) index of the disc
        int32_t pad
    # the minimum image, the contact pre-test and the list cutoff: one
    # definition each, in _geometry.h, for the Cython and the C loops
    double min_image "pyc_min_image1"(double d, double L)
    int may_touch "pyc_may_touch"(double d2, double reach)
    double cutoff2 "pyc_cutoff2"(double ri, double rj, double H, double extra)


ctypedef struct Hash:
    # Spatial hash of one radius class: cell (cx, cy) -> bucket, the row-major
    # cell index when the cells fit the table (linear), else cell_hash
    # (Teschner).  "dense" mode (used to sort particles in memory) is always
    # row-major and keeps no entries.
    int64_t n               # points hashed
    int32_t *members        # global index of each hashed point (NULL: points are 0..n-1)
    double rmax             # largest radius among them
    int dense
    int linear              # bucket = row-major cell index (the cells fit the table)
    int bshift              # buckets come in blocks of 2**bshift x 2**bshift cells (cell_hash)
    int64_t nbuckets        # power of two >= max(n, 16) (linear: ncx * ncy)
    uint64_t mask
    double ox, oy           # world position of the corner of cell (0, 0)
    double sx, sy           # cell sides
    double isx, isy         # 1/sx, 1/sy
    int periodic
    int64_t ncx, ncy        # cells per side (of the box, or of the points' bounding box)
    int64_t capacity        # allocated point slots (pb, order)
    int64_t ecapacity       # allocated entries
    int64_t bcapacity       # allocated buckets
    # int32: points and buckets are fewer than 2**31 (Engine and find_pairs
    # refuse more), and half the bytes are half the memory traffic of a build
    int32_t *pb             # (n) bucket of each hashed point
    int32_t *start          # (nbuckets + 1) bucket b holds order[start[b]:start[b+1]]
    int32_t *order          # (n) global indices sorted by bucket, ascending within a bucket
    Entry *ent              # (n) the discs order[k], packed (not filled in dense mode)


cdef enum:
    MAXLEV = 6
    # discs from which the hot loops prefetch their next lines (_select.h):
    # below it everything sits in the caches and the hints only cost
    PREFETCH_MIN = 32768


ctypedef struct Grid:
    # One hash per radius class ("level"): a large disc cannot force small ones
    # into huge cells.  A disc searches the 3x3 block of its own and of every
    # larger class, and a wider block (as wide as its reach) of smaller ones.
    int nlev
    Hash lev[MAXLEV]
    int32_t *mem            # (n) members of all levels, level by level
    int64_t capacity
    # Large discs among small ones: when level l's block in the smaller
    # classes' fine cells would cost more than one 3x3 block over all of
    # them (uses_up[l]), up[l] hashes levels 0..l together in level l's
    # cells and l's discs search it instead (_hash.grid_build)
    Hash up[MAXLEV]
    unsigned char uses_up[MAXLEV]
    const unsigned char *lvl    # (n) the level of each disc, as grid_build was given


ctypedef struct NList:
    # Verlet neighbour list, CSR, full (i lists j and j lists i), each row in
    # ascending j: the fixed order in which forces are gathered.
    int64_t n
    int64_t *start          # (n + 1)
    int32_t *idx            # (capacity)
    int64_t capacity
    double skin
    double *xref            # (n, 2) positions at the last build
    int valid
    int64_t builds
    int64_t kept            # Verlet triggers that nlist_check_movers answered: no rebuild
    int64_t work            # the last build's search work: bucket entries examined + cells looked up
    double t_hash, t_search, t_check     # seconds: grid builds, row searches + CSR, rebuild checks
    # The single-pass build searches chunks of consecutive rows in parallel,
    # chunk c straight into its region idx[rbeg[c]:rbeg[c+1]] (sized from the
    # last build, with slack); the chunks are then slid down into one CSR.  A
    # chunk that outgrows its region goes on in its own overflow buffer, and
    # that build moves the list into a new, re-planned array: the list is held
    # once, not once per chunk and again as the CSR.
    int nchunks
    int64_t *rbeg           # (nchunks + 1) region starts in idx
    int32_t **cbuf          # overflow buffers (NULL unless a chunk outgrew its region)
    int64_t *ccap


cdef enum:
    SPAN_ALIGN = 64         # thread spans start at multiples of this many discs
    CLAIM_PAD = 8           # span_claim's counters: one per 64-byte line
    MAXCLAIM = 64           # threads up to which the passes claim blocks (more: fixed spans)


cdef extern from "_select.h" nogil:
    long long pyc_fetch_add(long long *p, long long v)


cdef inline int64_t thread_span_start(int64_t n, int t, int nthreads) noexcept nogil:
    """Where thread t's span of discs 0..n-1 starts (t = nthreads: n).  The
    passes over every disc that run each step -- the force gather and the
    velocity-Verlet kick and drift -- give thread t these same discs, so the
    f, x and v that one pass leaves in a core's cache are the ones the next
    pass reads there (a dynamic schedule hands them to whichever thread comes,
    and half the lines cross between the cores).  Who computes a disc changes
    no bit: each disc's update is its own."""
    cdef int64_t b
    if t >= nthreads:
        return n
    b = (n * t) // nthreads
    return b - b % SPAN_ALIGN


cdef inline int span_claim(long long *q, int t, int nthreads, int64_t n, int64_t blk,
                           int *k, int64_t *lo, int64_t *hi) noexcept nogil:
    """Thread t's next block (lo..hi-1, at most blk discs) of 0..n-1: from the
    front of its own span (thread_span_start) while it lasts, then from the
    back of the others' (t+1, t+2, ... mod nthreads).  Returns 0 when every
    block is taken.  k: the caller's cursor, 0 before the first claim;
    q: nthreads counters CLAIM_PAD apart, zeroed before the pass.

    Why: with fixed spans a thread that the host deschedules for a while holds
    the other at the end of the pass (a two-thread step at N = 1e5 lasts 1.7
    ms; this host takes a core away for 1-4 ms now and then); here the other
    finishes its span and then takes the stalled one's blocks from the far
    end, so each thread still works on its own discs unless it has to.  Who
    computes a disc changes no bit.  The counter of span u holds the blocks
    taken from its front (low 32 bits) and from its back (high): one atomic
    add per claim, and a claim is good while the two sum to less than the
    span's blocks, so each block goes to exactly one thread."""
    cdef int u
    cdef int64_t s0, s1, nblk, f, b, idx
    cdef long long old
    while k[0] < nthreads:
        u = t + k[0]
        if u >= nthreads:
            u -= nthreads
        s0 = thread_span_start(n, u, nthreads)
        s1 = thread_span_start(n, u + 1, nthreads)
        nblk = (s1 - s0 + blk - 1) // blk
        if nblk > 0:
            old = pyc_fetch_add(&q[u * CLAIM_PAD], 1 if k[0] == 0 else (<long long>1) << 32)
            f = old & <long long>0xffffffff
            b = old >> 32
            if f + b < nblk:
                idx = f if k[0] == 0 else nblk - 1 - b
                lo[0] = s0 + idx * blk
                hi[0] = min(lo[0] + blk, s1)
                return 1
        k[0] += 1
    return 0


cdef inline uint64_t cell_hash(int64_t cx, int64_t cy, uint64_t mask, int bshift) noexcept nogil:
    # Teschner et al. 2003 (large primes, xor), applied to blocks of B x B cells
    # (B = 2**bshift, 4 to 32): the block's B*B cells get B*B consecutive
    # buckets, row-major.  A 3x3 search then reads one to four blocks, a few
    # short contiguous runs, and -- with particles stored in bucket order (see
    # Engine._reorder) -- a block of space is one stretch of memory, while empty
    # space still costs nothing.  Unsigned arithmetic makes negative cells well
    # defined; >> on int64 floors (gcc).
    cdef int64_t bm = (<int64_t>1 << bshift) - 1
    cdef uint64_t slot = ((<uint64_t>(cx >> bshift)) * <uint64_t>73856093ULL
                          ^ (<uint64_t>(cy >> bshift)) * <uint64_t>19349663ULL) & (mask >> (2 * bshift))
    return (slot << (2 * bshift)) | <uint64_t>((cx & bm) | ((cy & bm) << bshift))


cdef inline void kick_velocity(const System *s, int64_t i, double dt, double vx0, double vy0,
                               double *vx, double *vy) noexcept nogil:
    """(vx0, vy0) + dt * f_i / m_i, as every integrator and check computes a
    kick (one definition: the fused velocity-Verlet pass relies on a check made
    in the force pass giving the very bits the kick will give)."""
    cdef double im = s.invm0 if s.uniform_m else s.invm[i]
    vx[0] = vx0 + dt * (s.f[2 * i] * im)
    vy[0] = vy0 + dt * (s.f[2 * i + 1] * im)


cdef inline double rebuild_lim2(double skin) noexcept nogil:
    """(skin/2)^2 for the rebuild test; a slightly smaller trigger than skin/2
    absorbs rounding in the distances."""
    cdef double half = 0.5 * skin * (1.0 - 1e-9)
    return half * half if half > 0.0 else 0.0


cdef inline int moved_too_far(const double *x, const double *xref, int64_t i, double lim2,
                              int periodic, double Lx, double Ly) noexcept nogil:
    """Particle i is further than sqrt(lim2) from where the list was built."""
    cdef double dx = x[2 * i] - xref[2 * i]
    cdef double dy = x[2 * i + 1] - xref[2 * i + 1]
    if periodic:
        dx = min_image(dx, Lx)
        dy = min_image(dy, Ly)
    # "not <=" so that a NaN position also forces a rebuild (which reports it)
    return not (dx * dx + dy * dy <= lim2)


cdef inline double pair_overlap(const System *s, int64_t i, int64_t j,
                                double *nx, double *ny) noexcept nogil:
    """delta = r_i + r_j + H - d for the pair (i, j), and the unit normal n = (x_i - x_j)/d.

    Returns a value <= 0 when not in contact (then n is not set).  Coincident
    centres (d == 0) get the normal +-x by index order, antisymmetric like the rest.
    """
    cdef double dx = s.x[2 * i] - s.x[2 * j]
    cdef double dy = s.x[2 * i + 1] - s.x[2 * j + 1]
    cdef double d2, d, reach
    if s.periodic:
        dx = min_image(dx, s.Lx)
        dy = min_image(dy, s.Ly)
    d2 = dx * dx + dy * dy
    reach = s.r[i] + s.r[j] + s.H
    # cheap reject before the sqrt; the margin keeps the exact test below authoritative
    if not may_touch(d2, reach):
        return -1.0
    d = sqrt(d2)
    if not (d < reach):
        return -1.0
    cdef double inv
    if d > 0.0:
        inv = 1.0 / d
        nx[0] = dx * inv
        ny[0] = dy * inv
    else:
        nx[0] = 1.0 if s.ids[i] > s.ids[j] else -1.0
        ny[0] = 0.0
    return reach - d


cdef inline void wall_overlaps(const System *s, int64_t i, double *d) noexcept nogil:
    """d[0:4] = r_i + H minus the distance to the left, right, bottom and top
    wall plane (> 0: in contact; an open side at +-inf never is).  Walls use
    the wall normals +x, -x, +y, -y in that order."""
    cdef double reach = s.r[i] + s.H, x = s.x[2 * i], y = s.x[2 * i + 1]
    d[0] = reach - (x - s.wxmin)
    d[1] = reach - (s.wxmax - x)
    d[2] = reach - (y - s.wymin)
    d[3] = reach - (s.wymax - y)


cdef inline int64_t segment_cell(const System *s, int64_t i) noexcept nogil:
    """The segment grid's cell of disc i's centre, or -1 outside the grid (no
    segment is within reach there; a NaN centre is outside too).  The cell is
    floor((x - ox) / side) computed as floor((x - ox) * (1/side)), the formula
    core/segments.py bins with: both are monotone in x, so the binning's
    margin covers the rounding."""
    cdef double fx = (s.x[2 * i] - s.sg_ox) * s.sg_iside
    cdef double fy = (s.x[2 * i + 1] - s.sg_oy) * s.sg_iside
    if not (fx >= 0.0 and fx < <double>s.sg_ncx and fy >= 0.0 and fy < <double>s.sg_ncy):
        return -1
    # (truncation is floor here, both being >= 0: no libm call)
    return (<int64_t>fy) * s.sg_ncx + <int64_t>fx


cdef inline double segment_overlap(const System *s, int64_t i, int64_t k,
                                   double *nx, double *ny) noexcept nogil:
    """delta = r_i + H - (distance from disc i's centre to segment k), and the
    unit normal n from the segment's closest point to the centre.

    The one definition of the disc-segment contact (force, energy and any
    tangential term use it).  Returns a value <= 0 when not in contact (then n
    is not set).  The closest point is an end when the projection falls
    outside the segment (the rounded ends: n along the end-to-centre
    direction), else x1 + t (x2 - x1), t in (0, 1).  A zero-length segment is
    a rounded point.  A centre exactly on the segment (distance 0) gets the
    segment's left normal, (-ey, ex)/|e| for e = (x2 - x1, y2 - y1) (on a
    zero-length segment: +y)."""
    cdef const double *q = s.seg + 5 * k
    cdef double x1 = q[0], y1 = q[1], ex = q[2] - q[0], ey = q[3] - q[1]
    cdef double px = s.x[2 * i] - x1, py = s.x[2 * i + 1] - y1
    cdef double l2 = ex * ex + ey * ey, t, dx, dy, d2, d, reach, inv
    t = (px * ex + py * ey) / l2 if l2 > 0.0 else 0.0
    if t <= 0.0:
        dx = px
        dy = py
    elif t >= 1.0:
        dx = s.x[2 * i] - q[2]
        dy = s.x[2 * i + 1] - q[3]
    else:
        dx = s.x[2 * i] - (x1 + t * ex)
        dy = s.x[2 * i + 1] - (y1 + t * ey)
    d2 = dx * dx + dy * dy
    reach = s.r[i] + s.H
    if not may_touch(d2, reach):
        return -1.0
    d = sqrt(d2)
    if not (d < reach):
        return -1.0
    if d > 0.0:
        inv = 1.0 / d
        nx[0] = dx * inv
        ny[0] = dy * inv
    elif l2 > 0.0:
        inv = 1.0 / sqrt(l2)
        nx[0] = -ey * inv
        ny[0] = ex * inv
    else:
        nx[0] = 0.0
        ny[0] = 1.0
    return reach - d
