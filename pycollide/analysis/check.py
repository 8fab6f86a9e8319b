"""``pycollide check``: a stability and extreme-case report to read before a long run.

:func:`check_scene` looks at a scene without running it and returns a
:class:`CheckReport`: the numbers (``notes``) and the ``problems`` found, each
with a stable short code and a concrete fix.  ``pycollide simulate`` runs it
first and refuses an unsafe scene unless ``--force`` is given; the run-time
guard (:mod:`pycollide.analysis.guard`, re-exported here as
:class:`RunGuard`) then watches the written frames.  The stable steps come
from :mod:`pycollide.analysis.stability`.

The bounds, and why, are in ``docs/check.md``.  In short, for a contact of
stiffness K between discs of masses m_i, m_j the relative motion is a spring
of frequency omega = sqrt(K / m_eff), m_eff = m_i m_j / (m_i + m_j), damping
ratio zeta = C / (2 sqrt(K m_eff)); a wall is the same spring with
m_eff = m_i.  The stiffest spring of a scene is the lightest pair (the two
lightest movable discs, or the lightest movable disc against a fixed one) and
the lightest disc against a wall.  The stable time step of each explicit
integrator is the largest h for which its one-step map of the damped linear
spring has spectral radius <= 1 (:func:`stable_dt`): 2/omega for
symplectic-euler and velocity-verlet without damping, a little less with
damping, and none at all for explicit-euler without damping (C / K in the
underdamped case with damping).

Problem codes (severity ``error`` makes the scene unsafe, exit 1;
``warning`` is reported but the scene stays safe, exit 0); :data:`CHECKS`
maps each to its function ``(scene, context) -> list[Problem]``, which reads
the measurements taken once per scene (``_measure``):

=====================  ========  =============================================
code                   severity  condition
=====================  ========  =============================================
``stiffness``          error     dt >= the stable bound of the integrator
``steps-per-contact``  warning   contact time / dt < 20 (stable, but coarse);
                       error     < 5 for the explicit integrators (collisions
                                 no longer keep their energy, measured)
``tunnelling``         error     a disc moves more than r_min / 2 in one step,
                                 or the fastest impact overlaps by more than
                                 r_min / 2 (contacts too soft for the speed)
``overlap``            error     an initial overlap deeper than 10 % of the
                                 smaller radius (pairs and walls)
``precision``          error     ulp(largest coordinate) / 2 is more than 1e-3
                                 of the smallest motion per step or overlap
``crowding``           warning   the fullest hash bucket holds > 64 discs
``radius-ratio``       warning   r_max / r_min > 10
``segment-outside``    warning   a segment wall no disc can reach: wholly
                                 outside the walled box
``overflow``           error     a quantity of the run leaves float64's range
                                 (over 1e-6 of the largest float64: a speed
                                 after one step, the energies, the positions
                                 the run reaches, K / m_eff); the other checks
                                 are skipped, their numbers would be inf
``clock``              error     dt cannot advance time: dt is subnormal, the
                                 duration steps x dt overflows, or t + dt == t
                                 at the run's end
``extent``             error     the spatial hash cannot be built for these
                                 positions (they span too many cells)
=====================  ========  =============================================

Every measurement is total: it runs under ``np.errstate(all="ignore")``, squares
and exponentials go through helpers that give inf instead of raising, and a
value float64 cannot hold is reported as ``overflow`` or ``clock``, never raised.

A segment wall is a wall of its own stiffness: its spring (the stiffest
segment, lightest disc) joins the stiffness and steps-per-contact checks, its
impact overlap the tunnelling check, and discs overlapping a segment at the
start the overlap check.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..core.integrators import INTEGRATORS as INTEGRATOR_RECORDS
from ..scene import INTEGRATORS, Scene
from ._text import _floor_sig, _g
from .guard import RunGuard, _drop_along_gravity
from .stability import Spring as _Spring, _radius, _two, governing_map, stable_dt, stable_step
from .stability import frictional as _frictional
from .stability import segment_springs as _segment_springs
from .stability import tangential_springs as _tangential_springs
from .stability import springs as _springs

__all__ = ["Problem", "CheckReport", "check_scene", "stable_dt", "stable_step", "RunGuard",
           "CODES", "CHECKS"]

CODES = ("stiffness", "steps-per-contact", "tunnelling", "overlap", "precision", "crowding",
         "radius-ratio", "segment-outside", "overflow", "clock", "extent")

# thresholds (docs/check.md explains each)
MIN_STEPS_PER_CONTACT = 20.0     # below: a warning (coarse)
MIN_STEPS_HARD = 5.0             # below, for the explicit integrators: an error
TUNNEL_FRACTION = 0.5          # of the smallest radius: travel per step, impact overlap
DEEP_OVERLAP = 0.1             # of the smaller radius of the pair (of the disc, for walls)
PRECISION_LIMIT = 1e-3         # ulp/2 against the smallest motion per step / overlap scale
CROWDED_BUCKET = 64            # discs in the fullest hash bucket
RADIUS_RATIO = 10.0
FLOAT_MAX = float(np.finfo(np.float64).max)
SMALLEST_NORMAL = float(np.finfo(np.float64).tiny)
# a quantity above this is out of float64's range: the run adds, squares and sums
# what the check measures, so it needs headroom below FLOAT_MAX (1.8e302)
RANGE_LIMIT = 1e-6 * FLOAT_MAX

EXPLICIT = tuple(i.name for i in INTEGRATOR_RECORDS.values() if i.explicit)


# ----------------------------------------------------------------------------- report types

@dataclass
class Problem:
    """One finding: a stable short ``code`` (see :data:`CODES`), what is wrong with the
    numbers (``message``), a concrete ``fix``, and ``severity`` ``"error"`` (unsafe) or
    ``"warning"`` (reported, still safe)."""

    code: str
    message: str
    fix: str
    severity: str = "error"


@dataclass
class CheckReport:
    """What :func:`check_scene` found.  ``notes`` holds the numbers (stable keys, see
    :meth:`format`), ``problems`` the findings; the scene is ``safe`` when no problem is an
    error."""

    scene: Optional[str]
    integrator: str
    dt: float
    problems: list = field(default_factory=list)
    notes: dict = field(default_factory=dict)

    @property
    def safe(self) -> bool:
        return not any(p.severity == "error" for p in self.problems)

    @property
    def codes(self) -> list:
        """The distinct problem codes, in report order."""
        seen = []
        for p in self.problems:
            if p.code not in seen:
                seen.append(p.code)
        return seen

    @property
    def errors(self) -> list:
        return [p for p in self.problems if p.severity == "error"]

    @property
    def warnings(self) -> list:
        return [p for p in self.problems if p.severity != "error"]

    def to_dict(self) -> dict:
        return {"scene": self.scene, "integrator": self.integrator, "dt": self.dt,
                "safe": self.safe, "notes": _jsonable(self.notes),
                "problems": [vars(p).copy() for p in self.problems]}

    def format(self) -> str:
        return _format(self)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    return obj


# ----------------------------------------------------------------------------- helpers

def _sq(x: float) -> float:
    """x * x: inf past float64's range (Python's ``x ** 2`` raises OverflowError)."""
    x = float(x)
    return x * x


def _times(a, b):
    """a * b elementwise with 0 * inf = 0 (no motion gives no overlap, however soft)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return np.where((a == 0) | (b == 0), 0.0, a * b)


def _harmonic_array(m: np.ndarray, big: float) -> np.ndarray:
    """m big / (m + big) per element (float64), without overflow to nan or underflow
    to 0 (the plain formula where it is finite and positive)."""
    plain = m * big / (m + big)
    safe = np.maximum(m / (1.0 + m / big), 5e-324)
    return np.where(np.isfinite(plain) & (plain > 0), plain, safe)


def _finite_g(x: float) -> str:
    """_g(x), or 'beyond float64 (> 1.8e+308)' for inf."""
    return _g(x) if math.isfinite(x) else "beyond float64 (> 1.8e+308)"


def _implicit_available() -> bool:
    from ..core import _integrate

    return "implicit-euler" in _integrate.INTEGRATOR_CODES


def _hash_levels(scene: Scene, nthreads: int, notes: dict) -> list:
    """Occupancy of the spatial hash the kernels build for these positions: one dict per
    radius class (cell [length], discs, occupied_cells, mean/max_per_cell, worst_bucket,
    buckets).  A hash that cannot be built puts its error in ``notes["hash_error"]`` and
    gives []."""
    from ..core import _hash

    x = np.ascontiguousarray(scene.positions)
    box = tuple(scene.periodic) if scene.periodic is not None else None
    try:
        snaps = _hash.hash_cells(x, np.ascontiguousarray(scene.radii), scene.contact.thickness,
                                 box, nthreads)
    except (FloatingPointError, MemoryError) as e:
        notes["hash_error"] = str(e)
        return []
    out = []
    for snap in snaps:
        cx, cy = np.asarray(snap["cx"]), np.asarray(snap["cy"])
        if len(cx) == 0:
            continue
        cx, cy = cx - cx.min(), cy - cy.min()
        span = int(cy.max()) + 1
        if int(cx.max()) < (1 << 62) // span:      # one int64 key per cell
            _, per_cell = np.unique(cx * span + cy, return_counts=True)
        else:
            _, per_cell = np.unique(np.stack([cx, cy], axis=1), axis=0, return_counts=True)
        per_bucket = np.bincount(np.asarray(snap["bucket"]))
        out.append({"cell": float(snap["size"][0]), "discs": int(len(cx)),
                    "occupied_cells": int(len(per_cell)),
                    "mean_per_cell": float(per_cell.mean()), "max_per_cell": int(per_cell.max()),
                    "worst_bucket": int(per_bucket.max()), "buckets": int(snap["nbuckets"])})
    return out


# the hash's search costs (r_max / r_min)^2 per large disc: a small scene with a wide size
# range gets its touching pairs from all n (n - 1) / 2 distances instead
DIRECT_PAIRS_N = 1024
DIRECT_PAIRS_RATIO = 1e3


def _touching_pairs_direct(x: np.ndarray, r: np.ndarray, H: float, box) -> np.ndarray:
    """find_pairs' answer from every pair: int64 (P, 2), i < j, rows sorted, for discs
    with d_ij < r_i + r_j + H (minimum image in a periodic box (xmin, ymin, xmax, ymax))."""
    i, j = np.triu_indices(len(r), 1)
    d = x[i] - x[j]
    if box is not None:
        L = np.array([box[2] - box[0], box[3] - box[1]])
        d = d - L * np.rint(d / L)
    touch = np.hypot(d[:, 0], d[:, 1]) < r[i] + r[j] + H
    return np.stack([i[touch], j[touch]], axis=1).astype(np.int64)


# ----------------------------------------------------------------------------- the measurements

@dataclass
class _Context:
    """The quantities the checks share, measured once per scene by :func:`_measure`.

    Every number a report shows is also written to ``notes`` (in the order the JSON
    report lists them); the fields hold what the checks need besides.  Lengths in the
    scene's length unit, speeds in length / s, masses in its mass unit.
    """

    scene: Scene
    notes: dict
    nthreads: int
    movable: np.ndarray                 # bool (N,)
    speed: np.ndarray                   # float64 (N,), 0 for fixed discs
    r_min: float                        # smallest radius (all discs)
    r_min_mov: float                    # smallest radius of a movable disc
    implicit_fix: str = ""              # " or implicit-euler" when it is in this build
    # springs: the stiffest (lightest) and softest (heaviest) of each kind, None if absent
    pair_light: Optional[_Spring] = None
    pair_heavy: Optional[_Spring] = None
    wall_light: Optional[_Spring] = None
    wall_heavy: Optional[_Spring] = None
    segment_light: Optional[_Spring] = None           # the stiffest segment's
    segment_heavy: Optional[_Spring] = None
    springs: list = field(default_factory=list)      # [pair_light, wall_light, segment_light], those present
    # speeds: the two largest, and what gravity adds (to every speed, to relative speeds)
    v1: float = 0.0
    v2: float = 0.0
    dv_g: float = 0.0
    dv_rel: float = 0.0
    # tunnelling: one sentence and one fix per way a disc gets through
    tunnel: list = field(default_factory=list)       # [(message, fix)]
    # initial overlaps
    n_deep: int = 0
    deep_launch: float = 0.0            # speed the deepest overlap releases
    # the hash, one dict per radius class (see _hash_levels)
    levels: list = field(default_factory=list)
    # which spring a problem is about: id(problem) -> index in springs
    spring_of: dict = field(default_factory=dict)
    # float64's range: one (message, fix) per quantity that leaves it, per way time stalls
    overflow: list = field(default_factory=list)
    clock: list = field(default_factory=list)
    extent_error: str = ""               # the hash's refusal, when it cannot be built


def _measure(scene: Scene, nthreads: int, notes: dict) -> Optional[_Context]:
    """Every measurement of the scene, into ``notes`` and the context; None when no disc
    moves (nothing to check)."""
    dt = scene.dt
    n = scene.n
    movable = ~scene.fixed
    nm = int(movable.sum())
    notes.update(particles=n, movable=nm, fixed=n - nm, integrator=scene.integrator, dt=dt,
                 steps=scene.steps, duration=scene.steps * dt,
                 implicit_available=_implicit_available())
    if nm == 0:
        notes["nothing_moves"] = True
        return None
    v, r = scene.velocities, scene.radii
    speed = np.hypot(v[:, 0], v[:, 1])
    speed[~movable] = 0.0          # fixed discs never move, whatever the file says
    r_min, r_max = float(r.min()), float(r.max())
    notes.update(r_min=r_min, r_max=r_max, radius_ratio=r_max / r_min)
    ctx = _Context(scene, notes, nthreads, movable, speed, r_min, float(r[movable].min()),
                   # (implicit-euler refuses segment walls and friction: not a fix there)
                   " or implicit-euler" if notes["implicit_available"]
                   and scene.segments is None and scene.friction is None else "")
    _measure_springs(ctx)
    _measure_clock(ctx)
    _measure_range(ctx)
    if ctx.overflow:
        # the speeds, overlaps and precision would be inf or nan: float64's range first
        notes["out_of_range"] = True
        return ctx
    _measure_speeds(ctx)
    _measure_overlaps(ctx)
    _measure_hash(ctx)
    _measure_precision(ctx)
    return ctx


def _gravity_speedup(scene: Scene, movable: np.ndarray) -> float:
    """What gravity adds to a speed over the run: min(|g| T, sqrt(2 |g| h)), h the
    largest drop along g to a wall (|g| T without one)."""
    if scene.gravity is None:
        return 0.0
    gn = math.hypot(*scene.gravity)
    if not gn > 0:
        return 0.0
    T = scene.steps * scene.dt
    if not math.isfinite(gn):
        return math.inf
    drop = _drop_along_gravity(scene, scene.positions)
    dmax = float(drop[movable].max())
    return min(gn * T, math.sqrt(2.0 * gn * dmax)) if math.isfinite(dmax) else gn * T


def _measure_clock(ctx: _Context) -> None:
    """Whether dt advances time: dt normal, steps x dt finite, t + dt > t at the end."""
    scene, notes = ctx.scene, ctx.notes
    dt, steps = scene.dt, scene.steps
    T = steps * dt
    if dt < SMALLEST_NORMAL:
        ctx.clock.append((
            f"dt = {_g(dt)} is subnormal (under {_g(SMALLEST_NORMAL)}, the smallest normal "
            "float64): dt keeps fewer than 53 bits, and g dt, a dt and dt^2 round to a few "
            "or no bits",
            f"use dt >= {_g(SMALLEST_NORMAL * 1e8)}, or measure time in a smaller unit so "
            "that dt is a normal number"))
    if not math.isfinite(T):
        ctx.clock.append((
            f"the duration steps x dt = {steps} x {_g(dt)} overflows float64",
            f"use steps <= {_floor_sig(FLOAT_MAX / dt * 1e-6)} at this dt"))
    elif steps > 0 and T + dt == T:
        # the frames' times (step x dt) stop telling consecutive steps apart
        ok = 2 ** 52
        ctx.clock.append((
            f"at the run's end t = {_g(T)} s, t + dt == t in float64 (dt = {_g(dt)} is under "
            f"half the float64 spacing of t, {_g(float(np.spacing(T)))}): the times of "
            "consecutive steps are the same number",
            f"use steps <= {ok} (2^52) per run, or a larger dt"))
    notes["clock_ok"] = not ctx.clock


def _measure_range(ctx: _Context) -> None:
    """Every quantity the run computes that can leave float64's range (above RANGE_LIMIT):
    the springs' K / m_eff, speeds after one step and over the run, the energies, the
    positions the run reaches, the gravity force."""
    scene, notes, movable = ctx.scene, ctx.notes, ctx.movable
    dt = scene.dt
    T = scene.steps * dt
    m, x = scene.masses[movable], scene.positions
    over = ctx.overflow
    lim = RANGE_LIMIT
    for s in (ctx.pair_light, ctx.wall_light):
        if s is None:
            continue
        what = "contact K" if s.name == "pair" else "wall K"
        w2 = _sq(s.omega)
        if not w2 <= lim or not math.isfinite(s.zeta):
            bad = (f"K / m_eff = {_finite_g(w2)}" if not w2 <= lim
                   else f"the damping ratio C / (2 sqrt(K m_eff)) = {_finite_g(s.zeta)}")
            over.append((
                f"the {what} = {_g(s.K)} on m_eff = {_g(s.m_eff)} gives {bad}: the contact "
                "acceleration per unit overlap (or per unit speed) is out of float64's range",
                f"bring K / m_eff under {_g(lim)} (a softer {what}, heavier discs, or masses in a "
                "smaller unit)"))
    speed = ctx.speed[movable]
    v1 = float(speed.max())
    gn = math.hypot(*scene.gravity) if scene.gravity is not None else 0.0
    dv_g = _gravity_speedup(scene, movable)
    v_step = v1 + gn * dt
    notes.update(largest_speed_after_one_step=v_step)
    if not v_step <= lim:
        over.append((
            f"a speed after one step, |v| + |g| dt = {_g(v1)} + {_g(gn)} x {_g(dt)} = "
            f"{_finite_g(v_step)}, is out of float64's range (limit {_g(lim)})",
            "lower the speeds" + (" and gravity" if gn else "") + f" (|v| + |g| dt <= {_g(lim)}),"
            " or measure lengths in a larger unit"))
    elif not v1 + dv_g <= lim:
        over.append((
            f"gravity ({_g(gn)}) speeds discs up by {_finite_g(dv_g)} over the run "
            f"(T = {_g(T)} s): out of float64's range (limit {_g(lim)})",
            f"use steps <= {_floor_sig(lim / (gn * dt))} at this dt, or a weaker gravity"))
    # the energies at the start and the largest the run can give the discs
    v_run = speed + dv_g
    kinetic = float(np.sum(0.5 * m * v_run * v_run))
    notes.update(largest_kinetic_energy=kinetic)
    if not kinetic <= lim:
        k = int(np.argmax(m * v_run * v_run))
        over.append((
            f"the kinetic energy sum m v^2 / 2 {'over the run ' if dv_g else ''}is "
            f"{_finite_g(kinetic)} (disc {int(np.flatnonzero(movable)[k])}: m = {_g(float(m[k]))}, "
            f"v = {_g(float(v_run[k]))}), out of float64's range (limit {_g(lim)})",
            "lower the masses or speeds (masses or lengths in a smaller unit) so that "
            f"sum m v^2 / 2 <= {_g(lim)}"))
    # with friction the spins are stepped and in the energy: sum I w^2 / 2 (I = m r^2 / 2)
    # and the surface speed r |w| the contact velocity carries
    w0 = scene.angular_velocities
    if scene.friction is not None and w0 is not None and len(m):
        w = np.abs(np.asarray(w0, dtype=np.float64)[movable])
        r = scene.radii[movable]
        with np.errstate(all="ignore"):
            surface = r * w
            rotational = float(np.sum(0.25 * m * surface * surface))
        notes.update(largest_rotational_energy=rotational)
        if not (float(surface.max()) <= lim and rotational <= lim):
            k = int(np.argmax(np.nan_to_num(m * surface * surface, nan=math.inf)))
            over.append((
                f"the spins' energy sum I omega^2 / 2 is {_finite_g(rotational)} (disc "
                f"{int(np.flatnonzero(movable)[k])}: omega = {_g(float(w[k]))}, r = "
                f"{_g(float(r[k]))}, surface speed r omega = {_finite_g(float(surface[k]))}), "
                f"out of float64's range (limit {_g(lim)})",
                "lower the angular velocities (or the masses, or lengths in a smaller unit) so "
                f"that sum m r^2 omega^2 / 4 <= {_g(lim)}"))
    # the positions one step and the whole run can reach (walls and periodic boxes bound
    # them; one step can still jump past a wall)
    x_abs = float(np.abs(x).max())
    step_reach = x_abs + v_step * dt
    run_reach = x_abs + v1 * T + (0.5 * gn * T * T if gn else 0.0) if (v1 > 0 or gn) else x_abs
    bounded = scene.periodic is not None or (
        scene.walls is not None and all(math.isfinite(b) for b in scene.walls[:4]))
    notes.update(largest_reach=run_reach if not bounded else step_reach)
    if not step_reach <= FLOAT_MAX * 0.5:
        over.append((
            f"one step carries a disc to |x| = {_finite_g(step_reach)} (|x| {_g(x_abs)} + "
            f"(|v| + |g| dt) dt): out of float64's range",
            f"use dt <= {_floor_sig(math.sqrt(FLOAT_MAX * 1e-6 / max(v_step, 1e-300)))} "
            "or lower the speeds"))
    elif not bounded and not run_reach <= FLOAT_MAX * 0.5:
        over.append((
            f"the run carries discs to |x| ~ {_finite_g(run_reach)} (|x| + |v| T + |g| T^2 / 2,"
            f" T = {_g(T)} s): out of float64's range",
            "shorten the run (fewer steps or a smaller dt) or lower the speeds, or enclose "
            "the scene in walls or a periodic box"))
    if gn:
        force = float(m.max()) * gn
        if bounded:        # the box's largest coordinate bounds |x| over the run
            box = scene.periodic if scene.periodic is not None else scene.walls
            reach = max(abs(float(b)) for b in tuple(box)[:4])
        else:
            reach = run_reach
        potential = float(m.sum()) * gn * max(reach, x_abs)
        notes.update(largest_gravity_force=force, largest_gravity_energy=potential)
        if not (force <= lim and potential <= lim):
            over.append((
                f"gravity on these masses (|g| = {_g(gn)}, m up to {_g(float(m.max()))}) gives "
                f"a force m |g| = {_finite_g(force)} and an energy m |g| |x| up to "
                f"{_finite_g(potential)}: out of float64's range (limit {_g(lim)})",
                f"lower gravity or the masses (m |g| |x| <= {_g(lim)}), or measure masses in "
                "a larger unit"))
    for s in ctx.springs if scene.integrator in EXPLICIT else ():
        if (s.omega > 0 and stable_step(_map(scene, s), s.zeta) > 0.0
                and not stable_dt(_map(scene, s), s.omega, s.zeta) >= SMALLEST_NORMAL):
            bound = stable_dt(_map(scene, s), s.omega, s.zeta)
            over.append((
                f"{scene.integrator}'s stable dt for the {s.name} spring (omega = "
                f"{_g(s.omega)}, damping ratio {_g(s.zeta)}) is {_g(bound)}, under the smallest "
                f"normal float64 {_g(SMALLEST_NORMAL)}: no dt float64 can step is stable",
                "use " + (f"{ctx.implicit_fix[4:]}, or " if ctx.implicit_fix else "")
                + "a softer K or a smaller C (omega and zeta omega under 1e300)"))
    if scene.integrator == "implicit-euler":
        for s in ctx.springs:
            wdt = s.omega * dt
            if not _sq(wdt) <= lim:
                over.append((
                    f"implicit-euler's system matrix holds (omega dt)^2 = {_finite_g(_sq(wdt))} "
                    f"for the {s.name} spring (omega = {_g(s.omega)}): out of float64's range",
                    f"use dt <= {_floor_sig(math.sqrt(lim) / s.omega)}"))


def _restitution(zeta: float) -> float:
    # the linear spring-dashpot's normal restitution (0 when overdamped)
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta)) if zeta < 1.0 else 0.0


def _friction_regimes(scene: Scene, ctx: _Context) -> dict:
    """Where friction sticks and where it slides, in closed form (a disc, I = m r^2 / 2):
    on a slope of angle theta a disc rolls without slipping while tan(theta) < 3 MU and
    slides above; an impact at normal speed v_n with restitution e slides throughout
    (gross sliding: tangential speed after v_t - MU (1 + e) v_n) when v_t / v_n > 3 MU (1 + e);
    below, the slip stops inside the contact and the stretched tangential spring throws
    part of it back (no closed form).  With gravity, "slopes": the scene's own segments
    and box walls by their angle to the horizontal (gravity's normal), each rolling or
    sliding by that rule (slopes_of)."""
    wall_k = scene.walls.stiffness if scene.walls is not None else None
    mu, kt, ct, wkt = scene.friction.resolved(scene.contact, wall_k)
    normal = ctx.wall_light or ctx.segment_light or ctx.pair_light
    e = _restitution(normal.zeta) if normal is not None else 1.0
    return {"mu": mu, "KT": kt, "CT": ct, "wall_KT": wkt,
            "roll_below_deg": math.degrees(math.atan(3.0 * mu)),
            "restitution": e, "gross_sliding_above": 3.0 * mu * (1.0 + e),
            "restitution_of": normal.name if normal is not None else None,
            "slopes": slopes_of(scene, mu)}


def slopes_of(scene: Scene, mu: float) -> Optional[dict]:
    """The slopes of the scene's static bodies under gravity, for the friction report:
    None without gravity or with MU = 0 (no tangential force), else {"segments":
    (rolling, sliding, lowest, steepest) -- counts of the segments of nonzero length
    whose angle theta to gravity's horizontal has tan(theta) < 3 MU or not, and the
    angles' range [degrees] (None without such segments) --, "walls": [(side, theta,
    regime)] for each finite box wall that gravity presses discs onto (its inward
    normal against g: a ceiling under gravity down carries no weight and is left
    out)}."""
    g = scene.gravity
    if g is None or not mu > 0.0:
        return None
    gx, gy = float(g[0]), float(g[1])
    gn = math.hypot(gx, gy)
    if not (gn > 0.0 and math.isfinite(gn)):
        return None
    gx, gy = gx / gn, gy / gn                   # (a unit vector: no underflow below)

    def theta(dx, dy):
        # the angle between the direction (dx, dy) and gravity's horizontal, in degrees
        ln = np.hypot(dx, dy)
        with np.errstate(all="ignore"):
            c = np.clip(np.abs(dx / ln * gx + dy / ln * gy), 0.0, 1.0)
        return np.degrees(np.arcsin(c))

    limit = math.degrees(math.atan(3.0 * mu))
    out = {"segments": None, "walls": []}
    if scene.segments is not None and len(scene.segments):
        sg = np.asarray(scene.segments, dtype=np.float64)
        dx, dy = sg[:, 2] - sg[:, 0], sg[:, 3] - sg[:, 1]
        line = (dx != 0.0) | (dy != 0.0)            # a rounded point has no slope
        if line.any():
            a = theta(dx[line], dy[line])
            roll = int(np.count_nonzero(a < limit))
            out["segments"] = (roll, len(a) - roll, float(a.min()), float(a.max()))
    if scene.walls is not None:
        w = scene.walls
        for side, bound, (dx, dy), (nx, ny) in (
                ("floor", w.ymin, (1.0, 0.0), (0.0, 1.0)),
                ("ceiling", w.ymax, (1.0, 0.0), (0.0, -1.0)),
                ("left wall", w.xmin, (0.0, 1.0), (1.0, 0.0)),
                ("right wall", w.xmax, (0.0, 1.0), (-1.0, 0.0))):
            if math.isfinite(bound) and nx * gx + ny * gy < 0.0:
                t = float(theta(np.float64(dx), np.float64(dy)))
                out["walls"].append((side, t, "rolls" if t < limit else "slides"))
    return out


def _measure_springs(ctx: _Context) -> None:
    """The stiffest springs and each integrator's stable dt against them."""
    scene, notes = ctx.scene, ctx.notes
    ctx.pair_light, ctx.pair_heavy, ctx.wall_light, ctx.wall_heavy = _springs(scene)
    ctx.segment_light, ctx.segment_heavy = _segment_springs(scene)
    if scene.segments is not None:
        notes["segments"] = int(len(scene.segments))
    if scene.friction is not None:
        notes["friction"] = _friction_regimes(scene, ctx)
    ctx.springs = [s for s in (ctx.pair_light, ctx.wall_light, ctx.segment_light)
                   if s is not None]
    # friction: the sticking contacts' tangential-rotational modes join the
    # stability and steps-per-contact checks (stability.tangential_springs)
    tangential = _tangential_springs(scene)
    ctx.springs += tangential
    dt = scene.dt
    for s in tangential:
        notes[s.name.replace(" ", "_")] = {
            "K": s.K, "m_eff": s.m_eff, "omega": s.omega, "zeta": s.zeta,
            "contact_time": s.contact_time, "steps_per_contact": s.contact_time / dt}
    for key, s in (("pair", ctx.pair_light), ("pair_heaviest", ctx.pair_heavy),
                   ("wall", ctx.wall_light), ("wall_heaviest", ctx.wall_heavy),
                   ("segment", ctx.segment_light), ("segment_heaviest", ctx.segment_heavy)):
        if s is not None:
            notes[key] = {"K": s.K, "m_eff": s.m_eff, "omega": s.omega, "zeta": s.zeta,
                          "contact_time": s.contact_time,
                          "steps_per_contact": s.contact_time / dt}
    fr = _frictional(scene)
    notes["stable_dt"] = {name: min((stable_dt(governing_map(name, s.name, fr), s.omega, s.zeta)
                                     for s in ctx.springs), default=math.inf)
                          for name in INTEGRATORS}


def _static_tunnel(ctx: _Context, K: float, speed, m, key: str, bodies: str, body: str,
                   kname: str) -> None:
    """The tunnelling estimate against a static body of stiffness K (a wall, a
    segment): each movable disc (speed, gravity's gain included, and mass m)
    hits it undamped and overlaps speed sqrt(m / K); notes["impact_overlap_KEY"]
    is the largest, and one past TUNNEL_FRACTION r_min joins ctx.tunnel."""
    ov = _times(speed, np.sqrt(m / K))
    k = int(np.argmax(ov))
    ctx.notes[f"impact_overlap_{key}"] = float(ov[k])
    lim = max(TUNNEL_FRACTION * ctx.r_min_mov, 5e-324)
    if ov[k] > lim:
        ctx.tunnel.append((
            f"{bodies} are too soft for the speeds: the fastest disc hits {body} "
            f"{_g(float(ov[k]))} deep = {_g(float(ov[k]) / ctx.r_min_mov)} x the smallest "
            f"radius at {kname} = {_g(K)}",
            f"raise the {kname} to >= {_finite_g(K * _sq(float(ov[k]) / lim))}"))


def _measure_speeds(ctx: _Context) -> None:
    """The largest speeds, gravity's share, and the travel and impact overlaps they give."""
    scene, notes, movable, speed = ctx.scene, ctx.notes, ctx.movable, ctx.speed
    v1, v2 = _two(speed[movable], largest=True)
    v2 = 0.0 if math.isnan(v2) else v2
    dv_g = _gravity_speedup(scene, movable)
    # gravity changes relative speeds only where something holds discs back
    dv_rel = dv_g if (scene.walls is not None or scene.segments is not None
                      or scene.fixed.any()) else 0.0
    ctx.v1, ctx.v2, ctx.dv_g, ctx.dv_rel = v1, v2, dv_g, dv_rel
    notes.update(max_speed=v1, gravity_speedup=dv_g)
    has_contact = scene.contact is not None
    r_min = ctx.r_min
    lim = max(TUNNEL_FRACTION * r_min, 5e-324)      # (half the smallest subnormal is 0)
    if has_contact or ctx.wall_light is not None or ctx.segment_light is not None:
        v_app = (v1 + v2 + dv_rel) if has_contact else (v1 + dv_g)
        travel = v_app * scene.dt
        notes.update(approach_speed=v_app, travel_per_step=travel)
        if travel > lim and v_app > 0:
            ctx.tunnel.append((
                f"the fastest approach ({_g(v_app)} m/s{', gravity included' if dv_rel else ''}) "
                f"covers {_g(travel)} per step, {_g(travel / r_min)} x the smallest radius "
                f"{_g(r_min)}: a disc can jump into or past another in one step",
                f"use dt <= {_floor_sig(lim / v_app)}"))
    m = scene.masses
    if has_contact and ctx.pair_light is not None:
        K = scene.contact.stiffness
        # per disc: approach speed against the fastest other disc, partner the heaviest
        # movable disc (or a fixed one: infinite mass), undamped overlap v sqrt(m_eff / K)
        mm = m[movable]
        sp = speed[movable]
        other = np.where(sp >= v1, v2, v1)
        m_big = math.inf if scene.fixed.any() else float(mm.max())
        m_eff = mm if math.isinf(m_big) else _harmonic_array(mm, m_big)
        ov = _times(sp + other + dv_rel, np.sqrt(m_eff / K))
        k = int(np.argmax(ov))
        notes["impact_overlap_pair"] = float(ov[k])
        if ov[k] > lim:
            need = K * _sq(float(ov[k]) / lim)
            ctx.tunnel.append((
                f"contacts are too soft for the speeds: the fastest impact "
                f"({_g(float(sp[k] + other[k] + dv_rel))} m/s, m_eff = {_g(float(m_eff[k]))}) "
                f"overlaps by {_g(float(ov[k]))} = {_g(float(ov[k]) / r_min)} x the smallest "
                f"radius at K = {_g(K)}: a disc can squeeze through others",
                f"raise the contact K to >= {_finite_g(need)} "
                f"(impact overlap <= {TUNNEL_FRACTION:g} r_min)"))
    if ctx.wall_light is not None:
        _static_tunnel(ctx, scene.walls.stiffness, speed[movable] + dv_g, m[movable], "wall",
                       "the walls", "a wall", "wall K")
    if ctx.segment_light is not None:
        # the softest segment lets a disc deepest
        _static_tunnel(ctx, float(scene.segments[:, 4].min()), speed[movable] + dv_g,
                       m[movable], "segment", "the segment walls", "the softest segment",
                       "segment K")


def _measure_overlaps(ctx: _Context) -> None:
    """Initial overlaps of pairs (one vectorised pair search) and of discs with walls."""
    scene, notes, movable = ctx.scene, ctx.notes, ctx.movable
    x, r = scene.positions, scene.radii
    has_contact = scene.contact is not None
    deep_launch = 0.0
    n_pairs = n_wall = n_deep = 0
    deepest = None   # (delta, rel, description)
    if has_contact:
        from ..core.neighbors import find_pairs

        H = scene.contact.thickness
        box = tuple(scene.periodic) if scene.periodic is not None else None
        try:
            if len(r) <= DIRECT_PAIRS_N and float(r.max()) > DIRECT_PAIRS_RATIO * float(r.min()):
                pairs = _touching_pairs_direct(x, r, H, box)
            else:
                pairs = find_pairs(x, r, H, box=box, threads=ctx.nthreads)
        except (FloatingPointError, MemoryError, ValueError) as e:
            # the hash cannot be built (find_pairs refuses a reach 2 r_max + H that
            # overflows float64 with a ValueError): 'extent' reports it, the run
            # could not start
            ctx.extent_error = str(e)
            pairs = np.zeros((0, 2), dtype=np.int64)
        if len(pairs):
            pairs = pairs[~(scene.fixed[pairs[:, 0]] & scene.fixed[pairs[:, 1]])]
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            d = x[i] - x[j]
            if box is not None:
                L = np.array(scene.periodic.lengths)
                d = d - L * np.rint(d / L)
            delta = r[i] + r[j] + H - np.hypot(d[:, 0], d[:, 1])
            rel = delta / np.minimum(r[i], r[j])
            energy = float(np.sum(0.5 * scene.contact.stiffness * delta * delta))
            if not energy <= RANGE_LIMIT:
                ctx.overflow.append((
                    f"the initial contact energy sum K delta^2 / 2 = {_finite_g(energy)} is "
                    f"out of float64's range (limit {_g(RANGE_LIMIT)})",
                    "separate the overlapping discs or use a softer contact K"))
            n_pairs = len(pairs)
            n_deep += int(np.count_nonzero(rel > DEEP_OVERLAP))
            k = int(np.argmax(rel))
            deepest = (float(delta[k]), float(rel[k]), f"discs {int(i[k])} and {int(j[k])}")
            if ctx.pair_light is not None:
                deep_launch = float(delta.max()) * ctx.pair_light.omega
    if ctx.wall_light is not None:
        w = scene.walls
        reach = r + (scene.contact.thickness if has_contact else 0.0)
        dw = np.stack([reach - (x[:, 0] - w.xmin), reach - (w.xmax - x[:, 0]),
                       reach - (x[:, 1] - w.ymin), reach - (w.ymax - x[:, 1])], axis=1)
        dw[~movable] = -1.0           # fixed discs feel no wall
        dmax_w = dw.max(axis=1)
        touching = dmax_w > 0
        n_wall = int(np.count_nonzero(dw > 0))
        if touching.any():
            relw = np.where(touching, dmax_w / r, -1.0)
            n_deep += int(np.count_nonzero(dw / r[:, None] > DEEP_OVERLAP))
            k = int(np.argmax(relw))
            if deepest is None or relw[k] > deepest[1]:
                side = ("left", "right", "bottom", "top")[int(np.argmax(dw[k]))]
                deepest = (float(dmax_w[k]), float(relw[k]), f"disc {k} and the {side} wall")
            deep_launch = max(deep_launch, float(dmax_w.max()) * ctx.wall_light.omega)
    n_seg = 0
    if ctx.segment_light is not None:
        from ..core.segments import segment_contacts

        H = scene.contact.thickness if has_contact else 0.0
        try:
            disc, which, delta, _ = segment_contacts(x, r, H, scene.segments)
        except (FloatingPointError, MemoryError) as e:
            # the segments' grid cannot be built: 'extent' reports it
            ctx.extent_error = ctx.extent_error or str(e)
            disc = which = np.zeros(0, np.int64)
            delta = np.zeros(0)
        keep = movable[disc]              # fixed discs feel no segment
        disc, which, delta = disc[keep], which[keep], delta[keep]
        n_seg = len(disc)
        if n_seg:
            rel = delta / r[disc]
            n_deep += int(np.count_nonzero(rel > DEEP_OVERLAP))
            k = int(np.argmax(rel))
            if deepest is None or rel[k] > deepest[1]:
                deepest = (float(delta[k]), float(rel[k]),
                           f"disc {int(disc[k])} and segment {int(which[k])}")
            deep_launch = max(deep_launch, float(delta.max()) * ctx.segment_light.omega)
    ctx.n_deep, ctx.deep_launch = n_deep, deep_launch
    notes.update(overlapping_pairs=n_pairs, wall_overlaps=n_wall, deep_overlaps=n_deep)
    if scene.segments is not None:
        notes["segment_overlaps"] = n_seg
    if deepest is not None:
        notes.update(deepest_overlap=deepest[0], deepest_overlap_relative=deepest[1],
                     deepest_between=deepest[2])


def _measure_hash(ctx: _Context) -> None:
    """The hash as the kernels build it (only a scene with 'contact' hashes)."""
    if ctx.scene.contact is None:
        return
    notes = ctx.notes
    levels = _hash_levels(ctx.scene, ctx.nthreads, notes)
    if not levels and notes.get("hash_error"):
        ctx.extent_error = ctx.extent_error or notes["hash_error"]
    ctx.levels = levels
    if not levels:
        return
    worst_level = max(levels, key=lambda lv: lv["worst_bucket"])
    occupied = sum(lv["occupied_cells"] for lv in levels)
    notes.update(hash_levels=len(levels), cell_size=worst_level["cell"],
                 occupied_cells=occupied,
                 mean_per_cell=float(sum(lv["mean_per_cell"] * lv["occupied_cells"]
                                         for lv in levels) / max(1, occupied)),
                 max_per_cell=max(lv["max_per_cell"] for lv in levels),
                 worst_bucket=worst_level["worst_bucket"],
                 buckets=worst_level["buckets"], levels=levels)


def _measure_precision(ctx: _Context) -> None:
    """float64 spacing at the largest coordinate the run can reach, against the smallest
    length that changes every step (motion per step, resting or impact overlap)."""
    scene, notes, movable = ctx.scene, ctx.notes, ctx.movable
    x, m = scene.positions, scene.masses
    T = scene.steps * scene.dt
    lo = x.min(axis=0)
    hi = x.max(axis=0)
    if scene.periodic is not None:
        b = scene.periodic
        lo, hi = np.array([b.xmin, b.ymin]), np.array([b.xmax, b.ymax])
    else:
        reach_run = (ctx.v1 * T if ctx.v1 > 0 else 0.0) + (
            0.5 * math.hypot(*scene.gravity) * T * T if scene.gravity else 0.0)
        lo = lo - reach_run
        hi = hi + reach_run
        if scene.walls is not None:
            w = scene.walls
            lo = np.maximum(lo, [w.xmin, w.ymin])
            hi = np.minimum(hi, [w.xmax, w.ymax])
    max_abs = float(max(np.abs(lo).max(), np.abs(hi).max()))
    ulp = float(np.spacing(max_abs)) if max_abs > 0 else 5e-324
    sp = ctx.speed[movable]
    v_typ = float(np.sqrt(np.mean(sp * sp)))
    v_source = "rms speed"
    if v_typ == 0.0 and ctx.dv_g > 0:
        v_typ = math.sqrt(2.0 * math.hypot(*scene.gravity) * ctx.r_min_mov)
        v_source = "speed after falling one radius"
    if v_typ == 0.0 and ctx.deep_launch > 0:
        v_typ = ctx.deep_launch
        v_source = "speed released by the deepest overlap"
    scales = {}
    if v_typ > 0:
        scales["motion per step"] = v_typ * scene.dt
    gn = math.hypot(*scene.gravity) if scene.gravity is not None else 0.0
    for s in (ctx.pair_light, ctx.wall_light, ctx.segment_light):
        if s is None:
            continue
        label = {"pair": "contact"}.get(s.name, s.name)
        if gn > 0:
            scales[f"resting {label} overlap"] = float(m[movable].min()) * gn / s.K
        elif v_typ > 0:
            scales[f"{label} impact overlap"] = v_typ / s.omega
    notes.update(max_coordinate=max_abs, ulp=ulp, typical_speed=v_typ,
                 typical_speed_source=v_source, length_scales=scales)
    if scales:
        label, smallest = min(scales.items(), key=lambda kv: kv[1])
        notes.update(smallest_scale=smallest, smallest_scale_kind=label,
                     rounding=0.5 * ulp / smallest if smallest > 0 else math.inf)


# ----------------------------------------------------------------------------- the checks
#
# One function per problem code: (scene, context) -> list[Problem].  Each reads the
# measurements and says what is wrong and how to fix it.

def _map(scene: Scene, s: _Spring, integrator: Optional[str] = None) -> str:
    """The integrator whose one-step map bounds spring s when the scene steps with
    ``integrator`` (its own by default): stability.governing_map."""
    return governing_map(integrator or scene.integrator, s.name, _frictional(scene))


def _packed_factor(s: _Spring) -> float:
    """How much faster than spring s alone its stiffest mode in a hexagonal packing of
    equal discs is (omega_max / omega).  Normal springs: sqrt(3) (docs/check.md).
    Tangential springs, every disc turning the same way so that each contact's slip is
    2 r omega (r omega at a wall): a disc of z pair contacts has I theta'' = -2 z r^2 KT
    theta, omega^2 = 4 z KT / m = 24 KT / m at z = 6, 4 times the isolated pair's
    6 KT / m (factor 2); a disc of the bottom row on a wall has one wall and four pair
    contacts, (2 * 4 + 1) 2 KT / m = 18 KT / m, 6 times the wall's 3 KT / m."""
    if s.name == "tangential pair":
        return 2.0
    if s.name.startswith("tangential"):
        return math.sqrt(6.0)
    return math.sqrt(3.0)


def _map_note(scene: Scene, s: _Spring) -> str:
    """Why spring s's bound is another integrator's (governing_map), or ""."""
    m = _map(scene, s)
    if m == scene.integrator:
        return ""
    why = ("it opens each frictional step with the mid-step forces F(x', v*)"
           if scene.integrator == "velocity-verlet" else
           "the tangential history advances before the force that uses it")
    return f"; with friction {scene.integrator} steps this spring as {m} does ({why})"


def _unstable(scene: Scene, s: _Spring) -> bool:
    """dt at or past the stable bound of an explicit integrator for spring s."""
    return (scene.integrator in EXPLICIT
            and scene.dt >= stable_dt(_map(scene, s), s.omega, s.zeta))


def _spring_what(s: _Spring) -> tuple:
    """(what the spring is, the name of its stiffness) for the messages."""
    if s.name == "pair":
        return "contact (lightest pair, m_eff = %s)" % _g(s.m_eff), "K"
    if s.name == "segment":
        return "stiffest segment wall (lightest disc, m = %s)" % _g(s.m_eff), "segment K"
    if s.name.startswith("tangential"):
        body = s.name.split()[1]
        return ("sticking %s contact's tangential-rotational mode (m_eff = %s; K here is "
                "3 KT: the spin makes the mode 3 times lighter)" % (body, _g(s.m_eff)),
                "3 KT")
    return "wall (lightest disc, m = %s)" % _g(s.m_eff), "wall K"


#: the movable discs a packing needs before its modes count (one disc and its six
#: neighbours)
PACKED_MIN_DISCS = 7


def _packing_dt(scene: Scene, s: _Spring) -> float:
    """The stable dt of spring s's stiffest mode in a hexagonal packing of equal discs:
    _packed_factor(s) times the omega and, the dashpots acting on the same displacements,
    the damping ratio."""
    f = _packed_factor(s)
    return stable_dt(_map(scene, s), s.omega * f, s.zeta * f)


def _packed_bound(scene: Scene, ctx: _Context, s: _Spring) -> float:
    """_packing_dt where the packed check applies (an explicit integrator, at least
    PACKED_MIN_DISCS movable discs), else inf."""
    if scene.integrator not in EXPLICIT or ctx.notes.get("movable", 0) < PACKED_MIN_DISCS:
        return math.inf
    return _packing_dt(scene, s)


def _hard_floor_dt(scene: Scene, ctx: _Context, s: _Spring) -> float:
    """The largest dt the explicit fixes suggest for spring s: MIN_STEPS_HARD steps per
    contact, and inside the packed bound where it applies."""
    return min(s.contact_time / MIN_STEPS_HARD, _packed_bound(scene, ctx, s) * (1 - 1e-9))


def _packed_unstable(scene: Scene, ctx: _Context, s: _Spring) -> Optional[Problem]:
    """dt at or past spring s's _packed_bound, where the isolated contact is stable (for
    an undamped or lightly damped spring the steps-per-contact error sits inside that
    bound; a damped one's symplectic-Euler bound falls below it); None where it does not
    apply or dt is inside it."""
    packed = _packed_bound(scene, ctx, s)
    if scene.dt < packed:
        return None
    f = _packed_factor(s)
    what, _ = _spring_what(s)
    bound = stable_dt(_map(scene, s), s.omega, s.zeta)
    mode = ("when every disc turns the same way, the mode has"
            if s.name.startswith("tangential") else "its fastest mode has")
    return Problem(
        "stiffness",
        f"{scene.integrator} at dt = {_g(scene.dt)} is stable for one {what} (dt < "
        f"{_g(bound)}), but not for discs packed together: in a hexagonal packing {mode} "
        f"{_g(f, 3)}x the omega and the damping ratio (omega = {_g(s.omega * f)} rad/s, "
        f"damping ratio {_g(s.zeta * f, 2)}), stable only for dt < {_g(packed)}"
        + _map_note(scene, s),
        f"use dt <= {_floor_sig(packed * (1 - 1e-9))}{ctx.implicit_fix}, or less damping "
        "(a smaller C or CT: the packed damping ratio lowers the bound, and a softer spring "
        "raises that ratio)")


def _check_stiffness(scene: Scene, ctx: _Context) -> list:
    """dt at or past an explicit integrator's stable bound for the stiffest springs."""
    out = []
    dt, integ = scene.dt, scene.integrator
    rec = INTEGRATOR_RECORDS[integ]
    for k, s in enumerate(ctx.springs):
        if s.omega * dt > rec.contact_safe:
            # implicit-linear: stable on the spring, unsafe where contacts start or end
            what, _ = _spring_what(s)
            p = Problem(
                "stiffness",
                f"{integ} is unsafe at dt = {_g(dt)} for the {what}: omega dt = "
                f"{_g(s.omega * dt)} > {rec.contact_safe:g}; it takes one linearised step, so a "
                "contact that forms or opens inside a step is integrated explicitly and gains "
                "energy (released overlaps and impacts throw discs)",
                "use implicit-euler (backward Euler solved to convergence: it never gains "
                f"energy), or dt <= {_floor_sig(rec.contact_safe / s.omega * (1 - 1e-9))}")
            ctx.spring_of[id(p)] = k
            out.append(p)
            continue
        if not _unstable(scene, s):
            p = _packed_unstable(scene, ctx, s)
            if p is not None:
                ctx.spring_of[id(p)] = k
                out.append(p)
            continue
        what, kname = _spring_what(s)
        spc = s.contact_time / dt
        floor_dt = _hard_floor_dt(scene, ctx, s)
        fine_dt = _floor_sig(s.contact_time / MIN_STEPS_PER_CONTACT)
        bound = stable_dt(_map(scene, s), s.omega, s.zeta)
        if bound == 0.0:
            # the explicit methods that are stable at some step on this spring
            others = [i.name for i in INTEGRATOR_RECORDS.values()
                      if i.explicit and stable_step(_map(scene, s, i.name), s.zeta) > 0.0]
            best = min((stable_dt(_map(scene, s, name), s.omega, s.zeta) for name in others),
                       default=0.0)
            growth = _sq(_radius(_map(scene, s), s.omega * dt, s.zeta))
            msg = (f"{integ} is unconditionally unstable for an undamped spring: the "
                   f"{what} (omega = {_g(s.omega)} rad/s) gains energy in every contact, "
                   f"by a factor {INTEGRATOR_RECORDS[_map(scene, s)].energy_growth} = "
                   f"{_g(growth)} per step")
            ok_here = dt < best and dt <= floor_dt
            fix = (f"use {' or '.join(others)} (stable here for dt < "
                   f"{_g(best)}; "
                   + ("this dt is fine for them" if ok_here else
                      f"with dt <= {_floor_sig(min(best * (1 - 1e-9), floor_dt))}")
                   + f"){ctx.implicit_fix}")
        else:
            good = _floor_sig(min(bound * (1 - 1e-9), floor_dt))
            msg = (f"{integ} is unstable at dt = {_g(dt)} for the {what}: {kname} = "
                   f"{_g(s.K)}, omega = sqrt(K/m_eff) = {_g(s.omega)} rad/s, "
                   f"damping ratio {_g(s.zeta, 2)}, stable only for dt < {_g(bound)} "
                   f"(omega dt = {_g(s.omega * dt)}; a contact lasts {_g(spc)} steps)"
                   + _map_note(scene, s))
            # the stiffness that gives MIN_STEPS_HARD steps per contact at this dt
            w_ok = min(math.pi / (MIN_STEPS_HARD * dt), stable_step(_map(scene, s), s.zeta) / dt)
            k_ok = _floor_sig(_sq(w_ok) * s.m_eff)
            fix = (f"use dt <= {good}{ctx.implicit_fix} (the stability limit is dt < "
                   f"{_floor_sig(bound * (1 - 1e-9))}, and a collision needs >= "
                   f"{MIN_STEPS_HARD:g} steps to keep its energy; {MIN_STEPS_PER_CONTACT:g} "
                   f"steps per contact: dt <= {fine_dt}), or a softer {kname} <= {_g(k_ok)}")
        p = Problem("stiffness", msg, fix)
        ctx.spring_of[id(p)] = k
        out.append(p)
    return out


def _check_steps_per_contact(scene: Scene, ctx: _Context) -> list:
    """Fewer than MIN_STEPS_PER_CONTACT steps per contact of a stable spring (an error
    below MIN_STEPS_HARD for the explicit integrators)."""
    out = []
    dt, integ = scene.dt, scene.integrator
    for k, s in enumerate(ctx.springs):
        spc = s.contact_time / dt
        if _unstable(scene, s) or spc >= MIN_STEPS_PER_CONTACT:
            continue
        floor_dt = _hard_floor_dt(scene, ctx, s)
        fine_dt = _floor_sig(s.contact_time / MIN_STEPS_PER_CONTACT)
        if s.name.startswith("tangential"):
            body = s.name.split()[1]
            who = (f"half a period of a sticking {body} contact's tangential-rotational mode "
                   f"({'lightest pair' if body == 'pair' else 'lightest disc'})")
        else:
            who = {"pair": "a pair contact (lightest pair)",
                   "segment": "a segment contact (stiffest segment, lightest disc)"}.get(
                       s.name, "a wall contact (lightest disc)")
        if not INTEGRATOR_RECORDS[integ].explicit:
            p = Problem(
                "steps-per-contact",
                f"{who} lasts {_g(s.contact_time)} s = {_g(spc)} steps of dt = {_g(dt)} (under "
                f"{MIN_STEPS_PER_CONTACT:g}): {integ} stays stable but damps such a contact "
                "numerically (the bounce loses energy)",
                f"use dt <= {fine_dt} for {MIN_STEPS_PER_CONTACT:g} steps per contact",
                severity="warning")
        elif spc < MIN_STEPS_HARD:
            bound = stable_dt(_map(scene, s), s.omega, s.zeta)
            packed = _packing_dt(scene, s)
            p = Problem(
                "steps-per-contact",
                f"{who} lasts {_g(s.contact_time)} s = {_g(spc)} steps of dt = {_g(dt)}: stable "
                f"for an isolated spring (dt < {_g(bound)}), but with fewer than "
                f"{MIN_STEPS_HARD:g} steps per contact every collision changes the energy by a "
                f"large, random amount (measured, docs/check.md: over 200 collisions up to 1.5x "
                f"at 5 steps per contact, 2x below about 4), and packed discs are stable only "
                f"for dt < {_g(packed)}",
                f"use dt <= {_floor_sig(floor_dt)}{ctx.implicit_fix} (dt <= {fine_dt} for "
                f"{MIN_STEPS_PER_CONTACT:g} steps per contact)")
        else:
            p = Problem(
                "steps-per-contact",
                f"{who} lasts {_g(s.contact_time)} s = {_g(spc)} steps of dt = {_g(dt)} (under "
                f"{MIN_STEPS_PER_CONTACT:g}): stable, but each collision's energy error grows like "
                f"(omega dt)^2 (here omega dt = {_g(s.omega * dt)})",
                f"use dt <= {fine_dt} for {MIN_STEPS_PER_CONTACT:g} steps per contact",
                severity="warning")
        ctx.spring_of[id(p)] = k
        out.append(p)
    return out


def _check_tunnelling(scene: Scene, ctx: _Context) -> list:
    """A disc that moves past r_min / 2 in a step, or an impact deeper than that."""
    if not ctx.tunnel:
        return []
    return [Problem("tunnelling", "; ".join(m for m, _ in ctx.tunnel),
                    "; and ".join(f for _, f in ctx.tunnel))]


def _check_overlap(scene: Scene, ctx: _Context) -> list:
    """Initial overlaps deeper than DEEP_OVERLAP of the smaller radius."""
    n_deep, notes = ctx.n_deep, ctx.notes
    if not n_deep:
        return []
    where, depth = notes["deepest_between"], notes["deepest_overlap"]
    return [Problem(
        "overlap",
        f"{n_deep} initial overlap{'s' if n_deep != 1 else ''} deeper than "
        f"{DEEP_OVERLAP:.0%} of the smaller radius ({notes['overlapping_pairs']} pair and "
        f"{notes['wall_overlaps']} wall"
        + (f", {notes['segment_overlaps']} segment" if "segment_overlaps" in notes else "")
        + f" overlaps in all); the deepest, {where}, is "
        f"{_g(depth)} = {notes['deepest_overlap_relative']:.0%} of the radius: the stored "
        "energy K delta^2/2 is released in the first steps",
        f"separate the discs before the run (move {where} apart by {_g(depth)}), "
        "or start from a packing without overlaps (pycollide generate places discs "
        "without overlap)")]


def _check_crowding(scene: Scene, ctx: _Context) -> list:
    """A hash bucket fuller than CROWDED_BUCKET discs."""
    levels = ctx.levels
    if not levels:
        return []
    worst_level = max(levels, key=lambda lv: lv["worst_bucket"])
    if worst_level["worst_bucket"] <= CROWDED_BUCKET:
        return []
    how = ("sized by the largest reach 2 r_max + H plus skin" if len(levels) == 1
           else f"radius class {levels.index(worst_level)} of {len(levels)}")
    return [Problem(
        "crowding",
        f"the spatial hash (cell {_g(worst_level['cell'])}, {how}) puts up to "
        f"{worst_level['max_per_cell']} discs in one cell and "
        f"{worst_level['worst_bucket']} in one bucket: every disc there tests "
        f"~{9 * worst_level['worst_bucket']} candidates per neighbour-list build",
        f"spread the crowded discs out or narrow the size range "
        f"(r_max / r_min = {_g(ctx.notes['radius_ratio'])}); the run is correct but slow",
        severity="warning")]


def _check_radius_ratio(scene: Scene, ctx: _Context) -> list:
    """r_max / r_min over RADIUS_RATIO in a scene with contacts."""
    notes = ctx.notes
    ratio, r_max, r_min = notes["radius_ratio"], notes["r_max"], notes["r_min"]
    if scene.contact is None or ratio <= RADIUS_RATIO:
        return []
    touching = math.pi * (ratio + 1.0)
    if notes.get("hash_levels", 1) == 1:
        why = (f"the hash cells are sized by the largest disc "
               f"({_g(notes.get('cell_size'))}), "
               f"~{_g(_sq(notes.get('cell_size', 2 * r_max) / r_min))} x the area of the "
               "smallest, so small discs crowd the cells; ")
    else:
        why = f"(the hash splits the discs into {notes['hash_levels']} radius classes) "
    return [Problem(
        "radius-ratio",
        f"radius ratio r_max / r_min = {_g(ratio)} (over {RADIUS_RATIO:g}): {why}"
        f"a largest disc touches up to ~{touching:.0f} of the smallest at once (long "
        "neighbour rows), and the smallest set the time step, tunnelling and "
        "precision limits above",
        f"keep r_max / r_min <= {RADIUS_RATIO:g} where the physics allows (e.g. model "
        f"the {_g(r_max)} discs as fixed obstacles or walls); the run is correct",
        severity="warning")]


def _check_precision(scene: Scene, ctx: _Context) -> list:
    """float64 rounding at the largest coordinate over PRECISION_LIMIT of the smallest
    length that changes every step."""
    notes = ctx.notes
    if "rounding" not in notes or notes["rounding"] <= PRECISION_LIMIT:
        return []
    max_abs, ulp = notes["max_coordinate"], notes["ulp"]
    label, smallest = notes["smallest_scale_kind"], notes["smallest_scale"]
    if not smallest >= SMALLEST_NORMAL:
        # no shift helps: float64 cannot hold this length anywhere with 53 bits
        return [Problem(
            "precision",
            f"the smallest {label} ({_g(smallest)}) is under the smallest normal float64 "
            f"({_g(SMALLEST_NORMAL)}): float64 cannot resolve it at any coordinate",
            "choose units in which the motion per step and the overlaps are normal numbers "
            "(a larger dt, lengths in a smaller unit)")]
    # how near the origin the scene must sit: spacing(X)/2 <= limit * smallest
    x_ok = PRECISION_LIMIT * smallest * 2.0 / np.finfo(float).eps
    return [Problem(
        "precision",
        f"float64 at the largest coordinate |x| = {_g(max_abs)} is spaced {_g(ulp)}: "
        f"rounding changes the smallest {label} ({_g(smallest)}) by up to "
        f"{_g(notes['rounding'] * 100)} % every step (limit {PRECISION_LIMIT * 100:g} %)",
        f"shift the scene so that it lies near the origin (all |x| <= {_g(x_ok, 2)}); "
        "pycollide works in absolute coordinates")]


def _check_segment_outside(scene: Scene, ctx: _Context) -> list:
    """Segment walls wholly outside the walled box (grown by r_max + H): no disc
    can ever touch them."""
    if scene.segments is None or scene.walls is None:
        return []
    w, seg = scene.walls, scene.segments
    pad = ctx.notes["r_max"] + (scene.contact.thickness if scene.contact is not None else 0.0)
    xlo, xhi = np.minimum(seg[:, 0], seg[:, 2]), np.maximum(seg[:, 0], seg[:, 2])
    ylo, yhi = np.minimum(seg[:, 1], seg[:, 3]), np.maximum(seg[:, 1], seg[:, 3])
    out = ((xhi < w.xmin - pad) | (xlo > w.xmax + pad)
           | (yhi < w.ymin - pad) | (ylo > w.ymax + pad))
    ctx.notes["segments_outside"] = int(np.count_nonzero(out))
    if not out.any():
        return []
    k = int(np.flatnonzero(out)[0])
    return [Problem(
        "segment-outside",
        f"{int(out.sum())} of {len(seg)} segment walls lie wholly outside the walled box "
        f"{tuple(w[:4])} (the first: segment {k}, {tuple(seg[k, :4].tolist())}): no disc "
        "can reach them",
        "move them into the box or remove them; the run is correct",
        severity="warning")]


def _check_overflow(scene: Scene, ctx: _Context) -> list:
    """A quantity of the run out of float64's range (above RANGE_LIMIT)."""
    return [Problem("overflow", m, f) for m, f in ctx.overflow]


def _check_clock(scene: Scene, ctx: _Context) -> list:
    """A dt that cannot advance time."""
    return [Problem("clock", m, f) for m, f in ctx.clock]


def _check_extent(scene: Scene, ctx: _Context) -> list:
    """The spatial hash cannot be built for the initial positions."""
    if not ctx.extent_error:
        return []
    x = scene.positions
    span = float(np.max(x.max(axis=0) - x.min(axis=0))) if scene.n else 0.0
    reach = scene.max_reach
    return [Problem(
        "extent",
        f"the spatial hash cannot be built: {ctx.extent_error} (positions span "
        f"{_finite_g(span)}, contact reach 2 r_max + H = {_g(reach)}): the run cannot start",
        "bring the discs closer together (a span of at most ~1e15 contact reaches) or "
        "drop the far ones")]


#: the checks that still run when a quantity is out of float64's range
RANGE_CHECKS = ("overflow", "clock", "extent")

#: code -> check, in the order the report lists the problems
CHECKS = {
    "stiffness": _check_stiffness,
    "steps-per-contact": _check_steps_per_contact,
    "tunnelling": _check_tunnelling,
    "overlap": _check_overlap,
    "crowding": _check_crowding,
    "radius-ratio": _check_radius_ratio,
    "precision": _check_precision,
    "segment-outside": _check_segment_outside,
    "overflow": _check_overflow,
    "clock": _check_clock,
    "extent": _check_extent,
}
assert set(CHECKS) == set(CODES)


def check_scene(scene: Scene, threads: Optional[int] = None) -> CheckReport:
    """Check ``scene`` for its integrator and dt; see the module docstring for the codes.

    Nothing is simulated: the numbers come from the masses, stiffnesses, radii,
    speeds and positions, with one vectorised pair search (``find_pairs``) and one
    hash of the positions (``_hash.hash_cells``).  Each code's check (:data:`CHECKS`)
    then reads them; the problems about the springs come first, one per spring
    (lightest pair, then lightest disc at a wall), then the others in table order.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"expected a pycollide.Scene, got {type(scene).__name__}")
    from ..core.threads import resolve_threads

    rep = CheckReport(scene=scene.source, integrator=scene.integrator, dt=scene.dt)
    nthreads = resolve_threads(threads)
    # float64 edge cases give inf / nan, never a warning on stderr or an exception
    # (np.errstate, not warnings.catch_warnings: changing the warning filters would show
    # the command line's once-only warnings again)
    with np.errstate(all="ignore"):
        ctx = _measure(scene, nthreads, rep.notes)
        if ctx is None:
            return rep
        if ctx.overflow:
            rep.notes["out_of_range"] = True
        run = [code for code in CHECKS if code in RANGE_CHECKS or not ctx.overflow]
        problems = [p for code in run for p in CHECKS[code](scene, ctx)]
    # stable: a spring's problem by its spring, the rest after them in table order
    problems.sort(key=lambda p: ctx.spring_of.get(id(p), len(ctx.springs)))
    rep.problems = problems
    return rep


# ----------------------------------------------------------------------------- report text

def _format(rep: CheckReport) -> str:
    n = rep.notes
    out = [f"pycollide check: {rep.scene or '<scene>'}",
           f"  {n['particles']} discs ({n['fixed']} fixed), {rep.integrator}, "
           f"dt = {_g(rep.dt)}, {n['steps']} steps ({_g(n['duration'])} s)"]
    if n.get("nothing_moves"):
        out.append("  no discs: nothing to run" if n["particles"] == 0
                   else "  every disc is fixed: nothing moves")
        out.append("result: SAFE")
        return "\n".join(out)
    if n.get("out_of_range"):
        sections = (_format_range, _format_result)
    else:
        sections = (_format_springs, _format_friction, _format_speeds, _format_overlaps,
                    _format_hash,
                    _format_precision, _format_range, _format_result)
    for section in sections:
        out += section(rep, n)
    return "\n".join(out)


def _format_friction(rep: CheckReport, n: dict) -> list:
    """Where the scene's friction sticks and where it slides (closed forms for a disc)."""
    f = n.get("friction")
    if not f:
        return []
    kts = f"KT = {_g(f['KT'])}" + (f", walls' KT = {_g(f['wall_KT'])}" if f["wall_KT"] else "")
    return [f"friction: MU = {_g(f['mu'])}, {kts}, CT = {_g(f['CT'])}",
            f"  sticking while |F_t| < MU |F_n|; a disc on a slope rolls without slipping "
            f"below atan(3 MU) = {_g(f['roll_below_deg'])} deg and slides above",
            f"  an impact slides throughout (gross sliding) when v_t / v_n > 3 MU (1 + e) = "
            f"{_g(f['gross_sliding_above'])} (e = {_g(f['restitution'], 3)}, the "
            f"{f['restitution_of'] or 'undamped'} contact's); below, the slip stops inside "
            f"the contact and the stretched tangential spring throws part of it back"
            ] + _format_slopes(f.get("slopes"))


def _format_slopes(sl: Optional[dict]) -> list:
    """The friction report's line on the scene's own slopes (slopes_of), or none."""
    if not sl:
        return []
    parts = []
    seg = sl["segments"]
    if seg is not None:
        roll, slide, lo, hi = seg
        rng = f"{_g(lo, 3)} deg" if lo == hi else f"{_g(lo, 3)} to {_g(hi, 3)} deg"
        parts.append(f"segments at {rng}: {roll} where a disc rolls, {slide} where it slides")
    parts += [f"{side} at {_g(t, 3)} deg: {regime}" for side, t, regime in sl["walls"]]
    return ["  under gravity: " + "; ".join(parts)] if parts else []


def _format_range(rep: CheckReport, n: dict) -> list:
    """The float64 range section: only when something is out of it."""
    if not (n.get("out_of_range") or not n.get("clock_ok", True)):
        return []
    out = [f"float64 range (limit {_g(RANGE_LIMIT)}; the other checks "
           + ("are skipped):" if n.get("out_of_range") else "ran):")]
    for key, label in (("largest_speed_after_one_step", "largest speed after one step"),
                       ("largest_kinetic_energy", "largest kinetic energy"),
                       ("largest_reach", "largest |x| reached"),
                       ("largest_gravity_force", "largest gravity force"),
                       ("largest_gravity_energy", "largest gravity energy")):
        if key in n:
            out.append(f"  {label} {_finite_g(n[key])}")
    out.append(f"  duration {_finite_g(n['duration'])} s, dt {_g(rep.dt)}")
    return out


def _format_springs(rep: CheckReport, n: dict) -> list:
    out = ["stiffness (omega = sqrt(K / m_eff), contact time pi / omega_damped):"]
    any_spring = False
    for key, label in (("pair", "lightest pair"), ("pair_heaviest", "heaviest pair"),
                       ("wall", "wall, lightest disc"), ("wall_heaviest", "wall, heaviest disc"),
                       ("segment", "segment, lightest"), ("segment_heaviest", "segment, heaviest"),
                       ("tangential_pair", "tangential pair"), ("tangential_wall", "tangential wall"),
                       ("tangential_segment", "tangential segment")):
        # (a pair with a fixed disc has m_eff = the movable mass)
        s = n.get(key)
        if s is None:
            continue
        if key.endswith("_heaviest") and s["m_eff"] == n[key[:-len("_heaviest")]]["m_eff"]:
            continue          # one mass: the same line again
        any_spring = True
        out.append(f"  {label:<20} K = {_g(s['K']):<8} m_eff = {_g(s['m_eff']):<8} "
                   f"omega = {_g(s['omega']):<8} zeta = {_g(s['zeta'], 2):<6} "
                   f"contact {_g(s['contact_time'])} s = {_g(s['steps_per_contact'])} steps")
    if not any_spring:
        out.append("  no contact springs (no 'contact', no walls, no segments): nothing to "
                   "be unstable")
        return out
    parts = []
    for name, b in n["stable_dt"].items():
        if name.startswith("implicit-") and n.get("segments"):
            parts.append(f"{name} refuses segment walls")
        elif name.startswith("implicit-") and n.get("friction"):
            parts.append(f"{name} refuses friction")
        elif math.isinf(b):
            parts.append(f"{name} any dt")
        elif b == 0:
            parts.append(f"{name} none (unconditionally unstable)")
        else:
            parts.append(f"{name} dt < {_g(b)}")
    out.append("  stable dt: " + "; ".join(parts))
    if not n["implicit_available"]:
        out.append("  (implicit-euler is not in this build)")
    return out


def _format_speeds(rep: CheckReport, n: dict) -> list:
    out = ["speeds:",
           f"  largest speed {_g(n['max_speed'])}"
           + (f", + up to {_g(n['gravity_speedup'])} from gravity over the run"
              if n.get("gravity_speedup") else "")]
    if "travel_per_step" in n:
        out.append(f"  fastest approach {_g(n['approach_speed'])} -> "
                   f"{_g(n['travel_per_step'])} per "
                   f"step = {_g(n['travel_per_step'] / n['r_min'])} x r_min "
                   f"(limit {TUNNEL_FRACTION:g})")
    for key, label in (("impact_overlap_pair", "pair"), ("impact_overlap_wall", "wall"),
                       ("impact_overlap_segment", "segment")):
        if key in n:
            out.append(f"  fastest {label} impact overlaps {_g(n[key])} = "
                       f"{_g(n[key] / n['r_min'])} x r_min (limit {TUNNEL_FRACTION:g})")
    return out


def _format_overlaps(rep: CheckReport, n: dict) -> list:
    if not (n.get("overlapping_pairs", 0) or n.get("wall_overlaps", 0)
            or n.get("segment_overlaps", 0)):
        return ["initial overlaps:", "  none"]
    segs = f", {n['segment_overlaps']} segment contacts" if "segment_overlaps" in n else ""
    return ["initial overlaps:",
            f"  {n['overlapping_pairs']} pairs, {n['wall_overlaps']} wall contacts{segs}; "
            f"{n['deep_overlaps']} deeper than {DEEP_OVERLAP:.0%} of the radius; deepest "
            f"{_g(n['deepest_overlap'])} ({n['deepest_overlap_relative']:.1%}) between "
            f"{n['deepest_between']}"]


def _format_hash(rep: CheckReport, n: dict) -> list:
    if "cell_size" not in n:
        return [f"spatial hash: {n['hash_error']}"] if "hash_error" in n else []
    if not n.get("levels"):
        return []
    out = ["spatial hash (as find_pairs builds it; the simulator adds its skin to the cells):"]
    for k, lv in enumerate(n["levels"]):
        label = f"  class {k}: " if len(n["levels"]) > 1 else "  "
        out.append(f"{label}cell {_g(lv['cell'])}, {lv['discs']} discs in "
                   f"{lv['occupied_cells']} "
                   f"cells, per cell mean {_g(lv['mean_per_cell'])} max {lv['max_per_cell']}; "
                   f"fullest bucket {lv['worst_bucket']} of {lv['buckets']} "
                   f"(limit {CROWDED_BUCKET})")
    out.append(f"  radius ratio {_g(n['radius_ratio'])} (limit {RADIUS_RATIO:g})")
    return out


def _format_precision(rep: CheckReport, n: dict) -> list:
    if "rounding" not in n:
        return ["float64 precision:",
                f"  largest coordinate {_g(n['max_coordinate'])}; nothing moves at the start"]
    return ["float64 precision:",
            f"  largest coordinate {_g(n['max_coordinate'])}, spacing (ulp) {_g(n['ulp'])}; "
            f"smallest scale: {n['smallest_scale_kind']} {_g(n['smallest_scale'])} "
            f"({n['typical_speed_source']} {_g(n['typical_speed'])}); rounding "
            f"{_g(n['rounding'])} of it per step (limit {PRECISION_LIMIT:g})"]


def _format_result(rep: CheckReport, n: dict) -> list:
    if not rep.problems:
        return [f"result: SAFE for {rep.integrator} at dt = {_g(rep.dt)}"]
    errs, warns = rep.errors, rep.warnings
    counts = []
    if errs:
        counts.append(f"{len(errs)} problem{'s' if len(errs) != 1 else ''}")
    if warns:
        counts.append(f"{len(warns)} warning{'s' if len(warns) != 1 else ''}")
    out = [f"result: {'UNSAFE' if errs else 'SAFE'} for {rep.integrator} at dt = {_g(rep.dt)} "
           f"({', '.join(counts)})"]
    for p in errs + warns:
        tag = "problem" if p.severity == "error" else "warning"
        out.append(f"  {tag} [{p.code}]: {p.message}")
        out.append(f"      fix: {p.fix}")
    return out
