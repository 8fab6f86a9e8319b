/* The force pass's screen (_forces._gather_rows): for a block's m pair
 * entries, the pairs that may touch (may_touch, a superset of the contacts),
 * compacted, with their rows, neighbours, separations (minimum image), squares
 * and reaches.
 *
 * Why in C: the screen is most of the force pass at small N, and it is bound
 * by the number of instructions a pair.  Written in Cython the minimum image
 * is two compare-and-branch pairs per coordinate and every coordinate is a
 * scalar of its own; with SSE2 the pair's x and y go through one packed
 * subtract, one packed minimum image without a branch and one packed square.
 * Each lane does the scalar code's own operations, so the bits are the same:
 *   - minimum image: pyc_min_image2 (_geometry.h);
 *   - d^2 = dx*dx + dy*dy: the two lanes' squares, added once (pyc_norm2).
 * pyc_screen_scalar is the same loop without SSE2 (builds for other
 * targets); pyc_screen_paths_differ checks that the two agree bitwise (the
 * tests call it through _forces.screen_paths_agree).
 *
 * Arguments: IN  m, ti[m] (the row starting at each entry, or -1), idx[m]
 *                (the neighbours), pf[npf] (entries whose x to prefetch),
 *                x (2n), r (n; unused when uniform), geometry;
 *            OUT ci, cj, sx, sy, s2 (first c entries), sr (only when not
 *                uniform: the reach is reach0 for all).
 * Returns c, the number of pairs kept. */
#ifndef PYC_SCREEN_H
#define PYC_SCREEN_H
#include <stdint.h>
#include <string.h>
#include "_geometry.h"

typedef struct {
    int periodic;
    double Lx, Ly;
    int uniform;         /* every radius r0: reach0 for every pair */
    double reach0;       /* (r0 + r0) + H */
    double H;
} pyc_screen_geom;

static inline pyc_screen_geom pyc_screen_geom_make(int periodic, double Lx, double Ly,
                                                   int uniform, double reach0, double H) {
    pyc_screen_geom g;
    g.periodic = periodic;
    g.Lx = Lx;
    g.Ly = Ly;
    g.uniform = uniform;
    g.reach0 = reach0;
    g.H = H;
    return g;
}

/* x_i - x_j (minimum image in a periodic box) and its square: the scalar
 * loops' separation (the SSE2 loops' pyc_min_image2 and pyc_norm2 give these bits) */
static inline double pyc_screen_separation(const double *x, int32_t i, int32_t j,
                                           const pyc_screen_geom *g, double *dx, double *dy) {
    double ax = x[2 * (int64_t)i] - x[2 * (int64_t)j];
    double ay = x[2 * (int64_t)i + 1] - x[2 * (int64_t)j + 1];
    if (g->periodic) {
        ax = pyc_min_image1(ax, g->Lx);
        ay = pyc_min_image1(ay, g->Ly);
    }
    *dx = ax;
    *dy = ay;
    return ax * ax + ay * ay;
}

static PYC_ALWAYS_INLINE int64_t pyc_screen_scalar(
        int64_t m, const int32_t *ti, const int32_t *idx, const int32_t *pf, int64_t npf,
        const double *x, const double *r, const pyc_screen_geom *g,
        int32_t *ci, int32_t *cj, double *sx, double *sy, double *s2, double *sr) {
    int64_t t, c = 0;
    int32_t cur = -1, i, j;
    double dx, dy, d2, reach;
    for (t = 0; t < m; t++) {
        if (t < npf) pyc_prefetch(&x[2 * (int64_t)pf[t]]);
        cur = ti[t] > cur ? ti[t] : cur;
        i = cur;
        j = idx[t];
        d2 = pyc_screen_separation(x, i, j, g, &dx, &dy);
        reach = g->uniform ? g->reach0 : r[i] + r[j] + g->H;
        ci[c] = i;
        cj[c] = j;
        sx[c] = dx;
        sy[c] = dy;
        s2[c] = d2;
        if (!g->uniform) sr[c] = reach;
        c += pyc_may_touch(d2, reach);
    }
    return c;
}

#if PYC_SSE2  /* _select.h */
#include <emmintrin.h>
#define PYC_SCREEN_SSE2 1

/* one entry: the body of the loop below (periodic and uniform are constants
 * where it is inlined, so each of the four variants has no test on them) */
static inline int64_t pyc_screen_one(
        int32_t i, int32_t j, const double *x, const double *r, int periodic,
        int uniform, pyc_box2 box, double reach0, double lim0, double H, int64_t c,
        int32_t *ci, int32_t *cj, double *sx, double *sy, double *s2, double *sr) {
    __m128d d = _mm_sub_pd(_mm_loadu_pd(&x[2 * (int64_t)i]), _mm_loadu_pd(&x[2 * (int64_t)j]));
    double d2, reach, lim;
    if (periodic)
        d = pyc_min_image2(d, box);
    d2 = pyc_norm2(d);
    ci[c] = i;
    cj[c] = j;
    _mm_storel_pd(&sx[c], d);
    _mm_storeh_pd(&sy[c], d);
    s2[c] = d2;
    if (uniform) {
        lim = lim0;
    } else {
        reach = r[i] + r[j] + H;
        sr[c] = reach;
        lim = reach * reach * PYC_TOUCH_MARGIN;
    }
    return c + (d2 <= lim);
}

#define PYC_SCREEN_LOOP(PERIODIC, UNIFORM)                                        \
    for (t = 0; t < npf; t++) {                                                   \
        pyc_prefetch(&x[2 * (int64_t)pf[t]]);                                     \
        cur = ti[t] > cur ? ti[t] : cur;                                          \
        c = pyc_screen_one(cur, idx[t], x, r, PERIODIC, UNIFORM, box, g->reach0,    \
                           lim0, g->H, c, ci, cj, sx, sy, s2, sr);                \
    }                                                                             \
    for (; t < m; t++) {                                                          \
        cur = ti[t] > cur ? ti[t] : cur;                                          \
        c = pyc_screen_one(cur, idx[t], x, r, PERIODIC, UNIFORM, box, g->reach0,    \
                           lim0, g->H, c, ci, cj, sx, sy, s2, sr);                \
    }

static PYC_ALWAYS_INLINE int64_t pyc_screen_sse2(
        int64_t m, const int32_t *ti, const int32_t *idx, const int32_t *pf, int64_t npf,
        const double *x, const double *r, const pyc_screen_geom *g,
        int32_t *ci, int32_t *cj, double *sx, double *sy, double *s2, double *sr) {
    const pyc_box2 box = pyc_box2_make(g->Lx, g->Ly);
    const double lim0 = g->reach0 * g->reach0 * PYC_TOUCH_MARGIN;
    int64_t t, c = 0;
    int32_t cur = -1;
    if (npf > m) npf = m;
    if (g->periodic) {
        if (g->uniform) { PYC_SCREEN_LOOP(1, 1) } else { PYC_SCREEN_LOOP(1, 0) }
    } else {
        if (g->uniform) { PYC_SCREEN_LOOP(0, 1) } else { PYC_SCREEN_LOOP(0, 0) }
    }
    return c;
}
#undef PYC_SCREEN_LOOP

#else
#define PYC_SCREEN_SSE2 0
#endif

static PYC_ALWAYS_INLINE int64_t pyc_screen(
        int64_t m, const int32_t *ti, const int32_t *idx, const int32_t *pf, int64_t npf,
        const double *x, const double *r, const pyc_screen_geom *g,
        int32_t *ci, int32_t *cj, double *sx, double *sy, double *s2, double *sr) {
#if PYC_SCREEN_SSE2
    return pyc_screen_sse2(m, ti, idx, pf, npf, x, r, g, ci, cj, sx, sy, s2, sr);
#else
    return pyc_screen_scalar(m, ti, idx, pf, npf, x, r, g, ci, cj, sx, sy, s2, sr);
#endif
}

/* The terms' gather (_friction_terms.h) reads the neighbour's velocity, spin
 * and radius of every kept entry right after the screen: the screen, which
 * loads the neighbour's position anyway, asks for those lines too, so that
 * the gather finds them in cache (a prefetch changes no value) */
static inline void pyc_screen_prefetch_terms(const double *v, const double *w, const double *r,
                                             int uniform, int32_t j) {
    pyc_prefetch(&v[2 * (int64_t)j]);
    pyc_prefetch(&w[j]);
    if (!uniform) pyc_prefetch(&r[j]);    /* (a uniform gather reads no radius) */
}

/* The frictional force pass's screen (_forces._friction_rows): pyc_screen
 * over m entries of consecutive rows (entry k0 + t at t), keeping the pairs
 * that may touch and, when upd, those whose history hxi[2 (k0 + t)] (2)
 * holds something that has to end; with each its entry ck, row cr,
 * neighbour cj, separation, square and reach sr (reach0 for all when
 * uniform: the same bits as r_i + r_j + H then).  The same separations and
 * squares as pyc_screen's.  Returns c, the number kept. */
static PYC_ALWAYS_INLINE int64_t pyc_screen_friction_scalar(
        int64_t m, const int32_t *ti, const int32_t *idx, int64_t k0, const int32_t *pf,
        int64_t npf, const double *x, const double *r, const double *v, const double *w,
        const double *hxi, int upd, const pyc_screen_geom *g, int64_t *ck, int32_t *cr,
        int32_t *cj, double *sx, double *sy, double *s2, double *sr) {
    int64_t t, c = 0;
    int32_t cur = -1, i, j;
    double dx, dy, d2, reach;
    for (t = 0; t < m; t++) {
        if (t < npf) pyc_prefetch(&x[2 * (int64_t)pf[t]]);
        cur = ti[t] > cur ? ti[t] : cur;
        i = cur;
        j = idx[t];
        pyc_screen_prefetch_terms(v, w, r, g->uniform, j);
        d2 = pyc_screen_separation(x, i, j, g, &dx, &dy);
        reach = g->uniform ? g->reach0 : r[i] + r[j] + g->H;
        ck[c] = k0 + t;
        cr[c] = i;
        cj[c] = j;
        sx[c] = dx;
        sy[c] = dy;
        s2[c] = d2;
        sr[c] = reach;
        c += pyc_may_touch(d2, reach)
             | (upd & ((hxi[2 * t] != 0.0) | (hxi[2 * t + 1] != 0.0)));
    }
    return c;
}

#if PYC_SCREEN_SSE2
static PYC_ALWAYS_INLINE int64_t pyc_screen_friction_one(
        int64_t t, int32_t i, int32_t j, const double *x, const double *r, const double *v,
        const double *w, const double *hxi, int upd, int periodic, int uniform, pyc_box2 box, double reach0, double lim0,
        double H, int64_t k0, int64_t c, int64_t *ck, int32_t *cr, int32_t *cj, double *sx,
        double *sy, double *s2, double *sr) {
    __m128d d = _mm_sub_pd(_mm_loadu_pd(&x[2 * (int64_t)i]), _mm_loadu_pd(&x[2 * (int64_t)j]));
    double d2, reach, lim;
    int cand;
    pyc_screen_prefetch_terms(v, w, r, uniform, j);
    if (periodic)
        d = pyc_min_image2(d, box);
    d2 = pyc_norm2(d);
    if (uniform) {
        reach = reach0;
        lim = lim0;
    } else {
        reach = r[i] + r[j] + H;
        lim = reach * reach * PYC_TOUCH_MARGIN;
    }
    ck[c] = k0 + t;
    cr[c] = i;
    cj[c] = j;
    _mm_storel_pd(&sx[c], d);
    _mm_storeh_pd(&sy[c], d);
    s2[c] = d2;
    sr[c] = reach;
    cand = d2 <= lim;
    if (upd)
        cand |= _mm_movemask_pd(_mm_cmpneq_pd(_mm_loadu_pd(&hxi[2 * t]), _mm_setzero_pd())) != 0;
    return c + cand;
}

#define PYC_SCREEN_FRICTION_LOOP(UPD, PERIODIC, UNIFORM)                                  \
    for (t = 0; t < npf; t++) {                                                           \
        pyc_prefetch(&x[2 * (int64_t)pf[t]]);                                             \
        cur = ti[t] > cur ? ti[t] : cur;                                                  \
        c = pyc_screen_friction_one(t, cur, idx[t], x, r, v, w, hxi, UPD, PERIODIC, UNIFORM, box, \
                                    g->reach0, lim0, g->H, k0, c, ck, cr, cj, sx, sy, s2, \
                                    sr);                                                  \
    }                                                                                     \
    for (; t < m; t++) {                                                                  \
        cur = ti[t] > cur ? ti[t] : cur;                                                  \
        c = pyc_screen_friction_one(t, cur, idx[t], x, r, v, w, hxi, UPD, PERIODIC, UNIFORM, box, \
                                    g->reach0, lim0, g->H, k0, c, ck, cr, cj, sx, sy, s2, \
                                    sr);                                                  \
    }

static PYC_ALWAYS_INLINE int64_t pyc_screen_friction_sse2(
        int64_t m, const int32_t *ti, const int32_t *idx, int64_t k0, const int32_t *pf,
        int64_t npf, const double *x, const double *r, const double *v, const double *w,
        const double *hxi, int upd, const pyc_screen_geom *g, int64_t *ck, int32_t *cr,
        int32_t *cj, double *sx, double *sy, double *s2, double *sr) {
    const pyc_box2 box = pyc_box2_make(g->Lx, g->Ly);
    const double lim0 = g->reach0 * g->reach0 * PYC_TOUCH_MARGIN;
    int64_t t, c = 0;
    int32_t cur = -1;
    if (npf > m) npf = m;
    /* (the eight variants: periodic and uniform as in pyc_screen, and whether
     * the histories are read) */
    if (upd) {
        if (g->periodic) {
            if (g->uniform) { PYC_SCREEN_FRICTION_LOOP(1, 1, 1) } else { PYC_SCREEN_FRICTION_LOOP(1, 1, 0) }
        } else {
            if (g->uniform) { PYC_SCREEN_FRICTION_LOOP(1, 0, 1) } else { PYC_SCREEN_FRICTION_LOOP(1, 0, 0) }
        }
    } else {
        if (g->periodic) {
            if (g->uniform) { PYC_SCREEN_FRICTION_LOOP(0, 1, 1) } else { PYC_SCREEN_FRICTION_LOOP(0, 1, 0) }
        } else {
            if (g->uniform) { PYC_SCREEN_FRICTION_LOOP(0, 0, 1) } else { PYC_SCREEN_FRICTION_LOOP(0, 0, 0) }
        }
    }
    return c;
}
#undef PYC_SCREEN_FRICTION_LOOP
#endif

/* (inlined: the force pass's buffers are then at fixed places on its stack,
 * and the loop keeps no pointer to them in a register) */
static PYC_ALWAYS_INLINE int64_t pyc_screen_friction(
        int64_t m, const int32_t *ti, const int32_t *idx, int64_t k0, const int32_t *pf,
        int64_t npf, const double *x, const double *r, const double *v, const double *w,
        const double *hxi, int upd, const pyc_screen_geom *g, int64_t *ck, int32_t *cr,
        int32_t *cj, double *sx, double *sy, double *s2, double *sr) {
#if PYC_SCREEN_SSE2
    return pyc_screen_friction_sse2(m, ti, idx, k0, pf, npf, x, r, v, w, hxi, upd, g, ck, cr,
                                    cj, sx, sy, s2, sr);
#else
    return pyc_screen_friction_scalar(m, ti, idx, k0, pf, npf, x, r, v, w, hxi, upd, g, ck, cr,
                                      cj, sx, sy, s2, sr);
#endif
}

/* For the tests: 0 when pyc_screen_friction and its scalar twin keep the
 * same entries with the same bits (m entries from k0 = 0), else 1.  sv, sv2:
 * 4 m doubles each (sx, sy, s2, sr). */
static inline int64_t pyc_screen_friction_paths_differ(
        int64_t m, const int32_t *ti, const int32_t *idx, const double *x, const double *r,
        const double *hxi, int upd, const pyc_screen_geom *g, int64_t *ck, int32_t *cr,
        int32_t *cj, double *sv, int64_t *ck2, int32_t *cr2, int32_t *cj2, double *sv2,
        int64_t *c_out) {
    /* (x and r stand for the velocities and spins the screen only prefetches) */
    int64_t c = pyc_screen_friction(m, ti, idx, 0, idx, m / 2, x, r, x, r, hxi, upd, g, ck, cr,
                                    cj, sv, sv + m, sv + 2 * m, sv + 3 * m);
    int64_t c2 = pyc_screen_friction_scalar(m, ti, idx, 0, idx, m / 2, x, r, x, r, hxi, upd, g,
                                            ck2, cr2, cj2, sv2, sv2 + m, sv2 + 2 * m,
                                            sv2 + 3 * m);
    int64_t t, q, n = c < m ? c + 1 : m;   /* the slot after the last kept is written too */
    c_out[0] = c;
    if (c != c2) return 1;
    for (t = 0; t < n; t++) {
        if (ck[t] != ck2[t] || cr[t] != cr2[t] || cj[t] != cj2[t]) return 1;
        for (q = 0; q < 4; q++)
            if (memcmp(&sv[q * m + t], &sv2[q * m + t], 8)) return 1;
    }
    return 0;
}

/* For the tests: 0 when pyc_screen and pyc_screen_scalar give the same c
 * and the same bits in every output they write; 1 when the counts differ,
 * else 2 + the first entry that differs.  The caller gives two sets of outputs of m entries each. */
static inline int64_t pyc_screen_paths_differ(
        int64_t m, const int32_t *ti, const int32_t *idx, const double *x, const double *r,
        const pyc_screen_geom *g, int32_t *ci, int32_t *cj, double *sx, double *sy,
        double *s2, double *sr, int32_t *ci2, int32_t *cj2, double *sx2, double *sy2,
        double *s22, double *sr2, int64_t *c_out) {
    int64_t c = pyc_screen(m, ti, idx, idx, m / 2, x, r, g, ci, cj, sx, sy, s2, sr);
    int64_t c2 = pyc_screen_scalar(m, ti, idx, idx, m / 2, x, r, g, ci2, cj2, sx2, sy2, s22, sr2);
    int64_t t, n = c < m ? c + 1 : m;   /* the slot after the last kept is written too */
    c_out[0] = c;
    if (c != c2) return 1;
    for (t = 0; t < n; t++) {
        if (ci[t] != ci2[t] || cj[t] != cj2[t] || memcmp(&sx[t], &sx2[t], 8)
                || memcmp(&sy[t], &sy2[t], 8) || memcmp(&s2[t], &s22[t], 8)
                || (!g->uniform && memcmp(&sr[t], &sr2[t], 8)))
            return 2 + t;
    }
    return 0;
}
#endif
