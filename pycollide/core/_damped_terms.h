/* The damped normal terms of the frictionless flat gather
 * (_forces._gather_rows with C != 0): _forces._pair_term's operations for
 * c screened pairs at once, two lanes at a time with SSE2.  In: (sx, sy) =
 * x_i - x_j, s2 = |x_i - x_j|^2, the reaches sr (NULL: every reach is
 * reach0), (dvx, dvy) = v_i - v_j.  Out: the force on i, in place of (sx,
 * sy).  Each lane does _pair_term's operations in its order, the choices
 * as masks (delta's positive part, the factor (delta > 0) that zeroes a
 * damped force out of contact), so the bits are _pair_term's; sqrt and
 * division are correctly rounded in SSE2.  d == 0 gives garbage here: the
 * caller redoes those pairs with _pair_term (the odd pair of the tail is
 * pyc_damped_term1's).  A law without lanes (laws/linear.h:
 * PYC_LAW_LINEAR_LANES) or a build without SSE2 takes the scalar loop, the
 * same definition written once per pair.
 *
 * A NaN result (a NaN or infinite velocity: a state the step reports as
 * non-finite) is NaN in both, but its sign may differ: x86 passes on the
 * first operand's NaN and the compiler may order an addition's operands
 * either way. */
#ifndef PYC_DAMPED_TERMS_H
#define PYC_DAMPED_TERMS_H
#include <stdint.h>
#include <string.h>
#include <math.h>
#include "_select.h"
#include "laws/laws.h"

/* one pair: _pair_term with d > 0 */
static inline void pyc_damped_term1(int law, double K, double C, double reach, double d2,
                                    double dvx, double dvy, double *sx, double *sy) {
    double d = sqrt(d2);
    double delta = pyc_positive_part(reach - d);
    double inv, nx, ny, fn, vn;
    inv = 1.0 / d;
    nx = sx[0] * inv;
    ny = sy[0] * inv;
    fn = pyc_law_spring(law, K, delta);
    vn = dvx * nx + dvy * ny;
    fn = pyc_law_dashpot(law, fn, C, vn) * (double)(delta > 0.0);
    sx[0] = fn * nx;
    sy[0] = fn * ny;
}

static inline void pyc_damped_terms_scalar(int law, double K, double C, double *sx, double *sy,
                                           const double *s2, const double *sr, double reach0,
                                           const double *dvx, const double *dvy, int64_t c) {
    int64_t t;
    for (t = 0; t < c; t++)
        pyc_damped_term1(law, K, C, sr ? sr[t] : reach0, s2[t], dvx[t], dvy[t], &sx[t], &sy[t]);
}

#if PYC_SSE2 && PYC_LAW_LINEAR_LANES
#define PYC_DAMPED_TERMS_SSE2 1
static inline void pyc_damped_terms(int law, double K, double C, double *sx, double *sy,
                                    const double *s2, const double *sr, double reach0,
                                    const double *dvx, const double *dvy, int64_t c) {
    const __m128d zero = _mm_setzero_pd(), one = _mm_set1_pd(1.0);
    const __m128d vK = _mm_set1_pd(K), vC = _mm_set1_pd(C), vr0 = _mm_set1_pd(reach0);
    int64_t t = 0;
    if (law != PYC_LAW_LINEAR) {
        pyc_damped_terms_scalar(law, K, C, sx, sy, s2, sr, reach0, dvx, dvy, c);
        return;
    }
    for (; t + 2 <= c; t += 2) {
        __m128d reach = sr ? _mm_loadu_pd(&sr[t]) : vr0;
        __m128d d = _mm_sqrt_pd(_mm_loadu_pd(&s2[t]));
        __m128d delta = _mm_sub_pd(reach, d);
        __m128d live = _mm_cmpgt_pd(delta, zero);            /* delta > 0 (NaN: no) */
        __m128d inv, nx, ny, fn, vn;
        delta = _mm_and_pd(live, delta);                     /* the positive part */
        inv = _mm_div_pd(one, d);
        nx = _mm_mul_pd(_mm_loadu_pd(&sx[t]), inv);
        ny = _mm_mul_pd(_mm_loadu_pd(&sy[t]), inv);
        fn = PYC_LINEAR_SPRING_V(_mm_mul_pd, vK, delta);
        vn = _mm_add_pd(_mm_mul_pd(_mm_loadu_pd(&dvx[t]), nx),
                        _mm_mul_pd(_mm_loadu_pd(&dvy[t]), ny));
        fn = _mm_mul_pd(PYC_LINEAR_DASHPOT_V(_mm_mul_pd, _mm_sub_pd, fn, vC, vn),
                        _mm_and_pd(live, one));              /* x (double)(delta > 0) */
        _mm_storeu_pd(&sx[t], _mm_mul_pd(fn, nx));
        _mm_storeu_pd(&sy[t], _mm_mul_pd(fn, ny));
    }
    for (; t < c; t++)
        pyc_damped_term1(law, K, C, sr ? sr[t] : reach0, s2[t], dvx[t], dvy[t], &sx[t], &sy[t]);
}
#else
#define PYC_DAMPED_TERMS_SSE2 0
static inline void pyc_damped_terms(int law, double K, double C, double *sx, double *sy,
                                    const double *s2, const double *sr, double reach0,
                                    const double *dvx, const double *dvy, int64_t c) {
    pyc_damped_terms_scalar(law, K, C, sx, sy, s2, sr, reach0, dvx, dvy, c);
}
#endif

/* For the tests: 0 when pyc_damped_terms and pyc_damped_terms_scalar give
 * the same bits for every pair with s2 != 0 (any NaN equal to any NaN, see
 * above), else 1 + the first that differs.  ax, ay, bx, by: two copies of
 * the separations (c each). */
static inline int64_t pyc_damped_terms_differ(int law, double K, double C, double *ax,
                                              double *ay, double *bx, double *by,
                                              const double *s2, const double *sr, double reach0,
                                              const double *dvx, const double *dvy, int64_t c) {
    int64_t t;
    pyc_damped_terms(law, K, C, ax, ay, s2, sr, reach0, dvx, dvy, c);
    pyc_damped_terms_scalar(law, K, C, bx, by, s2, sr, reach0, dvx, dvy, c);
    for (t = 0; t < c; t++) {
        if (s2[t] == 0.0) continue;
        if ((memcmp(&ax[t], &bx[t], 8) && !(isnan(ax[t]) && isnan(bx[t])))
                || (memcmp(&ay[t], &by[t], 8) && !(isnan(ay[t]) && isnan(by[t]))))
            return 1 + t;
    }
    return 0;
}
#endif
