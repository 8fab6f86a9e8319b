"""``pycollide study``: error against run time (work-precision) for every integrator.

For one scene, every integrator is run at every time step up to a horizon T.
Each run's error is measured against a reference solution in an untimed pass,
and the run itself is timed separately as one ``Simulation.step(n)`` call
(repeated, the fastest kept), so that the measurement adds nothing to the time.

Reference solution
    The analytic one when the scene has one, detected from the scene itself
    (a scene file carries no generator name; see :func:`detect_analytic`):

    * ``rest``: discs resting on the floor wall under gravity that start in
      contact and never leave it (:func:`pycollide.analytic.rest` accepts the
      scene: it checks that the oscillation amplitude stays below the
      equilibrium overlap, that no other wall is in reach and that the discs
      do not interact);
    * ``two-body``: two discs with ``contact``, no gravity, walls or box,
      moving head-on (:func:`pycollide.analysis.analytic.two_body` accepts them);
    * ``ballistic``: no periodic box, and no wall or other disc comes within
      contact reach of any disc along its free-flight parabola up to T.

    Otherwise a velocity-verlet run at dt_ref = (finest dt) / 8, checked by a
    second one at dt_ref / 2 which is the reference used; the change between
    the two must stay below the smallest error reported, or the report says so.

Error measures (position differences use the minimum image in a periodic box)
    ``pos_max``    max over particles and over the sample times in (0, T] of
                   |x_i - x_ref,i|: the sup-norm error of the run (fitted).
                   Final-time errors alone mislead on periodic motion: at
                   exactly one period of the rest oscillation symplectic Euler
                   and velocity-verlet superconverge (orders 3 and 4).
    ``pos_rms_T``  RMS over particles of |x_i - x_ref,i| at T.
    ``pos_max_T``  max over particles at T.
    ``energy``     max over the sample times of |E - E_ref| / max_t KE_ref
                   (E as SPEC section 2; |E| is no scale: the gravity potential
                   depends on the origin).
    ``contact_duration``, ``exit_velocity`` (two-body only): relative errors
                   of the contact duration (overlap zero crossings interpolated
                   linearly between steps) and of the relative normal speed
                   after separation.

Chaos
    With a numerical reference the coarsest run of every integrator is stepped
    alongside the reference first.  When one of them, or the reference pair,
    separates by more than ``--diverge-at`` (default 1 %) of the smallest
    radius, the scene has diverged: the horizon is cut to the last sample time
    before that, and the divergence time (and the exponential growth rate of
    the error, when it fits one) is reported.  Runs still beyond the threshold
    at the cut horizon are shown as ``diverged``, without numbers.

Runs are independent: they go to a spawn-safe process pool, threads per run =
max(1, threads // workers).  Every finished run is cached as JSON in
``OUT/runs/`` keyed by a digest of the scene's content (:func:`scene_digest`),
integrator, dt, steps, horizon, sampling, timing settings, threads and code
version (pycollide version + hashes of the compiled kernels): starting the
same study of an unchanged scene again only runs what is missing.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import sys
import time as _time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from . import analytic
from .._version import __version__
from ..core.integrators import INTEGRATORS as INTEGRATOR_RECORDS
from ..scene import INTEGRATORS, Scene

STUDY_VERSION = 1
REF_FACTOR = 8            # dt_ref = finest dt / REF_FACTOR (then halved for the check)
MAX_SAMPLES = 512         # sample times per run with an analytic reference
MAX_GRID = 256            # common sample times with a numerical reference
GRID_TOLERANCE = 0.05     # largest relative change of a requested dt to fit the common grid
SATURATION = 0.3          # error / range of motion beyond which a run is not fitted
DEFAULT_DTS = 10          # dts in the default range scene.dt / 10 .. scene.dt
EPS = np.finfo(np.float64).eps


class StudyError(Exception):
    """A study that cannot be run (bad arguments, unusable scene): one line, exit 2."""


# --------------------------------------------------------------------------- helpers

def available_integrators() -> list[str]:
    """The integrators of this build, in SPEC order (implicit-euler once it is compiled in)."""
    from ..core._integrate import INTEGRATOR_CODES

    return [name for name in INTEGRATORS if name in INTEGRATOR_CODES]


def code_version() -> str:
    """pycollide version + a hash of the compiled kernels (a rebuilt engine invalidates the
    cache)."""
    import importlib

    h = hashlib.sha256(f"{__version__}/{STUDY_VERSION}".encode())
    for name in ("_integrate", "_forces", "_hash", "_implicit"):
        try:
            mod = importlib.import_module(f"pycollide.{name}")
        except ImportError:
            continue
        path = getattr(mod, "__file__", None)
        if path and os.path.exists(path):
            with open(path, "rb") as f:
                h.update(hashlib.sha256(f.read()).digest())
    return f"{__version__}+{h.hexdigest()[:16]}"


def _key(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:24]


def scene_digest(scene: Scene) -> str:
    """sha256 (hex) of a scene's content: each array's dtype, shape and bytes and each
    parameter's repr, field by field (``source`` is left out: the same scene read from
    another path has the same digest)."""
    h = hashlib.sha256()
    for name in scene.__dataclass_fields__:
        if name == "source":
            continue
        value = getattr(scene, name)
        h.update(name.encode() + b"=")
        if isinstance(value, np.ndarray):
            a = np.ascontiguousarray(value)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(value).encode())
        h.update(b";")
    return h.hexdigest()


def _write_json(path: str, obj) -> None:
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1)
    os.replace(tmp, path)


def _diff(x, xr, box) -> np.ndarray:
    """Distances |x - xr| per particle, minimum image in a periodic box."""
    d = np.asarray(x, dtype=np.float64) - xr
    if box is not None:
        lengths = np.array(box.lengths)
        d -= lengths * np.round(d / lengths)
    return np.hypot(d[:, 0], d[:, 1])


def _kinetic(scene: Scene, v) -> float:
    return float(0.5 * np.sum(scene.masses[:, None] * np.asarray(v) ** 2))


def _state_energy(scene: Scene, x, v) -> float:
    """SPEC energy of an arbitrary state, computed by the engine itself (so that run and
    reference use one definition)."""
    from ..simulation import Simulation

    s = scene.replace(positions=np.array(x), velocities=np.array(v), steps=0)
    return Simulation(s, threads=1).energy().total


# --------------------------------------------------------------------------- analytic detection

def _ballistic_ok(scene: Scene, horizon: float) -> Optional[str]:
    """None when free flight is exact up to ``horizon``; else why not."""
    if scene.periodic is not None:
        return "periodic box"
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
    its assumptions hold (each function in :mod:`pycollide.analytic` raises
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


def _two_body_contact(scene: Scene):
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


# --------------------------------------------------------------------------- references

class _AnalyticRef:
    def __init__(self, kind: str, scene: Scene):
        self.kind, self.scene = kind, scene
        self.func = {"rest": analytic.rest, "two-body": analytic.two_body,
                     "ballistic": analytic.ballistic}[kind]

    def state(self, j: int, t: float):
        x, v = self.func(self.scene, t)
        return x, v, _state_energy(self.scene, x, v), _kinetic(self.scene, v)


class _TableRef:
    """Numerical reference stored at the common sample times (index j = 0..M)."""

    def __init__(self, path: str):
        with np.load(path) as f:
            self.x, self.v = f["x"], f["v"]
            self.energy, self.ke = f["energy"], f["ke"]

    def state(self, j: int, t: float):
        return self.x[j], self.v[j], float(self.energy[j]), float(self.ke[j])


# --------------------------------------------------------------------------- one run (worker)

def run_one(job: dict) -> dict:
    """Measure one (integrator, dt) run: untimed error pass, then the timed runs.

    Module level and fed only picklable values, so that it runs in a spawned
    process.  Returns a JSON-able dict (see the CSV columns).
    """
    from ..simulation import InstabilityError, Simulation

    base = job["scene"]
    scene = base.replace(dt=job["dt"], integrator=job["integrator"], steps=job["steps"])
    n, every, threads = job["steps"], job["every"], job["threads"]
    samples = n // every
    ref = _TableRef(job["reference"]) if job["ref_kind"] == "numerical" \
        else _AnalyticRef(job["ref_kind"], base)
    out = {k: job[k] for k in ("integrator", "dt", "steps", "every", "threads", "key")}
    out.update(status="ok", message="", n=scene.n, horizon=n * scene.dt)
    box = scene.periodic

    contact = job.get("contact")          # (t_start, duration, reach) for two-body
    sim = Simulation(scene, threads=threads)
    x0, v0, e0, ke0 = ref.state(0, 0.0)
    ke_scale = ke0
    errs, de = [], []
    motion = 0.0                           # how far the reference moves: the scale of the errors
    cross = []                             # interpolated times where the overlap changes sign

    def overlap():
        p = sim.positions
        return contact[2] - math.hypot(p[1, 0] - p[0, 0], p[1, 1] - p[0, 1])

    try:
        d_prev = overlap() if contact else 0.0
        for j in range(1, samples + 1):
            if contact:
                for _ in range(every):
                    t_prev = sim.time
                    sim.step(1)
                    d = overlap()
                    if (d > 0) != (d_prev > 0) and len(cross) < 2:
                        cross.append(t_prev + scene.dt * (-d_prev) / (d - d_prev))
                    d_prev = d
            else:
                sim.step(every)
            xr, vr, er, ker = ref.state(j, sim.time)
            ke_scale = max(ke_scale, ker)
            motion = max(motion, float(_diff(xr, x0, box).max()))
            dist = _diff(sim.positions, xr, box)
            errs.append(float(dist.max()) if len(dist) else 0.0)
            de.append(abs(sim.energy().total - er))
    except InstabilityError as e:
        out.update(status="unstable", message=str(e))
        return out
    x_end = np.array(sim.positions)
    out["pos_errors"] = errs                               # per sample, for diagnosis
    out["pos_max"] = max(errs) if errs else 0.0
    out["motion"] = motion
    out["pos_rms_T"] = float(np.sqrt(np.mean(dist ** 2))) if len(dist) else 0.0
    out["pos_max_T"] = errs[-1] if errs else 0.0
    scale = ke_scale if ke_scale > 0 else max(abs(e0), 1.0)
    out["energy"] = max(de) / scale if de else 0.0
    out["length_scale"] = float(np.abs(xr).max() + scene.radii.max()) if scene.n else 1.0
    if contact:
        t0, duration, _ = contact
        if len(cross) == 2:
            out["contact_duration_value"] = cross[1] - cross[0]
            out["contact_duration"] = abs(cross[1] - cross[0] - duration) / duration
        else:
            out["contact_duration"] = None
            out["message"] = "contact did not end before the horizon"
        if len(cross) == 2 and sim.time > t0 + duration:
            p, v = sim.positions, sim.velocities
            e = (p[1] - p[0]) / np.hypot(*(p[1] - p[0]))
            u = float((v[1] - v[0]) @ e)
            ue = float((vr[1] - vr[0]) @ ((xr[1] - xr[0]) / np.hypot(*(xr[1] - xr[0]))))
            out["exit_velocity_value"] = u
            out["exit_velocity"] = abs(u - ue) / abs(ue) if ue != 0 else abs(u)
        else:
            out["exit_velocity"] = None

    # timed: fresh simulations, one step(n) call each, the fastest kept
    walls = []
    started = _time.perf_counter()
    while True:
        s2 = Simulation(scene, threads=threads)
        t = _time.perf_counter()
        s2.step(n)
        walls.append(_time.perf_counter() - t)
        spent = _time.perf_counter() - started
        if len(walls) >= job["repeat"] and (sum(walls) >= job["min_time"] or len(walls) >= 1000
                                             or spent > 5 * job["min_time"] + 1):
            break
    out["same_as_timed"] = bool(np.array_equal(np.asarray(s2.positions), x_end))
    wall = min(walls)
    out.update(wall=wall, wall_median=float(np.median(walls)), repeats=len(walls),
               steps_per_s=n / wall if wall > 0 else math.inf,
               particle_steps_per_s=n * scene.n / wall if wall > 0 else math.inf)
    return out


# --------------------------------------------------------------------------- planning

@dataclass
class Plan:
    horizon: float
    dts: list                  # actual dts, coarsest first
    steps: list
    every: list                # steps between samples
    samples: int               # common sample count (numerical reference) or 0 (per run)
    requested: list            # requested dts, same order
    notes: list = field(default_factory=list)


def _dedupe(plan: Plan) -> Plan:
    """Drop dts that rounded onto the same step count as a coarser one."""
    seen, keep = set(), []
    for i, n in enumerate(plan.steps):
        if n not in seen:
            seen.add(n)
            keep.append(i)
    if len(keep) < len(plan.steps):
        dropped = [plan.requested[i] for i in range(len(plan.steps)) if i not in keep]
        plan.notes.append("dropped dts that round to the same number of steps as another: "
                          + ", ".join(f"{h:.4g}" for h in dropped))
        for name in ("dts", "steps", "every", "requested"):
            setattr(plan, name, [getattr(plan, name)[i] for i in keep])
    if len(plan.dts) < 2:
        raise StudyError("fewer than two distinct time steps remain once each is made a whole "
                         "number of steps in the horizon")
    return plan


def _plan_analytic(horizon: float, dts: Sequence[float]) -> Plan:
    """Each dt made a whole number n of steps in T, sampled every s steps (<= 512 samples)."""
    steps, every, actual = [], [], []
    for h in dts:
        n = max(1, round(horizon / h))
        s = max(1, math.ceil(n / MAX_SAMPLES))
        n = s * max(1, round(n / s))
        steps.append(n)
        every.append(s)
        actual.append(horizon / n)
    return _dedupe(Plan(horizon, actual, steps, every, 0, list(dts)))


def _plan_grid(horizon: float, dts: Sequence[float]) -> Plan:
    """Common sample grid t_j = j T / M with every dt = T / (M m): the reference is exact there.

    Preference: distinct dts; at least min(16, coarsest steps) samples; dts changed by at
    most 5 %; dts unchanged; then as many samples as possible (<= 256).
    """
    n_c = max(1, round(horizon / max(dts)))
    best = None
    for M in range(min(MAX_GRID, n_c), 0, -1):
        m = [max(1, round(horizon / (M * h))) for h in dts]
        adj = max(abs(horizon / (M * mi) / h - 1.0) for mi, h in zip(m, dts))
        distinct = len(set(m)) == len(set(dts))
        score = (distinct, M >= min(16, n_c), adj <= GRID_TOLERANCE, adj <= 1e-9,
                 M if adj <= GRID_TOLERANCE else -adj)
        if best is None or score > best[0]:
            best = (score, M, m, adj)
    _, M, m, adj = best
    plan = Plan(horizon, [horizon / (M * mi) for mi in m], [M * mi for mi in m], list(m), M,
                list(dts))
    if adj > 1e-9:
        plan.notes.append(f"dts adjusted by up to {100 * adj:.2g} % so that each divides the "
                          f"{M} sample intervals of T")
    if M < min(16, n_c):
        plan.notes.append(f"only {M} common sample time(s): the dts share no finer grid, so "
                          "max|dx| is taken over these only")
    return _dedupe(plan)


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
    from ..simulation import InstabilityError, Simulation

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
    energy, ke = [ref2.energy().total], [_kinetic(scene, scene.velocities)]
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
        change.append(float(_diff(ref1.positions, x2, box).max()))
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
            coarse_err[name].append(float(_diff(sim.positions, x2, box).max()))
        xs.append(x2)
        vs.append(np.array(ref2.velocities))
        energy.append(ref2.energy().total)
        ke.append(_kinetic(scene, ref2.velocities))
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


def _numerical_reference(scene: Scene, horizon: float, dts, integrators, threads: int,
                         threshold: float, path: str, log):
    """Plan the common grid and compute the reference; when the runs separate, cut the
    horizon to the last sample before and plan again on the shorter horizon (finer samples),
    until a scan stays below the threshold.  Returns (plan, metadata)."""
    history = []
    pair = None
    for attempt in range(8):
        plan = _plan_grid(horizon, dts)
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


def _growth(t, e, lo, hi):
    """e-folding time of exponential growth of e(t) between lo and hi, or None."""
    t, e = np.asarray(t), np.asarray(e)
    ok = (e > lo) & (e < hi * 10)
    if ok.sum() < 4 or e[ok].max() / e[ok].min() < 100:
        return None
    a, b = np.polyfit(t[ok], np.log(e[ok]), 1)
    r = np.log(e[ok]) - (a * t[ok] + b)
    if a <= 0 or np.std(r) > 0.5 * np.std(np.log(e[ok])):
        return None
    return 1.0 / a


# --------------------------------------------------------------------------- fits

def fit_order(dts, errs, scale: Optional[float] = None) -> Optional[dict]:
    """Least-squares slope of log(err) against log(dt), with diagnostics of the regime.

    ``regime``: ``saturated`` when an error exceeds 30 % of ``scale`` (how far the
    reference moves: the error is as large as the motion); ``irregular`` when the
    errors scatter about any smooth curve (a quadratic in log-log leaves > 0.03 decades);
    ``drifting`` when the slope changes smoothly over the range (coarse and fine halves
    differ by > 0.08, or the straight line leaves > 0.05 decades); else ``asymptotic``.
    """
    pts = sorted((h, e) for h, e in zip(dts, errs) if e is not None and np.isfinite(e) and e > 0)
    if len(pts) < 2:
        return None
    x = np.log([p[0] for p in pts])
    y = np.log([p[1] for p in pts])
    slope, icpt = np.polyfit(x, y, 1)
    resid = float(np.sqrt(np.mean((y - (slope * x + icpt)) ** 2)) / math.log(10))
    local = np.diff(y) / np.diff(x)
    out = {"order": float(slope), "intercept": float(icpt), "points": len(pts),
           "residual_decades": resid, "local_min": float(local.min()),
           "local_max": float(local.max()), "dt_min": pts[0][0], "dt_max": pts[-1][0]}
    quad = resid
    if len(pts) >= 4:
        q = np.polyfit(x, y, 2)
        quad = float(np.sqrt(np.mean((y - np.polyval(q, x)) ** 2)) / math.log(10))
    out["residual_quadratic"] = quad
    if len(pts) >= 4:           # overlapping halves, >= 3 points each
        h = len(pts) // 2
        out["order_fine"] = float(np.polyfit(x[:h + 1], y[:h + 1], 1)[0])
        out["order_coarse"] = float(np.polyfit(x[len(pts) - h - 1:], y[len(pts) - h - 1:], 1)[0])
    largest = max(p[1] for p in pts)
    if scale is not None and scale > 0 and largest > SATURATION * scale:
        out["regime"] = "saturated"
        out["saturation"] = largest / scale
    elif quad > 0.03:
        out["regime"] = "irregular"
    elif resid > 0.05 or ("order_fine" in out
                          and abs(out["order_fine"] - out["order_coarse"]) > 0.08):
        out["regime"] = "drifting"
    else:
        out["regime"] = "asymptotic"
    return out


def _regime_text(f: dict) -> str:
    if f["regime"] == "saturated":
        return (f"outside the asymptotic regime: the largest error is "
                f"{100 * f['saturation']:.0f} % of how far the reference moves (saturated)")
    if f["regime"] == "irregular":
        return (f"irregular convergence: the errors scatter {f['residual_decades']:.2f} decades "
                f"about the fit, local orders {f['local_min']:.2f} to {f['local_max']:.2f}")
    if f["regime"] == "drifting":
        return (f"outside the asymptotic regime: order {f['order_coarse']:.2f} over the coarse "
                f"half, {f['order_fine']:.2f} over the fine half")
    return "asymptotic"


# --------------------------------------------------------------------------- the study

MEASURES = [("pos_max", "max|dx|"), ("pos_rms_T", "rms(T)"), ("pos_max_T", "max(T)"),
            ("energy", "dE"), ("contact_duration", "d(dur)"), ("exit_velocity", "d(v_out)")]


@dataclass
class StudyResult:
    name: str                         # the scene's name in the report and the plot
    scene: Scene
    reference: str                    # "rest", "two-body", "ballistic", "numerical"
    plan: Plan
    runs: list                        # dicts, in (integrator, dt coarsest first) order
    fits: dict                        # integrator -> measure -> fit dict
    report: str
    out_dir: str
    csv_path: str
    png_path: Optional[str]
    reused: int
    ref_meta: dict = field(default_factory=dict)


def parse_dts(text: str) -> list[float]:
    out = []
    for tok in text.split(","):
        tok = tok.strip()
        if not tok:
            continue
        try:
            v = float(tok)
        except ValueError:
            raise StudyError(f"--dts: expected numbers separated by commas, got {tok!r}") from None
        if not (v > 0 and math.isfinite(v)):
            raise StudyError(f"--dts: every dt must be finite and > 0, got {tok!r}")
        out.append(v)
    if len(out) < 2:
        raise StudyError("--dts: give at least two time steps")
    return out


def study(scene: Scene, name: Optional[str] = None,
          integrators: Optional[Sequence[str]] = None,
          dts: Optional[Sequence[float]] = None, horizon: Optional[float] = None,
          out: Optional[str] = None, threads: Optional[int] = None,
          workers: Optional[int] = None, repeat: int = 3, min_time: float = 0.2,
          diverge_at: float = 0.01, plot: bool = True, log=None) -> StudyResult:
    """Run the work-precision study of ``scene`` (see the module doc).

    ``name`` heads the report and the plot and gives the default output
    directory (default: ``scene.source``, the file it was read from, else
    ``"scene"``).  ``dts`` default: 10 log-spaced from scene.dt / 10 to
    scene.dt [s]; ``horizon`` default: the scene's duration (steps x dt) [s];
    ``out``: directory for the CSV, PNG, report and cache (default
    ``<name without directory and extension>.study``).
    """
    from ..core.threads import default_threads, resolve_threads

    log = log or (lambda msg: None)
    if not isinstance(scene, Scene):
        raise TypeError(f"expected a pycollide.Scene, got {type(scene).__name__}")
    name = name or scene.source or "scene"
    if scene.n == 0:
        raise StudyError(f"{name}: the scene has no particles")
    avail = available_integrators()
    if integrators is None:
        integrators = avail
    integrators = list(dict.fromkeys(integrators))
    for integ in integrators:
        if integ not in INTEGRATORS:
            raise StudyError(f"unknown integrator {integ!r}; expected some of "
                             f"{', '.join(INTEGRATORS)}")
        if integ not in avail:
            raise StudyError(f"integrator {integ!r} is not available in this build "
                             f"(available: {', '.join(avail)})")
    if not integrators:
        raise StudyError("no integrators to study")
    if horizon is None:
        horizon = scene.steps * scene.dt
        if horizon <= 0:
            raise StudyError(f"{name}: the scene has 0 steps; give --horizon")
    if not (horizon > 0 and math.isfinite(horizon)):
        raise StudyError(f"--horizon must be finite and > 0, got {horizon!r}")
    if dts is None:
        dts = list(np.geomspace(scene.dt, scene.dt / 10, DEFAULT_DTS))
    dts = sorted(set(float(h) for h in dts), reverse=True)
    if len(dts) < 2:
        raise StudyError("give at least two distinct time steps")
    if dts[0] > horizon:
        raise StudyError(f"the largest dt {dts[0]:g} exceeds the horizon {horizon:g}")
    threads = resolve_threads(threads) if threads is not None else default_threads()
    if not (diverge_at > 0):
        raise StudyError(f"--diverge-at must be > 0, got {diverge_at!r}")

    out = out or (os.path.splitext(os.path.basename(name))[0] + ".study")
    os.makedirs(os.path.join(out, "runs"), exist_ok=True)
    version = code_version()
    scene_hash = scene_digest(scene)
    kind, det_notes = detect_analytic(scene, horizon)
    ref_kind = kind or "numerical"
    plan = _plan_analytic(horizon, dts) if kind else None
    radii_free = scene.radii[~scene.fixed] if (~scene.fixed).any() else scene.radii
    threshold = diverge_at * float(radii_free.min())
    ref_meta, ref_path = {}, None
    log(f"study of {name}: {scene.n} particles, reference: {ref_kind}")

    if ref_kind == "numerical":
        rkey = _key({"scene": scene_hash, "version": version, "horizon": repr(horizon),
                     "dts": [repr(h) for h in dts], "integrators": integrators,
                     "threshold": repr(threshold), "ref_factor": REF_FACTOR,
                     "grid": [MAX_GRID, GRID_TOLERANCE]})
        ref_path = os.path.join(out, f"reference-{rkey}.npz")
        meta_path = os.path.join(out, f"reference-{rkey}.json")
        if os.path.exists(ref_path) and os.path.exists(meta_path):
            with open(meta_path) as f:
                ref_meta = json.load(f)
            plan = Plan(**ref_meta["plan"])
            log("reference: reused from " + meta_path)
        else:
            log(f"reference: velocity-verlet at the finest dt / {REF_FACTOR} and half that")
            plan, ref_meta = _numerical_reference(scene, horizon, dts, integrators, threads,
                                                  threshold, ref_path, log)
            ref_meta["plan"] = plan.__dict__
            ref_meta["horizon_requested"] = horizon
            _write_json(meta_path, ref_meta)

    contact = None
    if ref_kind == "two-body":
        contact = _two_body_contact(scene)

    jobs = []
    for integ in integrators:
        for h, n, s in zip(plan.dts, plan.steps, plan.every):
            job = {"scene": scene, "integrator": integ, "dt": h, "steps": n, "every": s,
                   "ref_kind": ref_kind, "reference": ref_path, "contact": contact,
                   "repeat": int(repeat), "min_time": float(min_time)}
            jobs.append(job)
    n_workers = max(1, min(workers or threads, len(jobs), os.cpu_count() or 1))
    per_run = max(1, threads // n_workers)
    for job in jobs:
        job["threads"] = per_run
        job["key"] = _key({"scene": scene_hash, "integrator": job["integrator"],
                           "dt": repr(job["dt"]), "steps": job["steps"], "every": job["every"],
                           "horizon": repr(plan.horizon), "ref": ref_kind,
                           "ref_path": os.path.basename(ref_path) if ref_path else None,
                           "repeat": job["repeat"], "min_time": job["min_time"],
                           "threads": per_run, "version": version})
    results, todo = {}, []
    for job in jobs:
        path = os.path.join(out, "runs", job["key"] + ".json")
        try:
            with open(path) as f:
                r = json.load(f)
            r["cached"] = True
            results[job["key"]] = r
        except (OSError, ValueError):
            todo.append(job)
    reused = len(results)
    log(f"{len(jobs)} runs: {reused} reused from {os.path.join(out, 'runs')}, {len(todo)} to do "
        f"({n_workers} worker{'s' if n_workers > 1 else ''} x {per_run} thread"
        f"{'s' if per_run > 1 else ''})")

    def finished(r):
        r["cached"] = False
        _write_json(os.path.join(out, "runs", r["key"] + ".json"), {k: v for k, v in r.items()
                                                                    if k != "cached"})
        results[r["key"]] = r
        log(f"  [{len(results)}/{len(jobs)}] {r['integrator']} dt={r['dt']:.4g}: {r['status']}")

    if todo and n_workers > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        ctx = multiprocessing.get_context("spawn")
        # longest first, so that the pool ends together
        todo.sort(key=lambda j: -j["steps"] * (2 if j["integrator"] == "implicit-euler" else 1))
        with ProcessPoolExecutor(max_workers=min(n_workers, len(todo)), mp_context=ctx) as pool:
            for fut in [pool.submit(run_one, job) for job in todo]:
                finished(fut.result())
    else:
        for job in todo:
            finished(run_one(job))

    runs = [results[job["key"]] for job in jobs]
    # divergence at the final horizon (numerical reference only)
    if ref_kind == "numerical":
        for r in runs:
            if r["status"] == "ok" and r["pos_max"] > threshold:
                r["status"] = "diverged"
    # rounding floor: errors below it say "exact to rounding" and are not fitted
    for r in runs:
        if r["status"] == "ok":
            floor = 8 * EPS * r.get("length_scale", 1.0) * r["steps"]
            r["rounding"] = r["pos_max"] <= floor
            # an error beyond 30 % of how far the reference moves is no perturbation any more
            r["saturated"] = bool(r.get("motion")) and r["pos_max"] > SATURATION * r["motion"]
    fits = {}
    for integ in integrators:
        mine = [r for r in runs if r["integrator"] == integ and r["status"] == "ok"]
        fits[integ] = {}
        use = [r for r in mine if not r.get("rounding") and not r.get("saturated")]
        for m, _ in MEASURES:
            scale = min((r.get("motion") or 0.0 for r in use), default=0.0) \
                if m in ("pos_max", "pos_rms_T", "pos_max_T") else None
            f = fit_order([r["dt"] for r in use], [r.get(m) for r in use], scale)
            if f is not None:
                f["saturated_left_out"] = sum(1 for r in mine if r.get("saturated"))
                fits[integ][m] = f

    csv_path = os.path.join(out, "study.csv")
    _write_csv(csv_path, runs, plan)
    res = StudyResult(name, scene, ref_kind, plan, runs, fits, "", out, csv_path, None,
                      reused, ref_meta)
    png_note = None
    if plot:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            png_note = ("plot skipped: matplotlib is not installed "
                        "(install matplotlib, a dependency of pycollide)")
        else:
            res.png_path = os.path.join(out, "study.png")
            _plot(res, res.png_path)
    res.report = _report(res, det_notes, threshold, n_workers, per_run, png_note, version)
    with open(os.path.join(out, "report.txt"), "w") as f:
        f.write(res.report)
    return res


# --------------------------------------------------------------------------- outputs

CSV_COLUMNS = ["integrator", "dt", "dt_requested", "steps", "horizon", "status", "pos_max_error",
               "pos_rms_error_T", "pos_max_error_T", "energy_error", "contact_duration_error",
               "exit_velocity_error", "wall_s", "wall_median_s", "repeats", "steps_per_s",
               "particle_steps_per_s", "threads", "cached"]


def _write_csv(path: str, runs, plan: Plan) -> None:
    req = {}
    for h, q in zip(plan.dts, plan.requested):
        req[h] = q
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in runs:
        ok = r["status"] == "ok"

        def val(k):
            v = r.get(k)
            return "" if (v is None or not ok) else repr(float(v))
        w.writerow([r["integrator"], repr(r["dt"]), repr(req.get(r["dt"], r["dt"])), r["steps"],
                    repr(r["horizon"]), r["status"] + (" (rounding)" if r.get("rounding") else ""),
                    val("pos_max"), val("pos_rms_T"), val("pos_max_T"), val("energy"),
                    val("contact_duration"), val("exit_velocity"),
                    val("wall") if "wall" in r else "", val("wall_median") if "wall" in r else "",
                    r.get("repeats", ""), val("steps_per_s") if "wall" in r else "",
                    val("particle_steps_per_s") if "wall" in r else "", r["threads"],
                    int(bool(r.get("cached")))])
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(buf.getvalue())
    os.replace(tmp, path)


def _fmt(v, width=9):
    if v is None:
        return "-".rjust(width)
    return f"{v:{width}.2e}"


def _winners(res: StudyResult):
    """Cheapest measured run (min wall time) reaching each decade of pos_max error."""
    ok = [r for r in res.runs if r["status"] == "ok" and r.get("wall") and not r.get("saturated")]
    if not ok:
        return []
    errs = [max(r["pos_max"], 1e-300) for r in ok]
    lo, hi = math.floor(math.log10(min(errs))), math.ceil(math.log10(max(errs)))
    rows = []
    for p in range(hi, lo - 1, -1):
        target = 10.0 ** p
        best = {}
        for r in ok:
            if r["pos_max"] <= target:
                b = best.get(r["integrator"])
                if b is None or r["wall"] < b["wall"]:
                    best[r["integrator"]] = r
        if best:
            ranked = sorted(best.values(), key=lambda r: r["wall"])
            rows.append((target, ranked))
    return rows


def _report(res: StudyResult, det_notes, threshold, n_workers, per_run, png_note,
            version) -> str:
    sc, plan = res.scene, res.plan
    lines = [f"pycollide study: {res.name}  (pycollide {version})"]
    parts = [f"{sc.n} disc{'s' if sc.n != 1 else ''}"]
    for name in ("contact", "walls", "periodic", "gravity"):
        if getattr(sc, name) is not None:
            parts.append(name)
    lines.append("scene: " + ", ".join(parts))
    T = plan.horizon
    ref = {"rest": "analytic: disc resting on the floor wall, harmonic oscillation about "
                   "equilibrium (pycollide.analytic.rest)",
           "two-body": "analytic: head-on two-body contact (pycollide.analytic.two_body)",
           "ballistic": "analytic: free flight, no contact reached up to T "
                        "(pycollide.analytic.ballistic)"}
    if res.reference in ref:
        lines.append("reference: " + ref[res.reference])
        if res.reference == "rest":
            T0 = analytic.rest_period(float(sc.masses[0]), sc.walls.stiffness)
            lines.append(f"  oscillation period {T0:.6g} s; T = {T / T0:.3g} periods")
        if res.reference == "two-body":
            c = _two_body_contact(sc)
            if c:
                lines.append(f"  contact from t = {c[0]:.6g} s for {c[1]:.6g} s; "
                             f"dt range = duration / {c[1] / plan.dts[0]:.3g} .. "
                             f"/ {c[1] / plan.dts[-1]:.3g}")
    else:
        m = res.ref_meta
        lines.append(f"reference: velocity-verlet at dt_ref/2 = {m['dt_ref2']:.4g} s "
                     f"(no analytic solution: {'; '.join(det_notes)})")
    lines.append(f"horizon: T = {T:.6g} s, {len(plan.dts)} dts from {plan.dts[0]:.4g} to "
                 f"{plan.dts[-1]:.4g} s (each a whole number of steps in T)")
    for note in plan.notes:
        lines.append("  " + note)
    lines.append(f"runs: {len(res.runs)} ({res.reused} reused from the cache), {n_workers} "
                 f"worker(s) x {per_run} thread(s); wall time = fastest of repeated "
                 "step(n) calls, measured apart from the error pass")
    samples = (f"the {plan.samples} common sample times" if plan.samples
               else "up to 512 sample times per run")
    lines.append("error measures (position differences use the minimum image in a periodic box):")
    lines.append(f"  max|dx|   max over particles and over {samples} in (0, T] of "
                 "|x - x_ref|  <- fitted")
    lines.append("  rms(T)    RMS over particles of |x - x_ref| at T;  max(T): max over "
                 "particles at T")
    lines.append("  dE        max over the sample times of |E - E_ref| / max_t KE_ref")
    if res.reference == "two-body":
        lines.append("  d(dur)    |contact duration - exact| / exact (overlap zero crossings "
                     "interpolated between steps)")
        lines.append("  d(v_out)  |relative normal speed after separation - exact| / exact")

    # divergence / chaos
    warn = []
    if res.reference == "numerical":
        m = res.ref_meta
        change = max(m["change"][:m["samples_kept"] + 1])
        if m.get("divergence"):
            d = m["divergence"][-1]
            pct = 100 * threshold / float(sc.radii.min())
            lines.append(f"DIVERGENCE: runs separate from the reference by more than "
                         f"{threshold:.3g} ({pct:.3g} % of the smallest radius) "
                         f"at t = {d['t']:.4g} s "
                         f"({d['culprit']} at the coarsest dt): beyond it the error no longer "
                         "scales like dt^p and is meaningless")
            lines.append(f"  horizon limited from {m['horizon_requested']:.4g} s to T = {T:.4g} s "
                         "(the last sample time before the separation)")
            if d["culprit"] in res.fits:
                lines.append(f"  the first to separate is {d['culprit']} at the coarsest dt: "
                             "without it (--integrators) or with smaller dts the horizon can "
                             "be longer")
            pair = m["pair"]
            pc, pt = np.array(pair["change"]), np.array(pair["t"])
            over = np.flatnonzero(pc > threshold)
            scale = float(np.abs(sc.positions).max() + sc.radii.max())
            tau = _growth(pt, pc, 1e3 * EPS * scale, threshold)
            if len(over):
                lines.append(f"  the reference pair itself (dt_ref and dt_ref/2, "
                             f"{pc[1]:.2g} apart after one sample) separates at t = "
                             f"{pt[over[0]]:.4g} s")
            else:
                lines.append(f"  the reference pair stayed within {threshold:.3g} up to "
                             f"t = {pt[-1]:.4g} s (largest difference {pc.max():.2g})")
            if tau is not None:
                lines.append(f"  the reference pair's difference grows exponentially, e-folding "
                             f"time {tau:.3g} s: the scene is chaotic (sensitive dependence on "
                             "the initial state)")
            elif not len(over):
                lines.append("  no exponential growth of the reference pair's difference was "
                             "found: the separation is the coarse runs' own inaccuracy")
        ok_errs = [r["pos_max"] for r in res.runs if r["status"] == "ok" and not r.get("rounding")]
        if ok_errs:
            smallest = min(ok_errs)
            verdict = "converged" if change < smallest else "NOT converged"
            line = (f"reference check: halving dt_ref = {m['dt_ref']:.4g} s changes it by "
                    f"{change:.3g} (max over samples), smallest reported error {smallest:.3g}: "
                    f"{verdict}")
            lines.append(line)
            if change >= smallest:
                warn.append("the reference is not converged below the smallest reported error: "
                            "errors below "
                            f"{change:.3g} are not trustworthy")
        for name, msg in m.get("unstable", {}).items():
            lines.append(f"  {name} at the coarsest dt went unstable during the scan: {msg}")

    # table
    contact = res.reference == "two-body"
    cols = [m for m in MEASURES if contact or m[0] not in ("contact_duration", "exit_velocity")]
    head = f"{'integrator':<17} {'dt':>9} {'steps':>7} " + " ".join(f"{c[1]:>9}" for c in cols) \
        + f" {'wall [s]':>9} {'steps/s':>9}  status"
    lines += ["", head, "-" * len(head)]
    for r in res.runs:
        row = f"{r['integrator']:<17} {r['dt']:9.3e} {r['steps']:7d} "
        if r["status"] == "ok":
            row += " ".join(_fmt(r.get(c[0])) for c in cols)
            row += f" {r['wall']:9.3e} {r['steps_per_s']:9.3e}"
            note = "ok" + (" (exact to rounding)" if r.get("rounding") else "")
            if r.get("saturated"):
                note += f" (saturated: error > {100 * SATURATION:.0f} % of the motion)"
            if not r.get("same_as_timed", True):
                note += " (timed run differs from error pass!)"
            if r.get("message"):
                note += f" ({r['message']})"
        else:
            row += " ".join(f"{'-':>9}" for _ in cols) + f" {'-':>9} {'-':>9}"
            note = r["status"]
            if r.get("message"):
                note += f": {r['message']}"
            elif r["status"] == "diverged":
                note += f": error > {threshold:.3g}"
        lines.append(row + "  " + note)

    # fits
    lines += ["", "fitted order p (error ~ dt^p, least squares over the ok runs):"]
    fh = f"{'integrator':<17} " + " ".join(f"{c[1]:>9}" for c in cols) + "  dts  regime of max|dx|"
    lines.append(fh)
    for name, fm in res.fits.items():
        row = f"{name:<17} " + " ".join(
            f"{fm[c[0]]['order']:9.2f}" if c[0] in fm else f"{'-':>9}" for c in cols)
        f = fm.get("pos_max")
        runs = [r for r in res.runs if r["integrator"] == name and r["status"] == "ok"]
        n_sat = sum(1 for r in runs if r.get("saturated"))
        if f:
            row += f"  {f['points']:3d}  {_regime_text(f)}"
            nominal = INTEGRATOR_RECORDS[name].order
            if abs(f["order"] - nominal) > 0.3:
                row += f"; differs from the method's nominal order {nominal}"
            if n_sat:
                row += (f"; {n_sat} saturated run(s) (error > {100 * SATURATION:.0f} % of the "
                        "motion, outside the asymptotic regime) left out of the fit")
        elif runs and all(r.get("rounding") for r in runs):
            row += "    -  exact to rounding at every dt"
        elif n_sat:
            row += (f"    -  no fit: {n_sat} of {len(runs)} runs saturated (error > "
                    f"{100 * SATURATION:.0f} % of the motion): outside the asymptotic regime")
        else:
            row += "    -  no fit (too few ok runs)"
        lines.append(row)
    regimes = {f.get("pos_max", {}).get("regime") for f in res.fits.values()}
    if regimes & {"drifting", "saturated"} or any(r.get("saturated") for r in res.runs):
        lines.append("  outside the asymptotic regime, the error is not one power of dt over this "
                     "range: a long horizon mixes in the O(dt^2) phase error of the Euler "
                     "methods, and coarse dts damp or pump the motion until the error is as "
                     "large as the motion; use smaller dts or a shorter horizon")
    same = _se_vv_same(res)
    if same is not None and _zero_initial_force(sc):
        lines.append(f"  symplectic-euler and velocity-verlet positions agree to {same:.2g} "
                     "(relative, max|dx|): with no force at t = 0 the two methods produce the "
                     "same positions (their velocities differ while forces act)")

    # conclusions
    rows = _winners(res)
    if rows:
        lines += ["", "cheapest measured run reaching each error level (max|dx|; wall time of "
                      "the run, ratio to the runner-up):"]
        groups = []
        for target, ranked in rows:
            if groups and groups[-1][0] == ranked[0]["integrator"]:
                groups[-1][2] = target
                groups[-1][3] = ranked
            else:
                groups.append([ranked[0]["integrator"], target, target, ranked])
        for name, loose, tight, ranked in groups:
            best = ranked[0]
            span = f"<= {loose:.0e}" if loose == tight else f"<= {loose:.0e} .. {tight:.0e}"
            text = (f"  {span}: {name} (at {tight:.0e}: dt {best['dt']:.3g}, "
                    f"{best['wall']:.2g} s")
            if len(ranked) > 1:
                nxt = ranked[1]
                text += (f"; next {nxt['integrator']} {nxt['wall']:.2g} s, "
                         f"{nxt['wall'] / best['wall']:.2g}x")
            else:
                text += "; no other integrator reaches it"
            lines.append(text + ")")
    lines.append("")
    lines.append(f"wrote {res.csv_path}")
    if res.png_path:
        lines.append(f"wrote {res.png_path}")
    if png_note:
        lines.append(png_note)
    for w in warn:
        lines.append("WARNING: " + w)
    return "\n".join(lines) + "\n"


def _zero_initial_force(scene: Scene) -> bool:
    """No gravity and no overlap with a disc or a wall at t = 0: every force vanishes."""
    from ..simulation import Simulation

    if scene.gravity is not None and any(scene.gravity):
        return False
    return Simulation(scene, threads=1).energy().potential == 0.0


def _se_vv_same(res: StudyResult):
    ok = [r for r in res.runs if r["status"] == "ok"]
    se = {r["dt"]: r for r in ok if r["integrator"] == "symplectic-euler"}
    vv = {r["dt"]: r for r in ok if r["integrator"] == "velocity-verlet"}
    common = set(se) & set(vv)
    if not common:
        return None
    return max(abs(se[h]["pos_max"] - vv[h]["pos_max"]) / max(vv[h]["pos_max"], 1e-300)
               for h in common)


def _plot(res: StudyResult, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.3), dpi=100)
    for name, fm in res.fits.items():
        runs = [r for r in res.runs if r["integrator"] == name and r["status"] == "ok"]
        if not runs:
            continue
        st = dict(INTEGRATOR_RECORDS[name].plot)
        c = st.pop("color")
        e = np.array([max(r["pos_max"], 1e-300) for r in runs])
        a1.loglog([r["wall"] for r in runs], e, "-", color=c, label=name, **st)
        label = name
        f = fm.get("pos_max")
        if f:
            label += f": order {f['order']:.2f}" + ("" if f["regime"] == "asymptotic"
                                                     else f" ({f['regime']})")
        a2.loglog([r["dt"] for r in runs], e, color=c, linestyle="none", label=label, **st)
        if f:
            h = np.geomspace(f["dt_min"], f["dt_max"], 20)
            a2.loglog(h, np.exp(f["intercept"]) * h ** f["order"], "-", color=c, lw=1, alpha=0.7)
    a1.set_xlabel("wall time per run [s]")
    a1.set_ylabel("max position error up to T")
    a1.set_title("work-precision")
    a2.set_xlabel("dt [s]")
    a2.set_title("convergence (lines: fits)")
    if res.reference == "numerical":
        m = res.ref_meta
        change = max(m["change"][:m["samples_kept"] + 1])
        if change > 0:
            for a in (a1, a2):
                a.axhline(change, color="grey", ls=":", lw=1)
            a2.text(res.plan.dts[-1], change, " reference change", color="grey", va="bottom",
                    fontsize=8)
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for a in (a1, a2):
        lo, hi = a.get_xlim()
        if hi / lo < 30:           # less than ~1.5 decades: label 1, 2, 5 x 10^k
            a.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            a.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0e}"))
        a.xaxis.set_minor_formatter(NullFormatter())
        a.grid(True, which="major", alpha=0.3)
        a.legend(fontsize=8)
    name = os.path.basename(res.name)
    ref = res.reference if res.reference == "numerical" else f"analytic {res.reference}"
    fig.suptitle(f"{name}: T = {res.plan.horizon:.4g} s, reference {ref}", fontsize=10)
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, format="png")
    plt.close(fig)
    os.replace(tmp, path)
