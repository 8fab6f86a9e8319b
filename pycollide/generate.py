"""Scene generators (``pycollide generate KIND``).

Each generator returns a validated :class:`~pycollide.scene.Scene`; all
randomness comes from ``np.random.default_rng(seed)``, so a (kind, parameters,
seed) triple always gives the same scene, bitwise.  Units: SI (m, s, kg, N/m,
N s/m) by convention.

* :func:`gas`      -- periodic square box at a given area fraction, Maxwellian velocities.
* :func:`pile`     -- slightly polydisperse discs dropped into a walled box under gravity,
  optionally with friction.
* :func:`two_body` -- two discs in a head-on collision (see :func:`pycollide.analysis.analytic.two_body`).
* :func:`rest`     -- one disc oscillating in contact with the floor (see
  :func:`pycollide.analysis.analytic.rest`).
* :func:`incline`  -- a row of discs resting on a slope made of one segment wall
  (optionally with friction: they roll).
* :func:`hopper`   -- a bed of polydisperse discs above a funnel of two segment walls
  with an opening, a floor segment far below (optionally with friction).

``pycollide generate`` (:mod:`pycollide.cli.generate`) writes them as scene files.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from .core import laws
from .scene import Box, Contact, Friction, Scene, Walls

__all__ = ["gas", "pile", "two_body", "rest", "incline", "hopper", "KINDS"]


# --------------------------------------------------------------------------- generators

def gas(n: int = 1000, seed: int = 0, area_fraction: float = 0.5, radius: float = 0.5,
        mass: float = 1.0, stiffness: float = 1e3, damping: float = 0.0, dt: float = 1e-3,
        steps: int = 1000, integrator: str = "velocity-verlet", overlaps: bool = False) -> Scene:
    """Monodisperse gas in a periodic square box.

    The box side is L = sqrt(n pi r^2 / area_fraction), box [0, L)^2.  Without
    ``overlaps`` the discs sit on randomly chosen sites of a jittered lattice (the
    better of square and offset/near-hexagonal for this n) and no two discs touch
    (centre distance > 2r, also across the periodic boundary).  That needs a
    lattice spacing > 2r, which caps the area fraction a little below the
    hexagonal packing pi / (2 sqrt 3) ~ 0.907 (about 0.85 for n ~ 1000; less for
    small or awkward n): ValueError, naming the limit, beyond.  With
    ``overlaps=True`` positions are uniform in the box (overlaps allowed: the
    benchmark scene).

    Velocities [m/s]: normal, zero total momentum, rescaled so that the mean of
    v_x^2 and v_y^2 over all discs is exactly 1 (unit variance; kT = mass).
    Contact: ``contact stiffness damping`` [N/m, N s/m], no thickness.
    """
    n = _count(n)
    if not (0.0 < area_fraction < 1.0):
        raise ValueError(f"area_fraction must be in (0, 1), got {area_fraction!r}")
    _positive(radius=radius, mass=mass, stiffness=stiffness)
    rng = np.random.default_rng(seed)
    side = math.sqrt(n * math.pi * radius * radius / area_fraction)
    if overlaps:
        pos = rng.uniform(0.0, side, size=(n, 2))
    else:
        sites, dmin, jitter_kind = _lattice(n, side)
        # A gap of 1e-9 dmin keeps rounding in the positions from creating a contact.
        if dmin <= 2.0 * radius * (1.0 + 1e-9):
            fmax = area_fraction * (dmin / (2.0 * radius)) ** 2
            raise ValueError(f"area_fraction {area_fraction:g} is too high for {n} discs without "
                             f"overlaps on a lattice: it must be below {fmax:.6g} "
                             "(or allow overlaps: overlaps=True, --overlaps on the command line)")
        clearance = 0.5 * (dmin - 2.0 * radius) * 0.999
        # Square lattice: neighbours are axis-aligned, so each coordinate may move by the
        # whole clearance.  Offset lattice: bound the displacement's length instead.
        half = clearance if jitter_kind == "square" else clearance / math.sqrt(2.0)
        chosen = sites[rng.choice(len(sites), size=n, replace=False)]
        pos = chosen + rng.uniform(-half, half, size=(n, 2))
        pos = np.where(pos < 0.0, pos + side, pos)
        pos = np.where(pos >= side, pos - side, pos)     # box is [0, L)
    vel = rng.normal(size=(n, 2))
    if n > 1:
        vel -= vel.mean(axis=0)
        vel /= math.sqrt(float(np.mean(vel * vel)))
    else:
        vel[:] = 0.0
    return Scene(positions=pos, velocities=vel, masses=np.full(n, float(mass)),
                 radii=np.full(n, float(radius)), dt=dt, steps=steps, integrator=integrator,
                 contact=Contact(stiffness, damping), periodic=Box(0.0, 0.0, side, side))


def pile(n: int = 500, seed: int = 0, radius: float = 0.5, polydispersity: float = 0.1,
         mass: float = 1.0, stiffness: float = 1e5, restitution: float = 0.5,
         damping: Optional[float] = None, wall_stiffness: Optional[float] = None,
         width: Optional[float] = None, closed_top: bool = False, gravity: float = 9.81,
         dt: float = 2e-4, steps: int = 20000, integrator: str = "velocity-verlet",
         friction: Optional[float] = None, tangential_stiffness: Optional[float] = None,
         tangential_damping: Optional[float] = None) -> Scene:
    """Discs dropped into a walled box, falling under gravity (0, -gravity) onto the floor.

    Radii are uniform in radius * [1 - polydispersity, 1 + polydispersity];
    masses scale with area (``mass`` is that of a disc of radius ``radius``).
    The discs start at rest on a jittered square lattice of spacing
    a = 2.1 r_max, one empty row above the floor, no overlaps with each other or
    the walls.  The box is [0, width] x [0, inf) (``closed_top``: up to one
    spacing above the top row); ``width`` defaults to ceil(sqrt(n)) columns.

    Contact damping C defaults to the value giving ``restitution`` for two discs
    of mass ``mass`` (the walls use the same C, docs/format.md section 2); the wall
    stiffness defaults to ``stiffness``.

    ``friction`` MU (None: frictionless) adds the statement ``friction MU [KT
    [CT]]`` (docs/format.md section 7) for every disc-disc and disc-wall
    contact; ``tangential_stiffness`` KT [N/m] and ``tangential_damping`` CT
    [N s/m] default to the statement's defaults (KT = 2K/7, CT = C/2) and need
    ``friction``.  Friction draws no random numbers: the positions and radii
    are those of the same call without it.
    """
    n = _count(n)
    if not 0.0 <= polydispersity < 1.0:
        raise ValueError(f"polydispersity must be in [0, 1), got {polydispersity!r}")
    tangential = _friction(friction, tangential_stiffness, tangential_damping)
    _positive(radius=radius, mass=mass, stiffness=stiffness, wall_stiffness=wall_stiffness,
              width=width, gravity=gravity)
    rng = np.random.default_rng(seed)
    radii = radius * (1.0 + polydispersity * rng.uniform(-1.0, 1.0, size=n))
    masses = mass * (radii / radius) ** 2
    r_max = radius * (1.0 + polydispersity)
    a = 2.1 * r_max
    if width is not None and not width / a <= MAX_COLUMNS:
        raise ValueError(f"width {width!r} is more than {MAX_COLUMNS:,} lattice spacings")
    cols = max(1, math.ceil(math.sqrt(n))) if width is None else int(width // a)
    if cols < 1:
        raise ValueError(f"width {width!r} is narrower than one lattice spacing {a:g}")
    box_w = cols * a if width is None else float(width)
    rows = max(1, math.ceil(n / cols))
    k = np.arange(n)
    # The free space around each disc in its cell is a/2 - r_i >= 0.05 r_max; jitter uses half.
    jitter = 0.5 * (0.5 * a - radii)
    x = (k % cols + 0.5) * a + rng.uniform(-1.0, 1.0, size=n) * jitter
    y = (k // cols + 1.5) * a + rng.uniform(-1.0, 1.0, size=n) * jitter
    top = (rows + 1.5) * a if closed_top else math.inf
    if damping is None:
        damping = laws.LinearSpringDashpot.damping_for_restitution(restitution, mass / 2.0, stiffness)
    walls = Walls(0.0, 0.0, box_w, top, stiffness if wall_stiffness is None else wall_stiffness)
    return Scene(positions=np.stack([x, y], axis=1), velocities=np.zeros((n, 2)), masses=masses,
                 radii=radii, dt=dt, steps=steps, integrator=integrator, gravity=(0.0, -gravity),
                 contact=Contact(stiffness, damping), walls=walls, friction=tangential)


def two_body(v: float = 1.0, radius: float = 0.5, mass: float = 1.0,
             stiffness: float = 1e4, damping: float = 0.0, gap: Optional[float] = None,
             dt: Optional[float] = None, steps: Optional[int] = None,
             integrator: str = "velocity-verlet", thickness: float = 0.0,
             mass2: Optional[float] = None, radius2: Optional[float] = None) -> Scene:
    """Two discs on the x axis moving head-on, each at speed ``v`` [m/s] towards the other.

    Disc 0 starts at x < 0 with velocity (+v, 0), disc 1 at x > 0 with (-v, 0);
    their surfaces are ``gap`` apart (default ``radius``; plus the contact
    thickness), so they start apart, touch at t0 = gap / (2 v), stay in contact
    for the law's :meth:`~pycollide.core.laws.LinearSpringDashpot.contact_duration` and separate.  ``dt``
    defaults to 1/100 of the contact duration; ``steps`` to cover 2 t0 + the
    contact duration, so the run ends with the discs apart again (for any
    restitution > 0).  ``mass2``/``radius2`` (default: equal) make disc 1
    different.  No gravity, walls or box.  Damping must be underdamped (z < 1).
    """
    if not v > 0:
        raise ValueError(f"v must be > 0 (approach speed of each disc), got {v!r}")
    _positive(v=v, radius=radius, mass=mass, stiffness=stiffness, mass2=mass2, radius2=radius2)
    m2 = mass if mass2 is None else mass2
    r2 = radius if radius2 is None else radius2
    gap = radius if gap is None else gap
    if not gap > 0:
        raise ValueError(f"gap must be > 0 so that the discs start apart, got {gap!r}")
    m_eff = laws.effective_mass(mass, m2)
    duration = laws.LinearSpringDashpot(stiffness, damping).contact_duration(m_eff)  # rejects z >= 1
    if dt is None:
        dt = duration / 100.0
    if steps is None:
        steps = math.ceil((2.0 * gap / (2.0 * v) + duration) / dt)
    reach = radius + r2 + thickness
    x0 = -0.5 * (reach + gap)
    pos = [[x0, 0.0], [x0 + reach + gap, 0.0]]
    return Scene(positions=pos, velocities=[[v, 0.0], [-v, 0.0]], masses=[mass, m2],
                 radii=[radius, r2], dt=dt, steps=steps, integrator=integrator,
                 contact=Contact(stiffness, damping, thickness))


def rest(radius: float = 0.5, mass: float = 1.0, wall_stiffness: float = 1e4,
         gravity: float = 9.81, amplitude: float = 0.5, damping: float = 0.0,
         dt: Optional[float] = None, steps: Optional[int] = None, periods: float = 10.0,
         integrator: str = "velocity-verlet") -> Scene:
    """One disc on the floor of ``walls -inf 0 inf inf K_w`` under gravity (0, -gravity).

    Released at rest from y0 = y_eq + amplitude * m g / K_w, where
    y_eq = r - m g / K_w is the equilibrium; with |amplitude| < 1 the overlap
    stays > 0, so the disc oscillates harmonically about y_eq for ever (period
    2 pi sqrt(m / K_w)).  No ``contact`` statement unless ``damping`` > 0 (the
    wall damping is the contact C; the contact stiffness is then irrelevant and
    set to K_w).  ``dt`` defaults to period / 200, ``steps`` to ``periods``
    periods.
    """
    if not abs(amplitude) < 1.0:
        raise ValueError(f"|amplitude| must be < 1 (fraction of the equilibrium overlap) so the "
                         f"disc stays on the floor, got {amplitude!r}")
    _positive(radius=radius, mass=mass, wall_stiffness=wall_stiffness, gravity=gravity)
    depth = mass * gravity / wall_stiffness
    y_eq = radius - depth
    period = laws.LinearSpringDashpot(wall_stiffness).period(mass)
    if dt is None:
        dt = period / 200.0
    if steps is None:
        steps = math.ceil(periods * period / dt)
    contact = Contact(wall_stiffness, damping) if damping > 0 else None
    return Scene(positions=[[0.0, y_eq + amplitude * depth]], velocities=[[0.0, 0.0]],
                 masses=[mass], radii=[radius], dt=dt, steps=steps, integrator=integrator,
                 gravity=(0.0, -gravity), contact=contact,
                 walls=Walls(-math.inf, 0.0, math.inf, math.inf, wall_stiffness))


def incline(n: int = 1, angle: float = 20.0, radius: float = 0.5, mass: float = 1.0,
            stiffness: float = 1e5, wall_stiffness: Optional[float] = None,
            restitution: float = 0.5, damping: Optional[float] = None,
            length: Optional[float] = None, gravity: float = 9.81, dt: float = 2e-4,
            steps: int = 10000, integrator: str = "velocity-verlet",
            friction: Optional[float] = None) -> Scene:
    """A row of ``n`` discs resting on a slope of ``angle`` degrees (0 < angle < 90).

    The slope is one segment wall from (0, h) down to (length cos a, 0),
    h = length sin a, with a floor segment from its foot to 2 length further
    right.  The discs sit in a row along the slope, 2.1 r apart starting
    2.1 r from the top, each at its equilibrium overlap m g cos(a) / K_s with
    the slope (so it starts without a normal bounce), at rest.  Without
    friction they slide down together with acceleration g sin(a) along the
    slope.  ``length`` defaults to 4.2 r (n + 2) + 10 r.  The segments' K_s
    is ``wall_stiffness`` (default ``stiffness``); the damping C defaults to
    the value giving ``restitution`` for two discs of mass ``mass``.
    ``friction`` MU (>= 0) adds the statement ``friction MU`` (docs/format.md
    section 7, default KT and CT): then each disc rolls without slipping, at
    (2/3) g sin(a), while tan(a) < 3 MU, and slides at g (sin(a) - MU cos(a))
    beyond.
    """
    n = _count(n)
    tangential = _friction(friction, None, None)
    if not 0.0 < angle < 90.0:
        raise ValueError(f"angle must be in (0, 90) degrees, got {angle!r}")
    _positive(radius=radius, mass=mass, stiffness=stiffness, wall_stiffness=wall_stiffness,
              length=length, gravity=gravity)
    a = math.radians(angle)
    ks = stiffness if wall_stiffness is None else wall_stiffness
    length = 4.2 * radius * (n + 2) + 10.0 * radius if length is None else float(length)
    if not length > 2.1 * radius * (n + 1):
        raise ValueError(f"length {length!r} is too short for {n} discs 2.1 r apart")
    h = length * math.sin(a)
    top = np.array([0.0, h])
    down = np.array([math.cos(a), -math.sin(a)])      # along the slope, downhill
    up_normal = np.array([math.sin(a), math.cos(a)])  # from the slope to the discs
    foot = top + length * down
    delta_eq = mass * gravity * math.cos(a) / ks
    s = 2.1 * radius * (np.arange(n) + 1.0)
    pos = top + s[:, None] * down + (radius - delta_eq) * up_normal
    if damping is None:
        damping = laws.LinearSpringDashpot.damping_for_restitution(restitution, mass / 2.0, stiffness)
    segments = [[top[0], top[1], foot[0], foot[1], ks],
                [foot[0], foot[1], foot[0] + 2.0 * length, foot[1], ks]]
    return Scene(positions=pos, velocities=np.zeros((n, 2)), masses=np.full(n, float(mass)),
                 radii=np.full(n, float(radius)), dt=dt, steps=steps, integrator=integrator,
                 gravity=(0.0, -gravity), contact=Contact(stiffness, damping),
                 segments=segments,
                 friction=tangential)


#: the hopper's defaults: its stiffness and step where the fall allows them, its duration
HOPPER_STIFFNESS, HOPPER_DT, HOPPER_DURATION = 1e5, 2e-4, 4.0
#: the largest impact overlap and travel per step a default hopper allows, in r_min
#: (check's tunnelling limit is 0.5)
HOPPER_IMPACT = 0.4


def hopper(n: int = 300, seed: int = 0, radius: float = 0.5, polydispersity: float = 0.2,
           mass: float = 1.0, opening: Optional[float] = None, angle: float = 60.0,
           stiffness: Optional[float] = None, wall_stiffness: Optional[float] = None,
           restitution: float = 0.5, damping: Optional[float] = None, gravity: float = 9.81,
           dt: Optional[float] = None, steps: Optional[int] = None,
           integrator: str = "velocity-verlet",
           friction: Optional[float] = None, tangential_stiffness: Optional[float] = None,
           tangential_damping: Optional[float] = None) -> Scene:
    """A bed of ``n`` polydisperse discs above a funnel with an opening D, a floor far below.

    Radii are uniform in radius * [1 - polydispersity, 1 + polydispersity],
    masses scale with area.  The funnel is two segment walls at ``angle``
    degrees from the horizontal, their lower ends ``opening`` apart (D,
    default 5 mean diameters) at height y0, their upper ends W/2 from the
    axis x = 0 (W: the bed's width, ceil(sqrt(n)) lattice spacings a = 2.1
    r_max, and at least D + 4a).  The bed fills columns of the top width on a
    jittered lattice from one spacing above the funnel's top, at rest.  The
    floor is a segment at y = 0 from -1.5 W to 1.5 W, with a side segment
    up to y0 / 2 at each end (frictionless discs would slide off); y0 is
    twice the funnel's height plus 4a, so the floor is far below the opening.  Segment K is
    ``wall_stiffness`` (default ``stiffness``); the damping C defaults to
    the value giving ``restitution`` for two discs of mass ``mass``.

    The fall sets the defaults.  The run lasts T = steps x dt, by default
    4 s x sqrt((radius / 0.5 m) (9.81 / gravity)) (the geometry scales with
    the radius); a disc may gain dv = g T, the bound ``pycollide check``
    takes where no box wall stops a fall.  ``stiffness`` defaults to
    1e5 N/m per kg of ``mass``, raised where the heaviest disc at dv would
    press more than 0.4 r_min into a segment (K >= m_max (dv / (0.4 r_min))^2);
    ``dt`` to 2e-4 s, lowered to keep the lightest pair's omega dt that of
    the default bed at 1e5 N/m, and where dv dt would pass 0.4 r_min;
    ``steps`` to T / dt.  So a wide spread of radii, small or light discs
    give a scene that ``pycollide check`` calls safe (its tunnelling limit
    is 0.5 r_min); the default hopper is 1e5 N/m, 2e-4 s and 20,000 steps.
    ``friction``, ``tangential_stiffness`` and ``tangential_damping``: as
    :func:`pile`'s, for every disc-disc and disc-segment contact (the same
    positions and radii as without).
    """
    n = _count(n)
    tangential = _friction(friction, tangential_stiffness, tangential_damping)
    if not 0.0 <= polydispersity < 1.0:
        raise ValueError(f"polydispersity must be in [0, 1), got {polydispersity!r}")
    if not 0.0 < angle < 90.0:
        raise ValueError(f"angle must be in (0, 90) degrees, got {angle!r}")
    _positive(radius=radius, mass=mass, opening=opening, stiffness=stiffness,
              wall_stiffness=wall_stiffness, gravity=gravity)
    rng = np.random.default_rng(seed)
    radii = radius * (1.0 + polydispersity * rng.uniform(-1.0, 1.0, size=n))
    masses = mass * (radii / radius) ** 2
    r_max = radius * (1.0 + polydispersity)
    a = 2.1 * r_max
    D = 10.0 * radius if opening is None else float(opening)
    if not (D + 4.0 * a) / a <= MAX_COLUMNS:
        raise ValueError(f"opening {D!r} makes the bed more than {MAX_COLUMNS:,} lattice "
                         f"spacings ({a:g} m) wide (the opening plus 4 spacings)")
    cols = max(1, math.ceil(math.sqrt(n)), math.ceil((D + 4.0 * a) / a))
    width = cols * a
    funnel_h = 0.5 * (width - D) * math.tan(math.radians(angle))
    y0 = 2.0 * funnel_h + 4.0 * a
    y_top = y0 + funnel_h
    k = np.arange(n)
    jitter = 0.5 * (0.5 * a - radii)
    x = -0.5 * width + (k % cols + 0.5) * a + rng.uniform(-1.0, 1.0, size=n) * jitter
    y = y_top + (k // cols + 1.0) * a + rng.uniform(-1.0, 1.0, size=n) * jitter
    stiffness, dt, steps = _hopper_step(radius, mass, radii, masses, gravity, stiffness, dt,
                                        steps)
    ks = stiffness if wall_stiffness is None else wall_stiffness
    if damping is None:
        damping = laws.LinearSpringDashpot.damping_for_restitution(restitution, mass / 2.0, stiffness)
    segments = [[-0.5 * width, y_top, -0.5 * D, y0, ks],
                [0.5 * width, y_top, 0.5 * D, y0, ks],
                [-1.5 * width, 0.0, 1.5 * width, 0.0, ks],
                [-1.5 * width, 0.0, -1.5 * width, 0.5 * y0, ks],
                [1.5 * width, 0.0, 1.5 * width, 0.5 * y0, ks]]
    return Scene(positions=np.stack([x, y], axis=1), velocities=np.zeros((n, 2)), masses=masses,
                 radii=radii, dt=dt, steps=steps, integrator=integrator, gravity=(0.0, -gravity),
                 contact=Contact(stiffness, damping), segments=segments, friction=tangential)


def _hopper_step(radius: float, mass: float, radii, masses, gravity: float, stiffness, dt,
                 steps):
    """hopper's (stiffness, dt, steps): the given ones, the defaults where None
    (hopper's docstring)."""
    r_min, m_min, m_max = float(radii.min()), float(masses.min()), float(masses.max())
    lim = HOPPER_IMPACT * r_min
    # the geometry scales with the radius, so its times with sqrt(radius / g)
    duration = HOPPER_DURATION * math.sqrt((radius / 0.5) * (9.81 / gravity))
    dv = gravity * (duration if steps is None else steps * (HOPPER_DT if dt is None else dt))
    if stiffness is None:
        stiffness = max(HOPPER_STIFFNESS * mass, m_max * (dv / lim) ** 2)
        _positive(stiffness=stiffness)      # (a fall past float64's range)
    if dt is None:
        # omega dt of the default's lightest pair (m_min = 0.64 mass at K = 1e5 mass)
        dt = HOPPER_DT * math.sqrt(min(1.0, (HOPPER_STIFFNESS * mass / stiffness)
                                       * (m_min / (0.64 * mass))))
        if dv * dt > lim:
            dt = lim / dv
    if steps is None:
        steps = max(1, math.ceil(duration / dt - 1e-9))
    return float(stiffness), float(dt), int(steps)


def _lattice(n: int, side: float):
    """Lattice sites for >= n discs in the periodic box [0, side)^2, spread as far apart as
    possible: the better of a square m x m lattice and an offset (near-hexagonal) lattice of
    mx columns and my (even) rows whose odd rows are shifted by half a column.

    Returns (sites float64 (K, 2), smallest site distance across the periodic box, "square"
    or "offset").
    """
    m = math.ceil(math.sqrt(n))
    best = (side / m, "square", m, m)
    for my in range(2, 2 * m + 3, 2):
        mx = math.ceil(n / my)
        ax, ay = side / mx, side / my
        # same row, next row (half a column across), same column two rows up
        d = min(ax, math.hypot(0.5 * ax, ay), 2.0 * ay)
        if mx >= 2 and d > best[0]:
            best = (d, "offset", mx, my)
    dmin, kind, mx, my = best
    i, j = np.meshgrid(np.arange(mx, dtype=np.float64), np.arange(my, dtype=np.float64))
    x = (i + 0.5) * (side / mx)
    if kind == "offset":
        x = x + (j % 2) * (0.5 * side / mx)
    y = (j + 0.5) * (side / my)
    return np.stack([x.ravel(), y.ravel()], axis=1), dmin, kind


def _friction(mu, kt, ct) -> Optional[Friction]:
    """The statement ``friction MU [KT [CT]]`` of a generator's ``friction``,
    ``tangential_stiffness`` and ``tangential_damping`` (None without MU)."""
    if mu is None and (kt is not None or ct is not None):
        raise ValueError("tangential_stiffness and tangential_damping need friction (MU)")
    if ct is not None and kt is None:
        # the statement's order is MU [KT [CT]]: CT cannot be written without KT
        raise ValueError("tangential_damping needs tangential_stiffness too "
                         "(the statement is 'friction MU [KT [CT]]')")
    if mu is None:
        return None
    if not (math.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"friction must be finite and >= 0, got {mu!r}")
    return Friction(float(mu), kt, ct)


def _positive(**values) -> None:
    """ValueError naming the first of ``values`` (name=value) that is not a finite
    number > 0 (None: the default, skipped)."""
    for name, v in values.items():
        if v is None:
            continue
        try:
            ok = (isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)
                  and math.isfinite(v) and v > 0)
        except OverflowError:           # an int past float64's range
            ok = False
        if not ok:
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")


#: the most lattice columns a generated bed may have (hopper's opening sets them)
MAX_COLUMNS = 10_000_000


def _count(n) -> int:
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    return int(n)


KINDS = {"gas": gas, "pile": pile, "two-body": two_body, "rest": rest, "incline": incline,
         "hopper": hopper}
