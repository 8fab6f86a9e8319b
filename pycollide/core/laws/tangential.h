/* The tangential contact law: a linear spring with history, capped by
 * Coulomb (Cundall-Strack; LAMMPS pair_style granular, tangential
 * linear_history).  Python: laws.LinearHistoryTangential, the same formulas.
 *
 * In 2-D the tangent of a contact is one direction, t = (-n_y, n_x) with n
 * the unit normal from the other body to this disc, and the law is written
 * along it: xi [m] is the signed length of the tangential displacement
 * along t, vt = v_c . t [m/s] the tangential speed of the contact point,
 * and the result f [N] the tangential force along t (the force vector is
 * f t, the torque about the disc's centre -a f with a its arm).
 *
 * LAMMPS keeps xi as a vector and, each step, projects it onto the new
 * tangent and rescales it to its old length.  After each update xi lies
 * along the tangent of that step, so the projection onto the next one,
 * rescaled, is the same length with the same sign along the new t: the
 * scalar carries over unchanged, with no square root and no division.  Two
 * details differ from LAMMPS's vector code, both far below what a
 * trajectory resolves:
 *   - LAMMPS skips the projection while |xi . n| KT <= 1e-10 MU |F_n|; the
 *     normal part it keeps then is at most that, so its force differs from
 *     this one by at most 1e-10 of the Coulomb limit along n;
 *   - a normal that turns by more than 90 degrees in one step (discs that
 *     pass through each other) would flip LAMMPS's xi; here it keeps its
 *     sign.
 *
 * update != 0 advances the history by one step (the one force evaluation
 * per step that does): xi += h vt.  update == 0 evaluates the force from
 * the history as it is (LAMMPS's history_update off).  xi is written back
 * either way (the Coulomb cap rescales it): a caller that only evaluates
 * passes a copy.
 *
 * Seen from the other disc, n and t are negated and v_c too, so vt, xi
 * and f are the same numbers: both rows of a pair keep bitwise equal
 * copies of xi and their forces f t are exact opposites. */
#ifndef PYC_LAW_TANGENTIAL_H
#define PYC_LAW_TANGENTIAL_H
#include <math.h>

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

/* The tangential force f along t from the history *xi (in/out), the
 * tangential speed vt, the Coulomb limit fscrit = MU |F_n| [N], KT [N/m],
 * neg_inv_KT = -1.0 / KT (a pass over many contacts of one KT divides
 * once), CT [N s/m] and the step h [s]. */
static inline double pyc_tangential_linear_history_k(double vt, double fscrit, double KT,
                                                     double neg_inv_KT, double CT, double h,
                                                     int update, double *xi) {
    double x = *xi, ct, f, g, z;
    if (update)
        x = x + h * vt;
    ct = CT * vt;
    f = -KT * x - ct;
    /* The Coulomb cap, without a branch: whether a contact slides is a coin
     * toss to the branch predictor.  Both outcomes are computed and the
     * result picked bit by bit (a pick never rounds).  A quotient that is
     * not picked may be inf or NaN (KT == 0): it is discarded.
     *   |f| > fscrit, xi != 0 (sliding): the force on the cone,
     *     f = fscrit with f's sign, and the spring stretched to match,
     *     xi = (f + CT vt) (-1 / KT) (a spring that can carry no force,
     *     KT = 0 or MU |F_n| = 0, holds none: xi = 0 where LAMMPS leaves
     *     -CT v_t / KT, so that MU = 0 stores no tangential energy);
     *   |f| > fscrit, xi == 0 (LAMMPS: no history yet, a fresh contact
     *     seen without update): f = 0;
     *   else (sticking): f and xi as they are. */
    {
        int slide = fabs(f) > fscrit;
        int held = x != 0.0;
        int spring = KT > 0.0 && fscrit > 0.0;
        g = copysign(fscrit, f);
        z = pyc_tangential_pick((g + ct) * neg_inv_KT, 0.0, spring);
        f = pyc_tangential_pick(pyc_tangential_pick(g, 0.0, held), f, slide);
        x = pyc_tangential_pick(z, x, slide && held);
    }
    *xi = x;
    return f;
}

static inline double pyc_tangential_linear_history(double vt, double fscrit, double KT,
                                                   double CT, double h, int update,
                                                   double *xi) {
    return pyc_tangential_linear_history_k(vt, fscrit, KT, -1.0 / KT, CT, h, update, xi);
}

/* the energy KT xi^2 / 2 of one tangential spring */
static inline double pyc_tangential_energy(double KT, double xi) {
    return 0.5 * KT * (xi * xi);
}
#endif
