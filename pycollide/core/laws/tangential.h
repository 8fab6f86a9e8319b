/* The tangential contact law: a linear spring with history, capped by
 * Coulomb (Cundall-Strack; LAMMPS pair_style granular, tangential
 * linear_history).  Python: laws.LinearHistoryTangential, the same formulas.
 *
 * n [1] the unit normal (from the other body to this disc), (vcx, vcy)
 * [m/s] the relative velocity at the contact point, fscrit = MU |F_n| [N]
 * the Coulomb limit, KT [N/m], CT [N s/m], h [s] the step, xi [m] (2) the
 * contact's tangential displacement (in/out), ft [N] (2) the tangential
 * force on this disc (out).
 *
 * update != 0 advances the history by one step (the one force evaluation
 * per step that does): xi is projected onto the tangent and rescaled to
 * its old length (only when its normal part is above LAMMPS's threshold
 * |xi . n| KT > 1e-10 fscrit), then xi += h v_t.  update == 0 evaluates the
 * force from the history as it is (LAMMPS's history_update off).  xi
 * is written back either way (the Coulomb cap rescales it): a caller that
 * only evaluates passes a copy.
 *
 * Every operation is odd in (n, vc, xi): seen from the other disc (n, vc
 * and xi negated) the results are the exact negatives, so both rows of a
 * pair keep bitwise opposite copies of xi and forces cancel exactly. */
#ifndef PYC_LAW_TANGENTIAL_H
#define PYC_LAW_TANGENTIAL_H
#include <math.h>

#define PYC_TANGENTIAL_EPSILON 1e-10

/* a when pick, else b: a choice of bits, no branch and no rounding (a union
 * mask, which gcc keeps branch-free where it would turn `pick ? a : b` on
 * doubles into a jump) */
static inline double pyc_tangential_pick(double a, double b, int pick) {
    union { double d; unsigned long long u; } ua, ub;
    unsigned long long m = -(unsigned long long)(pick != 0);
    ua.d = a;
    ub.d = b;
    ua.u = (ua.u & m) | (ub.u & ~m);
    return ua.d;
}

/* The Coulomb cap of a history held as a vector (the general form, LAMMPS's
 * own): F = -KT xi - CT v_t, capped on |F| > fscrit.  Without a branch:
 * whether a contact slides is a coin toss to the branch predictor, and a
 * miss here discards the square roots of the contacts after it.  Both
 * outcomes are computed and the result picked bit by bit (a pick never
 * rounds).  A quotient that is not picked may be inf or NaN (mag == 0,
 * KT == 0): it is discarded.
 *   mag > fscrit, xi != 0 (sliding): the force on the cone,
 *     sc = fscrit (1 / mag), F = sc F, and the spring stretched to match,
 *     xi = (F + CT v_t) (-1 / KT) (a spring that can carry no force, KT = 0
 *     or MU |F_n| = 0, holds none: xi = 0 where LAMMPS leaves -CT v_t / KT,
 *     so that MU = 0 stores no tangential energy);
 *   mag > fscrit, xi == 0 (LAMMPS: no history yet, a fresh contact seen
 *     without update): F = 0;
 *   else (sticking): F and xi as they are. */
static inline void pyc_tangential_cap_vector(double x, double y, double vtx, double vty,
                                             double fscrit, double KT, double neg_inv_KT,
                                             double CT, double *xi, double *ft) {
    double fx = -KT * x - CT * vtx;
    double fy = -KT * y - CT * vty;
    double mag = sqrt(fx * fx + fy * fy);
    int slide = mag > fscrit;
    int held = x != 0.0 || y != 0.0;
    int spring = KT > 0.0 && fscrit > 0.0;
    double sc = fscrit * (1.0 / mag);
    double gx = sc * fx, gy = sc * fy;
    double zx = pyc_tangential_pick((gx + CT * vtx) * neg_inv_KT, 0.0, spring);
    double zy = pyc_tangential_pick((gy + CT * vty) * neg_inv_KT, 0.0, spring);
    fx = pyc_tangential_pick(pyc_tangential_pick(gx, 0.0, held), fx, slide);
    fy = pyc_tangential_pick(pyc_tangential_pick(gy, 0.0, held), fy, slide);
    xi[0] = pyc_tangential_pick(zx, x, slide && held);
    xi[1] = pyc_tangential_pick(zy, y, slide && held);
    ft[0] = fx;
    ft[1] = fy;
}

/* pyc_tangential_linear_history with neg_inv_KT = -1.0 / KT given: a pass
 * over many contacts of one KT divides once, not per contact (the same
 * quotient, so the same bits).
 *
 * An update first turns xi with the contact, as LAMMPS does: where
 * |xi . n| KT > 1e-10 fscrit, xi - (xi . n) n rescaled to |xi|, which in
 * 2-D is s t with t = (-n_y, n_x) and s = |xi| sign(xi . t) (0 when xi is
 * along n); a normal that turns by more than 90 degrees in a step flips s,
 * as it flips LAMMPS's vector.  Below the threshold LAMMPS leaves xi as it
 * is, which for a fresh contact's xi = 0 is s = 0 as well.  Then xi = s t is one number along
 * one direction, and the step is done along t (the frame form): u = s +
 * h v_t with v_t = v_c . t, f = -KT u - CT v_t, and the Coulomb cap is
 * |f| > fscrit, f = fscrit sign(f), u = (f + CT v_t) (-1 / KT): no square
 * root and no division, where the vector form takes a square root for |F|
 * and a quotient for the cap.  xi = u t and F = f t are the vectors
 * LAMMPS's form gives, to rounding (its v_t = v_c - (v_c . n) n has a
 * normal part of rounding size that v_c . t leaves out).  A history
 * below the threshold that is not 0, and every evaluation without update,
 * keep the vector form (pyc_tangential_cap_vector), LAMMPS's own
 * operations: such a history is not turned, and s t would scale it by |t|
 * (1 - 2^-53 for some normals) at every step, where LAMMPS keeps it as it
 * is (a turned one picks up |t| too, but |t| varies from step to step, as
 * does the rounding of LAMMPS's own rescale).  One difference is not
 * rounding: where u = s + h v_t cancels to exactly 0 while |CT v_t| > fscrit,
 * the frame form has no history to cap (F = 0, xi = 0, as LAMMPS's xi == 0
 * branch), where LAMMPS's vector keeps the normal residue of its v_t and
 * caps at fscrit; it takes an exact cancellation of two doubles. */
static inline void pyc_tangential_linear_history_k(double nx, double ny, double vcx, double vcy,
                                                   double fscrit, double KT, double neg_inv_KT,
                                                   double CT, double h, int update, double *xi,
                                                   double *ft) {
    double x = xi[0], y = xi[1];
    double vn, vtx, vty;
    if (update) {
        double nny = -ny;
        double rsht = x * nx + y * ny;
        double prjmag = x * nny + y * nx;
        int proj = fabs(rsht) * KT > PYC_TANGENTIAL_EPSILON * fscrit;
        if (proj || (x == 0.0 && y == 0.0)) {
            double s, u, f, g, z, vts, ctt;
            int slide, held, spring;
            double shrmag = sqrt(x * x + y * y);
            s = prjmag > 0.0 ? shrmag : (prjmag < 0.0 ? -shrmag : 0.0);
            vts = vcx * nny + vcy * nx;
            u = s + h * vts;
            ctt = CT * vts;
            f = -KT * u - ctt;
            slide = fabs(f) > fscrit;
            held = u != 0.0;
            spring = KT > 0.0 && fscrit > 0.0;
            g = copysign(fscrit, f);
            z = pyc_tangential_pick((g + ctt) * neg_inv_KT, 0.0, spring);
            f = pyc_tangential_pick(pyc_tangential_pick(g, 0.0, held), f, slide);
            u = pyc_tangential_pick(z, u, slide && held);
            xi[0] = u * nny;
            xi[1] = u * nx;
            ft[0] = f * nny;
            ft[1] = f * nx;
            return;
        }
    }
    vn = vcx * nx + vcy * ny;
    vtx = vcx - vn * nx;
    vty = vcy - vn * ny;
    if (update) {
        x = x + h * vtx;
        y = y + h * vty;
    }
    pyc_tangential_cap_vector(x, y, vtx, vty, fscrit, KT, neg_inv_KT, CT, xi, ft);
}

static inline void pyc_tangential_linear_history(double nx, double ny, double vcx, double vcy,
                                                 double fscrit, double KT, double CT, double h,
                                                 int update, double *xi, double *ft) {
    pyc_tangential_linear_history_k(nx, ny, vcx, vcy, fscrit, KT, -1.0 / KT, CT, h, update,
                                    xi, ft);
}

/* the energy KT |xi|^2 / 2 of one tangential spring */
static inline double pyc_tangential_energy(double KT, const double *xi) {
    return 0.5 * KT * (xi[0] * xi[0] + xi[1] * xi[1]);
}
#endif
