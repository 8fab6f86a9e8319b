# Plain C structs shared by the kernel modules, and the small inline helpers
# (minimum image, cell hash) that every inner loop needs.  Arrays are raw
# pointers into buffers owned by Python objects (numpy arrays) or malloc'd by
# the owning cdef class; the kernels never allocate per step.
from libc.stdint cimport int32_t, int64_t, uint64_t
from libc.math cimport floor, rint

# Status codes returned by nogil kernels (0 = fine).  Python turns them into
# exceptions: nothing is ever truncated silently.
cdef enum:
    PYC_OK = 0
    PYC_ENOMEM = 1          # malloc/realloc failed
    PYC_EXTENT = 2          # positions span more cells than int64 cell coordinates allow
    PYC_NONFINITE = 3       # a NaN/inf position showed up while hashing
    PYC_TUNNEL = 4          # a particle moved more than a periodic box length in one step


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
    int nthreads
    # contact (particle-particle)
    int has_contact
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


ctypedef struct Hash:
    # Teschner-style spatial hash: cell (cx, cy) -> bucket (cx*p1 ^ cy*p2) & mask.
    int64_t n               # particles hashed
    int64_t nbuckets        # power of two >= n
    uint64_t mask
    double ox, oy           # world position of the corner of cell (0, 0)
    double sx, sy           # cell sides
    double isx, isy         # 1/sx, 1/sy
    int periodic
    int64_t ncx, ncy        # cells per side of a periodic box (0 in open space)
    int64_t capacity        # allocated particle slots
    int64_t bcapacity       # allocated buckets
    int64_t *cx             # (n) cell of each particle
    int64_t *cy
    int64_t *pb             # (n) bucket of each particle
    int64_t *start          # (nbuckets + 1) bucket i holds order[start[i]:start[i+1]]
    int64_t *cursor         # (nbuckets) scatter cursors
    int32_t *order          # (n) particles sorted by bucket, ascending index within a bucket
    int64_t *scx            # (n) cell of order[k]: contiguous for the search loops
    int64_t *scy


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


cdef inline uint64_t cell_hash(int64_t cx, int64_t cy, uint64_t mask) noexcept nogil:
    # Teschner et al. 2003, with the large primes of the paper; unsigned
    # arithmetic so that negative cells and wrap-around are well defined.
    return ((<uint64_t>cx) * <uint64_t>73856093ULL ^ (<uint64_t>cy) * <uint64_t>19349663ULL) & mask


cdef inline double min_image(double d, double L) noexcept nogil:
    # Antisymmetric (rint is), so F_ij = -F_ji holds bitwise across the seam.
    return d - L * rint(d / L)
