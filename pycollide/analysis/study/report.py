"""A study's outputs in text: the report (one function per section) and the CSV."""
from __future__ import annotations

import csv
import io
import math
import os
from typing import TYPE_CHECKING

import numpy as np

from .. import analytic
from ...core.integrators import INTEGRATORS as INTEGRATOR_RECORDS
from ...scene import Scene
from .fit import EPS, MEASURES, SATURATION, growth_time
from .plan import Plan
from .reference import two_body_contact

if TYPE_CHECKING:
    from . import StudyResult

CSV_COLUMNS = ["integrator", "dt", "dt_requested", "steps", "horizon", "status", "pos_max_error",
               "pos_rms_error_T", "pos_max_error_T", "energy_error", "contact_duration_error",
               "exit_velocity_error", "wall_s", "wall_median_s", "repeats", "steps_per_s",
               "particle_steps_per_s", "threads", "cached"]


def write_csv(path: str, runs, plan: Plan) -> None:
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


def _zero_initial_force(scene: Scene) -> bool:
    """No gravity and no overlap with a disc or a wall at t = 0: every force vanishes."""
    from ...simulation import Simulation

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



def format_report(res: StudyResult, det_notes, threshold: float, n_workers: int, per_run: int,
                  png_note, version: str) -> str:
    """The report text of a finished study: the setup, the reference's checks, the table of
    runs, the fitted orders, the cheapest run per error level and the files written.
    ``threshold`` is the divergence separation [length]; ``det_notes`` why each analytic
    reference was rejected."""
    contact = res.reference == "two-body"
    cols = [m for m in MEASURES if contact or m[0] not in ("contact_duration", "exit_velocity")]
    lines = _setup_lines(res, det_notes, n_workers, per_run, version)
    checked, warn = _reference_lines(res, threshold)
    lines += checked
    lines += _table_lines(res, threshold, cols)
    lines += _fit_lines(res, cols)
    lines += _winner_lines(res)
    lines.append("")
    lines.append(f"wrote {res.csv_path}")
    if res.png_path:
        lines.append(f"wrote {res.png_path}")
    if png_note:
        lines.append(png_note)
    for w in warn:
        lines.append("WARNING: " + w)
    return "\n".join(lines) + "\n"


_ANALYTIC_TEXT = {
    "rest": "analytic: disc resting on the floor wall, harmonic oscillation about "
            "equilibrium (pycollide.analysis.analytic.rest)",
    "two-body": "analytic: head-on two-body contact (pycollide.analysis.analytic.two_body)",
    "ballistic": "analytic: free flight, no contact reached up to T "
                 "(pycollide.analysis.analytic.ballistic)"}


def _setup_lines(res: StudyResult, det_notes, n_workers: int, per_run: int,
                 version: str) -> list:
    """The scene, the reference, the horizon and dts, the runs and the error measures."""
    sc, plan = res.scene, res.plan
    lines = [f"pycollide study: {res.name}  (pycollide {version})"]
    parts = [f"{sc.n} disc{'s' if sc.n != 1 else ''}"]
    for name in ("contact", "walls", "periodic", "gravity"):
        if getattr(sc, name) is not None:
            parts.append(name)
    if sc.segments is not None and len(sc.segments):
        parts.append(f"{len(sc.segments)} segment wall{'s' if len(sc.segments) != 1 else ''}")
    if sc.friction is not None:
        parts.append(f"friction MU = {sc.friction.mu:g}")
    lines.append("scene: " + ", ".join(parts))
    T = plan.horizon
    if res.reference in _ANALYTIC_TEXT:
        lines.append("reference: " + _ANALYTIC_TEXT[res.reference])
        if res.reference == "rest":
            T0 = analytic.rest_period(float(sc.masses[0]), sc.walls.stiffness)
            lines.append(f"  oscillation period {T0:.6g} s; T = {T / T0:.3g} periods")
        if res.reference == "two-body":
            c = two_body_contact(sc)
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
    return lines


def _reference_lines(res: StudyResult, threshold: float):
    """A numerical reference's divergence (chaos) diagnosis and its convergence check:
    (lines, warnings); nothing for an analytic one."""
    lines, warn = [], []
    if res.reference != "numerical":
        return lines, warn
    m = res.ref_meta
    change = max(m["change"][:m["samples_kept"] + 1])
    if m.get("divergence"):
        lines += _divergence_lines(res, threshold)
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
    return lines, warn


def _divergence_lines(res: StudyResult, threshold: float) -> list:
    """Where the runs separated, how the horizon was cut, and whether the reference pair
    itself separates exponentially (the scene is chaotic)."""
    sc, m, T = res.scene, res.ref_meta, res.plan.horizon
    lines = []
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
    tau = growth_time(pt, pc, 1e3 * EPS * scale, threshold)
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
    return lines


def _table_lines(res: StudyResult, threshold: float, cols) -> list:
    """One row per run: dt, steps, the error measures, wall time, steps/s, status."""
    head = f"{'integrator':<17} {'dt':>9} {'steps':>7} " + " ".join(f"{c[1]:>9}" for c in cols) \
        + f" {'wall [s]':>9} {'steps/s':>9}  status"
    lines = ["", head, "-" * len(head)]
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
    return lines


def _fit_lines(res: StudyResult, cols) -> list:
    """The fitted order per integrator and measure, the regime of max|dx|, and notes on
    saturation and on methods that coincide."""
    lines = ["", "fitted order p (error ~ dt^p, least squares over the ok runs):"]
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
    if same is not None and _zero_initial_force(res.scene):
        lines.append(f"  symplectic-euler and velocity-verlet positions agree to {same:.2g} "
                     "(relative, max|dx|): with no force at t = 0 the two methods produce the "
                     "same positions (their velocities differ while forces act)")
    return lines


def _winner_lines(res: StudyResult) -> list:
    """The cheapest run reaching each error decade, consecutive decades of one winner
    merged."""
    rows = _winners(res)
    if not rows:
        return []
    lines = ["", "cheapest measured run reaching each error level (max|dx|; wall time of "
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
    return lines
