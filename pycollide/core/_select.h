/* Branch-free selects for the inner loops.  A contact test is a coin toss to
 * the branch predictor and gcc turns `a > 0 ? a : 0` into a branch, so the
 * clamp is written with the SSE2 max instruction where there is one (x86-64
 * always has it).  maxsd(a, 0) is a when a > 0, else 0 (also for NaN): exactly
 * the C expression it replaces, so results do not depend on which is used. */
#ifndef PYC_SELECT_H
#define PYC_SELECT_H
/* PYC_SSE2: SSE2 intrinsics, and doubles computed in SSE registers.  The
 * SSE2 loops (here, _geometry.h, _screen.h, _rowscan.h, _drift.h) give the bits of the
 * scalar code only when the scalar code rounds every operation to double as
 * well: always on x86-64; on 32-bit x86 only with -mfpmath=sse
 * (__SSE2_MATH__), not with the x87 unit's extended precision. */
/* PYCOLLIDE_NO_SIMD=1 (setup.py, from the environment variable of that name)
 * builds every loop from its scalar twin: CI runs the kernel tests on that
 * build too, so each scalar path runs. */
#ifndef PYCOLLIDE_NO_SIMD
#define PYCOLLIDE_NO_SIMD 0
#endif
#if defined(__SSE2__) && (defined(__x86_64__) || defined(__SSE2_MATH__)) && !PYCOLLIDE_NO_SIMD
#define PYC_SSE2 1
#else
#define PYC_SSE2 0
#endif
#if PYC_SSE2
#include <emmintrin.h>
static inline double pyc_positive_part(double a) {
    return _mm_cvtsd_f64(_mm_max_sd(_mm_set_sd(a), _mm_setzero_pd()));
}
#else
static inline double pyc_positive_part(double a) { return a > 0.0 ? a : 0.0; }
#endif

/* a when keep, else +0.0, without a branch (a bit mask: exactly a or 0.0).
 * With SSE2 the mask is applied by andpd in the floating-point registers: the
 * integer version sends a through a general register and back, and in the
 * force pass's row sums (ax = select(ax, same row) + term) that round trip is
 * on the loop-carried chain -- several cycles a pair on AMD's cores.  The
 * mask itself comes from the integer compare, off the chain.  The same bits
 * either way.  (_mm_cvtsi64_si128 moves a 64-bit integer: x86-64 only; a
 * 32-bit SSE2 build takes the integer version.) */
#if PYC_SSE2 && defined(__x86_64__)
static inline double pyc_select_keep(double a, int keep) {
    __m128d m = _mm_castsi128_pd(_mm_cvtsi64_si128(-(long long)(keep != 0)));
    return _mm_cvtsd_f64(_mm_and_pd(_mm_set_sd(a), m));
}
#else
static inline double pyc_select_keep(double a, int keep) {
    union { double d; unsigned long long u; } c;
    c.d = a;
    c.u &= -(unsigned long long)(keep != 0);
    return c.d;
}
#endif

/* The next free slot of a shared list (relaxed: only the count matters, and
 * the set of indices written, never their order). */
static inline long long pyc_fetch_add(long long *p, long long v) {
    return __atomic_fetch_add(p, v, __ATOMIC_RELAXED);
}

/* Software prefetch: a hint, never a fault, no effect on any value.  This
 * host's hardware prefetch does not keep up with the streaming passes at
 * large N (a hash pass over 1e6 discs: 12.5 -> 4.4 ns per disc with a
 * prefetch 64 discs ahead), so the hot loops ask for their next lines. */
/* A helper whose constant arguments must reach its body (a loop's variants):
 * inlined whatever the compiler's size heuristics say. */
#if defined(__GNUC__)
#define PYC_ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define PYC_ALWAYS_INLINE inline
#endif

#if defined(__GNUC__)
static inline void pyc_prefetch(const void *p) { __builtin_prefetch(p, 0, 3); }
static inline void pyc_prefetch_w(const void *p) { __builtin_prefetch(p, 1, 3); }
#else
static inline void pyc_prefetch(const void *p) { (void)p; }
static inline void pyc_prefetch_w(const void *p) { (void)p; }
#endif
#endif
