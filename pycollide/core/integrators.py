"""The integrators: one record each, read by the engine, ``check``, ``study``,
the run-time guard and the command line.

A record holds what the rest of the package needs to know about a method:
its kernel code in ``core._integrate``, its nominal order, whether it is
explicit, the map of one step on the test oscillator x'' = -x - 2 zeta x'
(omega = 1), from which ``check`` derives the stable step, the closed-form
stable step where there is one, the run-time guard's energy tolerance and
the style of its line in ``study``'s plot.  ARCHITECTURE.md lists the steps
to add one.

>>> [i.name for i in INTEGRATORS.values() if i.explicit]
['explicit-euler', 'symplectic-euler', 'velocity-verlet']
>>> INTEGRATORS["velocity-verlet"].order
2
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

__all__ = ["Integrator", "INTEGRATORS", "NAMES", "DEFAULT", "get"]


def _explicit_euler(x, v, s, acc):
    return x + s * v, v + s * acc(x, v)


def _symplectic_euler(x, v, s, acc):
    v1 = v + s * acc(x, v)
    return x + s * v1, v1


def _velocity_verlet(x, v, s, acc):
    # the engine's order: the damping force of the second half kick is taken at v*
    vh = v + 0.5 * s * acc(x, v)
    x1 = x + s * vh
    return x1, vh + 0.5 * s * acc(x1, vh)


def _ee_stable(zeta: float) -> float:
    # Jury conditions on the 2x2 map (docs/check.md):
    # det = 1 - 2 zeta s + s^2 < 1  and  4 - 4 zeta s + s^2 > 0
    if zeta <= 1.0:
        return 2.0 * zeta
    if zeta > 1e150:             # zeta^2 overflows; sqrt(zeta^2 - 1) = zeta in float64
        return 1.0 / zeta
    return 2.0 / (zeta + math.sqrt(zeta * zeta - 1.0))


def _se_stable(zeta: float) -> float:
    # det = 1 - 2 zeta s, trace = 2 - s^2 - 2 zeta s: s^2 + 4 zeta s - 4 < 0
    if zeta > 1e150:             # zeta^2 overflows; sqrt(1 + zeta^2) = zeta in float64
        return 1.0 / zeta
    return 2.0 / (math.sqrt(1.0 + zeta * zeta) + zeta)


def _growth_tol(growth: Callable[[float], float]):
    """The guard tolerance of a symplectic method whose energy on a stable linear spring
    oscillates up to a factor growth(omega dt) above its value at contact start."""
    def tol(omega_dt: float) -> float:
        if omega_dt >= 2.0:
            return 0.25          # past the stability limit: growth is exponential
        s = min(omega_dt, 1.9)
        return max(0.25, 2.0 * (growth(s) - 1.0))
    return tol


@dataclass(frozen=True)
class Integrator:
    """One time integrator.

    name        the scene file's and the command line's name
    code        its code in the engine (``core._integrate.INTEGRATOR_CODES``)
    order       nominal order of accuracy (global error ~ dt^order)
    explicit    True when a step needs no solve
    step_map    (x, v, s, acc) -> (x', v'): one step of size s on x'' = acc(x, v),
                in the engine's order; None for implicit methods
    stable      zeta -> the largest omega dt of a stable step in closed form, or
                None to find it from step_map (``analysis.check.stable_step``)
    guard_tol   omega dt of the stiffest spring -> the relative energy growth a
                stable run may show (``analysis.check.RunGuard``)
    gravity_gain  energy a stable run gains under gravity, per M dt |g|^2 t
                (M the movable mass, t the time run [s]; ``RunGuard`` adds it)
    energy_growth  the factor by which one step multiplies the energy of an
                undamped spring, as text in omega dt, for a method that is
                stable at no step there (``check``'s message); "" otherwise
    contact_safe  omega dt of the stiffest spring above which a contact that
                forms or opens inside a step may gain energy (``check``'s
                "linearised" error); inf when no such bound applies
    plot        matplotlib keywords of its line in ``study``'s plot
    """

    name: str
    code: int
    order: int
    explicit: bool
    step_map: Optional[Callable] = None
    stable: Optional[Callable[[float], float]] = None
    guard_tol: Callable[[float], float] = field(default=lambda omega_dt: 0.25)
    gravity_gain: float = 0.0
    energy_growth: str = ""
    contact_safe: float = math.inf
    plot: dict = field(default_factory=dict)

    def one_step_matrix(self, s: float, zeta: float) -> np.ndarray:
        """float64 (2, 2): the map (x, v) -> (x', v') of one step h = s on
        x'' = -x - 2 zeta x' (omega = 1)."""
        if self.step_map is None:
            raise ValueError(f"no one-step map for {self.name!r}")
        c = 2.0 * zeta
        out = np.empty((2, 2))
        for k, (x, v) in enumerate(((1.0, 0.0), (0.0, 1.0))):
            out[:, k] = self.step_map(x, v, s, lambda x, v: -x - c * v)
        return out


INTEGRATORS = {i.name: i for i in (
    # explicit Euler gains energy in every contact, even when damping makes it
    # stable, so its guard is looser (the energy may double the scale)
    Integrator("explicit-euler", 0, 1, True, _explicit_euler, _ee_stable,
               guard_tol=lambda omega_dt: 1.0, gravity_gain=0.5,
               energy_growth="1 + (omega dt)^2",
               plot=dict(color="tab:red", marker="o", ms=4)),
    Integrator("symplectic-euler", 1, 1, True, _symplectic_euler, _se_stable,
               guard_tol=_growth_tol(lambda s: 1.0 / (1.0 - s / 2.0)),
               plot=dict(color="tab:blue", marker="s", ms=7, mfc="none")),
    Integrator("velocity-verlet", 2, 2, True, _velocity_verlet, None,
               guard_tol=_growth_tol(lambda s: 1.0 / (1.0 - s * s / 4.0)),
               plot=dict(color="tab:green", marker="o", ms=4)),
    # backward Euler solved to convergence (Newton on the incremental
    # potential): stable at every step, and it only dissipates
    Integrator("implicit-euler", 3, 1, False, None, lambda zeta: math.inf,
               guard_tol=lambda omega_dt: 0.25, plot=dict(color="tab:purple", marker="o", ms=4)),
    # one linearised Newton step per time step: stable on a persistent spring
    # at every step, but a contact that forms or opens inside a step is taken
    # explicitly, and gains energy once omega dt is past about 1
    Integrator("implicit-linear", 4, 1, False, None, lambda zeta: math.inf,
               guard_tol=lambda omega_dt: 0.25, contact_safe=1.0,
               plot=dict(color="tab:pink", marker="v", ms=4)),
)}

NAMES = tuple(INTEGRATORS)
DEFAULT = "symplectic-euler"


def get(name: str) -> Integrator:
    """The record of ``name``; ValueError naming the known ones otherwise."""
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; expected one of {', '.join(NAMES)}") from None
