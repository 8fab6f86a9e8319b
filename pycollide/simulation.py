"""The Python stepping loop over the compiled engine."""
from __future__ import annotations

import operator
import time as _time
from typing import Callable, Iterable, NamedTuple, Optional

import numpy as np

from ._version import __version__
from .frames import CellInfo, Frame
from .scene import Scene, SceneError, outside_walls, validate
from .core import laws
from .core.threads import default_threads, resolve_threads


class InstabilityError(FloatingPointError):
    """The simulation went bad: .step is the step at which it was detected,
    .particle the first bad particle (-1 when no single particle is to blame)."""

    def __init__(self, step: int, particle: int, reason: str):
        self.step = step
        self.particle = particle
        self.reason = reason
        who = f", first bad particle {particle}" if particle >= 0 else ""
        super().__init__(f"unstable at step {step}{who}: {reason}")


class Energy(NamedTuple):
    """Energies [J] of one state.  With ``friction``, ``kinetic`` includes the
    rotational part sum I w^2 / 2 (also given as ``rotational``) and
    ``potential`` the tangential springs' sum KT |xi|^2 / 2 (``tangential``);
    without it those two are 0.0 and the others are what they always were."""

    kinetic: float
    potential: float
    total: float
    contacts: int
    max_overlap: float
    rotational: float = 0.0
    tangential: float = 0.0


def build_info() -> dict:
    """Version, whether the kernels were compiled with OpenMP and with the SSE2 loops,
    the default thread count and the cores."""
    from .core import _buildinfo

    return {
        "version": __version__,
        "openmp": _buildinfo.openmp_enabled(),
        "simd": _buildinfo.simd_enabled(),
        "threads": default_threads(),
        "cores": _buildinfo.num_procs(),
    }


class Simulation:
    """A scene being simulated.

    >>> import pycollide as pc
    >>> scene = pc.Scene(positions=[[0.0, 0.0], [2.0, 0.0]], velocities=[[1.0, 0], [-1.0, 0]],
    ...                  masses=[1, 1], radii=[0.5, 0.5], dt=1e-3, steps=2000,
    ...                  contact=pc.Contact(1e4), integrator="velocity-verlet")
    >>> sim = pc.Simulation(scene, threads=1)
    >>> sim.step(2000)
    >>> bool(sim.velocities[0, 0] < 0)     # they bounced
    True

    Threads (``threads=``) only change the speed, never the result: every
    kernel writes per particle and sums in a fixed order.
    ``skin`` is the Verlet-list buffer; None (default) chooses it
    automatically, starting at 0.45 x the reach of the smallest radius class
    (``core._integrate.DEFAULT_SKIN``) and tuned by a hill climb on a model of
    the cost per step made of counts (list entries, search work, builds per
    step), so the skins are the same on any thread count.  It changes only
    the speed: results are bitwise the same for any skin.  ``reorder_every``: sort particles in memory by cell every
    that many list rebuilds (0: never); invisible in every output.
    ``cg_tol`` / ``cg_maxiter``: relative residual and iteration cap of the
    conjugate-gradient solves of ``implicit-euler`` and ``implicit-linear``
    (see :meth:`cg_stats`); ``newton_tol`` / ``newton_maxiter``: an
    ``implicit-euler`` step has converged when the largest component of a
    Newton step is at most ``newton_tol`` x the smallest radius, within at
    most ``newton_maxiter`` iterations.

    One step, in order (``integrator`` as docs/format.md section 2; see
    ``pycollide.core._integrate`` for the exact formulas):

    1. if the forces are stale: check the neighbour list (rebuild from the
       spatial hash when a particle moved more than skin/2), gather forces;
    2. the integrator's kicks and drifts, gathering forces again where the
       method needs them; positions in a periodic box are wrapped after each
       drift;
    3. ``timestep += 1``; ``time = timestep * dt``.
    """

    def __init__(self, scene: Scene, threads: Optional[int] = None, skin: Optional[float] = None,
                 cg_tol: float = 1e-10, cg_maxiter: int = 1000, reorder_every: int = 8,
                 newton_tol: float = 1e-9, newton_maxiter: int = 100):
        from .core import _integrate

        if not isinstance(scene, Scene):
            raise TypeError(f"expected a pycollide.Scene, got {type(scene).__name__}")
        # the scene may have changed since it was built (scene.radii[0] = -1,
        # scene.dt = ...): the engine takes only what validate accepts
        validate(scene)
        if scene.integrator not in _integrate.INTEGRATOR_CODES:
            raise SceneError(f"integrator {scene.integrator!r} is not available in this build")
        self.scene = scene
        self.dt = scene.dt
        self.integrator = scene.integrator
        self._engine = _integrate.Engine(
            scene.positions, scene.velocities, scene.masses, scene.radii, scene.fixed,
            contact=scene.contact, walls=scene.walls, periodic=scene.periodic,
            gravity=scene.gravity, nthreads=resolve_threads(threads), skin=skin,
            reorder_every=reorder_every, law=laws.law_of(scene.contact).code if scene.contact else 0,
            segments=scene.segments,
            friction=(scene.friction.resolved(scene.contact, scene.walls.stiffness if scene.walls
                                              else None) if scene.friction is not None else None),
            angular_velocities=scene.angular_velocities,
            segment_kt=(scene.friction.segment_stiffnesses(scene.segments)
                        if scene.friction is not None and scene.segments is not None else None))
        self._engine.set_cg(cg_tol, cg_maxiter)
        self._engine.set_newton(newton_tol, newton_maxiter)
        self.timestep = 0

    # -- state -----------------------------------------------------------
    @property
    def n(self) -> int:
        return self.scene.n

    @property
    def time(self) -> float:
        """Simulated time, timestep * dt (seconds)."""
        return self.timestep * self.dt

    @property
    def positions(self) -> np.ndarray:
        """float64 (N, 2), read-only, in the scene's particle order.

        The engine keeps particles sorted by cell in memory, so this is a
        fresh array in the user's order, not a view of the engine's buffer."""
        v = self._engine.positions()
        v.flags.writeable = False
        return v

    @property
    def velocities(self) -> np.ndarray:
        """float64 (N, 2), read-only, in the scene's particle order."""
        v = self._engine.velocities()
        v.flags.writeable = False
        return v

    @property
    def angles(self) -> np.ndarray:
        """float64 (N,) [rad], read-only, in the scene's particle order: the disc
        angles, 0 at the start (they change only with ``friction``)."""
        a = self._engine.angles()
        if a is None:
            a = np.zeros(self.n)
        a.flags.writeable = False
        return a

    @property
    def angular_velocities(self) -> np.ndarray:
        """float64 (N,) [rad/s, counter-clockwise], read-only, in the scene's
        particle order (without ``friction``: the scene's initial values)."""
        w = self._engine.angular_velocities()
        if w is None:
            w = (np.array(self.scene.angular_velocities) if self.scene.angular_velocities
                 is not None else np.zeros(self.n))
        w.flags.writeable = False
        return w

    @property
    def threads(self) -> int:
        return self._engine.threads

    @threads.setter
    def threads(self, value: int) -> None:
        self._engine.threads = resolve_threads(value)

    @property
    def neighbour_builds(self) -> int:
        """How many times the neighbour list was rebuilt from the hash so far."""
        return self._engine.builds

    def cg_stats(self) -> dict:
        """The implicit methods' Newton and CG iterations (``core._integrate.Engine.cg_stats``):
        CG "last" (the last step's, all its solves), "total", "max" (one solve),
        "max_step", "unconverged" (solves at the cap), "residual", "solves";
        Newton (implicit-euler) "newton_last", "newton_total", "newton_max",
        "newton_unconverged", "line_search_failures", "backtracks",
        "inner_builds", "step_norm", "newton_tol" (length units); "steps"."""
        return self._engine.cg_stats()

    def timers(self) -> dict:
        """What the kernels spent so far: seconds in the list (hash, search, mover checks,
        reorders, skin), force and integrate passes, and counters (builds, kept lists,
        reorders, the current skin, search work); every key the engine returns."""
        return self._engine.timers()

    def translate(self, indices, shift) -> None:
        """Move discs rigidly between steps, fixed ones included: a kinematic
        obstacle, a funnel lifted as its heap grows (tools/repose.py).

        ``indices``: the discs' numbers (int array-like (k,), each in 0..n-1,
        no repeats) or a bool mask (n,); ``shift``: (dx, dy) [m], finite.
        Velocities, spins and every contact's tangential history are kept (a
        new Simulation from the moved state would start every history again);
        a contact the move ends, ends at the next step.  In a periodic box the
        moved discs are wrapped back into it; in a walled box a move that
        would take a disc outside the walls is refused.  Nothing moves when
        the arguments are refused (IndexError, ValueError, TypeError).

        >>> import pycollide as pc
        >>> scene = pc.Scene(positions=[[0.0, 0.0], [3.0, 0.0]], velocities=[[0, 0], [0, 0]],
        ...                  masses=[1, 1], radii=[0.5, 0.5], dt=1e-3, steps=1,
        ...                  fixed=[False, True])
        >>> sim = pc.Simulation(scene, threads=1)
        >>> sim.translate([1], (0.0, 2.0))
        >>> sim.positions[1].tolist()
        [3.0, 2.0]
        """
        idx = _disc_indices(indices, self.n)
        try:
            d = np.asarray(shift, dtype=np.float64)
        except (TypeError, ValueError):
            d = np.full(3, np.nan)
        if d.shape != (2,) or not np.isfinite(d).all():
            raise ValueError(f"shift must be two finite numbers (dx, dy), got {shift!r}")
        w = self.scene.walls
        if w is not None and idx.size:
            to = self.positions[idx] + d
            out = outside_walls(to, w)
            if out.any():
                i = int(idx[np.flatnonzero(out)[0]])
                raise ValueError(f"disc {i} would move to {to[np.flatnonzero(out)[0]].tolist()}, "
                                 f"outside the walled box ({w.xmin}, {w.ymin}, {w.xmax}, {w.ymax})")
        if idx.size:
            self._engine.translate(idx, float(d[0]), float(d[1]))

    # -- stepping --------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance n steps (one call into the extension, GIL released).

        ``n``: an integer >= 0; an integer-valued float (``2.0``) counts as
        that integer, as in ``Scene(steps=...)``.  ``1.7``, a bool or text is
        a TypeError naming ``n``, a negative count a ValueError."""
        n = _count("n", n, 0)
        from .core._integrate import NonFiniteState

        try:
            done = self._engine.step(n, self.dt, self.integrator)
        except NonFiniteState as err:
            self.timestep += err.steps_done
            raise InstabilityError(self.timestep, self._first_bad_particle(), err.reason) from None
        except BaseException:
            # Ctrl-C (a signal handler's exception) inside the kernels: the
            # steps completed before it count
            self.timestep += self._engine.steps_last_call
            raise
        self.timestep += done

    def _first_bad_particle(self) -> int:
        x, v = self._engine.positions(), self._engine.velocities()
        bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1))
        if self.scene.periodic is not None:
            b = self.scene.periodic
            bad |= (x[:, 0] < b.xmin) | (x[:, 0] >= b.xmax) | (x[:, 1] < b.ymin) | (x[:, 1] >= b.ymax)
        idx = np.flatnonzero(bad)
        return int(idx[0]) if len(idx) else -1

    # -- observables -----------------------------------------------------
    def energy(self) -> Energy:
        """Energies of the current state (docs/format.md section 2), summed in a fixed order."""
        ek, ep, nc, mo = self._engine.energy()
        if self.scene.friction is None:
            return Energy(ek, ep, ek + ep, nc, mo)
        er, et = self._engine.friction_energy()
        return Energy(ek, ep, ek + ep, nc, mo, er, et)

    def tangential_forces(self):
        """The tangential contact forces now (scenes with ``friction``; else a
        SceneError): ``(pairs, forces, points)``, ``pairs`` int64 (P, 2) as
        :meth:`contacts` gives them, ``forces`` float64 (P, 2) [N] the tangential
        force on disc ``pairs[:, 0]`` from ``pairs[:, 1]`` (the other disc feels
        its negative), ``points`` float64 (P, 2) [m] the contact point, at
        (r_i + H/2) - delta/2 from disc i's centre (H the contact thickness).
        Each force is the law's value from the contact's history as the last
        step left it, at the current velocities and spins (evaluated, not
        advanced)."""
        if self.scene.friction is None:
            raise SceneError("tangential_forces: the scene has no friction statement")
        return self._engine.tangential_forces()

    def static_tangential_forces(self):
        """The tangential forces of the discs' contacts with the box walls and
        segments now (scenes with ``friction``; else a SceneError):
        ``(discs, bodies, forces, points)``, ``discs`` int64 (Q,) ascending,
        ``bodies`` int64 (Q,) what each touches (-1, -2, -3, -4: the box walls
        left, right, bottom, top; k >= 0: segment k in file order; walls
        first, then segments, for each disc), ``forces`` float64 (Q, 2) [N] the
        tangential force on the disc, ``points`` float64 (Q, 2) [m] the contact
        point x_i - r_i n (n the unit normal from the body to the disc's centre:
        the full radius, the torque arm of a static body).  Evaluated from each
        contact's history as the last step left it, at the current velocities
        and spins, as :meth:`tangential_forces`.  Fixed discs have none.

        >>> import pycollide as pc
        >>> scene = pc.Scene(positions=[[0.0, 0.45]], velocities=[[1.0, 0.0]], masses=[1.0],
        ...                  radii=[0.5], dt=1e-3, steps=1, contact=pc.Contact(1e4),
        ...                  segments=[[-5.0, 0.0, 5.0, 0.0, 1e4]],
        ...                  gravity=(0.0, -9.81), friction=pc.Friction(0.5))
        >>> sim = pc.Simulation(scene, threads=1)
        >>> sim.step(1)
        >>> discs, bodies, forces, points = sim.static_tangential_forces()
        >>> discs.tolist(), bodies.tolist(), bool(forces[0, 0] < 0.0)
        ([0], [0], True)
        """
        if self.scene.friction is None:
            raise SceneError("static_tangential_forces: the scene has no friction statement")
        return self._engine.static_tangential_forces()

    def contacts(self) -> np.ndarray:
        """int64 (P, 2): the pairs i < j in contact now: find_pairs on the current
        positions, less pairs of two fixed discs (they never interact)."""
        return self._engine.contact_pairs()

    def cells(self) -> Optional[CellInfo]:
        """The spatial hash the kernel uses now: the cells of the positions at the
        last neighbour-list rebuild (discs have moved up to skin/2 since), of every
        radius class, and which share a hash bucket with another cell of their
        class.  :meth:`frame_cells` is the hash of the current positions."""
        return _cell_info(self._engine.cells())

    def frame_cells(self) -> Optional[CellInfo]:
        """The spatial hash of the current positions, built as the kernel builds it at
        a list rebuild (``core._hash.hash_cells``: the same radius classes, cells of
        side 2 r_max + thickness + skin with the engine's current skin, the same
        buckets): every disc centre lies in one of its cells.  None without contacts
        or discs.  What ``frame(cells=True)`` and the recording's cells overlay show."""
        if self.scene.contact is None or self.n == 0:
            return None
        from .core import _hash

        box = tuple(self.scene.periodic) if self.scene.periodic is not None else None
        x = np.ascontiguousarray(self._engine.positions())
        levels = _hash.hash_cells(x, np.ascontiguousarray(self.scene.radii),
                                  float(self.scene.contact.thickness) + float(self._engine.skin),
                                  box, self._engine.threads)
        return _cell_info(levels)

    def frame(self, pairs: bool = False, cells: bool = False, wall_per_step: float = 0.0,
              tangential: bool = False) -> Frame:
        """A snapshot of the current state for the writers (copies); ``cells``: the
        hash of the current positions (:meth:`frame_cells`); ``tangential`` (scenes
        with ``friction``): the touching pairs with their tangential forces
        (:meth:`tangential_forces`), which also fills ``pairs``, and after them
        the contacts with walls and segments (:meth:`static_tangential_forces`)."""
        e = self.energy()
        tf = None
        if tangential and self.scene.friction is not None:
            tp, tfor, tpt = self.tangential_forces()
            _, _, sfor, spt = self.static_tangential_forces()
            tf = (np.concatenate([tpt, spt]), np.concatenate([tfor, sfor]))
            pairs_now = tp
        else:
            pairs_now = self.contacts() if pairs else None
        spin = ({} if self.scene.friction is None
                else {"rotational": e.rotational, "tangential": e.tangential})
        return Frame(step=self.timestep, time=self.time,
                     positions=self._engine.positions(), velocities=self._engine.velocities(),
                     kinetic=e.kinetic, potential=e.potential, total=e.total,
                     contacts=e.contacts, max_overlap=e.max_overlap, wall_per_step=wall_per_step,
                     pairs=pairs_now, tangential_forces=tf,
                     cells=self.frame_cells() if cells else None,
                     images=self._engine.images() if self.scene.periodic is not None else None,
                     angles=self._engine.angles(), angular_velocities=self._engine.angular_velocities(),
                     **spin)

    def run(self, steps: int, every: int = 1, writers: Iterable = (), pairs: bool = False,
            cells: bool = False, tangential: bool = False,
            progress: Optional[Callable[[int, float], None]] = None,
            guard: Optional[Callable[[Frame], None]] = None,
            guard_every: Optional[int] = None,
            check: Optional[Callable[[], None]] = None) -> "RunStats":
        """Advance ``steps`` steps, handing a :class:`Frame` to every writer
        (``writer.log_frame(frame)``) at the start, every ``every`` steps and at
        the end.  With no writers, frames are built only for ``guard``, every
        ``guard_every`` steps (default: ``every``) and at the end.  When nothing is written for a while, the steps go to the
        extension in blocks sized to ~0.1 s so that Ctrl-C stays responsive.

        ``guard(frame)`` may raise to stop the run (the frame is written first).
        ``progress(steps_done, wall_seconds)`` is called after every block.
        ``check()`` is called after every block and after every written frame,
        a safe point at which it may raise to stop the run (the command line's
        signal handlers only set a flag; ``check`` raises for them).
        A run stopped by an exception has written every frame completed so far.

        ``steps`` (>= 0), ``every`` and ``guard_every`` (>= 1) are integers as
        for :meth:`step`: a non-integer is a TypeError, one out of range a
        ValueError, each naming the argument.
        """
        steps = _count("steps", steps, 0)
        every = _count("every", every, 1)
        if guard_every is not None:
            guard_every = _count("guard_every", guard_every, 1)
        writers = list(writers)
        start_step = self.timestep
        end = start_step + steps
        t_start = _time.perf_counter()
        e0 = None

        def emit(wall_per_step):
            frame = self.frame(pairs=pairs, cells=cells, wall_per_step=wall_per_step,
                               tangential=tangential)
            for w in writers:
                w.log_frame(frame)
            if guard is not None:
                guard(frame)
            return frame

        first = emit(0.0)
        if check is not None:
            check()
        e0 = first.total
        last_frame = first
        writing = bool(writers)
        cadence = every if writing else max(1, int(guard_every or every))
        if not writing and guard is None:
            cadence = max(1, steps)  # nothing looks at the frames: straight to the end
        block = 1
        per_step = None
        since_frame_t = _time.perf_counter()
        since_frame_steps = 0
        while self.timestep < end:
            next_out = min(end, (self.timestep // cadence + 1) * cadence)
            k = min(block, next_out - self.timestep)
            t0 = _time.perf_counter()
            self.step(k)
            dt_wall = _time.perf_counter() - t0
            since_frame_steps += k
            per_step = dt_wall / k
            # aim for ~0.1 s per call into the extension
            block = int(min(max(1, 0.1 / max(per_step, 1e-9)), 1 << 20))
            if progress is not None:
                progress(self.timestep - start_step, _time.perf_counter() - t_start)
            if writing and self.timestep == next_out:
                now = _time.perf_counter()
                last_frame = emit((now - since_frame_t) / max(since_frame_steps, 1))
                since_frame_t = _time.perf_counter()
                since_frame_steps = 0
            elif not writing and self.timestep == next_out:
                # no writers: a frame for the guard (and the summary) only
                last_frame = self.frame(wall_per_step=per_step)
                if guard is not None:
                    guard(last_frame)
            if check is not None:
                check()
        wall = _time.perf_counter() - t_start
        return RunStats(steps=self.timestep - start_step, particles=self.n, wall=wall,
                        e0=e0, e1=last_frame.total)


#: the most steps one call takes (the extension counts in int64)
_MAX_COUNT = 2**63 - 1


def _disc_indices(indices, n: int) -> np.ndarray:
    """The discs named by ``indices`` (int array-like (k,), each in 0..n-1, no
    repeats, or a bool mask (n,)) as int64 (k,), in the order given; IndexError,
    ValueError or TypeError for anything else (:meth:`Simulation.translate`)."""
    idx = np.asarray(indices)
    if idx.dtype == bool:
        if idx.shape != (n,):
            raise ValueError(f"a mask of indices must have shape ({n},), got {idx.shape}")
        idx = np.flatnonzero(idx)
    elif idx.size == 0:
        idx = np.zeros(0, dtype=np.int64)
    elif idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
        raise TypeError("indices must be a 1-d sequence of integers or a bool mask")
    idx = idx.astype(np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        bad = int(idx[(idx < 0) | (idx >= n)][0])
        raise IndexError(f"disc {bad} out of range 0..{n - 1}")
    if np.unique(idx).size != idx.size:
        raise ValueError("indices name a disc more than once")
    return idx


def _count(name: str, value, minimum: int) -> int:
    """``value`` as an int in [minimum, 2**63 - 1]: an int, or an integer-valued
    float; a bool, a fraction or text is a TypeError naming ``name``."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    try:
        v = operator.index(value)
    except TypeError:
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            v = int(value)
        else:
            raise TypeError(f"{name} must be an integer, got {value!r}") from None
    if not minimum <= v <= _MAX_COUNT:
        raise ValueError(f"{name} must be an integer in [{minimum}, 2**63 - 1], got {value!r}")
    return v


def _cell_info(levels) -> Optional[CellInfo]:
    """A :class:`CellInfo` of hash snapshots (one dict per radius class), None for None."""
    if levels is None:
        return None
    cells, aliased, buckets, level = [], [], [], []
    for l, snap in enumerate(levels):
        if len(snap["cx"]) == 0:
            continue
        keys = np.stack([snap["cx"], snap["cy"]], axis=1)
        c, first = np.unique(keys, axis=0, return_index=True)
        b = snap["bucket"][first]
        _, binv, bcount = np.unique(b, return_inverse=True, return_counts=True)
        cells.append(c)
        aliased.append(bcount[binv.reshape(-1)] > 1)
        buckets.append(b)
        level.append(np.full(len(c), l, dtype=np.int64))
    sizes = np.array([snap["size"] for snap in levels], dtype=np.float64).reshape(-1, 2)
    return CellInfo(cells=np.concatenate(cells), aliased=np.concatenate(aliased),
                    buckets=np.concatenate(buckets), origin=tuple(levels[0]["origin"]),
                    size=tuple(levels[0]["size"]), level=np.concatenate(level),
                    level_sizes=sizes)


class RunStats(NamedTuple):
    steps: int
    particles: int
    wall: float
    e0: float
    e1: float

    @property
    def particle_steps_per_second(self) -> float:
        return self.steps * self.particles / self.wall if self.wall > 0 else float("inf")

    @property
    def energy_drift(self) -> float:
        """(E_end - E_start) / |E_start| (absolute when E_start is 0)."""
        if self.e0 == 0:
            return self.e1 - self.e0
        return (self.e1 - self.e0) / abs(self.e0)

    def summary(self) -> str:
        return (f"{self.steps} steps, {self.particles} particles, {self.wall:.3f} s wall, "
                f"{self.particle_steps_per_second:.3g} particle-steps/s, "
                f"energy drift {self.energy_drift:+.3e}")
