"""Fitting a study: the order p of error ~ dt^p per integrator and measure, the regime of
the convergence, and the exponential growth of a chaotic scene's separation.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

SATURATION = 0.3          # error / range of motion beyond which a run is not fitted
EPS = np.finfo(np.float64).eps

#: (run key, column title) of every error measure, in report order
MEASURES = [("pos_max", "max|dx|"), ("pos_rms_T", "rms(T)"), ("pos_max_T", "max(T)"),
            ("energy", "dE"), ("contact_duration", "d(dur)"), ("exit_velocity", "d(v_out)")]


def growth_time(t, e, lo, hi):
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



def classify_runs(runs, ref_kind: str, threshold: float) -> None:
    """Mark each run dict in place: ``status`` "diverged" past ``threshold`` [length]
    (numerical reference only), ``rounding`` when its error is within rounding of exact,
    ``saturated`` when its error exceeds SATURATION of how far the reference moves."""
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


def fit_runs(runs, integrators) -> dict:
    """integrator -> measure -> :func:`fit_order` dict, over the ok runs that are neither
    exact to rounding nor saturated (measures with fewer than two such runs are absent)."""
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
    return fits
