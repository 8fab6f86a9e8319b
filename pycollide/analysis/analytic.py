"""Closed-form solutions of the docs/format.md section 2 model, for tests and convergence studies.

All quantities in the scene's units (SI in the examples: m, s, kg, N/m, N s/m).

* Two-body head-on contact (linear spring-dashpot, :func:`two_body`): with
  effective mass ``m_eff = m1 m2 / (m1 + m2)``, the overlap obeys
  ``m_eff delta'' + C delta' + K delta = 0`` while ``delta > 0``, so
  ``omega0 = sqrt(K / m_eff)``, damping ratio ``z = C / (2 sqrt(K m_eff))``,
  ``omega_d = omega0 sqrt(1 - z^2)``; a contact that starts at ``delta = 0``
  lasts ``pi / omega_d`` and the restitution is ``exp(-pi z / sqrt(1 - z^2))``.
* Free flight under gravity (:func:`ballistic`): ``x(t) = x0 + v0 t + g t^2 / 2``.
* A disc resting on the floor wall (:func:`rest`): the wall overlap
  ``delta = ymin + r + H - y`` obeys ``m y'' = -m g + K_w delta - C y'``, so it
  oscillates about ``y_eq = ymin + r + H - m g / K_w`` with period
  ``2 pi sqrt(m / K_w)`` (undamped), as long as ``delta`` stays > 0.

The state functions take a :class:`~pycollide.scene.Scene` (as made by the
matching generator in :mod:`pycollide.generate`) or explicit parameters, and a
time ``t`` (scalar or array of shape S); they return ``(positions,
velocities)``, float64 arrays of shape ``S + (N, 2)``.  Only underdamped
contacts (``z < 1``) are supported: overdamped ones are rejected with
ValueError.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ..core import laws
from ..scene import Scene
from .stability import frictional

__all__ = [
    "effective_mass", "natural_frequency", "damping_ratio", "contact_duration", "restitution",
    "damping_for_restitution", "oscillator", "two_body", "ballistic", "rest_equilibrium",
    "rest_period", "rest",
]


# --------------------------------------------------------------------------- scalars

# The facts of one contact are the contact law's (pycollide.core.laws); these
# take the law's parameters as arguments.
effective_mass = laws.effective_mass


def natural_frequency(m_eff: float, stiffness: float) -> float:
    """Undamped angular frequency omega0 = sqrt(K / m_eff) [rad/s]."""
    return laws.LinearSpringDashpot(stiffness).natural_frequency(m_eff)


def damping_ratio(m_eff: float, stiffness: float, damping: float) -> float:
    """z = C / (2 sqrt(K m_eff)) (dimensionless; < 1 underdamped)."""
    return laws.LinearSpringDashpot(stiffness, damping).damping_ratio(m_eff)


def contact_duration(m_eff: float, stiffness: float, damping: float = 0.0) -> float:
    """Duration pi / omega_d [s] of a contact that starts at zero overlap
    (pi sqrt(m_eff / K) undamped)."""
    return laws.LinearSpringDashpot(stiffness, damping).contact_duration(m_eff)


def restitution(m_eff: float, stiffness: float, damping: float) -> float:
    """Normal coefficient of restitution exp(-pi z / sqrt(1 - z^2)) of one contact."""
    return laws.LinearSpringDashpot(stiffness, damping).restitution(m_eff)


damping_for_restitution = laws.LinearSpringDashpot.damping_for_restitution


def oscillator(u0, v0, omega0, zeta, t):
    """Underdamped oscillator u'' + 2 zeta omega0 u' + omega0^2 u = 0.

    ``u0``, ``v0`` (initial displacement and velocity), ``omega0`` [rad/s],
    ``zeta`` (0 <= zeta < 1) and ``t`` (time since the start [s]) are
    broadcastable arrays.  Returns ``(u(t), u'(t))`` as float64 arrays.  Exact
    for all t (no contact logic: callers decide where it applies).
    """
    zeta = np.asarray(zeta, dtype=np.float64)
    if np.any((zeta < 0) | (zeta >= 1)):
        raise ValueError(f"oscillator: need 0 <= zeta < 1, got {zeta!r}")
    omega0 = np.asarray(omega0, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    a = zeta * omega0
    wd = omega0 * np.sqrt(1.0 - zeta * zeta)
    decay = np.exp(-a * t)
    c, s = np.cos(wd * t), np.sin(wd * t)
    u = decay * (u0 * c + (v0 + a * u0) / wd * s)
    v = decay * (v0 * c - (a * v0 + omega0 * omega0 * u0) / wd * s)
    return u, v


# --------------------------------------------------------------------------- two bodies

def _params(scene, **explicit):
    """Merge a scene's arrays/forces with explicit overrides (explicit wins)."""
    out = {}
    for key, value in explicit.items():
        if value is not None:
            out[key] = value
        elif scene is not None:
            out[key] = getattr(scene, key)
        else:
            out[key] = None
    return out


def two_body(scene: Optional[Scene] = None, t=0.0, *, positions=None, velocities=None,
             masses=None, radii=None, fixed=None, contact=None):
    """Exact state of two discs in a head-on collision, for any time t >= 0.

    Parameters come from ``scene`` (e.g. :func:`pycollide.generate.two_body`),
    each overridable: ``positions``/``velocities`` (2, 2) at t = 0, ``masses``,
    ``radii`` (2,), ``fixed`` (2,) bool (a fixed disc must have zero velocity and
    acts as an infinite mass), ``contact`` (K, C, H) or None (no collision).
    The relative velocity must be along the line of centres (head-on); gravity,
    walls and periodic boxes are not modelled (ValueError when the scene has
    any).  ``t`` [s] scalar or array of shape S.

    Returns ``(positions, velocities)``, float64 of shape ``S + (2, 2)``: free
    flight until the overlap ``delta = r1 + r2 + H - d`` becomes positive, the
    damped oscillation of ``delta`` while it stays positive, free flight after.
    The discs may already overlap at t = 0.
    """
    if scene is not None and (scene.gravity is not None and any(scene.gravity)
                              or scene.walls is not None or scene.periodic is not None
                              or _has_segments(scene)):
        raise ValueError("two_body: the scene has gravity, walls, segment walls or a periodic "
                         "box; the analytic solution covers two free discs only")
    if scene is not None and _spins_with_friction(scene):
        raise ValueError("two_body: spinning discs with friction exchange tangential forces "
                         "(not modelled)")
    p = _params(scene, positions=positions, velocities=velocities, masses=masses, radii=radii,
                fixed=fixed, contact=contact)
    x = np.asarray(p["positions"], dtype=np.float64).reshape(2, 2)
    v = np.asarray(p["velocities"], dtype=np.float64).reshape(2, 2)
    m = np.asarray(p["masses"], dtype=np.float64).reshape(2)
    r = np.asarray(p["radii"], dtype=np.float64).reshape(2)
    fx = np.zeros(2, bool) if p["fixed"] is None else np.asarray(p["fixed"], bool).reshape(2)
    c = p["contact"]
    t = np.asarray(t, dtype=np.float64)

    if fx.all():
        shape = t.shape + (2, 2)
        return np.broadcast_to(x, shape).copy(), np.broadcast_to(v, shape).copy()
    if np.any(v[fx] != 0):
        raise ValueError("two_body: a fixed disc must have zero velocity")
    mm = np.where(fx, np.inf, m)
    # Weights of the relative coordinate in each disc's position (x1 = X - w1 s e, x2 = X + w2 s e).
    if fx[0]:
        w1, w2 = 0.0, 1.0
    elif fx[1]:
        w1, w2 = 1.0, 0.0
    else:
        w1, w2 = m[1] / m.sum(), m[0] / m.sum()
    m_eff = effective_mass(mm[0], mm[1])
    vcentre = w2 * v[0] + w1 * v[1]          # centre-of-mass velocity (0 with a fixed disc)
    sep = x[1] - x[0]
    s0 = float(np.hypot(*sep))
    if s0 == 0.0:
        raise ValueError("two_body: the two discs are at the same place")
    e = sep / s0
    vrel = v[1] - v[0]
    u0 = float(vrel @ e)
    perp = float(vrel @ np.array([-e[1], e[0]]))
    if abs(perp) > 1e-9 * float(np.hypot(*vrel)):
        raise ValueError(f"two_body: not head-on (relative velocity has a component {perp:g} "
                         "across the line of centres)")

    s = s0 + u0 * t                           # centre distance, free flight until contact
    u = np.full_like(t, u0)                   # its rate of change
    if c is not None:
        k, damp, h = (tuple(c) + (0.0, 0.0))[:3]
        reach = float(r.sum()) + h
        d0 = reach - s0
        if d0 > 0:
            tc, dd0 = 0.0, -u0                  # already in contact at t = 0
        elif u0 < 0:
            tc, dd0, d0 = (s0 - reach) / -u0, -u0, 0.0
        else:
            tc = None                           # separating: never touches
        if tc is not None:
            omega0 = natural_frequency(m_eff, k)
            z = damping_ratio(m_eff, k, damp)
            wd = laws.LinearSpringDashpot(k, damp).damped_frequency(m_eff)
            a = z * omega0
            # delta = A exp(-a tau) sin(wd tau + phi) returns to 0 at wd tau + phi = pi.
            phi = math.atan2(d0, (dd0 + a * d0) / wd)
            te = tc + (math.pi - phi) / wd
            _, dde = oscillator(d0, dd0, omega0, z, te - tc)
            ue = -float(dde)                    # separation speed after the contact
            tau = np.clip(t - tc, 0.0, te - tc)
            dl, ddl = oscillator(d0, dd0, omega0, z, tau)
            during = (t >= tc) & (t < te)
            after = t >= te
            s = np.where(during, reach - dl, s)
            u = np.where(during, -ddl, u)
            s = np.where(after, reach + ue * (t - te), s)
            u = np.where(after, ue, u)

    # Written as the initial state plus changes, so that t = 0 (and free flight before
    # the contact) reproduce the scene's numbers exactly rather than up to rounding.
    shift = vcentre * t[..., None]
    ds = (s - s0)[..., None, None] * e
    du = (u - u0)[..., None, None] * e
    w = np.array([-w1, w2])[:, None]
    pos = x + shift[..., None, :] + w * ds
    vel = v + w * du
    return pos, vel


# --------------------------------------------------------------------------- free flight

def ballistic(scene: Optional[Scene] = None, t=0.0, *, positions=None, velocities=None,
              gravity=None, fixed=None):
    """Free flight x(t) = x0 + v0 t + g t^2 / 2, v(t) = v0 + g t, ignoring every contact.

    ``positions``/``velocities`` (N, 2), ``gravity`` (2,) or None, ``fixed`` (N,)
    bool, from ``scene`` unless given.  Fixed discs keep their position and their
    (never integrated) velocity.  Returns float64 arrays of shape ``S + (N, 2)``.
    """
    p = _params(scene, positions=positions, velocities=velocities, gravity=gravity, fixed=fixed)
    x0 = np.asarray(p["positions"], dtype=np.float64)
    v0 = np.asarray(p["velocities"], dtype=np.float64)
    g = np.zeros(2) if p["gravity"] is None else np.asarray(p["gravity"], dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None, None]
    pos = x0 + v0 * t + 0.5 * g * t * t
    vel = v0 + g * t
    if p["fixed"] is not None:
        fx = np.asarray(p["fixed"], bool)
        pos = np.where(fx[:, None], x0, pos)
        vel = np.where(fx[:, None], v0, vel)
    return pos, vel


# --------------------------------------------------------------------------- resting disc

def _has_segments(scene: Scene) -> bool:
    return scene.segments is not None and len(scene.segments) > 0


def _spins_with_friction(scene: Scene) -> bool:
    # a spin turns into tangential force at the first contact with friction
    w = scene.angular_velocities
    return frictional(scene) and w is not None and bool(np.any(np.asarray(w) != 0.0))


def _floor(scene: Scene):
    if _has_segments(scene):
        raise ValueError("rest: segment walls are not modelled")
    if scene.walls is None or not math.isfinite(scene.walls.ymin):
        raise ValueError("rest: the scene needs walls with a finite floor YMIN")
    if scene.gravity is None or scene.gravity[1] >= 0:
        raise ValueError("rest: the scene needs gravity pointing down (GY < 0)")
    if scene.periodic is not None:
        raise ValueError("rest: periodic boxes are not modelled")
    h = scene.contact.thickness if scene.contact is not None else 0.0
    c = scene.contact.damping if scene.contact is not None else 0.0
    return scene.walls, -scene.gravity[1], h, c


def rest_equilibrium(scene: Scene) -> np.ndarray:
    """Equilibrium heights y_eq = ymin + r + H - m g / K_w [m], float64 (N,)."""
    w, g, h, _ = _floor(scene)
    return w.ymin + scene.radii + h - scene.masses * g / w.stiffness


def rest_period(mass: float, wall_stiffness: float) -> float:
    """Undamped period 2 pi sqrt(m / K_w) [s] of a disc bouncing in contact with a wall."""
    return laws.LinearSpringDashpot(wall_stiffness).period(mass)


def rest(scene: Scene, t=0.0):
    """Exact state of discs resting on the floor wall (e.g. :func:`pycollide.generate.rest`).

    Each disc must be in contact with the floor at t = 0 and stay so (its overlap
    never reaches 0: ValueError otherwise); it then oscillates about
    :func:`rest_equilibrium`, damped by the contact damping C when the scene has
    a ``contact`` statement.  Horizontal motion is free flight under GX.  Other
    walls must be out of reach and the discs must not interact (one disc, or no
    ``contact``).  Fixed discs stay put.  Returns float64 arrays ``S + (N, 2)``.
    """
    w, g, h, c = _floor(scene)
    if scene.contact is not None and scene.n > 1:
        raise ValueError("rest: with 'contact' the discs interact; the analytic solution "
                         "covers one disc, or discs without contact")
    m, r = scene.masses, scene.radii
    y_eq = rest_equilibrium(scene)
    depth = w.ymin + r + h - y_eq                      # equilibrium overlap m g / K_w
    u0 = scene.positions[:, 1] - y_eq
    vy0 = scene.velocities[:, 1]
    wall_law = laws.LinearSpringDashpot(w.stiffness, c)
    omega0 = wall_law.natural_frequency(m)
    zeta = wall_law.damping_ratio(m)
    if np.any(zeta >= 1.0):
        raise ValueError("rest: overdamped wall contact (z >= 1) is not supported")
    a = zeta * omega0
    wd = wall_law.damped_frequency(m)
    amp = np.hypot(u0, (vy0 + a * u0) / wd)            # envelope of |y - y_eq|
    free = ~scene.fixed
    if np.any(free & (amp >= depth)):
        i = int(np.flatnonzero(free & (amp >= depth))[0])
        raise ValueError(f"rest: disc {i} would leave the floor (amplitude {amp[i]:g} >= "
                         f"equilibrium overlap {depth[i]:g})")
    gx = scene.gravity[0]
    vx0 = scene.velocities[:, 0]
    x0 = scene.positions[:, 0]
    reach = r + h
    if (math.isfinite(w.xmin) or math.isfinite(w.xmax)) and np.any(free & ((vx0 != 0) | (gx != 0))):
        raise ValueError("rest: horizontal motion with side walls is not modelled")
    if frictional(scene) and (np.any(free & ((vx0 != 0) | (gx != 0)))
                               or _spins_with_friction(scene)):
        raise ValueError("rest: with friction a disc moving along the floor or spinning on it "
                         "slides and rolls (not modelled)")
    if np.any(free & ((x0 - w.xmin <= reach) | (w.xmax - x0 <= reach)
                      | (w.ymax - (y_eq + amp) <= reach))):
        raise ValueError("rest: a disc is within reach of a wall other than the floor")

    t = np.asarray(t, dtype=np.float64)
    tt = t[..., None]
    uy, vy = oscillator(u0, vy0, omega0, zeta, tt)
    pos = np.empty(t.shape + (scene.n, 2))
    vel = np.empty_like(pos)
    pos[..., 0] = x0 + vx0 * tt + 0.5 * gx * tt * tt
    vel[..., 0] = vx0 + gx * tt
    pos[..., 1] = y_eq + uy
    vel[..., 1] = vy
    pos = np.where(scene.fixed[:, None], scene.positions, pos)
    vel = np.where(scene.fixed[:, None], scene.velocities, vel)
    return pos, vel
