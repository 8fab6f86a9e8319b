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

static inline void pyc_tangential_linear_history(double nx, double ny, double vcx, double vcy,
                                                 double fscrit, double KT, double CT, double h,
                                                 int update, double *xi, double *ft) {
    double vn = vcx * nx + vcy * ny;
    double vtx = vcx - vn * nx, vty = vcy - vn * ny;
    double x = xi[0], y = xi[1];
    double fx, fy, mag, rsht, shrmag, prjmag, sc;
    if (update) {
        rsht = x * nx + y * ny;
        if (fabs(rsht) * KT > PYC_TANGENTIAL_EPSILON * fscrit) {
            /* LAMMPS: xi - (xi . n) n, rescaled to |xi|.  In 2-D that is
             * |xi| times the sign of xi . t along t = (-n_y, n_x) (0 when xi
             * is along n): the same vector, one square root and no division */
            shrmag = sqrt(x * x + y * y);
            prjmag = x * (-ny) + y * nx;
            sc = prjmag > 0.0 ? shrmag : (prjmag < 0.0 ? -shrmag : 0.0);
            x = sc * (-ny);
            y = sc * nx;
        }
        x = x + h * vtx;
        y = y + h * vty;
    }
    fx = -KT * x - CT * vtx;
    fy = -KT * y - CT * vty;
    mag = sqrt(fx * fx + fy * fy);
    if (mag > fscrit) {
        if (x != 0.0 || y != 0.0) {
            /* sliding: the force on the cone, the spring stretched to match
             * (a spring that can carry no force, KT = 0 or MU |F_n| = 0, holds
             * none: xi = 0 where LAMMPS leaves -CT v_t / KT, so that MU = 0
             * stores no tangential energy) */
            sc = fscrit * (1.0 / mag);
            fx = sc * fx;
            fy = sc * fy;
            if (KT > 0.0 && fscrit > 0.0) {
                x = (fx + CT * vtx) * (-1.0 / KT);
                y = (fy + CT * vty) * (-1.0 / KT);
            } else {
                x = 0.0;
                y = 0.0;
            }
        } else {
            /* LAMMPS: no history yet (a fresh contact seen without update) */
            fx = 0.0;
            fy = 0.0;
        }
    }
    xi[0] = x;
    xi[1] = y;
    ft[0] = fx;
    ft[1] = fy;
}

/* the energy KT |xi|^2 / 2 of one tangential spring */
static inline double pyc_tangential_energy(double KT, const double *xi) {
    return 0.5 * KT * (xi[0] * xi[0] + xi[1] * xi[1]);
}
#endif
