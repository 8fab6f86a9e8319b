from libc.stdint cimport int32_t, int64_t
from ._system cimport Grid, Hash, NList, System

cdef int hash_init(Hash *h) noexcept nogil
cdef void hash_free(Hash *h) noexcept nogil
cdef int hash_build(Hash *h, const double *x, const double *r, int32_t *members, int64_t n, double cell,
                    int dense, double ox, double oy, const double *ext,
                    int periodic, double bxmin, double bymin, double Lx, double Ly,
                    int nthreads) noexcept nogil
cdef int bounding_box(const double *x, int64_t n, double *ox, double *oy, double *ext,
                      int nthreads) noexcept nogil
cdef int grid_init(Grid *g) noexcept nogil
cdef void grid_free(Grid *g) noexcept nogil
cdef int grid_build(Grid *g, const double *x, const double *r, const unsigned char *lvl,
                    int nlev, int64_t n, double H, double extra,
                    int periodic, double bxmin, double bymin, double Lx, double Ly,
                    int nthreads, double r_all=*) noexcept nogil
cdef int nlist_init(NList *nl, int64_t n) noexcept nogil
cdef void nlist_free(NList *nl) noexcept nogil
cdef void grid_renumbered(Grid *g, int32_t *scratch, int nthreads) noexcept nogil
cdef int nlist_build(NList *nl, Grid *g, System *s, int nthreads, int hashed=*) noexcept nogil
cdef int nlist_needs_rebuild(NList *nl, System *s, int nthreads) noexcept nogil
cdef int nlist_check_movers(NList *nl, Grid *g, System *s, const int32_t *movers,
                            int64_t nmov, int nthreads) noexcept nogil
cdef object hash_snapshot(Hash *h, const double *x)
cdef object grid_snapshot(Grid *g, const double *x)
cdef int interrupt_poll() noexcept nogil
cdef int interrupt_stopped() noexcept nogil
cdef void interrupt_arm(int use_hook=*) noexcept
cdef void interrupt_disarm() noexcept
cdef int raise_pending(int err) except -1
