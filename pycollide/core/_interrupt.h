/* Ctrl-C inside the kernels.  They run with the GIL released, so Python's
 * SIGINT handler only notes the signal; nothing runs it until the kernel
 * returns.  pyc_interrupt_poll, called by the long loops (list build rows,
 * find_pairs rows, grid levels, Engine steps), runs the pending handlers
 * itself: at most every PYC_POLL_S seconds, on the thread that armed it (the
 * Python caller: OpenMP's master of every team it starts), it takes the
 * GIL and calls PyErr_CheckSignals.  When a handler raises (KeyboardInterrupt,
 * the CLI's Terminated), its exception stays set on the caller's thread state
 * and the flag tells every thread to stop; the kernel returns PYC_INTERRUPTED
 * and the caller re-raises that exception (_hash.raise_pending).  The other
 * threads only read the flag.  This header is included by _hash.pyx alone, so
 * there is one state per process; _integrate reaches it through _hash's
 * cdef functions. */
#ifndef PYC_INTERRUPT_H
#define PYC_INTERRUPT_H
#include <Python.h>
#include <pthread.h>
#include <time.h>

#define PYC_POLL_S 0.05

static volatile int pyc_stop_flag = 0;
static volatile int pyc_armed = 0;
static pthread_t pyc_owner;
static double pyc_next_poll = 0.0;
/* tests: >= 0, the owner's polls left before one stops the kernel as if a
 * handler had raised (no exception set: the caller raises KeyboardInterrupt) */
static long pyc_poll_countdown = -1;
/* called with the GIL when no handler raised: 1 asks the kernel to stop (no
 * exception set: the caller raises KeyboardInterrupt).  For handlers that
 * only record a signal (the CLI's), so that the kernel still stops. */
static int (*pyc_stop_hook)(void) = NULL;
static int pyc_arm_depth = 0;   /* arms minus disarms (with the GIL) */
static int pyc_use_hook = 0;    /* this call asks pyc_stop_hook (Engine.step) */

static inline double pyc_poll_clock(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* With the GIL, before a kernel call: this thread polls from now on.  A
 * kernel call from another Python thread meanwhile does not take the poll
 * over (it stops when the first one is stopped). */
static inline void pyc_interrupt_arm(int use_hook) {
    if (pyc_arm_depth++ > 0)
        return;
    pyc_use_hook = use_hook;
    pyc_owner = pthread_self();
    pyc_stop_flag = 0;
    pyc_next_poll = pyc_poll_clock() + PYC_POLL_S;
    pyc_armed = 1;
}

/* With the GIL, after the kernel call. */
static inline void pyc_interrupt_disarm(void) {
    if (--pyc_arm_depth > 0)
        return;
    pyc_arm_depth = 0;
    pyc_armed = 0;
    pyc_stop_flag = 0;
}

/* 1 when the kernel must stop (a handler raised); any thread may call it. */
static inline int pyc_interrupt_poll(void) {
    PyGILState_STATE st;
    double now;
    if (pyc_stop_flag)
        return 1;
    if (!pyc_armed || !pthread_equal(pthread_self(), pyc_owner))
        return 0;
    if (pyc_poll_countdown >= 0 && pyc_poll_countdown-- == 0) {
        pyc_stop_flag = 1;
        return 1;
    }
    now = pyc_poll_clock();
    if (now < pyc_next_poll)
        return 0;
    pyc_next_poll = now + PYC_POLL_S;
    st = PyGILState_Ensure();
    if (PyErr_CheckSignals() < 0)
        pyc_stop_flag = 1;      /* the handler's exception stays set */
    else if (pyc_use_hook && pyc_stop_hook != NULL && pyc_stop_hook())
        pyc_stop_flag = 1;
    PyGILState_Release(st);
    return pyc_stop_flag;
}

/* Whether a poll has stopped the kernel (no poll of its own). */
static inline int pyc_interrupt_stopped(void) {
    return pyc_stop_flag;
}
#endif
