"""A study's plot: error against wall time and against dt, one line per integrator."""
from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from ...core.integrators import INTEGRATORS as INTEGRATOR_RECORDS

if TYPE_CHECKING:
    from . import StudyResult


def write_png(res: StudyResult, path: str) -> None:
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
