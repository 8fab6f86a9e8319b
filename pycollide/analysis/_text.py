"""Number formatting of the analysis reports (``check``, the run-time guard)."""
from __future__ import annotations

import math


def _g(x: float, digits: int = 3) -> str:
    """A number for a person: 3 significant digits, inf as 'inf'."""
    if x is None:
        return "-"
    x = float(x)
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def _floor_sig(x: float, digits: int = 2) -> float:
    """x rounded down to ``digits`` significant digits (so a suggested bound stays inside)."""
    if not (x > 0 and math.isfinite(x)):
        return x
    e = math.floor(math.log10(x)) - (digits - 1)
    q = 10.0 ** e
    if q == 0.0:          # x is subnormal: no rounding to digits below float64's range
        return x
    v = math.floor(x / q * (1 + 1e-12)) * q
    if v > x:  # the 1e-12 nudge must not push it over
        v -= q
    return float(f"{v:.{digits}g}")
