/* The body of _friction_terms.h's SIMD loops, written once for any vector
 * width: included once per width with these defined (SSE2: 2 lanes; AVX:
 * 4), and undefined at the end.
 *   PYC_FL_FN      the function's name
 *   PYC_FL_ATTR    its attributes (the target of an AVX build)
 *   PYC_FL_W       lanes
 *   V              the vector type
 *   LD(p) ST(p, a) SET1(a) ZERO ONES
 *   ADD SUB MUL DIV SQRT MAX AND OR ANDN(a, b) = ~a & b, XOR
 *   GT LT LE EQ NEQ comparisons with C's meaning for NaN (ordered, except
 *                  NEQ: true for NaN), giving all-ones lanes
 *   ALL(m)         1 when every lane of the mask m is all ones
 *   PICK(m, a, b)  (optional) a where the mask m is all ones, else b: by
 *                  default and / andnot / or; a blend where the width has one
 * Every lane does the scalar definition's operations in its order
 * (pyc_friction_term1: _forces._friction_term, laws/tangential.h,
 * _friction.pair_friction), and every choice is a mask, so the bits are
 * the scalar's.  The inputs are contiguous: the caller's gather has formed
 * dvx = v_x,i - v_x,j, dvy, ws = r_i w_i + r_j w_j, wp = w_i + w_j,
 * ri = r_i + H/2 and the history hx, hy of each entry with the scalar
 * code's operations.  damped and update are constants where the function
 * is inlined. */

#ifndef PICK
#define PICK(m, a, b) OR(AND(m, a), ANDN(m, b))
#endif

static PYC_FL_ATTR void PYC_FL_FN(
        int64_t t, const double *sx, const double *sy, const double *s2, const double *sr,
        const double *dvxp, const double *dvyp, const double *wsp, const double *wpp,
        const double *rip,
        const double *hxp, const double *hyp, const pyc_friction_consts *k, int damped,
        int update, double *tx, double *ty, double *tq, double *xa, double *xb) {
    const V zero = ZERO, sign = SET1(-0.0);
    V dvx = LD(&dvxp[t]), dvy = LD(&dvyp[t]), wsum = LD(&wsp[t]), ri = LD(&rip[t]);
    V x = LD(&hxp[t]), y = LD(&hyp[t]);
    V dx = LD(&sx[t]), dy = LD(&sy[t]), d2 = LD(&s2[t]), reach = LD(&sr[t]);
    V lim = MUL(MUL(reach, reach), SET1(PYC_TOUCH_MARGIN));
    V d = SQRT(d2);
    V delta = MAX(SUB(reach, d), zero);            /* pyc_positive_part */
    V touch = AND(LE(d2, lim), GT(delta, zero));
    V inv = DIV(SET1(1.0), d);
    V nx = MUL(dx, inv), ny = MUL(dy, inv);
    V fn = PYC_LINEAR_SPRING_V(MUL, SET1(k->K), delta);
    V fx0, fy0, ai, vcx, vcy, vn, vtx, vty, fscrit, fx, fy, x0, y0;
    V frame = zero, tqv, any, spring;
    if (damped) {
        vn = ADD(MUL(dvx, nx), MUL(dvy, ny));
        fn = PYC_LINEAR_DASHPOT_V(MUL, SUB, fn, SET1(k->C), vn);  /* (* 1.0: in contact) */
    }
    fx0 = MUL(fn, nx);
    fy0 = MUL(fn, ny);
    ai = SUB(ri, MUL(SET1(0.5), delta));
    if (!k->lammps_arms)    /* a_i w_i + a_j w_j = ws + (H/2 - delta/2)(w_i + w_j) */
        wsum = ADD(wsum, MUL(SUB(SET1(k->half_H), MUL(SET1(0.5), delta)), LD(&wpp[t])));
    vcx = ADD(dvx, MUL(wsum, ny));
    vcy = SUB(dvy, MUL(wsum, nx));
    fscrit = MUL(SET1(k->mu), ANDN(sign, fn));      /* MU |F_n| */
    spring = AND(k->KT > 0.0 ? ONES : zero, GT(fscrit, zero));
    /* pyc_tangential_linear_history_k */
    x0 = x;
    y0 = y;
    if (update) {
        /* the frame form, in every lane */
        V nny = XOR(ny, sign);
        V rsht = ADD(MUL(x, nx), MUL(y, ny));
        V prjmag = ADD(MUL(x, nny), MUL(y, nx));
        V proj = GT(MUL(ANDN(sign, rsht), SET1(k->KT)),
                    MUL(SET1(PYC_TANGENTIAL_EPSILON), fscrit));
        V shrmag = SQRT(ADD(MUL(x, x), MUL(y, y)));
        V s = PICK(GT(prjmag, zero), shrmag, PICK(LT(prjmag, zero), XOR(shrmag, sign), zero));
        V vts = ADD(MUL(vcx, nny), MUL(vcy, nx));
        V u = ADD(s, MUL(SET1(k->h), vts));
        V ctt = MUL(SET1(k->CT), vts);
        V f = SUB(MUL(SET1(-k->KT), u), ctt);
        V fslide = GT(ANDN(sign, f), fscrit);
        V fheld = NEQ(u, zero);
        V g = OR(AND(sign, f), ANDN(sign, fscrit));  /* copysign(fscrit, f), -0.0 and NaN too */
        V z = AND(spring, MUL(ADD(g, ctt), SET1(k->neg_inv_KT)));
        f = PICK(fslide, AND(fheld, g), f);
        u = PICK(AND(fslide, fheld), z, u);
        x = MUL(u, nny);
        y = MUL(u, nx);
        fx = MUL(f, nny);
        fy = MUL(f, nx);
        frame = OR(proj, AND(EQ(x0, zero), EQ(y0, zero)));
    }
    if (!update || !ALL(frame)) {
        /* the vector form: every lane without update, else the lanes with a
         * history below the threshold that is not 0 (not turned) */
        V ctx, cty, gfx, gfy, mag, slide, held, sc, gx, gy, zx, zy, vx, vy;
        vn = ADD(MUL(vcx, nx), MUL(vcy, ny));
        vtx = SUB(vcx, MUL(vn, nx));
        vty = SUB(vcy, MUL(vn, ny));
        vx = x0;
        vy = y0;
        if (update) {
            vx = ADD(vx, MUL(SET1(k->h), vtx));
            vy = ADD(vy, MUL(SET1(k->h), vty));
        }
        ctx = MUL(SET1(k->CT), vtx);
        cty = MUL(SET1(k->CT), vty);
        gfx = SUB(MUL(SET1(-k->KT), vx), ctx);
        gfy = SUB(MUL(SET1(-k->KT), vy), cty);
        mag = SQRT(ADD(MUL(gfx, gfx), MUL(gfy, gfy)));
        slide = GT(mag, fscrit);
        held = OR(NEQ(vx, zero), NEQ(vy, zero));
        sc = MUL(fscrit, DIV(SET1(1.0), mag));
        gx = MUL(sc, gfx);
        gy = MUL(sc, gfy);
        zx = AND(spring, MUL(ADD(gx, ctx), SET1(k->neg_inv_KT)));
        zy = AND(spring, MUL(ADD(gy, cty), SET1(k->neg_inv_KT)));
        gfx = PICK(slide, AND(held, gx), gfx);
        gfy = PICK(slide, AND(held, gy), gfy);
        vx = PICK(AND(slide, held), zx, vx);
        vy = PICK(AND(slide, held), zy, vy);
        if (update) {
            fx = PICK(frame, fx, gfx);
            fy = PICK(frame, fy, gfy);
            x = PICK(frame, x, vx);
            y = PICK(frame, y, vy);
        } else {
            fx = gfx;
            fy = gfy;
            x = vx;
            y = vy;
        }
    }
    /* the torque and the sum (pair_friction, _friction_term) */
    tqv = MUL(XOR(ai, sign), SUB(MUL(nx, fy), MUL(ny, fx)));
    any = OR(NEQ(fx, zero), NEQ(fy, zero));
    fx0 = PICK(any, ADD(fx0, fx), fx0);
    fy0 = PICK(any, ADD(fy0, fy), fy0);
    ST(&tx[t], AND(touch, fx0));
    ST(&ty[t], AND(touch, fy0));
    ST(&tq[t], AND(touch, tqv));
    if (update) {
        ST(&xa[t], AND(touch, x));
        ST(&xb[t], AND(touch, y));
    }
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
#undef EQ
#undef ALL
