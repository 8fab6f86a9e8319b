/* The linear spring-dashpot (Hooke): F_n = K delta - C v_n while delta > 0,
 * U = K delta^2 / 2, dF_n/d delta = K.  Python: laws.LinearSpringDashpot.
 *
 * delta [m] the overlap (> 0 in contact), v_n [m/s] the normal approach
 * speed (v_i - v_j) . n, K [N/m], C [N s/m].  The callers clamp delta at 0
 * and zero a damped force out of contact. */
#ifndef PYC_LAW_LINEAR_H
#define PYC_LAW_LINEAR_H

/* the spring part of the normal force */
static inline double pyc_linear_spring(double K, double delta) { return K * delta; }

/* the whole normal force, from the spring part fs */
static inline double pyc_linear_dashpot(double fs, double C, double vn) { return fs - C * vn; }

/* the energy stored in one contact */
static inline double pyc_linear_energy(double K, double delta) { return 0.5 * K * delta * delta; }

/* dF_n / d delta: the implicit Jacobian's and check's stiffness */
static inline double pyc_linear_stiffness(double K, double delta) { (void)delta; return K; }

/* the spring and the dashpot of several contacts at once, for the SIMD
 * loops (_friction_lanes.h), from the vector operations MUL and SUB of
 * their width: each lane the operation above, so the same bits */
#define PYC_LAW_LINEAR_LANES 1
#define PYC_LINEAR_SPRING_V(MUL, K, delta) MUL(K, delta)
#define PYC_LINEAR_DASHPOT_V(MUL, SUB, fs, C, vn) SUB(fs, MUL(C, vn))
#endif
