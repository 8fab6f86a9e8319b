#!/usr/bin/env python3
"""The angle of repose: polydisperse discs poured from a funnel onto the floor of a wide box,
once with friction and once without; the heaps' flank angles and a picture.

    PYTHONPATH=. python tools/repose.py [--n 5000] [--mu 0.5] [--threads 2] [--seed 0]
                                        [--restitution 0.4] [--radii 0.3,0.7] [--drop 1]
                                        [--floor flat|rough] [--opening M]
                                        [--engine pycollide|lammps] [--no-rotation]
                                        [--rolling MU_ROLL]
                                        [--out docs/repose.png]
                                        [--case friction|none|both] [--save PREFIX]
    PYTHONPATH=. python tools/repose.py --draw PREFIX-friction.npz PREFIX-none.npz

The two pours of docs/repose.png ran as two processes side by side (``--threads 1
--case friction --save /tmp/r5000`` and ``--case none``), 260 s and 300 s on a
2-core host, then ``--draw`` made the picture from the saved states.
``--engine lammps`` pours the same scene in LAMMPS ``pair_style granular``
(tools/peers/lammps_granular.py, the peers extra; one thread), for the table below.

The scene (:func:`pour_scene`): N discs, radii uniform in [0.3, 0.7] m (``--radii``: a wide
spread, a disordered bed; with [0.4, 0.6] the same pours make heaps 2.5 degrees lower,
below), masses by area (1 kg at r = 0.5), start at rest on a
jittered lattice in a silo above a wedge funnel (walls at 60 degrees) of fixed discs whose
opening D (0.113 sqrt(heap area), at least 8 m: 8 m for 5000 discs) is centred on x = 0.  They drain through
the opening and fall onto the floor of the box ``walls -W/2 0 W/2 inf K``, with W wide
enough that a heap of 15 degrees does not touch the side walls.  With friction the floor
wall has it too (section 7: every contact of a frictional scene), so the heap's base
holds by Coulomb friction; a frictionless heap's base slides along it, and the pour
spreads across the box like a liquid.  ``--floor rough`` glues fixed discs of the moving
discs' sizes side by side on the floor instead, as experiments glue grains to the base:
then a frictionless heap's bottom layer sits in their hollows and cannot slide, and the
heap keeps the geometric friction of a frictionless packing (below).  Contact K = 1e5 N/m,
the damping for restitution 0.4 (two 1 kg discs), velocity Verlet, dt = 2.8e-4 s
(``pycollide check``: safe, 17 steps per contact for the lightest pair of 0.3 m discs,
which check notes in a warning under 20: each collision's energy error grows like
(omega dt)^2, here 0.21 at most; 21 steps with ``--radii 0.4,0.6``); ``friction MU``
(KT = 2K/7, CT = C/2) or none.

The pour (:func:`pour`) runs in chunks of 2000 steps.  The opening starts one opening
width D above the floor; whenever the heap's top under it (:func:`apex_height`) comes
within D/2, the funnel, the silo and every disc in them are lifted to put the opening D
above the top again, so that the discs land on the heap at no more than sqrt(2 g D)
(12.5 m/s for 5000 discs, D = 8 m) wherever its top is (a funnel fixed above the final
apex blasts a crater into the heap instead; a smaller gap throttles the flow).  A lift
moves the discs in the running simulation (:meth:`pycollide.Simulation.translate`), so
every contact keeps its tangential history: a restart from the state would start them all
again, and the heap would slump a little at each lift.
The heap has settled when no moving disc is left above the opening and the kinetic
energy, rotation included, is below 1e-6 N m g d (N moving discs of mean mass m and
diameter d, g = 9.81: a typical speed of sqrt(2e-6 g d) ~ 4 mm/s) at two checks in a row,
within ``--max-steps`` (600,000 by default: the eight wide-spread 5000-disc pours below
settled after 388,000 to 510,000 steps, the frictionless one after 476,000).

The angle (:func:`repose_angles`): the surface profile is the top (y + r) of the highest
moving disc in each column bin of one mean diameter along x; bins without a disc, and the
few discs bounced or rolled far out alone, are ignored by taking as the toe of each flank the
outermost bin whose top is at least 3 mean diameters above the floor.  Between the pour axis x = 0
(the apex) and the toe, the middle 60 % of the horizontal extent is fitted with a straight
line (least squares), which leaves out the rounded top and the toe; the angle is the
arctangent of its slope, in degrees, one per flank.

The tool prints both pours' settle steps, kinetic energies and angles, and draws both
heaps, discs to scale, with the fitted lines, to ``--out`` (matplotlib, PNG).

Measured (5000 discs, seed 0, one thread; the run of docs/repose.png):

    floor          friction 0.5        none
    flat (default) 16.34 / 16.68       -0.14 / -0.34 (a layer from wall to wall)
    rough                              6.44 / 6.15

The pour is chaotic: the codes' sums in another order part the trajectories after a
few thousand steps (tests/test_repose.py), so one flank is a sample.  Eight seeds on the
flat floor with friction 0.5, flanks left / right in degrees:

    --seed              0      1      2      3      4      5      6      7
    pycollide         16.34  18.96  15.88  18.52  15.04  15.85  18.60  14.31
                      16.68  18.02  17.83  19.00  17.37  16.48  18.51  17.09
    (the build before v_c took the torque arms, docs/format.md section 7)
                      17.05  18.61  15.39  17.30  15.36  17.89  17.27  17.64
                      14.61  16.78  18.93  17.10  18.02  18.78  16.94  18.17
    LAMMPS            18.34  17.64  14.55  19.38
    (seeds 0-3)       16.36  17.18  15.92  17.89

pycollide's 16 flanks lie between 14.3 and 19.0, mean 17.2 (standard deviation 1.4), one
of them below 15; the heaps (the mean of their two flanks) between 15.7 and 18.8.  The
build before the torque arms in v_c (the lever arms of LAMMPS's pair granular) pours
the same heaps: mean 17.2 (1.3), heaps 15.8 to 18.3.  LAMMPS ``pair_style granular``
pouring the first four scenes with the same law (its own lever arms; ``--engine
lammps``, 444 to 481 s a pour) makes flanks of 14.6 to 19.4, mean 17.2 (1.5), heaps
15.2 to 18.6: pycollide's four heaps are 0.5 +- 0.9 degrees steeper, the same heap.

The spread of the radii matters.  With ``--radii 0.4,0.6`` the same eight pours
(pycollide, the law) make flanks of 10.6 to 17.8 degrees, mean 14.7 (2.1), seven of 16
below 15, heaps 11.3 to 16.5: 2.5 +- 0.8 degrees below the wide spread (standard errors
over the eight heaps), the narrow spread's discs ordering into patches along which the
heap's surface rolls off.  LAMMPS ``pair_style granular`` with the same law (its own
lever arms) poured those narrow scenes too (``--engine lammps``):

    --radii 0.4,0.6     0      1      2      3      4      5      6      7
    pycollide         16.75  10.61  17.81  14.14  15.14  15.85  12.97  15.19
                      13.32  11.95  15.24  16.89  16.41  13.06  12.70  16.78
    (the build before v_c took the torque arms)
                      14.22  16.08  15.39  12.05  15.86  12.93  13.51  14.67
                      15.73  14.68  15.87  14.96  18.50  14.41  15.80  15.75
    LAMMPS            17.69  12.66  16.67  18.55  13.56  14.88  16.97  16.61
                      15.07  17.17  15.47  17.55  12.07  12.97  13.87  17.05

LAMMPS's 16 flanks lie between 12.1 and 18.6, mean 15.6 (2.0); the build before, 12.1
to 18.5, mean 15.0 (1.5).  One pour in LAMMPS takes 525 to 583 s on one core, pycollide
196 to 300 s (two side by side on this 2-core host).  With either spread the law of
section 7 (no rolling resistance: discs roll freely) makes low heaps for MU = 0.5: the
narrow spread's at the lower edge of the 15 to 35 degrees expected of granular heaps,
the wide spread's inside it.  The diagnostics below are narrow-spread pours
(``--radii 0.4,0.6``) of the build before v_c took the torque arms.

What keeps these heaps low is rolling.  ``--engine lammps --no-rotation`` pours
discs that never turn (``fix nve`` instead of ``nve/sphere disc``: a diagnostic outside
the law); they arch across an 8 m opening, so these pours use ``--opening 14``.  Seed 0:

    --opening 14, seed 0,            flanks (degrees)
    --radii 0.4,0.6, the build before
    LAMMPS, discs that never turn    52.90 / 53.62
    LAMMPS, the law                  12.10 / 12.25
    pycollide, the law               14.08 / 12.95

Three LAMMPS pours with resistance to rolling came out steeper.  ``--engine lammps
--rolling MU_ROLL`` adds LAMMPS's ``rolling sds KT CT MU_ROLL`` to every contact, pairs and
walls alike: a rolling spring and dashpot with the pairs' KT and CT (the walls' too),
capped at MU_ROLL |F_n|, torque arm the reduced radius.  It is another diagnostic outside
the law: section 7 has no rolling resistance.  A larger MU steepens the heap as well.
Flanks left / right, degrees:

    pour (flat floor, --opening 8,           seed 0           seed 1
    --radii 0.4,0.6, the build before)
    pycollide, --mu 0.25                     12.94 / 10.34
    pycollide, --mu 0.5 (the issue's)        14.22 / 15.73    16.08 / 14.68
    LAMMPS, --mu 0.5                         17.69 / 15.07    12.66 / 17.17
    pycollide, --mu 1                        19.09 / 17.75 *  17.62 / 17.96
    LAMMPS, --mu 0.5 --rolling 0.1           21.29 / 18.74    17.16 / 17.68
    LAMMPS, --mu 0.5 --rolling 0.2           21.12 / 22.68

(* kinetic energy 0.071 J at the 600,000 steps allowed, against 0.050 for settled.)
The six flanks with rolling resisted lie between 17.2 and 22.7 degrees; the law's 32
narrow-spread flanks of the build before (eight seeds, two codes) lie between 12.1 and
18.6.  These are few pours of a chaotic process: with the narrow spread the law does not
put every heap at MU = 0.5 inside 15 to 35 degrees, with the wide spread (the default)
it puts all eight there, one flank of 16 at 14.3.  Resistance to rolling (LAMMPS's
``rolling sds``) steepens every heap; section 7 does not have it.

Variants (pycollide, ``--radii 0.4,0.6``, the build before, seed 0 unless said):
``--restitution 0.2`` 11.93 / 18.75; ``--opening 6``
(a slower stream) 14.91 / 14.10 and 16.18 / 17.57 (seed 1); the build before the
tangential step along t 17.04 / 16.01 (flat) and 17.6 / 18.4 (rough).  ``--drop 0.5``
chokes the opening.

On the rough floor the frictionless heap's angle is that of a frictionless packing's own
geometric friction, about 0.1 (tan 6 degrees; Peyneau and Roux, Phys. Rev. E 78, 011307
(2008) find 0.1 for frictionless spheres), not of the pour: with ``--floor rough``,
``--radii 0.3,0.7`` gives 6.44 / 6.15, ``--restitution 0.8`` 6.24 / 6.57 and ``--drop 2``
(the stream lands at sqrt(2) the speed) 5.70 / 6.36.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import NamedTuple, Optional

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import pycollide as pc  # noqa: E402
from pycollide.core import laws  # noqa: E402

R_MIN, R_MAX = 0.3, 0.7         # disc radii [m]
R_FIXED = 0.5                   # the funnel's and silo's fixed discs [m]
PACKING = 0.8                   # the heap's area fraction, for its size estimates
FUNNEL_ANGLE = 60.0             # funnel walls from the horizontal [degrees]
KE_PER_DISC = 1e-6              # settled: kinetic energy below this x N m g d
GAP_TARGET = 1.0                # the opening is raised to this x D above the apex
GAP_MIN = 0.5                   # ... whenever the apex comes closer than this x D
APEX_CLEAR = 2.5                # discs this close below the opening are not the heap [m]


class Geometry(NamedTuple):
    """The pour's lengths [m]: box width, funnel opening, funnel top width, the opening's
    height, the funnel's top, the silo's top; and ``drop``, the opening's height above the
    heap's top after each lift, in openings (1 unless ``--drop``)."""

    box_width: float
    opening: float
    top_width: float
    y_opening: float
    y_funnel_top: float
    y_silo_top: float
    drop: float = GAP_TARGET


def _chain(p, q, spacing):
    """Centres of fixed discs from p to q, at most ``spacing`` apart, float64 (K, 2)."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    k = max(1, math.ceil(np.hypot(*(q - p)) / spacing))
    t = np.linspace(0.0, 1.0, k + 1)[:, None]
    return p + t * (q - p)


def geometry(n: int, radii=(R_MIN, R_MAX), drop: float = GAP_TARGET,
             opening: Optional[float] = None) -> Geometry:
    """The box and funnel for ``n`` discs of radii uniform in ``radii`` (module
    docstring), the opening (``opening`` m, or by the rule below when None) at its first
    height ``drop`` openings above the floor; lengths scale with sqrt(n)."""
    r_min, r_max = radii
    mean_area = math.pi * (r_min ** 2 + r_min * r_max + r_max ** 2) / 3.0   # E[pi r^2]
    heap_area = n * mean_area / PACKING
    # a triangular heap of flank angle a has area h^2 / tan a and half base h / tan a
    half_base_15 = math.sqrt(heap_area / math.tan(math.radians(15.0)))
    # a slow stream: a wider opening (0.23 sqrt(area), 16 m for 5000 discs) pours so fast
    # that the heap's flanks flow as avalanches and settle some 3 degrees flatter; 8 mean
    # diameters still drain without arching
    if opening is None:
        opening = max(8.0, 0.113 * math.sqrt(heap_area))
    top_width = 3.5 * opening
    y_opening = drop * opening
    funnel_h = 0.5 * (top_width - opening) * math.tan(math.radians(FUNNEL_ANGLE))
    return Geometry(box_width=2.2 * half_base_15, opening=opening, top_width=top_width,
                    y_opening=y_opening, y_funnel_top=y_opening + funnel_h,
                    y_silo_top=math.nan, drop=drop)


def pour_scene(n: int = 5000, mu: Optional[float] = 0.5, seed: int = 0, radii=(R_MIN, R_MAX),
               drop: float = GAP_TARGET, floor: str = "flat", opening: Optional[float] = None,
               stiffness: float = 1e5, restitution: float = 0.4, dt: float = 2.8e-4):
    """The pour of ``n`` discs (module docstring); ``mu`` None or 0: no friction statement;
    ``floor`` "flat" (the box's floor wall) or "rough" (fixed discs glued on it).

    Returns (scene, geometry): the scene's first ``n`` discs move (user ids 0..n-1), the
    rest are the fixed discs of the funnel and the silo.
    """
    if floor not in ("flat", "rough"):
        raise ValueError(f"floor must be 'flat' or 'rough', got {floor!r}")
    g = geometry(n, radii, drop, opening)
    r_min, r_max = radii
    rng = np.random.default_rng(seed)
    radii = rng.uniform(r_min, r_max, size=n)
    a = 2.1 * r_max                                   # lattice spacing: no initial contact
    clear = R_FIXED + r_max + 0.05                    # site to wall-line distance
    # lattice sites inside the funnel and the silo above it, lowest rows first
    half_open, half_top = 0.5 * g.opening, 0.5 * g.top_width
    slope = math.tan(math.radians(FUNNEL_ANGLE))
    cols = np.arange(-half_top + clear + 0.5 * a, half_top - clear, a)
    sites = []
    y = g.y_opening + a
    while sum(len(s) for s in sites) < n:
        if y < g.y_funnel_top:
            # distance from (x, y) to the funnel wall line, measured perpendicular to it
            half = half_open + (y - g.y_opening) / slope
            ok = (half - np.abs(cols)) * math.sin(math.radians(FUNNEL_ANGLE)) > clear
        else:
            ok = np.abs(cols) < half_top - clear
        sites.append(np.stack([cols[ok], np.full(ok.sum(), y)], axis=1))
        y += a
    sites = np.concatenate(sites)[:n]
    jitter = 0.5 * (0.5 * a - radii)[:, None]
    moving = sites + rng.uniform(-1.0, 1.0, size=(n, 2)) * jitter
    y_silo_top = float(moving[:, 1].max()) + 2.0 * a
    g = g._replace(y_silo_top=y_silo_top)
    # the funnel's two walls and the silo's two walls, chains of overlapping fixed discs
    # (spacing R_FIXED: no disc of radius >= 0.4 passes between two of them)
    fixed = np.concatenate([
        _chain((-half_open - R_FIXED, g.y_opening), (-half_top - R_FIXED, g.y_funnel_top), R_FIXED),
        _chain((half_open + R_FIXED, g.y_opening), (half_top + R_FIXED, g.y_funnel_top), R_FIXED),
        _chain((-half_top - R_FIXED, g.y_funnel_top + R_FIXED), (-half_top - R_FIXED, y_silo_top),
               R_FIXED),
        _chain((half_top + R_FIXED, g.y_funnel_top + R_FIXED), (half_top + R_FIXED, y_silo_top),
               R_FIXED)])
    # floor "rough" (as experiments glue grains to the base): fixed discs of the moving
    # discs' sizes side by side on y = 0, 0.02 m apart, so that no disc slides or rolls
    # along it; "flat": the box's floor wall alone
    floor_r = np.zeros(0)
    floor_x = np.zeros(0)
    if floor == "rough":
        floor_r = rng.uniform(r_min, r_max, size=int(g.box_width / (2.0 * r_min)) + 2)
        floor_x = -0.5 * g.box_width + np.cumsum(2.0 * floor_r + 0.02) - floor_r - 0.01
        keep = floor_x + floor_r < 0.5 * g.box_width
        floor_r, floor_x = floor_r[keep], floor_x[keep]
    fixed_r = np.concatenate([np.full(len(fixed), R_FIXED), floor_r])
    fixed = np.concatenate([fixed, np.stack([floor_x, floor_r], axis=1)])
    nf = len(fixed)
    all_radii = np.concatenate([radii, fixed_r])
    masses = (all_radii / 0.5) ** 2
    damping = laws.LinearSpringDashpot.damping_for_restitution(restitution, 0.5, stiffness)
    scene = pc.Scene(
        positions=np.concatenate([moving, fixed]), velocities=np.zeros((n + nf, 2)),
        masses=masses, radii=all_radii, fixed=np.concatenate([np.zeros(n, bool), np.ones(nf, bool)]),
        dt=dt, steps=1, integrator="velocity-verlet", gravity=(0.0, -9.81),
        contact=pc.Contact(stiffness, damping),
        walls=pc.Walls(-0.5 * g.box_width, 0.0, 0.5 * g.box_width, math.inf, stiffness),
        friction=pc.Friction(mu) if mu else None)
    return scene, g


class Pour(NamedTuple):
    """A finished pour: the moving discs' final positions float64 (n, 2) [m] and radii (n,),
    the steps run, whether it settled, the kinetic energy [J] and its threshold, the
    number of moving discs still above the funnel's opening, the wall time [s], the
    funnel's lifts, the final geometry, and the fixed discs' positions and radii."""

    positions: np.ndarray
    radii: np.ndarray
    steps: int
    settled: bool
    kinetic: float
    threshold: float
    in_funnel: int
    seconds: float
    raises: int
    geometry: Geometry
    fixed_positions: np.ndarray
    fixed_radii: np.ndarray


def apex_height(positions, radii, velocities, n: int, geom: Geometry) -> float:
    """The heap's top [m] under the opening: the median, over bins of 1 m across the
    opening, of the highest y + r of the first ``n`` (moving) discs in the bin that are
    slower than 3 m/s and more than APEX_CLEAR below the opening (0 for an empty bin).

    The falling stream is faster (a disc leaving the opening has 7 m/s once it has fallen
    APEX_CLEAR) while the heap's top under the opening may flow slowly (a speed limit of
    0.5 m/s misses it, and the heap chokes the opening); the median ignores the few discs
    at the top of a bounce and a momentary arch across the opening."""
    x, y = positions[:n, 0], positions[:n, 1]
    speed = np.hypot(velocities[:n, 0], velocities[:n, 1])
    near = (np.abs(x) < 0.5 * geom.opening) & (y < geom.y_opening - APEX_CLEAR) & (speed < 3.0)
    centres, top = surface_profile(positions[:n][near], radii[:n][near], -0.5 * geom.opening,
                                   0.5 * geom.opening, 1.0)
    return float(np.median(np.nan_to_num(top, nan=0.0)))


def raise_funnel(sim, geom: Geometry, lift: float) -> Geometry:
    """Lift the funnel, the silo and every disc above the opening by ``lift`` in ``sim``
    (:meth:`pycollide.Simulation.translate`: velocities, spins and every contact's
    tangential history are kept, in the heap as in the funnel); the discs below keep their
    places.  Returns the geometry to match."""
    # the funnel's lowest fixed discs sit on y_opening; the rough floor stays
    up = sim.positions[:, 1] > geom.y_opening - 1e-9
    sim.translate(up, (0.0, lift))
    return geom._replace(y_opening=geom.y_opening + lift, y_funnel_top=geom.y_funnel_top + lift,
                         y_silo_top=geom.y_silo_top + lift)


def diagnostic_problem(engine: str, rotation: bool, rolling: Optional[float],
                       mu: float) -> Optional[str]:
    """What is wrong with pouring by ``engine`` ("pycollide" or "lammps") with
    ``rotation`` False (discs that never turn) or ``rolling`` MU_ROLL (resistance to
    rolling) in a scene of friction coefficient ``mu`` (0: none), as one sentence; None
    when nothing is.  Both diagnostics lie outside the law of section 7: LAMMPS only, and
    not together (``rolling sds`` acts on spins); rolling resistance needs friction."""
    if engine not in ("pycollide", "lammps"):
        return f"engine must be 'pycollide' or 'lammps', got {engine!r}"
    if rolling is not None:
        if not (math.isfinite(rolling) and rolling > 0.0):
            return f"the rolling coefficient must be a positive number, got {rolling!r}"
        if not mu > 0.0:
            return "resistance to rolling needs a frictional scene (friction MU > 0)"
        if engine == "pycollide":
            return ("resistance to rolling: LAMMPS only (engine='lammps'); the law of "
                    "section 7 has none")
        if not rotation:
            return "resistance to rolling needs discs that turn (not with rotation off)"
    if not rotation and engine == "pycollide":
        return "discs that never turn: LAMMPS only (engine='lammps')"
    return None


def open_simulation(scene, threads: int = 2, engine: str = "pycollide", rotation: bool = True,
                    rolling: Optional[float] = None, lammps_arms: bool = False):
    """(sim, kinetic): ``scene`` in a running simulation with ``step``, ``positions``,
    ``velocities`` and ``translate``, and a function of it giving the kinetic energy,
    rotation included [J].  ``engine`` "pycollide" (:class:`pycollide.Simulation`) or
    "lammps" (tools/peers/lammps_granular.py: LAMMPS ``pair_style granular`` with the
    same law, the same discs, walls and time step, one thread; needs the peers extra).
    ``rotation`` False (LAMMPS only): discs that never turn (``fix nve``), a diagnostic
    outside the law of section 7.  ``rolling`` MU_ROLL (LAMMPS only): resistance to rolling
    on every contact (``rolling sds KT CT MU_ROLL``: the pairs' KT and CT, for the walls
    too, capped at MU_ROLL |F_n|), the other diagnostic outside the law; a frictional
    scene only.  ``lammps_arms`` (pycollide only): a pair's contact velocity with the
    full radii, as LAMMPS computes it (``Engine.use_lammps_lever_arms``), for
    trajectory comparisons with ``engine="lammps"``."""
    problem = diagnostic_problem(engine, rotation, rolling,
                                 0.0 if scene.friction is None else scene.friction.mu)
    if problem is not None:
        raise ValueError(problem)
    if engine == "pycollide":
        sim = pc.Simulation(scene, threads=threads)
        if lammps_arms:
            sim._engine.use_lammps_lever_arms()
        return sim, lambda s: s.energy().kinetic
    from tools.peers import lammps_granular
    unmapped = [what for what, there in (
        ("segment walls", scene.segments is not None and len(scene.segments) > 0),
        ("a periodic box", scene.periodic is not None),
        ("a contact thickness H", scene.contact.thickness != 0.0),
        (f"the integrator {scene.integrator!r}", scene.integrator != "velocity-verlet"))
        if there]
    if unmapped:
        raise ValueError("the LAMMPS pour takes a walled box, discs and velocity Verlet; "
                         "this scene has " + ", ".join(unmapped))
    w = scene.walls
    if scene.friction is None:
        mu, kt, ct, ktw = 0.0, 0.0, 0.0, 0.0
    else:
        mu, kt, ct, ktw = scene.friction.resolved(scene.contact,
                                                  None if w is None else w.stiffness)
    spins = (np.zeros(scene.n) if scene.angular_velocities is None
             else scene.angular_velocities)
    sim = lammps_granular.Simulation(
        scene.positions, scene.velocities, spins, scene.masses, scene.radii,
        K=scene.contact.stiffness, C=scene.contact.damping, MU=mu, KT=kt, CT=ct, dt=scene.dt,
        walls=None if w is None else (w.xmin, w.ymin, w.xmax, w.ymax, w.stiffness),
        KTW=ktw, gravity=scene.gravity or (0.0, 0.0), fixed=scene.fixed, rotation=rotation,
        rolling=None if rolling is None else (kt, ct, rolling))
    return sim, lambda s: s.kinetic()


def pour(scene, geom: Geometry, n: int, threads: int = 2, chunk: int = 2000,
         max_steps: int = 600_000, progress=None, engine: str = "pycollide",
         rotation: bool = True, rolling: Optional[float] = None) -> Pour:
    """Run ``scene`` (from :func:`pour_scene`) until it settles (module docstring) or
    ``max_steps``, raising the funnel to put its opening ``geom.drop`` openings above the
    heap whenever it comes within half that;
    ``progress(steps, kinetic, in_funnel, y_opening)`` is called after each chunk.
    ``engine``, ``rotation``, ``rolling``: :func:`open_simulation`'s."""
    sim, kinetic_of = open_simulation(scene, threads, engine, rotation, rolling)
    try:
        return _pour(sim, kinetic_of, scene, geom, n, chunk, max_steps, progress)
    finally:
        if engine == "lammps":
            sim.close()         # (LAMMPS's instance holds its memory until closed)


def _pour(sim, kinetic_of, scene, geom, n, chunk, max_steps, progress) -> Pour:
    m_mean = float(scene.masses[:n].mean())
    d_mean = 2.0 * float(scene.radii[:n].mean())
    threshold = KE_PER_DISC * n * m_mean * 9.81 * d_mean
    below = 0
    t0 = time.perf_counter()
    steps = 0
    kinetic = math.inf
    in_funnel = n
    raises = 0
    while steps < max_steps:
        sim.step(chunk)
        steps += chunk
        kinetic = kinetic_of(sim)
        in_funnel = int(np.count_nonzero(sim.positions[:n, 1] > geom.y_opening))
        if progress is not None:
            progress(steps, kinetic, in_funnel, geom.y_opening)
        if in_funnel:
            apex = apex_height(sim.positions, scene.radii, sim.velocities, n, geom)
            if geom.y_opening - apex < GAP_MIN / GAP_TARGET * geom.drop * geom.opening:
                geom = raise_funnel(sim, geom, apex + geom.drop * geom.opening - geom.y_opening)
                raises += 1
        below = below + 1 if (in_funnel == 0 and kinetic < threshold) else 0
        if below == 2:
            break
    return Pour(positions=sim.positions[:n].copy(), radii=scene.radii[:n].copy(),
                steps=steps, settled=below == 2, kinetic=kinetic, threshold=threshold,
                in_funnel=in_funnel, seconds=time.perf_counter() - t0, raises=raises,
                geometry=geom, fixed_positions=sim.positions[n:].copy(),
                fixed_radii=scene.radii[n:].copy())


class Flank(NamedTuple):
    """One flank's fit: the angle [degrees] (> 0: the heap falls away from the axis), the
    line y = intercept + slope x over [x_from, x_to] [m], and the bins used."""

    angle: float
    slope: float
    intercept: float
    x_from: float
    x_to: float
    bins: int


def surface_profile(positions, radii, x_min: float, x_max: float, bin_width: float):
    """The heap's top per column bin: (bin centres float64 (B,), top y + r of the highest
    disc whose centre lies in the bin, float64 (B,), NaN where none)."""
    edges = np.arange(x_min, x_max + bin_width, bin_width)
    k = np.clip(np.searchsorted(edges, positions[:, 0], side="right") - 1, 0, len(edges) - 2)
    top = np.full(len(edges) - 1, -np.inf)
    np.maximum.at(top, k, positions[:, 1] + radii)
    top[~np.isfinite(top)] = np.nan
    return 0.5 * (edges[:-1] + edges[1:]), top


def repose_angles(positions, radii, box_width: float, axis: float = 0.0):
    """Both flanks' :class:`Flank` (left, right) of the heap ``positions``/``radii`` (float64
    (n, 2) and (n,), m) on the floor y = 0 of a box of ``box_width`` centred on ``axis``."""
    d = 2.0 * float(np.mean(radii))
    centres, top = surface_profile(positions, radii, axis - 0.5 * box_width,
                                   axis + 0.5 * box_width, d)
    flanks = []
    for side in (-1.0, 1.0):
        outward = side * (centres - axis)
        tall = (outward >= 0) & (top >= 3.0 * d)
        toe = float(outward[tall].max()) if tall.any() else 0.0
        use = tall & (outward >= 0.2 * toe) & (outward <= 0.8 * toe)
        if use.sum() < 3:
            flanks.append(Flank(math.nan, math.nan, math.nan, math.nan, math.nan, int(use.sum())))
            continue
        slope, intercept = np.polyfit(centres[use], top[use], 1)
        lo, hi = axis + side * 0.2 * toe, axis + side * 0.8 * toe
        flanks.append(Flank(math.degrees(math.atan(-side * slope)), float(slope),
                            float(intercept), min(lo, hi), max(lo, hi), int(use.sum())))
    return tuple(flanks)


def draw(results, geom: Geometry, path: Path) -> None:
    """Both heaps, discs to scale (the rough floor's fixed discs grey), with the fitted
    flank lines, as a PNG at ``path``.
    ``results``: [(title, Pour, (left, right))]."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection

    height = max(float((p.positions[:, 1] + p.radii).max()) for _, p, _ in results) + 3.0
    w = geom.box_width
    fig, axes = plt.subplots(len(results), 1, figsize=(12, 1.0 + len(results) * 12 * height / w),
                             squeeze=False)
    for ax, (title, p, flanks) in zip(axes[:, 0], results):
        low = p.fixed_positions[:, 1] < height + 1.0              # the floor, not the funnel
        ax.add_collection(EllipseCollection(2 * p.fixed_radii[low], 2 * p.fixed_radii[low], 0.0,
                                            units="xy", offsets=p.fixed_positions[low],
                                            offset_transform=ax.transData, facecolors="#9a9a9a",
                                            edgecolors="#555555", linewidths=0.2))
        ax.add_collection(EllipseCollection(2 * p.radii, 2 * p.radii, 0.0, units="xy",
                                            offsets=p.positions, offset_transform=ax.transData,
                                            facecolors="#c8a165", edgecolors="#6b4f2a",
                                            linewidths=0.2))
        for f in flanks:
            if math.isfinite(f.angle):
                xs = np.array([f.x_from, f.x_to])
                ax.plot(xs, f.intercept + f.slope * xs, color="#1f4e9c", lw=1.5)
        angles = ", ".join(f"{f.angle:.1f}" for f in flanks)
        ax.set_title(f"{title}: flanks {angles} degrees", fontsize=10)
        ax.plot([-w / 2, -w / 2, w / 2, w / 2], [height, 0, 0, height], color="k", lw=1)
        ax.set_xlim(-w / 2 - 1, w / 2 + 1)
        ax.set_ylim(-1, height)
        ax.set_aspect("equal")
        ax.set_yticks([0, 10 * math.floor(height / 10)])
        ax.tick_params(labelsize=8)
    axes[-1, 0].set_xlabel("x [m]", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


CASES = ("friction", "none")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5000, help="moving discs (default 5000)")
    ap.add_argument("--mu", type=float, default=0.5, help="friction coefficient (default 0.5)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--restitution", type=float, default=0.4,
                    help="restitution setting the normal damping (default 0.4)")
    ap.add_argument("--radii", default=f"{R_MIN:g},{R_MAX:g}", metavar="RMIN,RMAX",
                    help=f"the moving discs' radii, uniform in [RMIN, RMAX] m "
                         f"(default {R_MIN:g},{R_MAX:g})")
    ap.add_argument("--drop", type=float, default=GAP_TARGET, metavar="X",
                    help=f"the funnel's opening is lifted to X opening widths above the heap "
                         f"whenever it comes within X/2 (default {GAP_TARGET:g})")
    ap.add_argument("--opening", type=float, default=None, metavar="M",
                    help="the funnel's opening [m] (default max(8, 0.113 sqrt(heap area)))")
    ap.add_argument("--floor", choices=("flat", "rough"), default="flat",
                    help="the box's own floor wall (default), or fixed discs glued on it")
    ap.add_argument("--engine", choices=("pycollide", "lammps"), default="pycollide",
                    help="which code pours: pycollide (default) or LAMMPS pair_style granular "
                         "with the same law, on one thread whatever --threads says (needs "
                         "the peers extra)")
    ap.add_argument("--no-rotation", action="store_true",
                    help="with --engine lammps: discs that never turn (fix nve), a diagnostic "
                         "of what rolling does; not the law of section 7")
    ap.add_argument("--rolling", type=float, default=None, metavar="MU_ROLL",
                    help="with --engine lammps, the friction pour only: resistance to rolling "
                         "on every contact (LAMMPS rolling sds KT CT MU_ROLL), a diagnostic; "
                         "not the law of section 7")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-steps", type=int, default=600_000)
    ap.add_argument("--case", choices=CASES + ("both",), default="both",
                    help="which pour to run (default both)")
    ap.add_argument("--save", type=Path, default=None, metavar="PREFIX",
                    help="save each pour's final state to PREFIX-CASE.npz")
    ap.add_argument("--draw", type=Path, nargs=2, default=None, metavar="NPZ",
                    help="run nothing: draw the two saved pours (friction, none)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "repose.png",
                    help="picture (PNG); 'none': no picture")
    a = ap.parse_args(argv)
    try:
        r_min, r_max = (float(t) for t in a.radii.split(","))
    except ValueError:
        ap.error(f"--radii: expected RMIN,RMAX, got {a.radii!r}")
    if not (0.0 < r_min <= r_max and a.drop > 0.0):
        ap.error("--radii needs 0 < RMIN <= RMAX and --drop a positive number")
    if a.opening is not None and not (math.isfinite(a.opening) and a.opening > 2.0 * r_max):
        ap.error(f"--opening must be wider than the largest disc ({2.0 * r_max:g} m), "
                 f"got {a.opening:g}")
    if a.rolling is not None and a.case != "friction":
        ap.error("--rolling needs the friction pour alone (--case friction)")
    problem = diagnostic_problem(a.engine, not a.no_rotation, a.rolling, a.mu)
    if problem is not None:
        ap.error(problem)
    if a.engine == "lammps" and a.draw is None:
        try:
            from tools.peers import lammps_granular  # noqa: F401
        except (ImportError, OSError) as e:
            print(f"repose.py: --engine lammps needs the lammps module "
                  f"(pip install -e '.[peers]'): {e}", file=sys.stderr)
            return 1
    results = []
    if a.draw is not None:
        for path in a.draw:
            z = np.load(path, allow_pickle=False)
            geom = Geometry(*z["geometry"])
            p = Pour(z["positions"], z["radii"], int(z["steps"]), bool(z["settled"]),
                     float(z["kinetic"]), float(z["threshold"]), int(z["in_funnel"]),
                     float(z["seconds"]), int(z["raises"]), geom, z["fixed_positions"],
                     z["fixed_radii"])
            results.append((str(z["title"]), p, _report(str(z["title"]), p, geom, float(z["dt"]))))
    cases = CASES if a.case == "both" else (a.case,)
    for case in (cases if a.draw is None else ()):
        mu = a.mu if case == "friction" else None
        title = f"friction MU = {a.mu:g}" if mu else "no friction"
        if a.engine == "lammps":
            title = (f"LAMMPS, {title}" + (", discs that never turn" if a.no_rotation else "")
                     + (f", rolling resistance {a.rolling:g}" if a.rolling is not None else ""))
        scene, geom = pour_scene(a.n, mu=mu, seed=a.seed, radii=(r_min, r_max), drop=a.drop,
                                 restitution=a.restitution, floor=a.floor,
                                 opening=a.opening)
        print(f"{title}: {a.n} discs (+{scene.n - a.n} fixed), box width {geom.box_width:.1f} m, "
              f"opening {geom.opening:.1f} m at y = {geom.y_opening:.1f} m, dt = {scene.dt:g} s",
              flush=True)

        def progress(steps, kinetic, in_funnel, y_opening):
            print(f"  step {steps:7d}  t = {steps * scene.dt:6.1f} s  kinetic {kinetic:10.4g} J  "
                  f"in the funnel {in_funnel}  opening at y = {y_opening:.1f} m", flush=True)

        try:
            p = pour(scene, geom, a.n, threads=a.threads, max_steps=a.max_steps,
                     progress=progress, engine=a.engine, rotation=not a.no_rotation,
                     rolling=a.rolling)
        except Exception as e:
            if a.engine != "lammps":
                raise
            # (LAMMPS reports its errors as exceptions: lost atoms, a bad command)
            print(f"repose.py: LAMMPS stopped the pour: {str(e).strip().splitlines()[0]}",
                  file=sys.stderr)
            return 1
        results.append((title, p, _report(title, p, p.geometry, scene.dt)))
        if a.save is not None:
            np.savez(f"{a.save}-{case}.npz", title=title, dt=scene.dt,
                     radii_range=np.array([r_min, r_max]),
                     geometry=np.array(p.geometry), **{k: v for k, v in p._asdict().items()
                                                       if k != "geometry"})
    if str(a.out) != "none" and len(results) == 2:
        draw(results, results[0][1].geometry, a.out)
        print(f"picture: {a.out}")
    return 0


def _report(title, p: Pour, geom: Geometry, dt: float):
    """Print one pour's settle numbers and flank angles; returns the flanks."""
    flanks = repose_angles(p.positions, p.radii, geom.box_width)
    state = "settled" if p.settled else "NOT settled"
    print(f"{title}: {state} after {p.steps} steps ({p.steps * dt:.1f} s, wall {p.seconds:.0f} s): "
          f"kinetic {p.kinetic:.3g} J < {p.threshold:.3g} J = {KE_PER_DISC:g} N m g d "
          f"({p.in_funnel} discs above the opening; the funnel lifted {p.raises} times, "
          f"to y = {geom.y_opening:.1f} m)")
    for name, f in zip(("left", "right"), flanks):
        print(f"  {name} flank: {f.angle:.2f} degrees (slope {f.slope:+.4f}, "
              f"x {f.x_from:.1f} .. {f.x_to:.1f} m, {f.bins} bins)", flush=True)
    return flanks


if __name__ == "__main__":
    sys.exit(main())
