# cython: language_level=3
"""The stepping engine: owns the particle buffers, the hash and the neighbour
list, and advances many steps per call with the GIL released.

Loop order of one step (a = F(x, v) / m, forces from pycollide._forces):

* explicit-euler:   F(x, v);  x' = x + h v;  v' = v + h a
* symplectic-euler: F(x, v);  v' = v + h a;  x' = x + h v'
* velocity-verlet:  F(x, v) (reused from the previous step when no force
  depends on v);  v* = v + h/2 a;  x' = x + h v*;  F(x', v*);  v' = v* + h/2 a
* implicit-euler:   x' minimises the incremental potential, by Newton
  iterations with a line search, each system solved by PCG
  (pycollide._implicit);  v' = (x' - x) / h
* implicit-linear:  F(x, v), then one linearised backward-Euler step solved by
  PCG (pycollide._implicit);  v' = v + dv;  x' = x + h v'

After every drift, positions in a periodic box are wrapped into [min, max).
Before every force evaluation the neighbour list is checked (max displacement
> skin/2 -> rebuild from the hash).  Every loop is a prange over particles
(or blocks of them) writing only each particle's own entries: the result is
bitwise the same for any thread count.
"""
from cython.parallel cimport prange
from libc.math cimport isfinite
from libc.stdint cimport int32_t, int64_t

import numpy as np

from ._openmp_helpers cimport omp_get_wtime
from ._system cimport (Hash, Grid, NList, System, PYC_OK, PYC_TUNNEL, PYC_NONFINITE,
                       PYC_INTERRUPTED,
                       PREFETCH_MIN,
                       kick_velocity, moved_too_far, rebuild_lim2, thread_span_start,
                       span_claim, CLAIM_PAD, MAXCLAIM)
from ._hash cimport (hash_init, hash_free, grid_init, grid_free,
                     grid_renumbered, nlist_init, nlist_free, nlist_build, nlist_needs_rebuild, nlist_check_movers,
                     grid_snapshot, interrupt_poll, interrupt_arm, interrupt_disarm,
                     raise_pending)
from ._implicit cimport (ImplicitWork, implicit_init, implicit_free, implicit_euler_step,
                        implicit_newton_step)
from ._forces cimport (compute_forces, compute_forces_kick_ok, compute_energy, contact_counts,
                       tangential_fill, static_tangential_counts, static_tangential_fill,
                       contact_fill, compute_friction_energy, segment_history_commit)
from ._friction cimport (History, history_init, history_free, history_merge,
                         history_index_by_user, seg_history_init,
                         seg_history_free, SEG_SLOTS_START)
from ._reorder cimport cell_order, apply_order
from ._skin cimport (SkinClimb, AUTO_WINDOW, AUTO_RUNGS, AUTO_FORGET, COST_ENTRY,
                     COST_VISIT, COST_BUILD, climb_init, climb_rung_skin, climb_add_build, climb_due,
                     climb_window)
from ._hash import _check, check_particle_count, radius_levels

cdef enum:
    EXPLICIT_EULER = 0
    SYMPLECTIC_EULER = 1
    VELOCITY_VERLET = 2
    IMPLICIT_EULER = 3
    IMPLICIT_LINEAR = 4

# the automatic skin's starting point, x the contact reach of the smallest class
DEFAULT_SKIN = 0.45

# below this many particles every kernel runs on one thread
PARALLEL_MIN = 1000

cdef enum:
    ENERGY_CHUNKS = 256 # fixed chunks of user ids the energy is summed in

INTEGRATOR_CODES = {"explicit-euler": EXPLICIT_EULER, "symplectic-euler": SYMPLECTIC_EULER,
                    "velocity-verlet": VELOCITY_VERLET, "implicit-euler": IMPLICIT_EULER,
                    "implicit-linear": IMPLICIT_LINEAR}


cdef enum:
    BAD_TUNNEL = 1       # moved more than a periodic box length in one step
    BAD_NONFINITE = 2    # NaN or inf in x or v
    MOVED = 4            # (not bad) some particle moved more than skin/2 since the list build
    FAR = 8              # (not bad) some particle moved more than skin since the list build
    BAD_ANY = 3
    SPIN_SHIFT = 4       # _vv_pass: the rotation's bad bits, kept apart from the drift's



ctypedef struct Drift:
    # what a drift pass needs for the rebuild check it does on the side
    # (LAMMPS `neigh_modify check yes`, without a pass of its own)
    const double *xref   # positions at the last list build (NULL: no check)
    double lim2          # (skin/2)^2, a little less
    double far2          # skin^2, a little less
    # the discs past skin/2 ("movers", for nlist_check_movers): their count,
    # and the first cap of them in any order (more than cap: rebuild anyway)
    long long *nmov
    int32_t *movers
    int64_t cap


cdef extern from "_drift.h" nogil:
    ctypedef struct pyc_drift_geom:
        int periodic
        double bxmin, bxmax, bymin, bymax, Lx, Ly
    int PYC_DRIFT_SSE2
    int64_t pyc_vv_run(int64_t lo, int64_t hi, double *x, double *v, const double *f,
                       const double *invm, double im0, int kicks, double half, double h,
                       const pyc_drift_geom *g, const double *xref, double lim2,
                       int64_t pf_end)

cdef extern from "_select.h" nogil:
    long long pyc_fetch_add(long long *p, long long v)
    void pyc_prefetch(const void *p)
    void pyc_prefetch_w(const void *p)


cdef inline void _counts_to_starts(int64_t *c, int64_t n) noexcept nogil:
    # c (n + 1): c[0] = 0 and c[1..n] the counts of rows 0..n-1, in place to
    # where each row starts (an exclusive scan; c[n] the total)
    cdef int64_t i
    for i in range(n):
        c[i + 1] += c[i]


cdef inline int _finish(System *s, int64_t i, const Drift *dr) noexcept nogil:
    """After a drift: flag non-finite state, wrap into the periodic box, and
    flag a displacement of more than skin/2 since the list build (MOVED)."""
    cdef int bad = 0
    if not (isfinite(s.x[2 * i]) and isfinite(s.x[2 * i + 1])
            and isfinite(s.v[2 * i]) and isfinite(s.v[2 * i + 1])):
        return BAD_NONFINITE | MOVED    # a NaN position also forces a rebuild (which reports it)
    if s.periodic:
        bad = _wrap(s, i)
    return bad | _moved(s.x, i, dr, s.periodic, s.Lx, s.Ly)


cdef inline int _moved(const double *x, int64_t i, const Drift *dr, int periodic, double Lx,
                       double Ly) noexcept nogil:
    """nlist_needs_rebuild's test on disc i's (wrapped) x: MOVED past skin/2
    since the list build (and listed among the movers), with FAR past the
    skin; 0 when no list is checked."""
    cdef int bits = 0
    cdef long long k
    if dr.xref != NULL and moved_too_far(x, dr.xref, i, dr.lim2, periodic, Lx, Ly):
        bits = MOVED
        k = pyc_fetch_add(dr.nmov, 1)
        if k < dr.cap:
            dr.movers[k] = <int32_t>i
        if moved_too_far(x, dr.xref, i, dr.far2, periodic, Lx, Ly):
            bits = bits | FAR
    return bits


cdef inline int _wrap(System *s, int64_t i) noexcept nogil:
    """Wrap particle i back into the periodic box; BAD_TUNNEL if it moved more than a box length."""
    cdef double x = s.x[2 * i], y = s.x[2 * i + 1]
    # img counts the box lengths a particle has crossed (the unwrapped position
    # is x + img * L: the gravity potential uses it, so it does not jump)
    if x >= s.bxmax:
        x = x - s.Lx
        s.img[2 * i] += 1
    elif x < s.bxmin:
        x = x + s.Lx
        s.img[2 * i] -= 1
        if x >= s.bxmax:      # -tiny + L rounded up onto the edge
            x = s.bxmin
    if y >= s.bymax:
        y = y - s.Ly
        s.img[2 * i + 1] += 1
    elif y < s.bymin:
        y = y + s.Ly
        s.img[2 * i + 1] -= 1
        if y >= s.bymax:
            y = s.bymin
    s.x[2 * i] = x
    s.x[2 * i + 1] = y
    return BAD_TUNNEL if not (x >= s.bxmin and x < s.bxmax and y >= s.bymin and y < s.bymax) else 0


cdef inline void _drift(System *s, int64_t i, double h) noexcept nogil:
    s.x[2 * i] = s.x[2 * i] + h * s.v[2 * i]
    s.x[2 * i + 1] = s.x[2 * i + 1] + h * s.v[2 * i + 1]


cdef inline void _kick_only(System *s, int64_t i, double dt) noexcept nogil:
    kick_velocity(s, i, dt, s.v[2 * i], s.v[2 * i + 1], &s.v[2 * i], &s.v[2 * i + 1])


cdef inline int _explicit_euler(System *s, int64_t i, double h, const Drift *dr) noexcept nogil:
    # x with the old v, then v
    _drift(s, i, h)
    _kick_only(s, i, h)
    return _finish(s, i, dr)


cdef inline int _symplectic_euler(System *s, int64_t i, double h, const Drift *dr) noexcept nogil:
    _kick_only(s, i, h)
    _drift(s, i, h)
    return _finish(s, i, dr)


cdef inline int _kick_drift(System *s, int64_t i, double half, double h, const Drift *dr) noexcept nogil:
    _kick_only(s, i, half)
    _drift(s, i, h)
    return _finish(s, i, dr)


cdef inline int _kick_kick_drift(System *s, int64_t i, double half, double h,
                                 const Drift *dr) noexcept nogil:
    """The closing half kick of one velocity-Verlet step and the opening kick
    and drift of the next, in one pass over memory: the same operations in the
    same order as _kick then _kick_drift, so the same bits.  Allowed when no
    force depends on v (the force between the two kicks is the same), and only
    after compute_forces_kick_ok found every closing kick finite, so the first
    kick cannot fail here.  (In registers: v is stored once.)"""
    cdef double vx, vy
    kick_velocity(s, i, half, s.v[2 * i], s.v[2 * i + 1], &vx, &vy)
    kick_velocity(s, i, half, vx, vy, &s.v[2 * i], &s.v[2 * i + 1])
    _drift(s, i, h)
    return _finish(s, i, dr)


cdef enum:
    VV_BLOCK = 1024     # discs per work item of the block kernel below
    VV_AHEAD = 64       # discs ahead that it prefetches (4 per 64-byte line)


cdef int _vv_block(System *s, int64_t lo, int64_t hi, int kicks, double half, double h,
                   const Drift *dr) noexcept nogil:
    """Discs lo..hi-1 (all movable: memory index = movable index): `kicks`
    (1 or 2) half kicks, the drift and _finish, as _kick_drift (kicks = 1) or
    _kick_kick_drift (2) do them -- the same operations in the same order, so
    the same bits (the rebuild check is _finish's own, _moved).  The discs
    that need nothing but their new v and x go through pyc_vv_run (_drift.h:
    SSE2, the same bits); the one it stops at, and every disc without SSE2,
    through the scalar code here.  Why a copy of the per-disc functions:
    through the System pointer every store to x or v may alias its double
    fields (box, 1/m), so those functions reload them after each store; here
    they are locals, kept in registers.
    Returns the OR of the bad bits."""
    cdef double *x = s.x
    cdef double *v = s.v
    cdef const double *f = s.f
    cdef const double *invm = s.invm
    cdef int64_t *img = s.img
    cdef const double *xref = dr.xref
    cdef Drift drl = dr[0]      # (a local copy: no store to x or v can alias it)
    cdef int uniform_m = s.uniform_m, periodic = s.periodic
    cdef double im0 = s.invm0
    cdef double bxmin = s.bxmin, bxmax = s.bxmax, bymin = s.bymin, bymax = s.bymax
    cdef double Lx = s.Lx, Ly = s.Ly
    cdef double im, vx, vy, px, py
    cdef int bad = 0, b
    cdef int64_t i
    cdef pyc_drift_geom g
    g.periodic = periodic
    g.bxmin = bxmin
    g.bxmax = bxmax
    g.bymin = bymin
    g.bymax = bymax
    g.Lx = Lx
    g.Ly = Ly
    # prefetch while a disc VV_AHEAD on exists, from PREFETCH_MIN discs up
    cdef int64_t pf_end = s.n - VV_AHEAD if s.n >= PREFETCH_MIN else 0
    cdef const double *invm_run = invm      # pyc_vv_run's 1/m: NULL when all are im0
    if uniform_m:
        invm_run = NULL
    i = lo
    while True:
        i = pyc_vv_run(i, hi, x, v, f, invm_run, im0, kicks, half, h, &g, xref, drl.lim2,
                       pf_end)
        if i >= hi:
            break
        if (i & 3) == 0 and i < pf_end:
            pyc_prefetch_w(&x[2 * (i + VV_AHEAD)])
            pyc_prefetch_w(&v[2 * (i + VV_AHEAD)])
            pyc_prefetch(&f[2 * (i + VV_AHEAD)])
            if xref != NULL:
                pyc_prefetch(&xref[2 * (i + VV_AHEAD)])
        im = im0 if uniform_m else invm[i]
        # kick_velocity, once or twice
        vx = v[2 * i] + half * (f[2 * i] * im)
        vy = v[2 * i + 1] + half * (f[2 * i + 1] * im)
        if kicks == 2:
            vx = vx + half * (f[2 * i] * im)
            vy = vy + half * (f[2 * i + 1] * im)
        v[2 * i] = vx
        v[2 * i + 1] = vy
        # _drift
        px = x[2 * i] + h * vx
        py = x[2 * i + 1] + h * vy
        # _finish
        if not (isfinite(px) and isfinite(py) and isfinite(vx) and isfinite(vy)):
            x[2 * i] = px
            x[2 * i + 1] = py
            bad = bad | BAD_NONFINITE | MOVED
            i += 1
            continue
        b = 0
        if periodic:
            # _wrap
            if px >= bxmax:
                px = px - Lx
                img[2 * i] += 1
            elif px < bxmin:
                px = px + Lx
                img[2 * i] -= 1
                if px >= bxmax:
                    px = bxmin
            if py >= bymax:
                py = py - Ly
                img[2 * i + 1] += 1
            elif py < bymin:
                py = py + Ly
                img[2 * i + 1] -= 1
                if py >= bymax:
                    py = bymin
            if not (px >= bxmin and px < bxmax and py >= bymin and py < bymax):
                b = BAD_TUNNEL
        x[2 * i] = px
        x[2 * i + 1] = py
        bad = bad | b | _moved(x, i, &drl, periodic, Lx, Ly)
        i += 1
    return bad


cdef inline int _vv_spin_block(System *s, int64_t lo, int64_t hi, int kicks, double half,
                               double h) noexcept nogil:
    # the rotation of discs lo..hi-1 (all movable) with their translation:
    # kicks = 1, _spin mode 0; 2, mode 2 (the fused kicks); its bad bits
    # shifted by SPIN_SHIFT.  (_rotate over arrays held in locals: a
    # store through s.w would otherwise reload every pointer of s)
    cdef int64_t i
    cdef int bad = 0, mode = 0 if kicks == 1 else 2
    cdef double *w = s.w
    cdef double *th = s.th
    cdef const double *tq = s.tq
    cdef const double *invI = s.invI
    for i in range(lo, hi):
        bad |= _rotate(w, th, tq, invI, i, half, h, mode)
    return bad << SPIN_SHIFT


cdef inline int _vv_span(System *s, int64_t lo, int64_t hi, int kicks, double half, double h,
                         const Drift *dr) noexcept nogil:
    """_vv_block over discs lo..hi-1, VV_BLOCK at a time (and with friction
    the rotation of each block)."""
    cdef int64_t b = lo
    cdef int bad = 0
    while b < hi:
        bad |= _vv_block(s, b, min(b + VV_BLOCK, hi), kicks, half, h, dr)
        if s.has_friction:
            bad |= _vv_spin_block(s, b, min(b + VV_BLOCK, hi), kicks, half, h)
        b += VV_BLOCK
    return bad


cdef inline int _vv_claims(System *s, long long *q, int t, int nt, int kicks, double half,
                           double h, const Drift *dr) noexcept nogil:
    """_vv_block over the blocks of VV_BLOCK discs thread t claims
    (span_claim), and with friction the rotation of each block."""
    cdef int k = 0, bad = 0
    cdef int64_t lo, hi
    while span_claim(q, t, nt, s.nmovable, VV_BLOCK, &k, &lo, &hi):
        bad |= _vv_block(s, lo, hi, kicks, half, h, dr)
        if s.has_friction:
            bad |= _vv_spin_block(s, lo, hi, kicks, half, h)
    return bad


cdef inline int _check_only(System *s, int64_t i, const Drift *dr) noexcept nogil:
    return _finish(s, i, dr)


cdef inline int _kick(System *s, int64_t i, double half) noexcept nogil:
    _kick_only(s, i, half)
    return 0 if (isfinite(s.v[2 * i]) and isfinite(s.v[2 * i + 1])) else BAD_NONFINITE


cdef inline int _rotate(double *w, double *th, const double *tq, const double *invI,
                        int64_t i, double kick, double drift, int mode) noexcept nogil:
    """The rotation of disc i with friction: w += kick * torque / I and
    th += drift * w, in the integrator's order: mode 0 kick then drift, 1
    drift (with the old w, as explicit Euler moves x) then kick, 2 two kicks
    then the drift (velocity Verlet's fused closing and opening kicks: the
    operations of mode 0 twice, so the same bits).  BAD_NONFINITE when w is
    not finite."""
    cdef double wi = w[i]
    if mode == 1:
        th[i] = th[i] + drift * wi
    if kick != 0.0:
        wi = wi + kick * (tq[i] * invI[i])
        if mode == 2:
            wi = wi + kick * (tq[i] * invI[i])
        w[i] = wi
    if mode != 1:
        th[i] = th[i] + drift * wi
    return 0 if isfinite(wi) else BAD_NONFINITE


cdef inline int _spin(System *s, int64_t i, double kick, double drift, int mode) noexcept nogil:
    """_rotate on the system's arrays."""
    return _rotate(s.w, s.th, s.tq, s.invI, i, kick, drift, mode)


class NonFiniteState(FloatingPointError):
    """The state went bad during a step.  .steps_done counts the steps applied,
    the bad one included; the engine state is left as it is for diagnosis."""

    def __init__(self, steps_done, reason):
        self.steps_done = steps_done
        self.reason = reason
        super().__init__(reason)


cdef class Engine:
    """Particle state plus the contact machinery.  Internal; use pycollide.Simulation.

    The arrays are C-contiguous and in memory order (sorted by cell every
    reorder_every list builds): x, v, f float64 (n, 2); m, r float64 (n,);
    img_arr int64 (n, 2); ids_arr int32 (n,), the user index of each memory
    slot, and inv_arr its inverse.  The observables below return copies in
    the user's order.
    """
    cdef System s
    cdef Grid g
    cdef Hash hsort
    cdef NList nl
    cdef readonly object ids_arr, inv_arr, img_arr
    cdef object _lvl, _scratch_i
    cdef int32_t *scratch_i
    cdef readonly int reorder_every
    cdef int uniform_mass   # every m the same
    cdef readonly int64_t reorders
    cdef readonly object x, v, f, m, r, fixed_arr
    cdef object _invm, _movable, _keep, _segments_keep, _segment_kt
    cdef double[:, ::1] _xv, _vv, _fv
    cdef int forces_fresh
    cdef int vv_open        # within _run: this velocity-Verlet step's kick and drift are done
    cdef int kick_ok        # every half kick with the current f is finite (see _forces)
    cdef int moved_known    # moved holds the rebuild check for the current x (from a drift)
    cdef int moved
    cdef int moved_far      # with moved: some particle moved more than skin
    cdef long long nmov     # with moved: how many moved more than skin/2 ...
    cdef int32_t *movers    # ... and (up to movers_cap of) which
    cdef int64_t movers_cap
    cdef object _movers_arr
    cdef int vel_dependent
    cdef int reuse_mid      # velocity Verlet: the mid-step forces open the next step
    cdef int has_forces
    cdef int bad
    cdef ImplicitWork iw
    cdef int iw_ready
    cdef double cg_tol
    cdef int64_t cg_maxiter
    cdef double newton_tol          # relative to the smallest radius
    cdef double r_min
    cdef int64_t newton_maxiter
    cdef readonly int nthreads
    cdef int nt_eff
    cdef readonly double skin
    cdef readonly int auto_skin
    cdef double skin_limit
    cdef SkinClimb climb    # the automatic skin (_skin.pxd)
    cdef int64_t steps_run
    cdef readonly double t_list, t_force, t_integrate, t_reorder
    cdef readonly int64_t force_evals
    cdef History hist       # the pair contact history (friction only: _friction.pxd)
    cdef int hist_ready
    cdef int seg_hist_ready # the segment slots are allocated (friction with segments)
    cdef object _spin_arrays   # friction: w, th, tq, 1/I, the wall slots, the f and tq saver
    cdef double *fsave      # (3n) f and the torque across a reorder (friction only)
    cdef readonly int64_t steps_last_call   # steps the last step() completed (also when it raised)

    def __cinit__(self):
        grid_init(&self.g)
        hash_init(&self.hsort)
        self.nl.start = NULL
        self.nl.idx = NULL
        self.nl.xref = NULL
        self.nl.valid = 0

    def __dealloc__(self):
        grid_free(&self.g)
        hash_free(&self.hsort)
        nlist_free(&self.nl)
        if self.hist_ready:
            history_free(&self.hist)
        if self.seg_hist_ready:
            seg_history_free(&self.s)
        if self.iw_ready:
            implicit_free(&self.iw)

    def __init__(self, positions, velocities, masses, radii, fixed, *, contact=None, walls=None,
                 periodic=None, gravity=None, int nthreads=1, skin=None, int reorder_every=8,
                 int law=0, segments=None, friction=None, angular_velocities=None,
                 segment_kt=None):
        """segments: None or float64 (M, 5) rows x1 y1 x2 y2 K; friction: None,
        or (MU, KT, CT, the walls' KT) resolved (docs/format.md section 7: the
        defaults are the caller's), with angular_velocities float64 (n,)
        [rad/s] or None (zeros), and segment_kt float64 (M,) the segments'
        tangential stiffnesses [N/m] (None: 2/7 of each segment's K, the
        default of Friction.segment_stiffnesses)."""
        cdef int64_t n = len(positions)
        check_particle_count(n)
        self.x = np.array(positions, dtype=np.float64, order="C").reshape(n, 2)
        self.v = np.array(velocities, dtype=np.float64, order="C").reshape(n, 2)
        self.m = np.array(masses, dtype=np.float64, order="C").reshape(n)
        self.r = np.array(radii, dtype=np.float64, order="C").reshape(n)
        fixed = np.asarray(fixed, dtype=bool).reshape(n)
        self.fixed_arr = fixed.astype(np.uint8)
        # fixed particles never move: their velocity is zero whatever the file said
        self.v[fixed] = 0.0
        # np.full, not np.zeros: zeros are untouched pages until first written,
        # and the first reorder writes f (its scratch), img and the int scratch
        # in parallel -- two threads faulting pages in at once took longer than
        # one (the first reorder of the benchmark gas at N = 1e5: permute
        # 9-12.5 ms on two threads, 6-8 on one; touched here, 4.5-7 on two)
        self.f = np.full((n, 2), 0.0)
        self._invm = np.where(fixed, 0.0, 1.0 / self.m)
        self._movable = np.flatnonzero(~fixed).astype(np.int32)
        if len(self._movable) == 0:
            self._movable = np.zeros(1, dtype=np.int32)   # keep a valid pointer
        self._xv = self.x if n > 0 else np.zeros((1, 2))
        self._vv = self.v if n > 0 else np.zeros((1, 2))
        self._fv = self.f if n > 0 else np.zeros((1, 2))
        cdef double[::1] mv = self.m if n > 0 else np.ones(1)
        cdef double[::1] rv = self.r if n > 0 else np.ones(1)
        cdef double[::1] iv = self._invm if n > 0 else np.ones(1)
        cdef unsigned char[::1] fv = self.fixed_arr if n > 0 else np.zeros(1, dtype=np.uint8)
        cdef int32_t[::1] movv = self._movable
        self.img_arr = np.full((max(n, 1), 2), 0, dtype=np.int64)
        cdef int64_t[:, ::1] imgv = self.img_arr
        self.ids_arr = np.arange(max(n, 1), dtype=np.int32)
        self.inv_arr = np.arange(max(n, 1), dtype=np.int32)
        cdef int32_t[::1] idv = self.ids_arr, invv = self.inv_arr
        lvl, nlev = radius_levels(self.r)
        self._lvl = lvl if n > 0 else np.zeros(1, dtype=np.uint8)
        cdef unsigned char[::1] lvv = self._lvl
        self._scratch_i = np.full(max(n, 1), 0, dtype=np.int32)
        # more movers than this and the list is rebuilt: each costs a search,
        # a rebuild costs about n of them (and random accesses cost more)
        self.movers_cap = n // 256 + 8
        self._movers_arr = np.zeros(self.movers_cap, dtype=np.int32)
        cdef int32_t[::1] mov_buf = self._movers_arr
        self.movers = &mov_buf[0]
        cdef int32_t[::1] siv = self._scratch_i
        self._keep = (mv, rv, iv, fv, movv, idv, invv, lvv, siv, imgv)
        self.s.img = &imgv[0, 0]
        self.s.inv = &invv[0]
        self.scratch_i = &siv[0]
        self.reorder_every = max(0, reorder_every)
        s = &self.s
        s.n = n
        s.x = &self._xv[0, 0]
        s.v = &self._vv[0, 0]
        s.f = &self._fv[0, 0]
        s.m = &mv[0]
        s.r = &rv[0]
        s.invm = &iv[0]
        s.fixed = &fv[0]
        s.movable = &movv[0]
        s.nmovable = int(np.count_nonzero(~fixed))
        s.ids = &idv[0]
        s.lvl = &lvv[0]
        s.nlev = nlev
        s.rmax = float(self.r.max()) if n > 0 else 0.0
        # the length scale of implicit-euler's Newton tolerance
        self.r_min = float(self.r[self.r > 0].min()) if n > 0 and (self.r > 0).any() else 1.0
        s.general = 0
        self.uniform_mass = n > 0 and bool(np.all(self.m == self.m[0]))
        s.uniform_r = n > 0 and bool(np.all(self.r == self.r[0]))
        s.r0 = float(self.r[0]) if s.uniform_r else 0.0
        s.uniform_m = n > 0 and bool(np.all(self._invm == self._invm[0])) and self._invm[0] > 0
        s.invm0 = float(self._invm[0]) if s.uniform_m else 0.0
        s.has_contact = contact is not None
        s.law = law      # the contact law's code (core.laws; laws/laws.h)
        s.K, s.C, s.H = (float(contact[0]), float(contact[1]), float(contact[2])) if contact else (0.0, 0.0, 0.0)
        s.has_walls = walls is not None
        if walls is not None:
            s.wxmin, s.wymin, s.wxmax, s.wymax, s.wK = (float(w) for w in walls)
        s.periodic = periodic is not None
        s.Lx = s.Ly = 0.0
        if periodic is not None:
            s.bxmin, s.bymin, s.bxmax, s.bymax = (float(b) for b in periodic)
            s.Lx = s.bxmax - s.bxmin
            s.Ly = s.bymax - s.bymin
        s.has_gravity = gravity is not None
        s.gx, s.gy = (float(gravity[0]), float(gravity[1])) if gravity is not None else (0.0, 0.0)
        self._set_segments(segments)
        s.has_friction = friction is not None
        s.w = s.th = s.tq = s.invI = s.wxi = s.hxi = NULL
        s.sKT = NULL
        s.sn = s.sn_w = s.sidx = s.sidx_w = NULL
        s.sxi = s.sxi_w = NULL
        s.sslots = 0
        s.sfull = 0
        s.hstep = 0.0
        s.hupdate = 0
        s.mu = s.KT = s.CT = s.wKT = 0.0
        s.lammps_arms = 0
        self.fsave = NULL
        if friction is not None:
            self._init_friction(friction, angular_velocities, fixed, segment_kt)
        # (friction: the tangential damping, and the history's advance by
        # h v_t, make the forces depend on v -- unless MU = 0, where the
        # tangential force is 0 whatever v and the history)
        tangential = s.has_friction and s.mu != 0.0
        self.vel_dependent = s.C != 0.0 or (tangential and s.CT != 0.0)
        # velocity Verlet: the forces of the mid-step evaluation, F(x', v*),
        # open the next step -- exact when no force depends on v; with
        # friction always, as LAMMPS (fix nve/sphere around the pair force)
        # does, so that the history advances once per step from the state
        # LAMMPS's does (docs/format.md section 7).  A frictionless damped
        # scene keeps F(x, v) at the start of each step, as it always did,
        # and so does MU = 0: its forces are the frictionless ones, bit for
        # bit, and so is its step.
        self.reuse_mid = not self.vel_dependent or tangential
        self.has_forces = s.has_contact or s.has_walls or s.has_gravity or s.has_segments
        self.forces_fresh = 0
        self.nthreads = max(1, nthreads)
        s.nthreads = self.nthreads
        self._set_nt_eff()
        # a buffer for the motion of the smallest class; large discs keep
        # their own cells, so their size does not inflate everyone's list
        rsmall = float(self.r[lvl == 0].max()) if n > 0 else 0.0
        reach_small = 2.0 * rsmall + s.H
        # the neighbour cutoff must stay below half a periodic box for a unique image
        limit = (max(0.0, 0.5 * min(s.Lx, s.Ly) - (2.0 * s.rmax + s.H))
                 if (s.periodic and s.has_contact) else float("inf"))
        self.auto_skin = skin is None
        if skin is None:
            # where the automatic skin starts: its hill climb settles at 0.45-0.75
            # reach on the benchmark gas at every N (starting at 0.3, a run of
            # a hundred steps at N = 1e6 or more ended before it got there)
            skin = DEFAULT_SKIN * reach_small
        if not (float(skin) >= 0.0):
            raise ValueError(f"skin must be >= 0, got {skin}")
        self.skin = min(float(skin), limit)
        self.skin_limit = limit     # (inf in open space)
        # automatic skin: a hill climb on the modelled cost per step between
        # 0.05 and 1 reach (results do not depend on the skin: only speed does)
        climb_init(&self.climb, self.skin, min(0.05 * reach_small, self.skin),
                   min(1.0 * reach_small, limit))
        if nlist_init(&self.nl, n) != PYC_OK:
            raise MemoryError("neighbour list")
        self.nl.skin = self.skin
        self.cg_tol = 1e-10
        self.cg_maxiter = 1000
        self.newton_tol = 1e-9
        self.newton_maxiter = 100

    def _set_segments(self, segments):
        """The segment walls (float64 (M, 5): x1 y1 x2 y2 K) and their grid
        (core/segments.py), or none: every pointer NULL, has_segments 0."""
        cdef System *s = &self.s
        s.has_segments = 0
        s.nseg = 0
        s.seg = NULL
        s.sg_start = NULL
        s.sg_idx = NULL
        s.sg_ncx = s.sg_ncy = 0
        s.sg_ox = s.sg_oy = s.sg_side = s.sg_iside = 0.0
        if segments is None or len(segments) == 0 or s.n == 0:
            return
        if s.periodic:
            raise ValueError("segment walls are not supported in a periodic box")
        from .segments import segment_grid
        seg = np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 5)
        if len(seg) >= 2**31:
            raise ValueError("too many segments (at most 2**31 - 1)")
        grid = segment_grid(seg, s.rmax + s.H)
        cdef double[:, ::1] segv = seg
        cdef int64_t[::1] startv = grid.start
        cdef int32_t[::1] idxv = grid.idx if len(grid.idx) else np.zeros(1, dtype=np.int32)
        self._segments_keep = (seg, grid, segv, startv, idxv)
        s.seg = &segv[0, 0]
        s.nseg = len(seg)
        s.sg_start = &startv[0]
        s.sg_idx = &idxv[0]
        s.sg_ox, s.sg_oy, s.sg_side = grid.ox, grid.oy, grid.side
        s.sg_iside = 1.0 / grid.side
        s.sg_ncx, s.sg_ncy = grid.ncx, grid.ncy
        s.has_segments = 1

    def segment_grid_info(self):
        """(side, ncx, ncy, entries) of the segment grid; None without segments."""
        if not self.s.has_segments:
            return None
        return (self.s.sg_side, int(self.s.sg_ncx), int(self.s.sg_ncy),
                int(self.s.sg_start[self.s.sg_ncx * self.s.sg_ncy]))
    def _init_friction(self, friction, angular_velocities, fixed, segment_kt=None):
        cdef System *s = &self.s
        cdef int64_t n = s.n
        s.mu, s.KT, s.CT, s.wKT = (float(v) for v in friction)
        if not s.has_contact:
            raise ValueError("friction needs contact")
        w = (np.zeros(n) if angular_velocities is None
             else np.array(angular_velocities, dtype=np.float64).reshape(n))
        w[fixed] = 0.0          # fixed discs neither move nor spin
        invI = np.where(fixed, 0.0, 2.0 / (self.m * self.r * self.r))
        one = max(n, 1)
        arrays = [np.zeros(one) for _ in range(3)] + [np.zeros(one), np.zeros(8 * one),
                                                      np.zeros(3 * one)]
        arrays[0][:n] = w
        arrays[3][:n] = invI
        cdef double[::1] wv = arrays[0], tv = arrays[1], qv = arrays[2], iv = arrays[3]
        cdef double[::1] xv = arrays[4], fv = arrays[5]
        s.w = &wv[0]
        s.th = &tv[0]
        s.tq = &qv[0]
        s.invI = &iv[0]
        s.wxi = &xv[0]
        self.fsave = &fv[0]
        self._spin_arrays = arrays
        if history_init(&self.hist, n) != PYC_OK:
            history_free(&self.hist)
            raise MemoryError("contact history")
        self.hist_ready = 1
        s.hxi = self.hist.xi
        if s.has_segments:
            self._init_segment_friction(segment_kt)

    def _init_segment_friction(self, segment_kt):
        # each segment's KT, and the segment slots: SEG_SLOTS_START per disc,
        # or fewer when no grid cell lists that many segments (a disc touches
        # only segments its cell lists); more are added when needed
        cdef System *s = &self.s
        seg, grid = self._segments_keep[0], self._segments_keep[1]
        kt = (2.0 * seg[:, 4] / 7.0 if segment_kt is None
              else np.array(segment_kt, dtype=np.float64).reshape(-1))
        if kt.shape != (len(seg),) or not np.all(np.isfinite(kt) & (kt >= 0.0)):
            raise ValueError(f"segment_kt must be {len(seg)} finite values >= 0")
        kt = np.ascontiguousarray(kt)
        cdef double[::1] ktv = kt
        self._segment_kt = (kt, ktv)
        s.sKT = &ktv[0]
        most = int(np.diff(grid.start).max())
        err = seg_history_init(s, max(1, min(<int64_t>SEG_SLOTS_START, most)))
        self.seg_hist_ready = 1
        if err != PYC_OK:
            raise MemoryError("segment contact history")

    def _set_nt_eff(self):
        # Fork/join costs microseconds and oversubscribed cores turn OpenMP
        # barriers into scheduler waits: small systems run on one thread.
        # (Results are the same either way.)
        self.nt_eff = self.nthreads if self.s.n >= PARALLEL_MIN else 1

    # -- settings ----------------------------------------------------------

    def set_cg(self, double tol, int64_t maxiter):
        """Conjugate-gradient settings of implicit-euler: relative residual, iteration cap."""
        if not (tol > 0.0) or maxiter < 1:
            raise ValueError("cg tolerance must be > 0 and the iteration cap >= 1")
        self.cg_tol = tol
        self.cg_maxiter = maxiter

    def set_newton(self, double tol, int64_t maxiter):
        """Newton settings of implicit-euler: a step converges when the largest
        component of a Newton step is at most tol x the smallest radius; at most
        maxiter iterations per step."""
        if not (tol > 0.0) or maxiter < 1:
            raise ValueError("newton tolerance must be > 0 and the iteration cap >= 1")
        self.newton_tol = tol
        self.newton_maxiter = maxiter

    property threads:
        def __get__(self):
            return self.nthreads

        def __set__(self, int value):
            self.nthreads = max(1, value)
            self.s.nthreads = self.nthreads
            self._set_nt_eff()

    def invalidate(self):
        """Call after changing x or v from Python: forces and the neighbour list are stale."""
        self.nl.valid = 0
        self.forces_fresh = 0
        self.moved_known = 0

    def translate(self, idx, double dx, double dy):
        """Move the discs of user numbers idx (int64 (k,), in range, unique)
        by (dx, dy) [m] between steps, fixed discs too; in a periodic box
        they are wrapped back into it and their images counted.  Velocities,
        spins and every contact history stay as they are (keyed by user ids:
        the next list build carries over each pair still in range).  The list
        and the forces are stale afterwards (invalidate)."""
        import numpy as np
        cdef System *s = &self.s
        mem = self.inv_arr[np.asarray(idx, dtype=np.int64)]
        x = self.x
        x[mem, 0] += dx
        x[mem, 1] += dy
        if s.periodic:
            for axis, lo, L in ((0, s.bxmin, s.Lx), (1, s.bymin, s.Ly)):
                col = x[mem, axis]
                k = np.floor((col - lo) / L)
                col = col - k * L
                # (rounding can leave a position on the far edge or just below the near one)
                up = col >= lo + L
                col[up] -= L
                k[up] += 1
                down = col < lo
                col[down] += L
                k[down] -= 1
                x[mem, axis] = col
                self.img_arr[mem, axis] += k.astype(np.int64)
        self.invalidate()

    def use_general_paths(self):
        """Run only the general kernels from now on: no uniform-radius or
        uniform-mass shortcuts, no specialised row search, the force gathered
        row by row.  For tests: every specialised path must give the same bits."""
        self.s.general = 1
        self.s.uniform_r = 0
        self.s.uniform_m = 0
        self.uniform_mass = 0

    def use_lammps_lever_arms(self, bint on=True):
        """A pair contact's velocity v_c with the full radii, r_i w_i + r_j w_j,
        as LAMMPS's pair granular (2025.7.22) computes it, instead of section
        7's torque arms a = (r + H/2) - delta/2 (on=False: back to those).  The
        torques keep their arms, so this law gains or loses energy at
        (delta/2 - H/2)(w_i + w_j)(F_t . t) in a sticking contact.  For the
        comparisons with LAMMPS (tools/compare_lammps_granular.py, tools/bench.py,
        tests/test_lammps_granular.py): with it, the only differences left are
        rounding.  Walls and segments are unchanged (the full radius both ways,
        as LAMMPS's fix wall/gran).  The next step starts with a fresh force
        evaluation."""
        self.s.lammps_arms = 1 if on else 0
        self.invalidate()

    def set_skin(self, double skin):
        """A fixed skin from now on (the automatic choice is switched off),
        capped as the constructor caps it: in a periodic box the neighbour
        cutoff must stay below half the box (a unique image)."""
        if not (skin >= 0.0):
            raise ValueError(f"skin must be >= 0, got {skin}")
        self.auto_skin = 0
        self.skin = min(skin, self.skin_limit)
        self.nl.skin = self.skin
        self.nl.valid = 0

    # -- the neighbour list: rebuild check, automatic skin, reorder --------

    cdef int _ensure_list(self) noexcept nogil:
        """Make the neighbour list valid for the current x: keep it when the
        last drift's check (or a check here) finds no disc past skin/2, or
        only movers that met no one new; else close the skin's window when
        due, reorder every reorder_every builds, and rebuild.  Returns PYC_OK
        or the kernels' error code."""
        cdef double t0, t1
        if not self.s.has_contact:
            return PYC_OK
        t0 = omp_get_wtime()
        cdef int err = PYC_OK
        cdef int rebuild, hashed
        if self.nl.valid and self.moved_known:
            rebuild = self.moved        # found by the last drift pass
            if rebuild and not self.moved_far and self.nmov <= self.movers_cap:
                # the few discs past skin/2 may not have met anyone new yet
                rebuild = not nlist_check_movers(&self.nl, &self.g, &self.s, self.movers,
                                                 self.nmov, self.nt_eff)
        else:
            rebuild = nlist_needs_rebuild(&self.nl, &self.s, self.nt_eff)
        if rebuild:
            if self.auto_skin and climb_due(&self.climb, self.nl.builds):
                if climb_window(&self.climb, self.steps_run, self.nl.builds, self.s.n):
                    self.skin = climb_rung_skin(&self.climb, self.climb.rung)
                    self.nl.skin = self.skin
            hashed = 0
            if self.reorder_every > 0 and self.nl.builds % self.reorder_every == 0:
                t1 = omp_get_wtime()
                err = self._reorder(&hashed)
                self.t_reorder += omp_get_wtime() - t1
                if err != PYC_OK:
                    self.t_list += omp_get_wtime() - t0
                    return err
            err = nlist_build(&self.nl, &self.g, &self.s, self.nt_eff, hashed)
            if err == PYC_OK and self.s.has_friction:
                # the contact history follows the new rows (_friction.pxd)
                err = history_merge(&self.hist, &self.nl, &self.s, self.nt_eff)
                if err != PYC_OK:
                    self.nl.valid = 0
            if err == PYC_OK:
                climb_add_build(&self.climb, self.nl.start[self.s.n], self.nl.work)
            # x == xref now; a later drift pass says again
            self.moved = 0
            self.moved_known = err == PYC_OK
        self.t_list += omp_get_wtime() - t0
        return err

    cdef int _reorder(self, int *hashed) noexcept nogil:
        """Sort the particles in memory by cell (_reorder.pxd: cell_order,
        apply_order).  hashed[0] = 1 when self.g is left the hash of the new
        order at the list's skin (the contact hash sorted them: see
        grid_renumbered), so the list build that follows need not hash again."""
        cdef int32_t *p = NULL
        cdef int err
        cdef int64_t k, n = self.s.n
        cdef int nt = self.nt_eff
        cdef double *fs = self.fsave
        cdef System *s = &self.s
        if self.s.n < 2:
            return PYC_OK
        err = cell_order(&self.s, &self.g, &self.hsort, self.nl.skin, self.nt_eff, &p)
        if err != PYC_OK or p == NULL:
            return err
        if s.has_friction:
            # with friction the forces are not recomputed after a reorder (a
            # second evaluation would advance or re-read the histories, and
            # reordering must change no bit): f and the torque move with the discs
            for k in prange(n, nogil=True, num_threads=nt, schedule='static'):
                fs[3 * k] = s.f[2 * p[k]]
                fs[3 * k + 1] = s.f[2 * p[k] + 1]
                fs[3 * k + 2] = s.tq[p[k]]
        if s.has_friction:
            # the history's rows by user id, before the ids move (_friction.pxd)
            history_index_by_user(&self.hist, &self.s, self.nt_eff)
        apply_order(&self.s, p, self.scratch_i, not self.uniform_mass, self.nt_eff)
        if s.has_friction:
            for k in prange(n, nogil=True, num_threads=nt, schedule='static'):
                s.f[2 * k] = fs[3 * k]
                s.f[2 * k + 1] = fs[3 * k + 1]
                s.tq[k] = fs[3 * k + 2]
        else:
            self.forces_fresh = 0
        self.nl.valid = 0
        if p == self.g.lev[0].order:
            # the contact hash sorted them: renumber it rather than hash again
            grid_renumbered(&self.g, self.scratch_i, self.nt_eff)
            hashed[0] = 1
        self.reorders += 1
        return PYC_OK

    # -- stepping ----------------------------------------------------------

    cdef int _forces(self, double half=0.0, double hstep=0.0) noexcept nogil:
        """f = F(x, v).  half != 0: also find out whether every half kick with
        it will be finite (kick_ok), which the fused velocity-Verlet pass needs.
        With friction, hstep > 0 makes this the step's one evaluation that
        advances the contact histories by hstep (else they are only read)."""
        cdef double t0
        cdef int err
        self.s.hstep = hstep
        self.s.hupdate = hstep > 0.0
        self.kick_ok = 1
        if not self.has_forces:
            return PYC_OK
        err = self._ensure_list()
        if err != PYC_OK:
            return err
        t0 = omp_get_wtime()
        if half != 0.0:
            self.kick_ok = compute_forces_kick_ok(&self.s, &self.nl, half, self.nt_eff)
        else:
            compute_forces(&self.s, &self.nl, self.nt_eff)
        if self.s.hupdate and self.seg_hist_ready:
            # the segment slots this pass wrote become the current ones
            err = segment_history_commit(&self.s, self.nt_eff)
            if err != PYC_OK:
                return err
        self.t_force += omp_get_wtime() - t0
        self.force_evals += 1
        return PYC_OK

    cdef void _drift_setup(self, Drift *dr) noexcept nogil:
        # right before a drift pass only: it clears the movers of the state
        # the rebuild check is about
        dr.nmov = &self.nmov
        dr.movers = self.movers
        dr.cap = self.movers_cap
        self.nmov = 0
        if self.s.has_contact and self.nl.valid:
            dr.xref = self.nl.xref
            dr.lim2 = rebuild_lim2(self.nl.skin)
            dr.far2 = 4.0 * dr.lim2
        else:
            dr.xref = NULL
            dr.lim2 = 0.0
            dr.far2 = 0.0

    cdef int _drift_done(self, int bad, const Drift *dr) noexcept nogil:
        """Record the rebuild check of a drift pass; return the bad bits."""
        if bad & BAD_ANY:
            # a pass that failed part way: the check says nothing reliable
            self.moved_known = 0
        elif dr.xref != NULL:
            self.moved = (bad & MOVED) != 0
            self.moved_far = (bad & FAR) != 0
            self.moved_known = 1
        else:
            self.moved_known = 0
        return bad & BAD_ANY

    cdef int _vv_pass(self, int kicks, double half, double h, const Drift *dr) noexcept nogil:
        """Velocity Verlet's kick(s) and drift over every movable disc:
        kicks = 1, _kick_drift; 2, _kick_kick_drift.  Every disc movable and
        the specialised paths on: each thread its span (thread_span_start), by
        blocks of VV_BLOCK (_vv_block).  With friction the rotation too
        (_spin: kicks = 1, mode 0; 2, mode 2), block by block with the
        translation where the blocks run (its discs' values are its own, so
        the order changes no bit), else in a pass of its own.  Returns the
        OR of the drift's bad bits, and the rotation's shifted by SPIN_SHIFT."""
        cdef System *s = &self.s
        cdef int64_t ii, nm = s.nmovable
        cdef int nt = self.nt_eff
        cdef int bad = 0, t
        cdef long long q[MAXCLAIM * CLAIM_PAD]
        if nm == s.n and not s.general and nt <= MAXCLAIM:
            # thread t its own span, the one its force gather has
            # (thread_span_start), then blocks from the far end of the others'
            # (span_claim)
            for t in range(nt):
                q[t * CLAIM_PAD] = 0
            for t in prange(nt, nogil=True, num_threads=nt, schedule='static'):
                bad |= _vv_claims(s, &q[0], t, nt, kicks, half, h, dr)
        elif nm == s.n and not s.general:
            for t in prange(nt, nogil=True, num_threads=nt, schedule='static'):
                bad |= _vv_span(s, thread_span_start(nm, t, nt), thread_span_start(nm, t + 1, nt),
                                kicks, half, h, dr)
        elif kicks == 1:
            for ii in prange(nm, nogil=True, num_threads=nt, schedule='guided', chunksize=4096):
                bad |= _kick_drift(s, s.movable[ii], half, h, dr)
        else:
            for ii in prange(nm, nogil=True, num_threads=nt, schedule='guided', chunksize=4096):
                bad |= _kick_kick_drift(s, s.movable[ii], half, h, dr)
        if s.has_friction and not (nm == s.n and not s.general):
            bad |= self._spin_pass(half, h, 0 if kicks == 1 else 2) << SPIN_SHIFT
        return bad

    cdef int _vv_done(self, int bad, const Drift *dr) noexcept nogil:
        """_drift_done of a _vv_pass's drift bits, with its rotation's bad bits."""
        return self._drift_done(bad & ((1 << SPIN_SHIFT) - 1), dr) | (bad >> SPIN_SHIFT)

    cdef int _spin_pass(self, double kick, double drift, int mode) noexcept nogil:
        """_spin over every movable disc (friction only); the OR of the bad bits."""
        cdef System *s = &self.s
        cdef int64_t ii
        cdef int bad = 0
        for ii in prange(s.nmovable, nogil=True, num_threads=self.nt_eff, schedule='guided',
                         chunksize=4096):
            bad |= _spin(s, s.movable[ii], kick, drift, mode)
        return bad

    cdef int _run(self, int64_t nsteps, double h, int integrator, int64_t *done) noexcept nogil:
        cdef int64_t it, ii, nm = self.s.nmovable
        cdef int err = PYC_OK, bad
        cdef double half = 0.5 * h, t0
        cdef System *s = &self.s
        cdef int nt = self.nt_eff
        cdef Drift dr
        cdef int fuse
        cdef int spin = s.has_friction
        for it in range(nsteps):
            bad = 0
            # Ctrl-C between steps (a fused velocity-Verlet pass leaves the
            # next step half done: no stop there)
            if not self.vv_open and interrupt_poll():
                return PYC_INTERRUPTED
            if spin and integrator != VELOCITY_VERLET:
                # the Euler methods' one evaluation per step, at its start,
                # advances the contact histories
                err = self._forces(0.0, h)
                if err != PYC_OK:
                    return err
            elif not self.forces_fresh:
                if integrator == IMPLICIT_EULER:
                    # Newton gathers the forces at each of its iterates
                    err = self._ensure_list()
                else:
                    # (velocity Verlet with friction: the first step of a run,
                    # or after invalidate(); it only reads the histories, as
                    # LAMMPS's setup evaluation does; the mid-step evaluation
                    # below advances them and opens the next step)
                    err = self._forces()
                if err != PYC_OK:
                    return err
            t0 = omp_get_wtime()
            if not self.vv_open:        # (the fused pass did this step's drift)
                self._drift_setup(&dr)
            if integrator == EXPLICIT_EULER:
                for ii in prange(nm, nogil=True, num_threads=nt, schedule='guided', chunksize=4096):
                    bad |= _explicit_euler(s, s.movable[ii], h, &dr)
                bad = self._drift_done(bad, &dr)
                if spin:
                    bad |= self._spin_pass(h, h, 1)
                self.forces_fresh = 0
            elif integrator == IMPLICIT_EULER:
                self.iw.tol = self.cg_tol
                self.iw.maxiter = self.cg_maxiter
                self.iw.newton_tol = self.newton_tol * self.r_min
                self.iw.newton_maxiter = self.newton_maxiter
                err = implicit_newton_step(s, &self.nl, &self.g, &self.climb, &self.iw, h, nt)
                if err != PYC_OK:
                    self.forces_fresh = 0       # (s.f held the iterates' forces)
                    return err
                self._drift_setup(&dr)   # the list may have been rebuilt at an iterate
                for ii in prange(nm, nogil=True, num_threads=nt, schedule='guided', chunksize=4096):
                    bad |= _check_only(s, s.movable[ii], &dr)
                bad = self._drift_done(bad, &dr)
                self.forces_fresh = 0
            elif integrator == IMPLICIT_LINEAR:
                self.iw.tol = self.cg_tol
                self.iw.maxiter = self.cg_maxiter
                err = implicit_euler_step(s, &self.nl, &self.iw, h, nt)
                if err != PYC_OK:
                    return err
                for ii in prange(nm, nogil=True, num_threads=nt, schedule='guided', chunksize=4096):
                    bad |= _check_only(s, s.movable[ii], &dr)
                bad = self._drift_done(bad, &dr)
                self.forces_fresh = 0
            elif integrator == SYMPLECTIC_EULER:
                for ii in prange(nm, nogil=True, num_threads=nt, schedule='guided', chunksize=4096):
                    bad |= _symplectic_euler(s, s.movable[ii], h, &dr)
                bad = self._drift_done(bad, &dr)
                if spin:
                    bad |= self._spin_pass(h, h, 0)
                self.forces_fresh = 0
            else:
                # velocity Verlet.  Unless the step opened with a fused pass
                # (below), kick and drift here.
                if not self.vv_open:
                    bad = self._vv_done(self._vv_pass(1, half, h, &dr), &dr)
                self.vv_open = 0
                self.t_integrate += omp_get_wtime() - t0
                if bad:
                    self.bad = bad
                    return PYC_TUNNEL
                err = self._forces(half, h)
                if err != PYC_OK:
                    if err == PYC_INTERRUPTED:
                        # stopped in the middle of the step, after its drift:
                        # the next call picks it up where it stands (forces
                        # at x', then the closing kick), so an interrupted
                        # run continues bit for bit
                        self.vv_open = 1
                        self.forces_fresh = 0
                    return err
                t0 = omp_get_wtime()
                # F(x', v*) equals F(x', v') unless a force depends on velocity;
                # when it serves the next step (reuse_mid), the closing kick of
                # this step and the opening kick and drift of the next go in
                # one pass -- unless some closing kick will not be finite: then
                # this step fails in the plain kick below, leaving the state as
                # it always did
                fuse = it + 1 < nsteps and self.reuse_mid and self.kick_ok
                if fuse:
                    self._drift_setup(&dr)
                    bad = self._vv_done(self._vv_pass(2, half, h, &dr), &dr)
                    self.forces_fresh = 1
                    self.t_integrate += omp_get_wtime() - t0
                    done[0] += 1
                    self.steps_run += 1
                    if bad:
                        # the next step's drift went bad
                        self.bad = bad
                        return PYC_TUNNEL
                    self.vv_open = 1
                    continue
                for ii in prange(nm, nogil=True, num_threads=nt, schedule='guided', chunksize=4096):
                    bad |= _kick(s, s.movable[ii], half)
                if spin:
                    bad |= self._spin_pass(half, 0.0, 0)
                self.forces_fresh = self.reuse_mid
            self.t_integrate += omp_get_wtime() - t0
            if bad:
                self.bad = bad
                return PYC_TUNNEL
            done[0] += 1
            self.steps_run += 1
        return PYC_OK

    def step(self, int64_t nsteps, double dt, str integrator):
        """Advance nsteps of size dt (GIL released).  Returns the steps done."""
        cdef int code = INTEGRATOR_CODES[integrator]
        cdef int err
        cdef int64_t done = 0
        if self.s.n == 0 or nsteps <= 0:
            return nsteps if nsteps > 0 else 0
        self.bad = 0
        if (code == IMPLICIT_EULER or code == IMPLICIT_LINEAR) and self.s.has_friction:
            raise ValueError("implicit-euler and implicit-linear do not take friction "
                             "(docs/format.md section 7): use velocity-verlet, "
                             "symplectic-euler or explicit-euler")
        if (code == IMPLICIT_EULER or code == IMPLICIT_LINEAR) and not self.iw_ready:
            if implicit_init(&self.iw, self.s.n) != PYC_OK:
                implicit_free(&self.iw)
                raise MemoryError("implicit-euler work buffers")
            self.iw_ready = 1
        self.steps_last_call = 0
        interrupt_arm(1)
        with nogil:
            err = self._run(nsteps, dt, code, &done)
        interrupt_disarm()
        self.steps_last_call = done
        raise_pending(err)
        if err == PYC_TUNNEL:
            # the failing step was applied; report it as done so the caller's
            # step counter names the step that went bad
            done += 1
            if self.bad & BAD_NONFINITE:
                raise NonFiniteState(done, "non-finite position or velocity")
            raise NonFiniteState(done, "a particle moved more than a periodic box length in one "
                                       "step: the time step is far too large")
        if err == PYC_NONFINITE:
            raise NonFiniteState(done, "non-finite position")
        _check(err)
        return done

    # -- observables (user order where per particle) -----------------------

    def positions(self):
        """float64 (n, 2) copy of the positions in the user's particle order."""
        return self.x[self.inv_arr[:self.s.n]]

    def velocities(self):
        """float64 (n, 2) copy of the velocities in the user's particle order."""
        return self.v[self.inv_arr[:self.s.n]]

    def angles(self):
        """float64 (n,) copy of the angles [rad] in the user's order; None without friction."""
        if not self.s.has_friction:
            return None
        return self._spin_arrays[1][:self.s.n][self.inv_arr[:self.s.n]]

    def angular_velocities(self):
        """float64 (n,) copy of the angular velocities [rad/s, counter-clockwise]
        in the user's order; None without friction."""
        if not self.s.has_friction:
            return None
        return self._spin_arrays[0][:self.s.n][self.inv_arr[:self.s.n]]

    def torques(self):
        """float64 (n,) copy of the torques [N m] of the last force evaluation,
        in the user's order; None without friction."""
        if not self.s.has_friction:
            return None
        return self._spin_arrays[2][:self.s.n][self.inv_arr[:self.s.n]]

    def wall_history(self):
        """float64 (n, 4, 2) copy of the wall contacts' tangential displacements
        [m] (left, right, bottom, top), by user id; None without friction."""
        if not self.s.has_friction:
            return None
        return self._spin_arrays[4][:8 * self.s.n].reshape(self.s.n, 4, 2).copy()

    def segment_history(self):
        """The segment contacts' history by user ids: (start int64 (n+1,),
        segment int32 (E,), xi float64 (E, 2)), user u's contacts at
        start[u]:start[u+1] in file order, as of the last force pass that
        advanced them; None without friction or segments.  (For tests.)"""
        cdef int64_t n = self.s.n, u, q, e = 0, S = self.s.sslots
        if not self.seg_hist_ready:
            return None
        start = np.zeros(n + 1, dtype=np.int64)
        for u in range(n):
            start[u + 1] = start[u] + self.s.sn[u]
        seg = np.zeros(start[n], dtype=np.int32)
        xi = np.zeros((start[n], 2), dtype=np.float64)
        for u in range(n):
            for q in range(self.s.sn[u]):
                seg[e] = self.s.sidx[u * S + q]
                xi[e, 0] = self.s.sxi[2 * (u * S + q)]
                xi[e, 1] = self.s.sxi[2 * (u * S + q) + 1]
                e += 1
        return start, seg, xi

    @property
    def segment_slots(self):
        """The segment contacts each disc has room for (0 without friction or segments)."""
        return int(self.s.sslots)

    def pair_history(self):
        """The pair contact history by user ids: (start int64 (n+1,), partner int32 (E,),
        xi float64 (E, 2)), user u's row at start[u]:start[u+1] in ascending
        partner id, as of the last list build and force pass (every neighbour
        entry, zero out of contact); None without friction.  (For tests: a
        copy made entry by entry.)"""
        cdef int64_t n = self.s.n, u, k, e = 0
        if not self.s.has_friction:
            return None
        rows = [self._user_row(u) for u in range(n)]
        start = np.zeros(n + 1, dtype=np.int64)
        for u in range(n):
            start[u + 1] = start[u] + (rows[u][1] - rows[u][0])
        pid = np.zeros(start[n], dtype=np.int32)
        xi = np.zeros((start[n], 2), dtype=np.float64)
        for u in range(n):
            for k in range(rows[u][0], rows[u][1]):
                pid[e] = self.hist.pid[k]
                xi[e, 0] = self.hist.xi[2 * k]
                xi[e, 1] = self.hist.xi[2 * k + 1]
                e += 1
        return start, pid, xi

    def _user_row(self, int64_t u):
        """(begin, end) of user u's pair history row in hist.pid / hist.xi."""
        cdef int64_t i
        if self.hist.same_order:
            i = self.inv_arr[u]
            return self.hist.mstart[i], self.hist.mstart[i + 1]
        return self.hist.ubeg[u], self.hist.uend[u]

    def friction_energy(self):
        """(rotational kinetic, tangential springs) energies [J], in fixed chunks of
        user ids (as energy(), which includes them); (0.0, 0.0) without friction."""
        cdef int64_t c
        cdef double er = 0.0, et = 0.0
        cdef double a[ENERGY_CHUNKS]
        cdef double b[ENERGY_CHUNKS]
        cdef int err
        if self.s.n == 0 or not self.s.has_friction:
            return 0.0, 0.0
        with nogil:
            err = self._ensure_list()
            if err == PYC_OK:
                compute_friction_energy(&self.s, &self.nl, ENERGY_CHUNKS, a, b, self.nt_eff)
                for c in range(ENERGY_CHUNKS):
                    er += a[c]
                    et += b[c]
        _check(err)
        return er, et

    def images(self):
        """int64 (n, 2): periodic box lengths crossed, in the user's particle order."""
        return self.img_arr[self.inv_arr[:self.s.n]]

    def energy(self):
        """(kinetic, potential, contacts, max_overlap) of the current state.

        Summed over ENERGY_CHUNKS fixed chunks of user ids, each in user order,
        then the chunks in order: the same bits for any thread count and
        memory order, with no per-particle buffers."""
        cdef int64_t n = self.s.n, c, nc = 0
        cdef double ek = 0.0, ep = 0.0, mo = 0.0
        cdef double a[ENERGY_CHUNKS]
        cdef double b[ENERGY_CHUNKS]
        cdef double d[ENERGY_CHUNKS]
        cdef int64_t k[ENERGY_CHUNKS]
        cdef int err
        if n == 0:
            return 0.0, 0.0, 0, 0.0
        interrupt_arm()
        with nogil:
            err = self._ensure_list()
            if err == PYC_OK:
                compute_energy(&self.s, &self.nl, ENERGY_CHUNKS, a, b, k, d, self.nt_eff)
                for c in range(ENERGY_CHUNKS):
                    ek += a[c]
                    ep += b[c]
                    nc += k[c]
                    if d[c] > mo:
                        mo = d[c]
        interrupt_disarm()
        raise_pending(err)
        _check(err)
        if self.s.has_friction:
            er, et = self.friction_energy()
            ek += er
            ep += et
        return ek, ep, int(nc), mo

    def tangential_forces(self):
        """The tangential forces of the touching pairs (friction only, else
        None): (pairs int64 (P, 2) i < j as contact_pairs gives them, force
        float64 (P, 2) [N] the tangential force on disc i from j, point
        float64 (P, 2) [m] the contact point x_i - ((r_i + H/2) - delta/2) n), the
        force from each contact's stored history at the current state,
        evaluated without advancing it."""
        if not self.s.has_friction:
            return None
        if self.s.n == 0 or not self.s.has_contact:
            return np.zeros((0, 2), np.int64), np.zeros((0, 2)), np.zeros((0, 2))
        counts = self._contact_starts()
        cdef int64_t[::1] cv = counts
        cdef int64_t n = self.s.n
        pairs = np.empty((cv[n] + 1, 2), dtype=np.int64)
        vals = np.empty((cv[n] + 1, 4), dtype=np.float64)
        cdef int64_t[:, ::1] o = pairs
        cdef double[:, ::1] ov = vals
        with nogil:
            tangential_fill(&self.s, &self.nl, &cv[0], &o[0, 0], &ov[0, 0], self.nt_eff)
        pairs, vals = pairs[:cv[n]], vals[:cv[n]]
        order = np.lexsort((pairs[:, 1], pairs[:, 0]))
        return pairs[order], vals[order, :2].copy(), vals[order, 2:].copy()

    def static_tangential_forces(self):
        """The tangential forces of the discs' contacts with box walls and
        segments (friction only, else None): (discs int64 (Q,) user ids
        ascending, bodies int64 (Q,): -1 .. -4 the box walls left, right,
        bottom, top, >= 0 a segment's index in file order, in that order for
        each disc; force float64 (Q, 2) [N] on the disc; point float64 (Q, 2)
        [m] the contact point x_i - r_i n, n the unit normal from the body to
        the disc's centre), from each contact's stored history at the
        current state, evaluated without advancing it.  Fixed discs have none."""
        if not self.s.has_friction:
            return None
        cdef int64_t n = self.s.n
        counts = np.zeros(n + 1, dtype=np.int64)
        cdef int64_t[::1] cv = counts
        if n:
            with nogil:
                static_tangential_counts(&self.s, &cv[1], self.nt_eff)
                _counts_to_starts(&cv[0], n)
        bodies = np.empty(cv[n] + 1, dtype=np.int64)
        vals = np.empty((cv[n] + 1, 4), dtype=np.float64)
        cdef int64_t[::1] bv = bodies
        cdef double[:, ::1] ov = vals
        if n:
            with nogil:
                static_tangential_fill(&self.s, &cv[0], &bv[0], &ov[0, 0], self.nt_eff)
        discs = np.repeat(self.ids_arr[:n].astype(np.int64), np.diff(counts))
        bodies, vals = bodies[:cv[n]], vals[:cv[n]]
        order = np.argsort(discs, kind="stable")
        return (discs[order], bodies[order], vals[order, :2].copy(), vals[order, 2:].copy())

    def _contact_starts(self):
        """int64 (n + 1,): where each memory row's contacts (j > i by user id)
        start in the pair list (an exclusive scan of the counts), the list
        brought up to date first."""
        cdef int64_t n = self.s.n
        cdef int err
        interrupt_arm()
        with nogil:
            err = self._ensure_list()
        interrupt_disarm()
        raise_pending(err)
        _check(err)
        counts = np.zeros(n + 1, dtype=np.int64)
        cdef int64_t[::1] cv = counts
        with nogil:
            contact_counts(&self.s, &self.nl, &cv[1], self.nt_eff)
            _counts_to_starts(&cv[0], n)
        return counts

    def contact_pairs(self):
        """int64 (P, 2): pairs i < j in contact now, rows sorted lexicographically."""
        cdef int64_t n = self.s.n
        if n == 0 or not self.s.has_contact:
            return np.zeros((0, 2), dtype=np.int64)
        counts = self._contact_starts()
        cdef int64_t[::1] cv = counts
        out = np.empty((cv[n] + 1, 2), dtype=np.int64)
        cdef int64_t[:, ::1] o = out
        with nogil:
            contact_fill(&self.s, &self.nl, &cv[0], &o[0, 0], self.nt_eff)
        out = out[:cv[n]]
        # rows hold user ids (first < second); sort them lexicographically
        return out[np.lexsort((out[:, 1], out[:, 0]))]

    def cells(self):
        """The hash behind the current neighbour list (see pycollide.frames.CellInfo),
        member and order ids in the user's numbering; None without contacts."""
        cdef int err
        if not self.s.has_contact or self.s.n == 0:
            return None
        interrupt_arm()
        with nogil:
            err = self._ensure_list()
        interrupt_disarm()
        raise_pending(err)
        _check(err)
        # cells as hashed: from the positions of the last list build
        levels = grid_snapshot(&self.g, self.nl.xref)
        for lev in levels:
            lev["members"] = self.ids_arr[lev["members"]].astype(np.int64)
            lev["order"] = self.ids_arr[lev["order"]].astype(np.int64)
        return levels

    property builds:
        """How many times the neighbour list was rebuilt from the hash."""
        def __get__(self):
            return self.nl.builds

    def cg_stats(self):
        """The implicit methods' iterations (implicit-euler and implicit-linear).

        CG: "last" the iterations of the last step (all its solves), "total",
        "max" the most in one solve, "max_step" the most in one step,
        "unconverged" solves that hit the cap, "residual" the last solve's
        relative residual, "solves".  Newton (implicit-euler; 0 for
        implicit-linear): "newton_last", "newton_total", "newton_max"
        (iterations: solves per step), "newton_unconverged" (steps that
        stopped before the tolerance: the cap or a failed line search),
        "line_search_failures", "backtracks" (halvings), "inner_builds" (list
        rebuilds at iterates), "step_norm" (max |dx| of the last iteration,
        length units), "newton_tol" (its bound, length units).  "steps": the
        implicit steps taken."""
        cdef ImplicitWork *w = &self.iw
        keys = ("last", "total", "max", "max_step", "unconverged", "residual", "solves",
                "newton_last", "newton_total", "newton_max", "newton_unconverged",
                "line_search_failures", "backtracks", "inner_builds", "step_norm", "newton_tol",
                "steps")
        if not self.iw_ready:
            out = dict.fromkeys(keys, 0)
            out["residual"] = out["step_norm"] = 0.0
            out["newton_tol"] = self.newton_tol * self.r_min
            return out
        return dict(zip(keys, (w.step_cg, w.total_iters, w.max_iters, w.step_cg_max,
                               w.unconverged, w.last_residual, w.solves, w.newton_last,
                               w.newton_total, w.newton_max, w.newton_unconverged,
                               w.ls_failures, w.backtracks, w.inner_builds, w.last_step,
                               self.newton_tol * self.r_min, w.steps)))

    def timers(self):
        """Seconds spent so far (list: list checks and builds, reorders included;
        force; integrate; hash, search and check: the list's parts; reorder),
        counts (builds, force_evals, kept: Verlet triggers answered without a
        rebuild, reorders) and the list now (skin, length units)."""
        return {"list": self.t_list, "force": self.t_force, "integrate": self.t_integrate,
                "hash": self.nl.t_hash, "search": self.nl.t_search, "check": self.nl.t_check,
                "reorder": self.t_reorder,
                "builds": self.nl.builds, "force_evals": self.force_evals,
                "kept": self.nl.kept,
                "reorders": self.reorders, "skin": self.skin,
                # neighbour entries in the list now, and the array's room for them
                "list_entries": self.nl.start[self.s.n] if self.nl.valid else 0,
                "list_capacity": self.nl.capacity,
                # the last build's search work: bucket entries examined + cells looked up
                "search_work": self.nl.work}


# the automatic skin's constants (_skin.pxd), for tests and diagnostics
SKIN_CLIMB = {"window": AUTO_WINDOW, "rungs": AUTO_RUNGS, "forget": AUTO_FORGET,
              "cost_entry": COST_ENTRY, "cost_visit": COST_VISIT, "cost_build": COST_BUILD}


cdef class SkinTuner:
    """The engine's automatic skin (_skin.pxd) driven by counts given from
    Python, to test the hill climb on made-up windows.

    SkinTuner(skin0, skin_min, skin_max, n): the ladder skin0 x 1.25^k
    (length units) within skin_min..skin_max, for n discs.  The first window
    is not rated, as in the engine (there it holds the list's first build).
    """
    cdef SkinClimb c
    cdef int64_t n, steps, builds

    def __init__(self, double skin0, double skin_min, double skin_max, int64_t n=1):
        climb_init(&self.c, skin0, skin_min, skin_max)
        self.n = n
        self.steps = 0
        self.builds = 0

    def window(self, int64_t entries, int64_t work, int64_t builds, int64_t steps):
        """Close one window: `builds` list builds over `steps` steps, with
        `entries` list entries and `work` search work summed over its builds.
        Returns the skin (float) chosen for the next window."""
        if entries < 0 or work < 0 or builds < 0 or steps < 0:
            raise ValueError("window counts must be >= 0")
        climb_add_build(&self.c, entries, work)
        self.steps += steps
        self.builds += builds
        climb_window(&self.c, self.steps, self.builds, self.n)
        return self.skin

    def skins(self, windows):
        """window() over a sequence of (entries, work, builds, steps): the list of skins chosen."""
        return [self.window(*w) for w in windows]

    @property
    def skin(self):
        """The skin of the rung now (length units)."""
        return climb_rung_skin(&self.c, self.c.rung)

    @property
    def rung(self):
        """The rung now: skin = skin0 x 1.25^rung."""
        return self.c.rung

    @property
    def windows(self):
        """How many windows were rated."""
        return self.c.windows

    def cost(self, int k):
        """The modelled cost of rung k (ns per disc and step), None if unrated."""
        if k < -AUTO_RUNGS or k > AUTO_RUNGS or self.c.cost[k + AUTO_RUNGS] < 0.0:
            return None
        return self.c.cost[k + AUTO_RUNGS]
