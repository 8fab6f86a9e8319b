"""What a study measures errors against: the analytic solution when the scene has one
(:func:`detect_analytic`), else a velocity-verlet run at a finer dt
(:func:`numerical_reference`), stored at the common sample times.

States are positions and velocities, float64 (N, 2); times in seconds.
"""
from __future__ import annotations

import os
import time as _time
from typing import Optional

import numpy as np

from .. import analytic
from ...scene import Scene
from .plan import Plan, StudyError, plan_grid

REF_FACTOR = 8            # dt_ref = finest dt / REF_FACTOR (then halved for the check)


def min_image_distance(x, xr, box) -> np.ndarray:
    """Distances |x - xr| per particle, minimum image in a periodic box."""
    d = np.asarray(x, dtype=np.float64) - xr
    if box is not None:
        lengths = np.array(box.lengths)
        d -= lengths * np.round(d / lengths)
    return np.hypot(d[:, 0], d[:, 1])


def kinetic_energy(scene: Scene, v) -> float:
    return float(0.5 * np.sum(scene.masses[:, None] * np.asarray(v) ** 2))


def state_energy(scene: Scene, x, v) -> float:
    """Energy (docs/format.md section 2) of an arbitrary state, computed by the engine itself (so that run and
    reference use one definition)."""
    from ...simulation import Simulation

    s = scene.replace(positions=np.array(x), velocities=np.array(v), steps=0)
    return Simulation(s, threads=1).energy().total



# --------------------------------------------------------------------------- analytic detection

def _ballistic_ok(scene: Scene, horizon: float) -> Optional[str]:
    """None when free flight is exact up to ``horizon``; else why not."""
    if scene.periodic is not None:
        return "periodic box"
    if scene.segments is not None and len(scene.segments):
        return "segment walls (not modelled)"
    n = scene.n
    if n == 0:
        return "no particles"
    t = np.linspace(0.0, horizon, 2001)
    x, v = analytic.ballistic(scene, t)                   # (S, N, 2)
    dt = horizon / 2000.0
    free = ~scene.fixed
    h = scene.contact.thickness if scene.contact is not None else 0.0
    if scene.walls is not None:
        w = scene.walls
        margin = np.abs(v).max() * dt + 1e-12 * max(1.0, float(np.abs(x).max()))
        reach = scene.radii + h
        gaps = np.stack([x[..., 0] - w.xmin, w.xmax - x[..., 0],
                         x[..., 1] - w.ymin, w.ymax - x[..., 1]], axis=-1)  # (S, N, 4)
        gap = np.min(gaps, axis=(0, 2))
        if np.any(free & (gap <= reach + margin)):
            return "a disc reaches a wall"
    if scene.contact is not None and n > 1:
        if n > 50:
            return f"{n} discs with 'contact' (pair check only up to 50)"
        i, j = np.triu_indices(n, 1)
        keep = free[i] | free[j]
        i, j = i[keep], j[keep]
        d = x[:, j] - x[:, i]
        dist = np.hypot(d[..., 0], d[..., 1]).min(axis=0)
        u = v[:, j] - v[:, i]
        margin = np.hypot(u[..., 0], u[..., 1]).max() * dt + 1e-12
        reach = scene.radii[i] + scene.radii[j] + h
        if np.any(dist <= reach + margin):
            return "two discs come within contact reach"
    return None


def detect_analytic(scene: Scene, horizon: float):
    """``(kind, notes)``: kind is ``"rest"``, ``"two-body"``, ``"ballistic"`` or None.

    Detection looks at the scene itself and asks the analytic solution whether
    its assumptions hold (each function in :mod:`pycollide.analysis.analytic` raises
    ValueError when they do not); ``notes`` says why each case was rejected.
    """
    notes = []
    # resting contact: walls + gravity down; the disc must start in contact and stay
    try:
        if scene.walls is None or scene.gravity is None:
            raise ValueError("needs walls and gravity")
        analytic.rest(scene, 0.0)
        return "rest", notes
    except ValueError as e:
        notes.append("rest: " + str(e).removeprefix("rest: "))
    try:
        if scene.n != 2 or scene.contact is None:
            raise ValueError("needs two discs and 'contact'")
        analytic.two_body(scene, 0.0)
        return "two-body", notes
    except ValueError as e:
        notes.append("two-body: " + str(e).removeprefix("two_body: "))
    why = _ballistic_ok(scene, horizon)
    if why is None:
        return "ballistic", notes
    notes.append(f"ballistic: {why}")
    return None, notes


def two_body_contact(scene: Scene):
    """Exact contact of a two-body scene: (t_start, duration, reach) or None when the discs
    start in contact or never meet."""
    x, v = scene.positions, scene.velocities
    m = np.where(scene.fixed, np.inf, scene.masses)
    k, c, h = scene.contact
    reach = float(scene.radii.sum()) + h
    sep = x[1] - x[0]
    s0 = float(np.hypot(*sep))
    u0 = float((v[1] - v[0]) @ (sep / s0))
    if s0 <= reach or u0 >= 0:
        return None
    m_eff = analytic.effective_mass(m[0], m[1])
    return (s0 - reach) / -u0, analytic.contact_duration(m_eff, k, c), reach



# --------------------------------------------------------------------------- reference states

class AnalyticRef:
    def __init__(self, kind: str, scene: Scene):
        self.kind, self.scene = kind, scene
        self.func = {"rest": analytic.rest, "two-body": analytic.two_body,
                     "ballistic": analytic.ballistic}[kind]

    def state(self, j: int, t: float):
        x, v = self.func(self.scene, t)
        return x, v, state_energy(self.scene, x, v), kinetic_energy(self.scene, v)


class TableRef:
    """Numerical reference stored at the common sample times (index j = 0..M)."""

    def __init__(self, path: str):
        with np.load(path) as f:
            self.x, self.v = f["x"], f["v"]
            self.energy, self.ke = f["energy"], f["ke"]

    def state(self, j: int, t: float):
        return self.x[j], self.v[j], float(self.energy[j]), float(self.ke[j])



# --------------------------------------------------------------------------- numerical reference

def _scan(scene: Scene, plan: Plan, integrators, threads: int, threshold: float,
          path: Optional[str], log, pair_until: float = 0.0) -> dict:
    """Velocity-verlet at dt_ref and dt_ref / 2 on the common grid, stepped alongside the
    coarsest run of every integrator to find where the runs separate (> threshold).

    Writes the finer reference (samples up to the last one before a separation) to
    ``path`` (npz) unless it is None.  With ``pair_until`` > the separation time, the
    reference pair alone goes on to that time (same sample spacing) to see whether and
    how fast it separates itself: the chaos diagnosis.
    """
    from ...simulation import InstabilityError, Simulation

    M = plan.samples
    m_ref = REF_FACTOR * max(plan.every)
    dt_s = plan.horizon / M
    box = scene.periodic
    ref1 = Simulation(scene.replace(dt=dt_s / m_ref, integrator="velocity-verlet"),
                      threads=threads)
    ref2 = Simulation(scene.replace(dt=dt_s / (2 * m_ref), integrator="velocity-verlet"),
                      threads=threads)
    m_c = plan.every[0]
    coarse = {name: Simulation(scene.replace(dt=plan.dts[0], integrator=name), threads=threads)
              for name in integrators}
    xs, vs = [np.array(scene.positions)], [np.array(scene.velocities)]
    energy, ke = [ref2.energy().total], [kinetic_energy(scene, scene.velocities)]
    change, coarse_err = [0.0], {name: [0.0] for name in integrators}
    unstable = {}
    diverged_at, culprit = None, None
    t_log = _time.perf_counter()
    j = 0
    n_pair = max(M, int(round(pair_until / dt_s)))
    while j < n_pair:
        j += 1
        try:
            ref1.step(m_ref)
            ref2.step(2 * m_ref)
        except InstabilityError as e:
            raise StudyError(f"the velocity-verlet reference went unstable ({e}); the scene "
                             "needs a smaller dt than the finest studied / 16") from None
        x2 = np.array(ref2.positions)
        change.append(float(min_image_distance(ref1.positions, x2, box).max()))
        if diverged_at is not None or j > M:    # pair only, past the separation
            if change[-1] > threshold or (diverged_at is not None and j >= 20 * diverged_at):
                break
            continue
        for name, sim in list(coarse.items()):
            try:
                sim.step(m_c)
            except InstabilityError as e:
                unstable[name] = str(e)
                del coarse[name]
                continue
            coarse_err[name].append(float(min_image_distance(sim.positions, x2, box).max()))
        xs.append(x2)
        vs.append(np.array(ref2.velocities))
        energy.append(ref2.energy().total)
        ke.append(kinetic_energy(scene, ref2.velocities))
        live = [(e[-1], n) for n, e in coarse_err.items() if n in coarse]
        worst = max([(change[-1], "the reference pair")] + live)
        if worst[0] > threshold:
            diverged_at, culprit = j, worst[1]
            if pair_until <= j * dt_s or culprit == "the reference pair":
                break
        if _time.perf_counter() - t_log > 10:
            log(f"  reference: t = {j * dt_s:.4g} s")
            t_log = _time.perf_counter()
    keep = M if diverged_at is None else diverged_at - 1
    if path is not None and keep > 0:
        np.savez(path + ".tmp.npz", x=np.array(xs[:keep + 1]), v=np.array(vs[:keep + 1]),
                 energy=np.array(energy[:keep + 1]), ke=np.array(ke[:keep + 1]))
        os.replace(path + ".tmp.npz", path)
    return {"dt_ref": dt_s / m_ref, "dt_ref2": dt_s / (2 * m_ref), "change": change,
            "coarse_errors": coarse_err, "unstable": unstable, "samples_kept": keep,
            "diverged_at": diverged_at, "culprit": culprit, "dt_sample": dt_s,
            "t_samples": [k * dt_s for k in range(len(change))]}


def numerical_reference(scene: Scene, horizon: float, dts, integrators, threads: int,
                         threshold: float, path: str, log):
    """Plan the common grid and compute the reference; when the runs separate, cut the
    horizon to the last sample before and plan again on the shorter horizon (finer samples),
    until a scan stays below the threshold.  Returns (plan, metadata)."""
    history = []
    pair = None
    for attempt in range(8):
        plan = plan_grid(horizon, dts)
        first = attempt == 0
        meta = _scan(scene, plan, integrators, threads, threshold, path, log,
                     pair_until=horizon if first else 0.0)
        if first:
            pair = {"t": meta["t_samples"], "change": meta["change"]}
        if meta["diverged_at"] is None:
            break
        j = meta["diverged_at"]
        history.append({"t": j * meta["dt_sample"], "culprit": meta["culprit"],
                        "horizon": horizon, "samples": plan.samples})
        new = (j - 1) * meta["dt_sample"] if j > 1 else 0.5 * j * meta["dt_sample"]
        if new < max(dts):
            raise StudyError(f"the runs separate by more than {threshold:.3g} already at "
                             f"t = {j * meta['dt_sample']:.3g} s, before one step of the "
                             f"coarsest dt {max(dts):.3g}: choose smaller dts")
        log(f"reference: runs separate at t = {j * meta['dt_sample']:.4g} s "
            f"({meta['culprit']}); horizon cut to {new:.4g} s")
        horizon = new
    else:
        raise StudyError("could not find a horizon where the runs stay together")
    meta["divergence"] = history
    meta["pair"] = pair
    return plan, meta
