/* The contact laws of the kernels, by code (Python: pycollide.core.laws.LAWS,
 * each law's `code`).  The kernels call these four and nothing else of a law;
 * a law is one header beside this one and one case in each switch.  The code
 * is the same for a whole pass, so the switch is decided outside the loops. */
#ifndef PYC_LAWS_H
#define PYC_LAWS_H
#include "linear.h"

enum { PYC_LAW_LINEAR = 0 };

static inline double pyc_law_spring(int law, double K, double delta) {
    switch (law) {
    default: return pyc_linear_spring(K, delta);
    }
}

static inline double pyc_law_dashpot(int law, double fs, double C, double vn) {
    switch (law) {
    default: return pyc_linear_dashpot(fs, C, vn);
    }
}

static inline double pyc_law_energy(int law, double K, double delta) {
    switch (law) {
    default: return pyc_linear_energy(K, delta);
    }
}

static inline double pyc_law_stiffness(int law, double K, double delta) {
    switch (law) {
    default: return pyc_linear_stiffness(K, delta);
    }
}
#endif
