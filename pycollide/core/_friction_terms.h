/* The frictional force pass's terms (_forces._friction_rows): for c screened
 * list entries, the force and torque on each entry's row disc and the
 * contact's new history, each in arrays of their own; the caller sums them
 * into the rows in entry order and stores the histories.
 *
 * Why in C: a contact's terms are one long chain (sqrt -> 1/d -> n -> F_n
 * -> v_c -> sqrt |xi| -> the turn -> f along t -> the Coulomb cap), and one
 * contact at a time the chain's latency is most of the force pass.  With
 * SSE2 two contacts go through it at once (AVX: four), in the lanes of every
 * operation.
 * Each lane does the scalar code's own operations in its order (sqrt and
 * division are correctly rounded in both), and every choice is a bit mask,
 * so the bits are those of the scalar definition:
 *   - the normal part: _forces._friction_term (the linear law's spring and
 *     dashpot, pyc_linear_spring2 / pyc_linear_dashpot2 of laws/linear.h);
 *   - the tangential part: pyc_tangential_linear_history_k (laws/tangential.h);
 *   - the torque and the sum: _friction.pair_friction, _friction_term.
 * pyc_friction_terms_scalar is the same loop built from those definitions
 * themselves (builds without SSE2, other laws); pyc_friction_paths_differ
 * checks that the two agree bitwise (the tests call it through
 * _forces.friction_paths_agree).
 *
 * An entry whose separation is exactly zero (s2 == 0) takes its normal from
 * the user ids, which the loop does not see: its outputs here are garbage
 * and the caller redoes it (the count of such entries is returned).
 *
 * Arguments: IN  c, ci[c] / cj[c] (the entries' row and neighbour discs),
 *                ck[c] (the entries, for their history at hxi[2 ck]),
 *                sx, sy, s2, sr [c] (x_i - x_j, its square, the reach
 *                r_i + r_j + H), v (2n), w (n), r (n), hxi (2 entries),
 *                the constants k;
 *            OUT tx, ty, tq [c] (force and torque on the row disc, +0.0
 *                for an entry not in contact), xa, xb [c] (the new history
 *                of the entry: 0 for one not in contact; written only when
 *                k->update).
 * Returns the number of entries with s2 == 0. */
#ifndef PYC_FRICTION_TERMS_H
#define PYC_FRICTION_TERMS_H
#include <stdint.h>
#include <string.h>
#include <math.h>
#include "_geometry.h"
#include "laws/laws.h"
#include "laws/tangential.h"

typedef struct {
    int law;
    double K, C;            /* the normal law; C == 0: undamped */
    double mu, KT, neg_inv_KT, CT;
    double h;               /* the history advance */
    int update;             /* 1: the history advances (and xa, xb are written) */
    int uniform;            /* 1: every radius is r0 (the gather reads no radius) */
    double r0;
    double half_H;          /* H / 2: the torque arm a_i = (r_i + H/2) - delta/2 */
    int lammps_arms;        /* 1: v_c with the full radii, LAMMPS's pair granular */
} pyc_friction_consts;

/* one entry: _friction_term's value for an entry with s2 != 0 */
static inline void pyc_friction_term1(const pyc_friction_consts *k, int64_t i, int64_t j,
                                      double dx, double dy, double d2, double reach,
                                      const double *v, const double *w, const double *r,
                                      const double *slot, double *tx, double *ty, double *tq,
                                      double *xa, double *xb) {
    double d = 0.0, delta = 0.0, inv, nx, ny, fn, vn, ai, wsum, vcx, vcy;
    double xi[2], ft[2];
    if (pyc_may_touch(d2, reach)) {
        d = sqrt(d2);
        delta = pyc_positive_part(reach - d);
    }
    if (!(delta > 0.0)) {
        *tx = 0.0;
        *ty = 0.0;
        *tq = 0.0;
        *xa = 0.0;
        *xb = 0.0;
        return;
    }
    inv = 1.0 / d;
    nx = dx * inv;
    ny = dy * inv;
    fn = pyc_law_spring(k->law, k->K, delta);
    if (k->C != 0.0) {
        vn = (v[2 * i] - v[2 * j]) * nx + (v[2 * i + 1] - v[2 * j + 1]) * ny;
        fn = pyc_law_dashpot(k->law, fn, k->C, vn) * (double)(delta > 0.0);
    }
    *tx = fn * nx;
    *ty = fn * ny;
    ai = (r[i] + k->half_H) - 0.5 * delta;
    wsum = r[i] * w[i] + r[j] * w[j];
    if (!k->lammps_arms)   /* a_i w_i + a_j w_j: the arms are r + (H/2 - delta/2) */
        wsum = wsum + (k->half_H - 0.5 * delta) * (w[i] + w[j]);
    vcx = (v[2 * i] - v[2 * j]) + wsum * ny;
    vcy = (v[2 * i + 1] - v[2 * j + 1]) - wsum * nx;
    xi[0] = slot[0];
    xi[1] = slot[1];
    pyc_tangential_linear_history_k(nx, ny, vcx, vcy, k->mu * fabs(fn), k->KT, k->neg_inv_KT,
                                    k->CT, k->h, k->update, xi, ft);
    *tq = -ai * (nx * ft[1] - ny * ft[0]);
    if (ft[0] != 0.0 || ft[1] != 0.0) {
        *tx = *tx + ft[0];
        *ty = *ty + ft[1];
    }
    *xa = xi[0];
    *xb = xi[1];
}

static inline int64_t pyc_friction_terms_scalar(
        int64_t c, const int32_t *ci, const int32_t *cj, const int64_t *ck, const double *sx,
        const double *sy, const double *s2, const double *sr, const double *v, const double *w,
        const double *r, const double *hxi, const pyc_friction_consts *k, double *tx,
        double *ty, double *tq, double *xa, double *xb) {
    int64_t t, zero = 0;
    double a, b;
    for (t = 0; t < c; t++) {
        pyc_friction_term1(k, ci[t], cj[t], sx[t], sy[t], s2[t], sr[t], v, w, r,
                           &hxi[2 * ck[t]], &tx[t], &ty[t], &tq[t], &a, &b);
        if (k->update) {
            xa[t] = a;
            xb[t] = b;
        }
        zero += s2[t] == 0.0;
    }
    return zero;
}

/* ---- the SIMD loops: SSE2 (2 lanes) and, where the CPU has it, AVX (4) ----
 * Entries go in runs of PYC_FRICTION_RUN: a scalar gather of each entry's
 * velocities, spins, radius and history into contiguous arrays (the scalar
 * code's operations), then the lanes (_friction_lanes.h, one body for both
 * widths), an odd tail by pyc_friction_term1. */
#if PYC_SSE2 && PYC_LAW_LINEAR_LANES
#define PYC_FRICTION_TERMS_SSE2 1
#define PYC_FRICTION_RUN 256

typedef struct {
    double dvx[PYC_FRICTION_RUN], dvy[PYC_FRICTION_RUN], ws[PYC_FRICTION_RUN];
    double wp[PYC_FRICTION_RUN], ri[PYC_FRICTION_RUN], hx[PYC_FRICTION_RUN];
    double hy[PYC_FRICTION_RUN];
} pyc_friction_gathered;

/* (returns how many of the run have s2 == 0) */
static inline int64_t pyc_friction_gather(int64_t t0, int64_t n, const int32_t *ci,
                                          const int32_t *cj, const int64_t *ck, const double *s2,
                                          const double *v, const double *w, const double *r,
                                          const double *hxi, const pyc_friction_consts *k,
                                          pyc_friction_gathered *gd) {
    int64_t t, i, j, zero = 0;
    const double r0 = k->r0;
#define PYC_FRICTION_GATHER_LOOP(RI, RJ)                                                  \
    for (t = 0; t < n; t++) {                                                             \
        i = ci[t0 + t];                                                                   \
        j = cj[t0 + t];                                                                   \
        gd->dvx[t] = v[2 * i] - v[2 * j];                                                 \
        gd->dvy[t] = v[2 * i + 1] - v[2 * j + 1];                                         \
        gd->ws[t] = (RI) * w[i] + (RJ) * w[j];                                            \
        gd->wp[t] = w[i] + w[j];                                                          \
        gd->ri[t] = (RI) + k->half_H;                                                     \
        gd->hx[t] = hxi[2 * ck[t0 + t]];                                                  \
        gd->hy[t] = hxi[2 * ck[t0 + t] + 1];                                              \
        zero += s2[t0 + t] == 0.0;                                                        \
    }
    /* every r[i] == r0 when uniform: the same operands, the same bits */
    if (k->uniform) { PYC_FRICTION_GATHER_LOOP(r0, r0) } else { PYC_FRICTION_GATHER_LOOP(r[i], r[j]) }
#undef PYC_FRICTION_GATHER_LOOP
    return zero;
}

#define PYC_FL_FN pyc_friction_lanes2
#define PYC_FL_ATTR PYC_ALWAYS_INLINE
#define PYC_FL_W 2
#define V __m128d
#define LD(p) _mm_loadu_pd(p)
#define ST(p, a) _mm_storeu_pd(p, a)
#define SET1(a) _mm_set1_pd(a)
#define ZERO _mm_setzero_pd()
#define ONES _mm_castsi128_pd(_mm_set1_epi32(-1))
#define ADD _mm_add_pd
#define SUB _mm_sub_pd
#define MUL _mm_mul_pd
#define DIV _mm_div_pd
#define SQRT _mm_sqrt_pd
#define MAX _mm_max_pd
#define AND _mm_and_pd
#define OR _mm_or_pd
#define ANDN _mm_andnot_pd
#define XOR _mm_xor_pd
#define GT _mm_cmpgt_pd
#define LT _mm_cmplt_pd
#define LE _mm_cmple_pd
#define NEQ _mm_cmpneq_pd
#define EQ _mm_cmpeq_pd
#define ALL(m) (_mm_movemask_pd(m) == 3)
#include "_friction_lanes.h"

#if defined(__GNUC__) && defined(__x86_64__) && !defined(PYC_FRICTION_NO_AVX)
#include <immintrin.h>
#define PYC_FRICTION_TERMS_AVX 1
#define PYC_FL_FN pyc_friction_lanes4
#define PYC_FL_ATTR inline __attribute__((always_inline, target("avx")))
#define PYC_FL_W 4
#define V __m256d
#define LD(p) _mm256_loadu_pd(p)
#define ST(p, a) _mm256_storeu_pd(p, a)
#define SET1(a) _mm256_set1_pd(a)
#define ZERO _mm256_setzero_pd()
#define ONES _mm256_castsi256_pd(_mm256_set1_epi32(-1))
#define ADD _mm256_add_pd
#define SUB _mm256_sub_pd
#define MUL _mm256_mul_pd
#define DIV _mm256_div_pd
#define SQRT _mm256_sqrt_pd
#define MAX _mm256_max_pd
#define AND _mm256_and_pd
#define OR _mm256_or_pd
#define ANDN _mm256_andnot_pd
#define XOR _mm256_xor_pd
#define GT(a, b) _mm256_cmp_pd(a, b, _CMP_GT_OQ)
#define LT(a, b) _mm256_cmp_pd(a, b, _CMP_LT_OQ)
#define LE(a, b) _mm256_cmp_pd(a, b, _CMP_LE_OQ)
#define NEQ(a, b) _mm256_cmp_pd(a, b, _CMP_NEQ_UQ)
#define EQ(a, b) _mm256_cmp_pd(a, b, _CMP_EQ_OQ)
#define ALL(m) (_mm256_movemask_pd(m) == 15)
#include "_friction_lanes.h"
#else
#define PYC_FRICTION_TERMS_AVX 0
#endif

/* one run of n <= PYC_FRICTION_RUN entries from t0, W lanes at a time;
 * FN, DAMPED, UPDATE constants */
#define PYC_FRICTION_RUN_LOOP(FN, W, DAMPED, UPDATE)                                      \
    for (t = 0; t + W <= n; t += W)                                                      \
        FN(t, sx + t0, sy + t0, s2 + t0, sr + t0, gd.dvx, gd.dvy, gd.ws, gd.wp, gd.ri,    \
           gd.hx, gd.hy, k, DAMPED, UPDATE, tx + t0, ty + t0, tq + t0, xa + t0, xb + t0);

#define PYC_FRICTION_DRIVER(NAME, ATTR, FN, W)                                            \
static ATTR int64_t NAME(                                                                  \
        int64_t c, const int32_t *ci, const int32_t *cj, const int64_t *ck, const double *sx, \
        const double *sy, const double *s2, const double *sr, const double *v,            \
        const double *w, const double *r, const double *hxi, const pyc_friction_consts *k, \
        double *tx, double *ty, double *tq, double *xa, double *xb) {                     \
    pyc_friction_gathered gd;                                                             \
    int64_t t0, t, n, zero = 0;                                                           \
    for (t0 = 0; t0 < c; t0 += PYC_FRICTION_RUN) {                                        \
        n = c - t0 < PYC_FRICTION_RUN ? c - t0 : PYC_FRICTION_RUN;                        \
        zero += pyc_friction_gather(t0, n, ci, cj, ck, s2, v, w, r, hxi, k, &gd);            \
        if (k->C != 0.0) {                                                                \
            if (k->update) { PYC_FRICTION_RUN_LOOP(FN, W, 1, 1) }                         \
            else { PYC_FRICTION_RUN_LOOP(FN, W, 1, 0) }                                   \
        } else {                                                                          \
            if (k->update) { PYC_FRICTION_RUN_LOOP(FN, W, 0, 1) }                         \
            else { PYC_FRICTION_RUN_LOOP(FN, W, 0, 0) }                                   \
        }                                                                                 \
        for (t = t0 + (n / W) * W; t < t0 + n; t++) {   /* the tail */                    \
            double a, b;                                                                  \
            pyc_friction_term1(k, ci[t], cj[t], sx[t], sy[t], s2[t], sr[t], v, w, r,      \
                               &hxi[2 * ck[t]], &tx[t], &ty[t], &tq[t], &a, &b);          \
            if (k->update) {                                                              \
                xa[t] = a;                                                                \
                xb[t] = b;                                                                \
            }                                                                             \
        }                                                                                 \
    }                                                                                     \
    return zero;                                                                          \
}

PYC_FRICTION_DRIVER(pyc_friction_terms_sse2, inline, pyc_friction_lanes2, 2)
#if PYC_FRICTION_TERMS_AVX
PYC_FRICTION_DRIVER(pyc_friction_terms_avx, __attribute__((target("avx"))), pyc_friction_lanes4, 4)

/* whether this CPU and its OS run AVX (asked once) */
static inline int pyc_friction_has_avx(void) {
    static int has = -1;
    if (has < 0) {
        __builtin_cpu_init();
        has = __builtin_cpu_supports("avx") ? 1 : 0;
    }
    return has;
}
#endif
#undef PYC_FRICTION_DRIVER
#undef PYC_FRICTION_RUN_LOOP

#else
#define PYC_FRICTION_TERMS_SSE2 0
#define PYC_FRICTION_TERMS_AVX 0
#endif

/* The widest path this build and CPU have (4: AVX, 2: SSE2, 1: scalar). */
static inline int pyc_friction_width(void) {
#if PYC_FRICTION_TERMS_AVX
    if (pyc_friction_has_avx()) return 4;
#endif
    return PYC_FRICTION_TERMS_SSE2 ? 2 : 1;
}

/* The terms by one path: width 4, 2 or 1 (0: the widest); a width this
 * build or CPU lacks runs the scalar loop.  Other laws than the linear one
 * run the scalar loop. */
static inline int64_t pyc_friction_terms_width(
        int width, int64_t c, const int32_t *ci, const int32_t *cj, const int64_t *ck,
        const double *sx, const double *sy, const double *s2, const double *sr,
        const double *v, const double *w, const double *r, const double *hxi,
        const pyc_friction_consts *k, double *tx, double *ty, double *tq, double *xa,
        double *xb) {
    if (width == 0) width = pyc_friction_width();
    if (k->law == PYC_LAW_LINEAR) {
#if PYC_FRICTION_TERMS_AVX
        if (width == 4 && pyc_friction_has_avx())
            return pyc_friction_terms_avx(c, ci, cj, ck, sx, sy, s2, sr, v, w, r, hxi, k, tx,
                                          ty, tq, xa, xb);
#endif
#if PYC_FRICTION_TERMS_SSE2
        if (width == 2)
            return pyc_friction_terms_sse2(c, ci, cj, ck, sx, sy, s2, sr, v, w, r, hxi, k, tx,
                                           ty, tq, xa, xb);
#endif
    }
    return pyc_friction_terms_scalar(c, ci, cj, ck, sx, sy, s2, sr, v, w, r, hxi, k, tx, ty,
                                     tq, xa, xb);
}

static inline int64_t pyc_friction_terms(
        int64_t c, const int32_t *ci, const int32_t *cj, const int64_t *ck, const double *sx,
        const double *sy, const double *s2, const double *sr, const double *v, const double *w,
        const double *r, const double *hxi, const pyc_friction_consts *k, double *tx,
        double *ty, double *tq, double *xa, double *xb) {
    return pyc_friction_terms_width(0, c, ci, cj, ck, sx, sy, s2, sr, v, w, r, hxi, k, tx, ty,
                                    tq, xa, xb);
}

/* For the tests: 0 when pyc_friction_terms_width(width) and pyc_friction_terms_scalar
 * give the same bits in every output for every entry with s2 != 0 (and the
 * same count of s2 == 0), -1 when the counts differ, else 1 + the first
 * entry that differs.  The
 * caller gives two sets of the five outputs, c entries each. */
static inline int64_t pyc_friction_paths_differ(
        int width, int64_t c, const int32_t *ci, const int32_t *cj, const int64_t *ck, const double *sx,
        const double *sy, const double *s2, const double *sr, const double *v, const double *w,
        const double *r, const double *hxi, const pyc_friction_consts *k, double *o1,
        double *o2) {
    int64_t z1 = pyc_friction_terms_width(width, c, ci, cj, ck, sx, sy, s2, sr, v, w, r, hxi,
                                          k, o1, o1 + c, o1 + 2 * c, o1 + 3 * c, o1 + 4 * c);
    int64_t z2 = pyc_friction_terms_scalar(c, ci, cj, ck, sx, sy, s2, sr, v, w, r, hxi, k, o2,
                                           o2 + c, o2 + 2 * c, o2 + 3 * c, o2 + 4 * c);
    int64_t t, q, nout = k->update ? 5 : 3;
    if (z1 != z2) return -1;
    for (t = 0; t < c; t++) {
        if (s2[t] == 0.0) continue;
        for (q = 0; q < nout; q++)
            if (memcmp(&o1[q * c + t], &o2[q * c + t], 8)) return 1 + t;
    }
    return 0;
}
#endif
