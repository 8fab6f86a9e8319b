/* The body of _friction_terms.h's SIMD loops, written once for any vector
 * width: included once per width with these defined (SSE2: 2 lanes; AVX:
 * 4), and undefined at the end.
 *   PYC_FL_FN      the function's name
 *   PYC_FL_ATTR    its attributes (the target of an AVX build)
 *   PYC_FL_W       lanes
 *   V              the vector type
 *   LD(p) ST(p, a) SET1(a) ZERO ONES
 *   ADD SUB MUL DIV SQRT MAX AND OR ANDN(a, b) = ~a & b, XOR
 *   GT LT LE NEQ   comparisons with C's meaning for NaN (ordered, except
 *                  NEQ: true for NaN), giving all-ones lanes
 *   PICK(m, a, b)  (optional) a where the mask m is all ones, else b: by
 *                  default and / andnot / or; a blend where the width has one
 * Every lane does the scalar definition's operations in its order
 * (pyc_friction_term1: _forces._friction_term, laws/tangential.h,
 * _friction.pair_friction), and every choice is a mask, so the bits are
 * the scalar's.  The inputs are contiguous: the caller's gather has formed
 * dvx = v_x,i - v_x,j, dvy, ws = r_i w_i + r_j w_j, ri and the history hx
 * (xi along t) of each entry with the scalar code's operations.  damped
 * and update are constants where the function is inlined. */

#ifndef PICK
#define PICK(m, a, b) OR(AND(m, a), ANDN(m, b))
#endif

static PYC_FL_ATTR void PYC_FL_FN(
        int64_t t, const double *sx, const double *sy, const double *s2, const double *sr,
        const double *dvxp, const double *dvyp, const double *wsp, const double *rip,
        const double *hxp, const pyc_friction_consts *k, int damped, int update, double *tx,
        double *ty, double *tq, double *xa) {
    const V zero = ZERO, sign = SET1(-0.0);
    V dvx = LD(&dvxp[t]), dvy = LD(&dvyp[t]), wsum = LD(&wsp[t]), ri = LD(&rip[t]);
    V x = LD(&hxp[t]);
    V dx = LD(&sx[t]), dy = LD(&sy[t]), d2 = LD(&s2[t]), reach = LD(&sr[t]);
    V lim = MUL(MUL(reach, reach), SET1(PYC_TOUCH_MARGIN));
    V d = SQRT(d2);
    V delta = MAX(SUB(reach, d), zero);            /* pyc_positive_part */
    V touch = AND(LE(d2, lim), GT(delta, zero));
    V inv = DIV(SET1(1.0), d);
    V nx = MUL(dx, inv), ny = MUL(dy, inv);
    V fn = PYC_LINEAR_SPRING_V(MUL, SET1(k->K), delta);
    V fx0, fy0, ai, vt, fscrit, ct, f, slide, held, spring, g, z, any;
    if (damped) {
        V vn = ADD(MUL(dvx, nx), MUL(dvy, ny));
        fn = PYC_LINEAR_DASHPOT_V(MUL, SUB, fn, SET1(k->C), vn);  /* (* 1.0: in contact) */
    }
    fx0 = MUL(fn, nx);
    fy0 = MUL(fn, ny);
    ai = SUB(ri, MUL(SET1(0.5), delta));
    /* pair_tangential_speed: (v_i - v_j) . t - (r_i w_i + r_j w_j) */
    vt = SUB(SUB(MUL(dvy, nx), MUL(dvx, ny)), wsum);
    fscrit = MUL(SET1(k->mu), ANDN(sign, fn));      /* MU |F_n| */
    /* pyc_tangential_linear_history_k */
    if (update)
        x = ADD(x, MUL(SET1(k->h), vt));
    ct = MUL(SET1(k->CT), vt);
    f = SUB(MUL(SET1(-k->KT), x), ct);
    slide = GT(ANDN(sign, f), fscrit);
    held = NEQ(x, zero);
    spring = AND(k->KT > 0.0 ? ONES : zero, GT(fscrit, zero));
    g = OR(AND(sign, f), ANDN(sign, fscrit));       /* copysign(fscrit, f) */
    z = AND(spring, MUL(ADD(g, ct), SET1(k->neg_inv_KT)));
    f = PICK(slide, AND(held, g), f);
    x = PICK(AND(slide, held), z, x);
    /* the force f t, t = (-n_y, n_x), the torque -a_i f and the sum
     * (pair_friction, _friction_term) */
    any = NEQ(f, zero);
    fx0 = PICK(any, ADD(fx0, MUL(f, XOR(ny, sign))), fx0);
    fy0 = PICK(any, ADD(fy0, MUL(f, nx)), fy0);
    ST(&tx[t], AND(touch, fx0));
    ST(&ty[t], AND(touch, fy0));
    ST(&tq[t], AND(touch, MUL(XOR(ai, sign), f)));
    if (update)
        ST(&xa[t], AND(touch, x));
}

#undef PICK
#undef PYC_FL_FN
#undef PYC_FL_ATTR
#undef PYC_FL_W
#undef V
#undef LD
#undef ST
#undef SET1
#undef ZERO
#undef ONES
#undef ADD
#undef SUB
#undef MUL
#undef DIV
#undef SQRT
#undef MAX
#undef AND
#undef OR
#undef ANDN
#undef XOR
#undef GT
#undef LT
#undef LE
#undef NEQ
