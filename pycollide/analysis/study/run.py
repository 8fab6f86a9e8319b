"""Running a study: one (integrator, dt) run in a worker (:func:`run_one`), all of them
in a spawn-safe process pool, and the cache of finished runs and of the numerical
reference under ``OUT/``.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import time as _time

import numpy as np

from ..._version import __version__
from ...core.integrators import INTEGRATORS as INTEGRATOR_RECORDS
from ...scene import INTEGRATORS, Scene
from .plan import GRID_TOLERANCE, MAX_GRID, Plan
from .reference import REF_FACTOR, AnalyticRef, TableRef, min_image_distance, numerical_reference

STUDY_VERSION = 1


def available_integrators() -> list[str]:
    """The integrators of this build, in the registry's order (implicit-euler once it is compiled in)."""
    from ...core._integrate import INTEGRATOR_CODES

    return [name for name in INTEGRATORS if name in INTEGRATOR_CODES]


def code_version() -> str:
    """pycollide version + a hash of the compiled kernels (a rebuilt engine invalidates the
    cache)."""
    from ...core import _forces, _hash, _implicit, _integrate

    h = hashlib.sha256(f"{__version__}/{STUDY_VERSION}".encode())
    for mod in (_integrate, _forces, _hash, _implicit):
        path = getattr(mod, "__file__", None)
        if path and os.path.exists(path):
            with open(path, "rb") as f:
                h.update(hashlib.sha256(f.read()).digest())
    return f"{__version__}+{h.hexdigest()[:16]}"


def cache_key(obj) -> str:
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
        if value is None and name in ("friction", "angular_velocities"):
            # (fields added after the caches began: absent, they leave the digest as it was)
            continue
        h.update(name.encode() + b"=")
        if isinstance(value, np.ndarray):
            a = np.ascontiguousarray(value)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(value).encode())
        h.update(b";")
    return h.hexdigest()


def write_json(path: str, obj) -> None:
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1)
    os.replace(tmp, path)



# --------------------------------------------------------------------------- one run (worker)

def run_one(job: dict) -> dict:
    """Measure one (integrator, dt) run: untimed error pass, then the timed runs.

    Module level and fed only picklable values, so that it runs in a spawned
    process.  Returns a JSON-able dict (see the CSV columns).
    """
    from ...simulation import InstabilityError, Simulation

    base = job["scene"]
    scene = base.replace(dt=job["dt"], integrator=job["integrator"], steps=job["steps"])
    n, every, threads = job["steps"], job["every"], job["threads"]
    samples = n // every
    ref = TableRef(job["reference"]) if job["ref_kind"] == "numerical" \
        else AnalyticRef(job["ref_kind"], base)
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
            motion = max(motion, float(min_image_distance(xr, x0, box).max()))
            dist = min_image_distance(sim.positions, xr, box)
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



# --------------------------------------------------------------------------- all runs, cached

def cached_reference(scene: Scene, scene_hash: str, version: str, horizon: float, dts,
                     integrators, threads: int, threshold: float, out: str, log):
    """The numerical reference of a study, from ``out`` when a study with the same scene,
    code, horizon [s], dts [s], integrators and divergence threshold [length] computed it,
    else computed and stored there.  Returns (plan, metadata, path of the npz)."""
    rkey = cache_key({"scene": scene_hash, "version": version, "horizon": repr(horizon),
                      "dts": [repr(h) for h in dts], "integrators": integrators,
                      "threshold": repr(threshold), "ref_factor": REF_FACTOR,
                      "grid": [MAX_GRID, GRID_TOLERANCE]})
    ref_path = os.path.join(out, f"reference-{rkey}.npz")
    meta_path = os.path.join(out, f"reference-{rkey}.json")
    if os.path.exists(ref_path) and os.path.exists(meta_path):
        with open(meta_path) as f:
            ref_meta = json.load(f)
        log("reference: reused from " + meta_path)
        return Plan(**ref_meta["plan"]), ref_meta, ref_path
    log(f"reference: velocity-verlet at the finest dt / {REF_FACTOR} and half that")
    plan, ref_meta = numerical_reference(scene, horizon, dts, integrators, threads,
                                         threshold, ref_path, log)
    ref_meta["plan"] = plan.__dict__
    ref_meta["horizon_requested"] = horizon
    write_json(meta_path, ref_meta)
    return plan, ref_meta, ref_path


def make_jobs(scene: Scene, plan: Plan, integrators, ref_kind: str, ref_path, contact,
              repeat: int, min_time: float, workers, threads: int, scene_hash: str,
              version: str):
    """One job (a picklable dict, see :func:`run_one`) per integrator and dt, in report
    order, each with its cache key.  Returns (jobs, workers, threads per run)."""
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
        job["key"] = cache_key({"scene": scene_hash, "integrator": job["integrator"],
                                "dt": repr(job["dt"]), "steps": job["steps"],
                                "every": job["every"], "horizon": repr(plan.horizon),
                                "ref": ref_kind,
                                "ref_path": os.path.basename(ref_path) if ref_path else None,
                                "repeat": job["repeat"], "min_time": job["min_time"],
                                "threads": per_run, "version": version})
    return jobs, n_workers, per_run


def run_jobs(jobs, out: str, n_workers: int, per_run: int, log):
    """Every job's result, from ``OUT/runs/KEY.json`` when it is there, else run (in a
    spawned pool of ``n_workers`` processes when more than one) and stored there.
    Returns (results in job order, how many came from the cache)."""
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
        write_json(os.path.join(out, "runs", r["key"] + ".json"), {k: v for k, v in r.items()
                                                                   if k != "cached"})
        results[r["key"]] = r
        log(f"  [{len(results)}/{len(jobs)}] {r['integrator']} dt={r['dt']:.4g}: {r['status']}")

    if todo and n_workers > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        ctx = multiprocessing.get_context("spawn")
        # longest first, so that the pool ends together
        todo.sort(key=lambda j: -j["steps"] * (1 if INTEGRATOR_RECORDS[j["integrator"]].explicit
                                                else 2))
        with ProcessPoolExecutor(max_workers=min(n_workers, len(todo)), mp_context=ctx) as pool:
            for fut in [pool.submit(run_one, job) for job in todo]:
                finished(fut.result())
    else:
        for job in todo:
            finished(run_one(job))
    return [results[job["key"]] for job in jobs], reused
