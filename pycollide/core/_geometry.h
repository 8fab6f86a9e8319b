/* The geometry of the kernels, one definition for Cython and C alike: the
 * minimum image (scalar and SSE2), the margins of the contact pre-test and of
 * the neighbour-list cutoff, and the layout of a hashed disc.  _system.pxd
 * declares these for the Cython modules; _screen.h, _rowscan.h and _drift.h
 * include this header.  A change here changes every loop at once, which is
 * what keeps the SIMD loops and their scalar twins giving the same bits. */
#ifndef PYC_GEOMETRY_H
#define PYC_GEOMETRY_H
#include <stdint.h>
#include "_select.h"

/* One hashed disc, packed so that a candidate costs half a cache line, not
 * four lines of x, r and the index (_system.Entry is this struct).  Its cell
 * is not stored: the alias test of a Teschner table recomputes it from x, y
 * with the formula that hashed it (the same bits), and a row-major table has
 * no aliases. */
typedef struct {
    double x, y, r;
    int32_t j;          /* global (memory) index of the disc */
    int32_t pad;
} pyc_entry;

/* The cheap pre-test of contact: d^2 within reach^2 and a margin, a superset
 * of d < reach (the exact test) that needs no sqrt.  NaN: 0.  The force
 * pass's screen and pair_overlap both use it. */
#define PYC_TOUCH_MARGIN (1.0 + 1e-14)
static inline int pyc_may_touch(double d2, double reach) {
    return d2 <= reach * reach * PYC_TOUCH_MARGIN;
}

/* The neighbour list's squared cutoff for discs of radii ri, rj: (r_i + r_j +
 * H + extra) with a relative margin of 1e-12, so that rounding in a distance
 * never drops a pair the exact contact test (d < r_i + r_j + H) would keep.
 * extra is the skin (list builds) or 0 (find_pairs). */
#define PYC_CUTOFF_MARGIN (1.0 + 1e-12)
static inline double pyc_cutoff2(double ri, double rj, double H, double extra) {
    double cut = (ri + rj + H + extra) * PYC_CUTOFF_MARGIN;
    return cut * cut;
}

/* The minimum image of a separation |d| < 1.5 L (positions are wrapped into
 * the box, so every difference is < L).  Comparisons, not d - L*rint(d/L):
 * no division in the innermost loops.  Antisymmetric bitwise (-(d - L) ==
 * -d + L), so F_ij = -F_ji holds across the seam; at |d| == L/2 exactly the
 * separation is kept, as rint's round-half-even would.  Every loop, Cython
 * (_system.min_image) and C, uses this one. */
static inline double pyc_min_image1(double d, double L) {
    if (d > 0.5 * L) return d - L;
    if (d < -0.5 * L) return d + L;
    return d;
}

/* The minimum image of a separation's x and y at once, for the SSE2 loops
 * (_screen.h, _rowscan.h, _drift.h): lane 0 is x, lane 1 is y.  The same
 * bits as pyc_min_image1 in each lane:
 *   d - (L & [d > L/2]) - (-L & [d < -L/2]).
 * A mask that is off subtracts +0.0, which leaves every d as it is (-0.0
 * too, and NaN); one that is on subtracts L, or -L (d - (-L) == d + L
 * exactly).  At most one is on, and both come from the same d, as
 * pyc_min_image1's two tests do.  (Adding L & [d < -L/2] instead would turn a
 * -0.0 into +0.0.)  hL = 0.5 * L and nhL = -(0.5 * L), as pyc_min_image1
 * computes them. */
#if PYC_SSE2
typedef struct { __m128d L, hL, nL, nhL; } pyc_box2;

static inline pyc_box2 pyc_box2_make(double Lx, double Ly) {
    pyc_box2 b;
    b.L = _mm_set_pd(Ly, Lx);
    b.hL = _mm_set_pd(0.5 * Ly, 0.5 * Lx);
    b.nL = _mm_set_pd(-Ly, -Lx);
    b.nhL = _mm_set_pd(-0.5 * Ly, -0.5 * Lx);
    return b;
}

static inline __m128d pyc_min_image2(__m128d d, pyc_box2 b) {
    __m128d up = _mm_cmpgt_pd(d, b.hL);
    __m128d dn = _mm_cmplt_pd(d, b.nhL);
    d = _mm_sub_pd(d, _mm_and_pd(up, b.L));
    return _mm_sub_pd(d, _mm_and_pd(dn, b.nL));
}

/* dx * dx + dy * dy of the two lanes */
static inline double pyc_norm2(__m128d d) {
    __m128d sq = _mm_mul_pd(d, d);
    return _mm_cvtsd_f64(_mm_add_sd(sq, _mm_unpackhi_pd(sq, sq)));
}
#endif

#endif
