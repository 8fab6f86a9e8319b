/* The row search's inner loop (_hash._run_cutoff, MODE_CUTOFF, not half, no
 * fixed discs) with SSE2: for the packed hash entries k0..k1-1, write each
 * candidate's index to out[cnt] and count it when it is within the cutoff,
 * (d^2 <= pyc_cutoff2, _geometry.h), and is not
 * i itself.  The entry's x and y are the two lanes of one register; the
 * minimum image is pyc_min_image2 (_geometry.h: the same bits as min_image);
 * when every radius is r0, cut^2 is computed once (the same bits: r_i + r_j
 * is r0 + r0 for every pair).  Without SSE2, the scalar loop
 * (pyc_run_cutoff_scalar).
 *
 * Arguments: IN  ent (the hash's packed entries, _system.Entry: x, y, r as
 *                doubles, then the int32 index), k0, k1, i, xi, yi, ri, H,
 *                extra, periodic, Lx, Ly, uniform, cut2 (used when uniform);
 *            OUT out[cnt ... cnt + k1 - k0 - 1].
 * Returns the new count. */
#ifndef PYC_ROWSCAN_H
#define PYC_ROWSCAN_H
#include <stdint.h>
#include "_geometry.h"

/* _accept's MODE_CUTOFF test, one entry at a time (builds without SSE2;
 * and the tests' reference for the SSE2 loop: _hash.rowscan_paths_agree) */
static inline int64_t pyc_run_cutoff_scalar(const void *entries, int64_t k0, int64_t k1,
                                            int64_t i, double xi, double yi, double ri,
                                            double H, double extra, int periodic, double Lx,
                                            double Ly, int uniform, double cut2, int32_t *out,
                                            int64_t cnt) {
    const pyc_entry *ent = (const pyc_entry *)entries;
    int64_t k;
    for (k = k0; k < k1; k++) {
        double dx = xi - ent[k].x, dy = yi - ent[k].y, d2, c2;
        int32_t j = ent[k].j;
        if (periodic) {
            dx = pyc_min_image1(dx, Lx);
            dy = pyc_min_image1(dy, Ly);
        }
        d2 = dx * dx + dy * dy;
        c2 = uniform ? cut2 : pyc_cutoff2(ri, ent[k].r, H, extra);
        out[cnt] = j;
        cnt += (d2 <= c2) & (j != i);
    }
    return cnt;
}

#if PYC_SSE2  /* _select.h */
#include <emmintrin.h>
static inline int64_t pyc_run_cutoff(const void *entries, int64_t k0, int64_t k1, int64_t i,
                                     double xi, double yi, double ri, double H, double extra,
                                     int periodic, double Lx, double Ly, int uniform,
                                     double cut2, int32_t *out, int64_t cnt) {
    const pyc_entry *ent = (const pyc_entry *)entries;
    const __m128d p = _mm_set_pd(yi, xi);
    const pyc_box2 box = pyc_box2_make(Lx, Ly);
    int64_t k;
    for (k = k0; k < k1; k++) {
        __m128d d = _mm_sub_pd(p, _mm_loadu_pd(&ent[k].x));
        double d2, c2;
        int32_t j = ent[k].j;
        if (periodic)
            d = pyc_min_image2(d, box);
        d2 = pyc_norm2(d);
        c2 = uniform ? cut2 : pyc_cutoff2(ri, ent[k].r, H, extra);
        out[cnt] = j;
        cnt += (d2 <= c2) & (j != i);
    }
    return cnt;
}
#define PYC_ROWSCAN_SSE2 1
#else
#define PYC_ROWSCAN_SSE2 0
static inline int64_t pyc_run_cutoff(const void *entries, int64_t k0, int64_t k1, int64_t i,
                                     double xi, double yi, double ri, double H, double extra,
                                     int periodic, double Lx, double Ly, int uniform,
                                     double cut2, int32_t *out, int64_t cnt) {
    return pyc_run_cutoff_scalar(entries, k0, k1, i, xi, yi, ri, H, extra, periodic, Lx, Ly,
                                 uniform, cut2, out, cnt);
}
#endif
#endif
