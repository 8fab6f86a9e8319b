"""Planning a study: the time steps, each a whole number of steps in the horizon, and the
times at which runs are compared with the reference.

With an analytic reference every run has its own sample times
(:func:`plan_analytic`); with a numerical one all runs share one grid of
sample times where the reference is stored (:func:`plan_grid`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

MAX_SAMPLES = 512         # sample times per run with an analytic reference
MAX_GRID = 256            # common sample times with a numerical reference
GRID_TOLERANCE = 0.05     # largest relative change of a requested dt to fit the common grid
DEFAULT_DTS = 10          # dts in the default range scene.dt / 10 .. scene.dt


class StudyError(Exception):
    """A study that cannot be run (bad arguments, unusable scene): one line, exit 2."""


@dataclass
class Plan:
    """The runs of one integrator, coarsest first: ``dts`` [s] as run, ``steps`` each
    (so that steps x dt = ``horizon`` [s]), ``every`` steps between samples, the
    ``requested`` dts they came from; ``samples`` is the common sample count (numerical
    reference) or 0 (each run its own, analytic reference)."""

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


def plan_analytic(horizon: float, dts: Sequence[float]) -> Plan:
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


def plan_grid(horizon: float, dts: Sequence[float]) -> Plan:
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


def parse_dts(text: str) -> list[float]:
    """The dts [s] of ``--dts A,B,...``: at least two, each finite and > 0."""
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
