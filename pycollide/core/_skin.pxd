# The automatic Verlet skin: a hill climb on a ladder of skins, rated by a
# model of the work per step.  Plain C state and inline nogil functions,
# compiled into the module that cimports them (the engine, _integrate), so
# that no call crosses a module.
#
# One window is AUTO_WINDOW list builds.  The engine adds each build's list
# entries and search work (climb_add_build) and, at the first rebuild past a
# full window (climb_due), closes it (climb_window): the window's cost is
# put on its rung, and the climb picks the next rung, whose skin
# (climb_rung_skin) the list then uses.  The window's inputs are counts that
# follow from the trajectory alone, so the skins chosen are the same on any
# number of threads and however busy the machine.
from libc.math cimport pow
from libc.stdint cimport int64_t

cdef enum:
    AUTO_WINDOW = 4     # list builds per measurement window
    AUTO_RUNGS = 16     # the ladder: skin0 x 1.25^k, |k| <= AUTO_RUNGS
    AUTO_FORGET = 32    # rated windows after which the other rungs' costs are forgotten
    AUTO_NRUNGS = 2 * AUTO_RUNGS + 1

# The cost model (climb_window), ns per disc on the machine it was fitted on:
# the force pass per list entry and step; the search per unit of its work (a
# bucket entry examined or a cell looked up: NList.work); a build's other
# work per disc (the hash).  Fitted to fixed-skin runs of the benchmark gas
# on one thread (skins 0.29-0.88 reach): at N = 1e5 and 1e6 the force pass
# grew 3.2 ns per entry, the search took 6.1 ns per unit of work (its fixed
# part, 9 cells a disc, cost a little less: the intercept is about 0), the
# hash 12-17 ns.  With these the 1:100 polydisperse scene of
# tools/bench_polydisperse.py settles on the skin a timed climb finds.
cdef extern from *:
    """
    #define PYC_SKIN_COST_ENTRY 3.2
    #define PYC_SKIN_COST_VISIT 6.1
    #define PYC_SKIN_COST_BUILD 15.0
    """
    const double COST_ENTRY "PYC_SKIN_COST_ENTRY"
    const double COST_VISIT "PYC_SKIN_COST_VISIT"
    const double COST_BUILD "PYC_SKIN_COST_BUILD"


ctypedef struct SkinClimb:
    double skin0            # rung 0's skin (length units); <= 0: the climb never moves
    double skin_min         # the ladder's rungs lie within skin_min..skin_max
    double skin_max
    int rung                # the rung now, -AUTO_RUNGS..AUTO_RUNGS
    int dir                 # +1 / -1: the rung now was reached from rung - dir
    int64_t windows         # windows rated so far
    double cost[AUTO_NRUNGS]    # modelled ns per disc and step of rung k at [k + AUTO_RUNGS]; -1: none
    # the window open now: its builds' entries and search work summed, and
    # the engine's step and build counters when it opened
    double win_entries
    double win_work
    int64_t win_steps0
    int64_t win_builds0


cdef inline void climb_init(SkinClimb *c, double skin0, double skin_min,
                            double skin_max) noexcept nogil:
    """Rung 0 (skin0), heading up, nothing rated, a window open from step 0
    and build 0 (the first window, which holds the list's first build, is
    not rated)."""
    cdef int k
    c.skin0 = skin0
    c.skin_min = skin_min
    c.skin_max = skin_max
    c.rung = 0
    c.dir = 1
    c.windows = 0
    for k in range(AUTO_NRUNGS):
        c.cost[k] = -1.0
    c.win_entries = 0.0
    c.win_work = 0.0
    c.win_steps0 = 0
    c.win_builds0 = 0


cdef inline double climb_rung_skin(const SkinClimb *c, int k) noexcept nogil:
    """The skin of rung k: skin0 x 1.25^k."""
    return c.skin0 * pow(1.25, k)


cdef inline int climb_rung_ok(const SkinClimb *c, int k) noexcept nogil:
    """Rung k is on the ladder and its skin within skin_min..skin_max (up to
    a relative 1e-12, so that rounding keeps the end rungs)."""
    cdef double sk
    if k < -AUTO_RUNGS or k > AUTO_RUNGS:
        return 0
    sk = climb_rung_skin(c, k)
    return sk >= c.skin_min * (1.0 - 1e-12) and sk <= c.skin_max * (1.0 + 1e-12)


cdef inline void climb_add_build(SkinClimb *c, int64_t entries, int64_t work) noexcept nogil:
    """One list build of the open window: its entries and its search work."""
    c.win_entries += <double>entries
    c.win_work += <double>work


cdef inline int climb_due(const SkinClimb *c, int64_t builds) noexcept nogil:
    """The open window is full (the engine's build counter is `builds`)."""
    return builds >= c.win_builds0 + AUTO_WINDOW


cdef inline int climb_window(SkinClimb *c, int64_t steps_run, int64_t builds,
                             int64_t n) noexcept nogil:
    """Close the open window, at the engine's step counter steps_run and
    build counter builds (n discs), and open the next one.  Returns 1 when
    the rung changed (its skin: climb_rung_skin(c, c.rung)), else 0.

    The window's cost per disc and step is
    COST_ENTRY * E + (COST_VISIT * W + COST_BUILD) * builds / steps, E the
    list entries and W the search work (entries examined + cells looked up)
    per disc of the window's builds; a window without steps or builds, the
    first window, skin0 <= 0 or n = 0 rate nothing.  The cost goes on the
    rung now, k, reached from k - dir.  The next rung is, in this order of
    preference: k - dir when that rung is rated and k is dearer (back); k + dir
    when unrated (onwards: cheaper, or no comparison yet); k - dir when
    unrated; else the cheapest of k and its rated neighbours (at a minimum
    the rung stays; a tie keeps the earlier of k, k - 1, k + 1).  Only rungs
    that climb_rung_ok are candidates.  Every AUTO_FORGET rated windows, the
    other rungs' costs are forgotten before this one's is put down (the best
    skin moves as a run heats or cools).

    The weights are the fitted machine's costs on the benchmark gas; the
    optimum is flat (the gas at N = 1e5: within 5 % from 0.36 to 0.70
    reach), so a machine with other costs loses little.  The skin changes
    only speed: rows are sorted and tested against the exact contact
    condition, so results are bitwise the same for any skin."""
    cdef double cost, e, w
    cdef int64_t steps = steps_run - c.win_steps0
    cdef int64_t nb = builds - c.win_builds0
    cdef int k = c.rung, nxt, d, j
    cdef int changed = 0
    if steps > 0 and nb > 0 and c.win_builds0 > 0 and c.skin0 > 0.0 and n > 0:
        e = c.win_entries / (<double>nb * <double>n)
        w = c.win_work / (<double>nb * <double>n)
        cost = COST_ENTRY * e + (COST_VISIT * w + COST_BUILD) * (<double>nb / steps)
        c.windows += 1
        if c.windows % AUTO_FORGET == 0:
            for j in range(AUTO_NRUNGS):
                c.cost[j] = -1.0
        c.cost[k + AUTO_RUNGS] = cost
        d = c.dir
        nxt = k
        if (climb_rung_ok(c, k - d) and c.cost[k - d + AUTO_RUNGS] >= 0.0
                and c.cost[k + AUTO_RUNGS] > c.cost[k - d + AUTO_RUNGS]):
            nxt = k - d             # dearer than where it came from: back
        elif climb_rung_ok(c, k + d) and c.cost[k + d + AUTO_RUNGS] < 0.0:
            nxt = k + d             # cheaper (or no comparison yet): onwards
        elif climb_rung_ok(c, k - d) and c.cost[k - d + AUTO_RUNGS] < 0.0:
            nxt = k - d
        else:
            for j in range(-1, 2, 2):
                if (climb_rung_ok(c, k + j) and c.cost[k + j + AUTO_RUNGS]
                        < c.cost[nxt + AUTO_RUNGS]):
                    nxt = k + j
        if nxt != k:
            c.dir = 1 if nxt > k else -1
            c.rung = nxt
            changed = 1
    c.win_entries = 0.0
    c.win_work = 0.0
    c.win_steps0 = steps_run
    c.win_builds0 = builds
    return changed
