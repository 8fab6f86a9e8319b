"""Stability of the integrators on the scene's stiffest contact springs.

A contact of stiffness K between discs of masses m_i, m_j is a damped linear
spring of frequency omega = sqrt(K / m_eff), m_eff = m_i m_j / (m_i + m_j),
damping ratio zeta = C / (2 sqrt(K m_eff)); a wall is the same spring with
m_eff = m_i (the contact law's facts: :mod:`pycollide.core.laws`).
:func:`stable_step` is the largest omega dt for which an integrator's
one-step map of that spring (:mod:`pycollide.core.integrators`) has spectral
radius <= 1; :func:`springs` finds a scene's lightest and heaviest pair and
wall springs.  ``check`` and the run-time guard read both.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.integrators import INTEGRATORS as INTEGRATOR_RECORDS
from ..core.laws import law_of
from ..scene import Scene

__all__ = ["stable_step", "stable_dt", "Spring", "springs", "segment_springs"]


def _radius(integrator: str, s: float, zeta: float) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(
        INTEGRATOR_RECORDS[integrator].one_step_matrix(s, zeta)))))


_STEP_CACHE: dict = {}


def stable_step(integrator: str, zeta: float = 0.0) -> float:
    """Largest omega * dt for which ``integrator`` is stable on a linear spring of damping
    ratio zeta: 0.0 when it is stable at no step, inf when at every step (implicit-euler).

    >>> round(stable_step("velocity-verlet"), 9), round(stable_step("symplectic-euler"), 9)
    (2.0, 2.0)
    >>> stable_step("explicit-euler")
    0.0
    """
    zeta = float(zeta)
    if zeta < 0:
        raise ValueError(f"zeta must be >= 0, got {zeta}")
    closed = INTEGRATOR_RECORDS[integrator].stable
    if closed is not None:
        return closed(zeta)
    key = (integrator, zeta)
    if key in _STEP_CACHE:
        return _STEP_CACHE[key]

    def ok(s):
        return _radius(integrator, s, zeta) <= 1.0 + 1e-12

    # the first instability going up from s = 0 (with damping the map has stable
    # islands again at large s, which are of no use: scan, then bisect)
    lo = 1e-6
    if not ok(lo):
        res = 0.0
    else:
        hi = math.inf
        for s in np.arange(0.01, 8.0, 0.01):
            if not ok(s):
                hi = s
                break
            lo = s
        if hi == math.inf:
            _STEP_CACHE[key] = math.inf
            return math.inf
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if ok(mid):
                lo = mid
            else:
                hi = mid
        res = float(lo)
    _STEP_CACHE[key] = res
    return res


def stable_dt(integrator: str, omega: float, zeta: float = 0.0) -> float:
    """The stable time-step bound stable_step(integrator, zeta) / omega (inf when omega is 0)."""
    if omega <= 0:
        return math.inf
    return stable_step(integrator, zeta) / omega


def _two(values: np.ndarray, largest: bool):
    """The two smallest (or largest) values of a 1-D array without a full sort: (a, b),
    b = nan when there is only one."""
    if len(values) == 0:
        return math.nan, math.nan
    if len(values) == 1:
        return float(values[0]), math.nan
    if largest:
        part = np.partition(values, len(values) - 2)[-2:]
        return float(part[1]), float(part[0])
    part = np.partition(values, 1)[:2]
    return float(part[0]), float(part[1])


@dataclass
class Spring:
    """One kind of contact spring at its stiffest: omega, damping ratio, contact time."""

    name: str          # "pair", "wall" or "segment"
    K: float
    m_eff: float
    omega: float
    zeta: float
    contact_time: float

    @classmethod
    def make(cls, name, law, m_eff):
        zeta = law.damping_ratio(m_eff)
        omega = law.natural_frequency(m_eff)
        # an overdamped contact (zeta >= 1) gets the undamped time as its scale
        time = law.contact_duration(m_eff) if zeta < 1.0 else math.pi / omega
        return cls(name, law.stiffness_k, m_eff, omega, zeta, time)


def springs(scene: Scene):
    """(lightest pair, heaviest pair, lightest wall, heaviest wall); None where absent."""
    movable = ~scene.fixed
    m = scene.masses[movable]
    nm = len(m)
    has_fixed = bool(scene.fixed.any())
    pair_light = pair_heavy = wall_light = wall_heavy = None
    if nm == 0:
        return None, None, None, None
    if scene.contact is not None and (nm >= 2 or has_fixed):
        a, b = _two(m, largest=False)
        A, B = _two(m, largest=True)
        light = [a * b / (a + b)] if nm >= 2 else []
        heavy = [A * B / (A + B)] if nm >= 2 else []
        if has_fixed:
            light.append(a)
            heavy.append(A)
        law = law_of(scene.contact)
        pair_light = Spring.make("pair", law, min(light))
        pair_heavy = Spring.make("pair", law, max(heavy))
    if scene.walls is not None and any(math.isfinite(b) for b in scene.walls[:4]):
        Kw = scene.walls.stiffness
        law = law_of(scene.contact, stiffness=Kw)
        wall_light = Spring.make("wall", law, float(m.min()))
        wall_heavy = Spring.make("wall", law, float(m.max()))
    return pair_light, pair_heavy, wall_light, wall_heavy


def segment_springs(scene: Scene):
    """(lightest disc, heaviest disc) on the stiffest segment wall: a segment is
    a wall (m_eff = the disc's mass) of its own K; (None, None) without segments."""
    m = scene.masses[~scene.fixed]
    if scene.segments is None or len(m) == 0:
        return None, None
    law = law_of(scene.contact, stiffness=float(scene.segments[:, 4].max()))
    return Spring.make("segment", law, float(m.min())), Spring.make("segment", law, float(m.max()))
