"""``pycollide study``: error against run time (work-precision) for every integrator.

For one scene, every integrator is run at every time step up to a horizon T.
Each run's error is measured against a reference solution in an untimed pass,
and the run itself is timed separately as one ``Simulation.step(n)`` call
(repeated, the fastest kept), so that the measurement adds nothing to the time.

Reference solution
    The analytic one when the scene has one, detected from the scene itself
    (a scene file carries no generator name; see :func:`detect_analytic`):

    * ``rest``: discs resting on the floor wall under gravity that start in
      contact and never leave it (:func:`pycollide.analysis.analytic.rest` accepts the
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
                   (E as docs/format.md section 2; |E| is no scale: the gravity potential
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

Modules
    ``plan``       the dts and sample times (:class:`Plan`, :func:`parse_dts`)
    ``reference``  the analytic detection and the numerical reference
    ``run``        one run (:func:`run_one`), the pool and the cache
    ``fit``        the fitted orders and regimes (:func:`fit_order`)
    ``report``     the report text and the CSV
    ``plot``       the PNG
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ...scene import INTEGRATORS, Scene, SceneError
from .fit import EPS, MEASURES, SATURATION, classify_runs, fit_order, fit_runs, growth_time
from .plan import (DEFAULT_DTS, GRID_TOLERANCE, MAX_GRID, MAX_SAMPLES, Plan, StudyError,
                   parse_dts, plan_analytic, plan_grid)
from .plot import write_png
from .reference import REF_FACTOR, detect_analytic, numerical_reference, two_body_contact
from .report import CSV_COLUMNS, format_report, write_csv
from .run import (STUDY_VERSION, available_integrators, cache_key, cached_reference,
                  code_version, make_jobs, run_jobs, run_one, scene_digest, write_json)

__all__ = ["study", "StudyResult", "StudyError", "Plan", "parse_dts", "detect_analytic",
           "available_integrators", "code_version", "scene_digest", "run_one", "fit_order",
           "MEASURES", "CSV_COLUMNS", "DEFAULT_DTS", "REF_FACTOR", "MAX_SAMPLES", "MAX_GRID",
           "GRID_TOLERANCE", "SATURATION", "STUDY_VERSION", "EPS"]


@dataclass
class StudyResult:
    """A finished study: the scene, its reference kind, the plan, one dict per run (the
    CSV's columns), the fits (integrator -> measure -> :func:`fit_order` dict), the
    report text and the files written."""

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


def _refusal(scene: Scene, integrator: str) -> Optional[str]:
    """Why ``scene`` cannot run with ``integrator`` (validation's message), or None."""
    try:
        scene.replace(integrator=integrator)
    except SceneError as e:
        return str(e)
    return None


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
    from ...core.threads import default_threads, resolve_threads

    log = log or (lambda msg: None)
    if not isinstance(scene, Scene):
        raise TypeError(f"expected a pycollide.Scene, got {type(scene).__name__}")
    name = name or scene.source or "scene"
    if scene.n == 0:
        raise StudyError(f"{name}: the scene has no particles")
    avail = available_integrators()
    if integrators is None:
        # the methods this scene can run (implicit Euler refuses friction and segment walls)
        integrators = [i for i in avail if _refusal(scene, i) is None]
    integrators = list(dict.fromkeys(integrators))
    for integ in integrators:
        if integ not in INTEGRATORS:
            raise StudyError(f"unknown integrator {integ!r}; expected some of "
                             f"{', '.join(INTEGRATORS)}")
        if integ not in avail:
            raise StudyError(f"integrator {integ!r} is not available in this build "
                             f"(available: {', '.join(avail)})")
        why = _refusal(scene, integ)
        if why is not None:
            raise StudyError(f"{name}: {why}")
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
    plan = plan_analytic(horizon, dts) if kind else None
    radii_free = scene.radii[~scene.fixed] if (~scene.fixed).any() else scene.radii
    threshold = diverge_at * float(radii_free.min())
    log(f"study of {name}: {scene.n} particles, reference: {ref_kind}")
    if ref_kind == "numerical":
        plan, ref_meta, ref_path = cached_reference(scene, scene_hash, version, horizon, dts,
                                                    integrators, threads, threshold, out, log)
    else:
        ref_meta, ref_path = {}, None
    contact = two_body_contact(scene) if ref_kind == "two-body" else None
    jobs, n_workers, per_run = make_jobs(scene, plan, integrators, ref_kind, ref_path, contact,
                                         repeat, min_time, workers, threads, scene_hash,
                                         version)
    runs, reused = run_jobs(jobs, out, n_workers, per_run, log)
    classify_runs(runs, ref_kind, threshold)
    fits = fit_runs(runs, integrators)

    csv_path = os.path.join(out, "study.csv")
    write_csv(csv_path, runs, plan)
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
            write_png(res, res.png_path)
    res.report = format_report(res, det_notes, threshold, n_workers, per_run, png_note, version)
    with open(os.path.join(out, "report.txt"), "w") as f:
        f.write(res.report)
    return res
