/* The common case of the velocity-Verlet block pass (_integrate._vv_block)
 * with SSE2: a disc whose kicks and drift are finite, that stays in the
 * periodic box (or has no box) and has not moved past skin/2 since the list
 * build.  Such a disc needs nothing but its new v and x, and here its x and
 * y go through each step as the two lanes of one register.  Each lane does
 * the scalar code's own operations, so the bits are the same:
 *   - kick:  v + half * (f * im), once or twice (kick_velocity);
 *   - drift: x + h * v;
 *   - finite: |a| <= DBL_MAX for x and v (isfinite; NaN compares false);
 *   - in the box: xmin <= x < xmax (then _wrap leaves x as it is);
 *   - rebuild test: the minimum image of x - xref (pyc_min_image2,
 *     _geometry.h), its square dx*dx + dy*dy (pyc_norm2), and d2 <= lim2
 *     (moved_too_far is its negation).
 * pyc_vv_run stops at the first disc that fails one of these, before it
 * writes anything of that disc; the caller does that disc with the scalar
 * code (which computes the same kicks and drift again, bit for bit) and
 * goes on.  Without SSE2 it stops at once: every disc takes the scalar code.
 *
 * Arguments: IN  lo, hi, f (2n), invm (n; NULL: every 1/m is im0), kicks
 *                (1 or 2), half, h, geometry, xref (2n; NULL: no rebuild
 *                test), lim2, pf_end (prefetch while i + ahead < pf_end);
 *            IN/OUT x, v (2n).
 * Returns the first disc in lo..hi-1 that the caller must do, or hi. */
#ifndef PYC_DRIFT_H
#define PYC_DRIFT_H
#include <stdint.h>
#include <float.h>
#include "_geometry.h"

typedef struct {
    int periodic;
    double bxmin, bxmax, bymin, bymax, Lx, Ly;
} pyc_drift_geom;

#if PYC_SSE2  /* _select.h */
#include <emmintrin.h>
#define PYC_DRIFT_SSE2 1
#define PYC_VV_AHEAD 64     /* discs ahead that it prefetches (4 per 64-byte line) */

static inline int64_t pyc_vv_run(int64_t lo, int64_t hi, double *x, double *v, const double *f,
                                 const double *invm, double im0, int kicks, double half,
                                 double h, const pyc_drift_geom *g, const double *xref,
                                 double lim2, int64_t pf_end) {
    const __m128d hb = _mm_set1_pd(half), hh = _mm_set1_pd(h);
    const __m128d bmin = _mm_set_pd(g->bymin, g->bxmin), bmax = _mm_set_pd(g->bymax, g->bxmax);
    const pyc_box2 box = pyc_box2_make(g->Lx, g->Ly);
    const __m128d big = _mm_set1_pd(DBL_MAX);
    const __m128d nosign = _mm_castsi128_pd(_mm_set1_epi64x(0x7fffffffffffffffLL));
    const int periodic = g->periodic;
    int64_t i;
    for (i = lo; i < hi; i++) {
        __m128d im, fi, vi, pi, ok, d;
        if ((i & 3) == 0 && i < pf_end) {
            pyc_prefetch_w(&x[2 * (i + PYC_VV_AHEAD)]);
            pyc_prefetch_w(&v[2 * (i + PYC_VV_AHEAD)]);
            pyc_prefetch(&f[2 * (i + PYC_VV_AHEAD)]);
            if (xref != NULL) pyc_prefetch(&xref[2 * (i + PYC_VV_AHEAD)]);
        }
        im = _mm_set1_pd(invm != NULL ? invm[i] : im0);
        fi = _mm_mul_pd(_mm_loadu_pd(&f[2 * i]), im);
        vi = _mm_add_pd(_mm_loadu_pd(&v[2 * i]), _mm_mul_pd(hb, fi));
        if (kicks == 2)
            vi = _mm_add_pd(vi, _mm_mul_pd(hb, fi));
        pi = _mm_add_pd(_mm_loadu_pd(&x[2 * i]), _mm_mul_pd(hh, vi));
        ok = _mm_and_pd(_mm_cmple_pd(_mm_and_pd(pi, nosign), big),
                        _mm_cmple_pd(_mm_and_pd(vi, nosign), big));
        if (periodic)
            ok = _mm_and_pd(ok, _mm_and_pd(_mm_cmpge_pd(pi, bmin), _mm_cmplt_pd(pi, bmax)));
        if (_mm_movemask_pd(ok) != 3)
            return i;
        if (xref != NULL) {
            d = _mm_sub_pd(pi, _mm_loadu_pd(&xref[2 * i]));
            if (periodic)
                d = pyc_min_image2(d, box);
            if (!(pyc_norm2(d) <= lim2))
                return i;
        }
        _mm_storeu_pd(&v[2 * i], vi);
        _mm_storeu_pd(&x[2 * i], pi);
    }
    return hi;
}
#else
#define PYC_DRIFT_SSE2 0
static inline int64_t pyc_vv_run(int64_t lo, int64_t hi, double *x, double *v, const double *f,
                                 const double *invm, double im0, int kicks, double half,
                                 double h, const pyc_drift_geom *g, const double *xref,
                                 double lim2, int64_t pf_end) {
    (void)hi; (void)x; (void)v; (void)f; (void)invm; (void)im0; (void)kicks; (void)half;
    (void)h; (void)g; (void)xref; (void)lim2; (void)pf_end;
    return lo;
}
#endif
#endif
