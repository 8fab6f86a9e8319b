from libc.stdint cimport int64_t
from ._system cimport NList, System

cdef void compute_forces(System *s, NList *nl, int nthreads) noexcept nogil
cdef int compute_forces_kick_ok(System *s, NList *nl, double half, int nthreads) noexcept nogil
cdef void compute_energy(System *s, NList *nl, int64_t nchunks, double *ekin, double *epot,
                         int64_t *ncont, double *maxov, int nthreads) noexcept nogil
cdef int segment_history_commit(System *s, int nthreads) noexcept nogil
cdef void compute_friction_energy(System *s, NList *nl, int64_t nchunks, double *erot,
                                  double *etan, int nthreads) noexcept nogil
cdef void contact_counts(System *s, NList *nl, int64_t *cnt, int nthreads) noexcept nogil
cdef void contact_fill(System *s, NList *nl, const int64_t *start, int64_t *pairs,
                       int nthreads) noexcept nogil
cdef void tangential_fill(System *s, NList *nl, const int64_t *start, int64_t *pairs,
                          double *out, int nthreads) noexcept nogil
cdef void static_tangential_counts(System *s, int64_t *cnt, int nthreads) noexcept nogil
cdef void static_tangential_fill(System *s, const int64_t *start, int64_t *body, double *out,
                                 int nthreads) noexcept nogil
