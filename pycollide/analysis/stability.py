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
from ..core.laws import LinearSpringDashpot, law_of
from ..scene import Scene

__all__ = ["stable_step", "stable_dt", "frictional", "governing_map", "Spring", "springs",
           "segment_springs"]


def _radius(integrator: str, s: float, zeta: float) -> float:
    """Spectral radius of the one-step map at omega dt = s; inf where the map's entries
    overflow float64 (an instability as far as float64 can tell: callers treat it so)."""
    with np.errstate(all="ignore"):
        a = INTEGRATOR_RECORDS[integrator].one_step_matrix(s, zeta)
    if not np.isfinite(a).all():
        return math.inf
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def _radii(integrator: str, s: np.ndarray, zeta: float) -> np.ndarray:
    """_radius for every omega dt in the float64 (k,) array s at once (the same entries,
    so the same bits); inf where the map's entries overflow."""
    step_map = INTEGRATOR_RECORDS[integrator].step_map
    c = 2.0 * zeta
    s = np.asarray(s, dtype=np.float64)
    a = np.empty(s.shape + (2, 2))
    with np.errstate(all="ignore"):
        for k, (x, v) in enumerate(((1.0, 0.0), (0.0, 1.0))):
            x1, v1 = step_map(x, v, s, lambda x, v: -x - c * v)
            a[:, 0, k] = x1
            a[:, 1, k] = v1
    out = np.full(len(s), math.inf)
    finite = np.isfinite(a).all(axis=(1, 2))
    if finite.any():
        out[finite] = np.abs(np.linalg.eigvals(a[finite])).max(axis=1)
    return out


#: above this damping ratio the numerically found stable step is scaled as 1 / zeta
#: from its value here (velocity-verlet's omega dt bound is 2 / zeta for zeta >= 1, and
#: the scan below cannot resolve steps under 1e-6)
ZETA_ASYMPTOTIC = 1e3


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
    if not math.isfinite(zeta):
        return 0.0                 # an infinite damping ratio: no step is stable
    if zeta > ZETA_ASYMPTOTIC:
        return stable_step(integrator, ZETA_ASYMPTOTIC) * (ZETA_ASYMPTOTIC / zeta)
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
        grid = np.arange(0.01, 8.0, 0.01)
        bad = np.flatnonzero(~(_radii(integrator, grid, zeta) <= 1.0 + 1e-12))
        if len(bad):
            hi = grid[bad[0]]
            lo = grid[bad[0] - 1] if bad[0] > 0 else lo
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
    """The stable time-step bound stable_step(integrator, zeta) / omega (inf when omega is 0,
    0 when omega is inf and the integrator has a finite bound)."""
    if omega <= 0:
        return math.inf
    step = stable_step(integrator, zeta)
    if math.isinf(step):
        return math.inf
    return step / omega


def frictional(scene: Scene) -> bool:
    """Whether ``scene`` has friction that can act: ``friction`` with MU > 0 (with MU = 0
    no tangential force arises, and the scene steps as one without friction)."""
    return scene.friction is not None and scene.friction.mu > 0.0


def governing_map(integrator: str, spring: str, frictional: bool) -> str:
    """The integrator whose one-step map on a linear spring (stable_step, stable_dt)
    governs the spring named ``spring`` ("pair", "wall", "segment", "tangential ...")
    when a scene steps with ``integrator``; ``frictional``: the scene has friction
    with MU > 0.

    With friction a contact's history advances, xi += h v_t, before the force that
    uses it, so explicit Euler's tangential-rotational mode steps as symplectic Euler
    does (the position first: the same characteristic polynomial).  Velocity Verlet
    opens each frictional step with the previous mid-step forces F(x', v*), which makes
    the step symplectic Euler on (x, v*) with the damping read at v*: every spring of a
    frictional scene, the normal ones too, has symplectic Euler's bound (the same as
    velocity Verlet's without damping, smaller with it).

    >>> governing_map("velocity-verlet", "pair", True)
    'symplectic-euler'
    >>> governing_map("explicit-euler", "pair", True)
    'explicit-euler'
    >>> governing_map("explicit-euler", "tangential pair", True)
    'symplectic-euler'
    >>> governing_map("velocity-verlet", "pair", False)
    'velocity-verlet'
    """
    if frictional and (integrator == "velocity-verlet"
                       or (integrator == "explicit-euler" and spring.startswith("tangential"))):
        return "symplectic-euler"
    return integrator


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
        m_eff = max(float(m_eff), _TINY)
        with np.errstate(all="ignore"):
            zeta = float(law.damping_ratio(m_eff))
            omega = float(law.natural_frequency(m_eff))
        K, C = law.stiffness_k, getattr(law, "damping_c", 0.0)
        # where K / m_eff or K m_eff leaves float64's range, the same facts on logarithms
        # (omega and zeta may still be inf or 0 there: check reports that as 'overflow')
        plain = math.isfinite(omega) and omega > 0.0 and math.isfinite(zeta) \
            and not (zeta == 0.0 and C > 0.0)
        if not (math.isfinite(omega) and omega > 0.0):
            omega = _exp(0.5 * (math.log(K) - math.log(m_eff)))
        if not math.isfinite(zeta) or (zeta == 0.0 and C > 0.0):
            zeta = (0.0 if C == 0.0 else
                    _exp(math.log(C) - math.log(2.0) - 0.5 * (math.log(K) + math.log(m_eff))))
        # an overdamped contact (zeta >= 1) gets the undamped time as its scale
        with np.errstate(all="ignore"):
            if plain and zeta < 1.0:
                time = float(law.contact_duration(m_eff))
            elif zeta < 1.0:
                time = math.pi / (omega * math.sqrt(1.0 - zeta * zeta))
            else:
                time = math.pi / omega if omega > 0.0 else math.inf
        if not time > 0.0:       # nan (inf / inf) or an underflow: the undamped time
            time = math.pi / omega if omega > 0.0 else math.inf
        return cls(name, K, m_eff, omega, zeta, time)


_TINY = 5e-324          # the smallest positive float64


def _exp(y: float) -> float:
    """exp(y), inf past float64's range instead of OverflowError."""
    return math.inf if y > 709.78 else math.exp(y)


def _harmonic(a: float, b: float) -> float:
    """a b / (a + b) for masses a, b > 0 without overflow or underflow to 0 (the plain
    formula where it is finite and positive, so ordinary scenes keep their bits)."""
    with np.errstate(all="ignore"):
        h = a * b / (a + b)
    if math.isfinite(h) and h > 0.0:
        return float(h)
    lo, hi = min(a, b), max(a, b)
    return max(lo / (1.0 + lo / hi), _TINY)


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
        light = [_harmonic(a, b)] if nm >= 2 else []
        heavy = [_harmonic(A, B)] if nm >= 2 else []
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


def tangential_springs(scene: Scene) -> list:
    """The sticking contacts' tangential springs with friction (docs/format.md
    section 7): [] without ``friction`` or with MU = 0 (no tangential force can
    arise), else one Spring per kind of contact the
    scene has ("tangential pair", "tangential wall", "tangential segment", the
    stiffest KT and lightest disc of each).

    A sticking contact's slip s at the contact point obeys
    m_t s'' + CT s' + KT s = 0 with 1/m_t = 1/m_i + 1/m_j + r_i^2/I_i + r_j^2/I_j
    = 3/m_eff for discs (I = m r^2 / 2), 3/m against a wall: the spin makes the
    tangential mode 3 times lighter.  The Spring carries that mode as
    K = 3 KT, C = 3 CT on the normal spring's m_eff, so its omega is the
    tangential-rotational mode's, sqrt(3 KT / m_eff)."""
    if not frictional(scene) or scene.contact is None:
        return []
    fr = scene.friction
    movable = ~scene.fixed
    m = scene.masses[movable]
    if len(m) == 0:
        return []
    wall_k = scene.walls.stiffness if scene.walls is not None else None
    _, kt, ct, wkt = fr.resolved(scene.contact, wall_k)
    out = []
    light = []
    if len(m) >= 2:
        a, b = _two(m, largest=False)
        light.append(_harmonic(a, b))
    if scene.fixed.any():
        light.append(float(m.min()))
    if light and kt > 0:
        out.append(Spring.make("tangential pair", LinearSpringDashpot(3.0 * kt, 3.0 * ct),
                               min(light)))
    if scene.walls is not None and any(math.isfinite(b) for b in scene.walls[:4]) and wkt > 0:
        out.append(Spring.make("tangential wall", LinearSpringDashpot(3.0 * wkt, 3.0 * ct),
                               float(m.min())))
    if scene.segments is not None:
        skt = float(fr.segment_stiffnesses(scene.segments).max())
        if skt > 0:
            out.append(Spring.make("tangential segment",
                                   LinearSpringDashpot(3.0 * skt, 3.0 * ct), float(m.min())))
    return out
