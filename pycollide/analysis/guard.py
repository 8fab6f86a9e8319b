"""The run-time guard: :class:`RunGuard` watches a run frame by frame and stops it
(:class:`pycollide.simulation.InstabilityError`) at the first non-finite value or
at an energy growth that a stable run of the integrator cannot produce.
``pycollide simulate`` runs every written frame through it; the bounds, and
why, are in ``docs/check.md``.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.integrators import INTEGRATORS as INTEGRATOR_RECORDS
from ..scene import Scene
from ._text import _g
from .stability import frictional, governing_map, segment_springs, springs, tangential_springs

__all__ = ["RunGuard"]


def _drop_along_gravity(scene: Scene, x: np.ndarray) -> np.ndarray:
    """Per disc, the largest distance it can fall along g before a wall stops it
    (inf without walls on that side, in a periodic box, in open space)."""
    gx, gy = scene.gravity
    gn = math.hypot(gx, gy)
    drop = np.zeros(len(x))
    if scene.walls is None:
        return np.full(len(x), math.inf)
    w = scene.walls
    for comp, lo, hi, col in ((gx / gn, w.xmin, w.xmax, 0), (gy / gn, w.ymin, w.ymax, 1)):
        if comp == 0.0:
            continue
        bound = lo if comp < 0 else hi
        if not math.isfinite(bound):
            return np.full(len(x), math.inf)
        drop = drop + comp * (bound - x[:, col])
    return np.maximum(drop, 0.0)



class RunGuard:
    """Watches a run: ``check_frame(frame)`` for every written frame raises
    :class:`pycollide.simulation.InstabilityError` (step, particle, reason) when

    * a position, velocity or energy is NaN or infinite (the particle named is the
      first with a non-finite position or velocity, else the fastest one);
    * the energy grew by more than a stable run of the integrator can produce (the
      particle named is the fastest one).

    The energy test.  With C >= 0 the exact dynamics never gain energy: the
    total (kinetic + contact + wall + gravity potential) is conserved or falls.
    The first frame seen gives the reference E0, and the scale S of the run is
    its kinetic + contact + wall energy plus the work gravity can do over the
    run (each disc's mass x |g| x the drop to the wall below it, or its
    free-fall distance over the run when no wall stops it).  The quantity
    tested is the kinetic + gravity part E_kg = E - (contact + wall energy) <= E
    (with friction the tangential springs' energy is in E_kg too: their stretch
    grows by h |v_t| a step, so it does not spike, and a tangential instability that
    the Coulomb cap holds stores its energy there):
    a frame can land inside a contact that an under-resolved step entered deeply
    (implicit-euler at large dt, any method at few steps per contact), which
    shows as a transient spike of the overlap energy although nothing is
    unstable; the exact dynamics has E_kg <= E <= E0 at every instant (with friction
    and spin too: the law's torque arms are those of its contact velocity,
    docs/format.md section 7).  The
    guard stops the run when E_kg - E0 > tol x S, with

    * symplectic-euler, velocity-verlet: the energy of a stable linear spring
      oscillates up to a factor G = 1/(1 - omega dt/2) (symplectic Euler) or
      1/(1 - (omega dt)^2/4) (velocity Verlet) above its value at contact
      start; tol = max(0.25, 2 (G - 1)) with omega dt of the stiffest spring
      (capped at 1.9); a scene past the stability limit gets tol = 0.25, since
      its growth is exponential; with friction every spring, the tangential
      modes too, takes the map its integrator steps it by
      (stability.governing_map: velocity Verlet's springs symplectic Euler's G),
      and the loosest tolerance counts;
    * implicit-euler: tol = 0.25 (it only dissipates);
    * explicit-euler: looser, tol = 1.0 (the energy may double the scale): it gains
      energy in every contact even when it is stable with damping, and under
      gravity it gains M h |g|^2 t / 2 more, which is added to the bound.

    In a periodic box with gravity the wrapped positions make the gravity
    potential jump, so the guard tests the kinetic energy against the bound of
    the exact dynamics on E_m = kinetic + contact + wall energy,
    sqrt(E_m) <= sqrt(E_m0) + |g| t sqrt(M/2) (dE_m/dt <= |g| sum m|v| <=
    |g| sqrt(2 M E_m); M is the movable mass), plus the same tolerance.
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        self.integrator = scene.integrator
        self.dt = scene.dt
        movable = ~scene.fixed
        self._movable = movable
        self._mass = scene.masses
        self.g = np.array(scene.gravity if scene.gravity is not None else (0.0, 0.0))
        self.gn = float(np.hypot(*self.g))
        self.mass_total = float(scene.masses[movable].sum())
        self.periodic_gravity = scene.periodic is not None and self.gn > 0
        pl, _, wl, _ = springs(scene)
        sl, _ = segment_springs(scene)
        # every spring, the sticking contacts' tangential modes too, with the map its
        # integrator steps it by (stability.governing_map): the loosest tolerance
        with_friction = frictional(scene)
        every = [s for s in (pl, wl, sl) if s is not None] + tangential_springs(scene)
        self.omega_dt = max((s.omega for s in every), default=0.0) * scene.dt
        self.tol = max((self.tolerance(governing_map(scene.integrator, s.name, with_friction),
                                       s.omega * scene.dt) for s in every),
                       default=self.tolerance(scene.integrator, 0.0))
        # work gravity can do over the run
        T = scene.steps * scene.dt
        self.work_gravity = 0.0
        if self.gn > 0 and movable.any():
            x = scene.positions[movable]
            sp = np.hypot(scene.velocities[movable, 0], scene.velocities[movable, 1])
            free = sp * T + 0.5 * self.gn * T * T
            drop = (_drop_along_gravity(scene, x) if scene.periodic is None
                    else np.full(len(x), np.inf))
            self.work_gravity = float(np.sum(scene.masses[movable] * self.gn
                                             * np.minimum(drop, free)))
        self.e0 = None
        self.em0 = None
        self.t0 = None
        self.scale = None
        self.allowed = None

    @staticmethod
    def tolerance(integrator: str, omega_dt: float) -> float:
        """The relative energy growth (of the scale S) a stable run may show."""
        return INTEGRATOR_RECORDS[integrator].guard_tol(omega_dt)

    def _gravity_pe(self, positions: np.ndarray) -> float:
        if self.gn == 0:
            return 0.0
        x = positions[self._movable]
        return -float(np.dot(self._mass[self._movable], x @ self.g))

    def _fastest(self, velocities: np.ndarray) -> int:
        sp = np.einsum("ij,ij->i", velocities, velocities)
        sp = np.where(np.isnan(sp), np.inf, sp)
        return int(np.argmax(sp)) if len(sp) else -1

    def check_frame(self, frame) -> None:
        from ..simulation import InstabilityError

        x, v = frame.positions, frame.velocities
        bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            what = "position" if not np.isfinite(x[i]).all() else "velocity"
            value = x[i] if what == "position" else v[i]
            raise InstabilityError(frame.step, i, f"non-finite {what} {value.tolist()}")
        if not (math.isfinite(frame.kinetic) and math.isfinite(frame.potential)
                and math.isfinite(frame.total)):
            raise InstabilityError(frame.step, self._fastest(v),
                                   f"non-finite energy (kinetic {frame.kinetic}, potential "
                                   f"{frame.potential})")
        pe_g = self._gravity_pe(x)
        em = frame.total - pe_g                       # kinetic + contact + wall
        if self.e0 is None:
            self.e0, self.em0, self.t0 = frame.total, em, frame.time
            self.scale = max(em, 0.0) + self.work_gravity
            if self.periodic_gravity:
                T = self.scene.steps * self.dt
                root = math.sqrt(max(em, 0.0)) + self.gn * T * math.sqrt(self.mass_total / 2)
                self.scale = max(self.scale, root * root)     # (inf, not OverflowError)
            # rounding of the summed energies (the gravity term can be large)
            self.floor = 1e-9 * (self.scale + abs(frame.total) + abs(pe_g)) + 1e-300
            return
        t = frame.time - self.t0
        allowed = self.tol * self.scale + self.floor
        gain = INTEGRATOR_RECORDS[self.integrator].gravity_gain
        if gain and self.gn > 0:
            allowed += gain * self.mass_total * self.dt * self.gn * self.gn * t
        # (friction: the tangential springs' energy too; |xi| grows by h |v_t| a step,
        # so it has no under-resolved spikes, and an instability held at the Coulomb
        # cap stores its energy there)
        spring = frame.tangential or 0.0
        and_spring = " + tangential spring" if frame.tangential is not None else ""
        if self.periodic_gravity:
            root = math.sqrt(max(self.em0, 0.0)) + self.gn * t * math.sqrt(self.mass_total / 2)
            ref = root * root
            measured = frame.kinetic + spring
            label = f"kinetic{and_spring} energy"
            against = "the bound (sqrt(E0) + |g| t sqrt(M/2))^2"
        else:
            ref = self.e0
            measured = frame.kinetic + pe_g + spring
            label = f"kinetic + gravity{and_spring} energy"
            against = "the initial total energy"
        grown = measured - ref
        if grown > allowed:
            raise InstabilityError(
                frame.step, self._fastest(v),
                f"{label} {_g(measured, 6)} exceeds {against} {_g(ref, 6)} by {_g(grown)}, more "
                f"than {_g(allowed)} = {self.tol:g} x the run's energy scale {_g(self.scale)}: a "
                f"stable {self.integrator} run cannot gain that much (omega dt = "
                f"{_g(self.omega_dt)})")
