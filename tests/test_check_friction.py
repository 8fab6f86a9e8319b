"""check with friction (docs/check.md): the sticking contacts' tangential-rotational
mode is in the stability bound, and the report gives the sticking and sliding regimes.

The bound is shown, not claimed: a disc resting on a floor with a stiff tangential
spring runs just below the bound check prints and blows up just above it.
"""
import math

import numpy as np
import pytest

import pycollide as pc
from pycollide.analysis.check import check_scene


def _resting(dt, kt_factor=10.0, integrator="velocity-verlet", steps=4000):
    K, m, r = 1e5, 1.0, 0.5
    y = r - m * 9.81 / K                    # resting overlap
    return pc.Scene(positions=[[0.0, y]], velocities=[[1e-3, 0.0]], masses=[m], radii=[r],
                    dt=dt, steps=steps, integrator=integrator, contact=pc.Contact(K, 0.0),
                    walls=pc.Walls(-50.0, 0.0, 50.0, 10.0, K), gravity=(0.0, -9.81),
                    friction=pc.Friction(0.5, kt_factor * K, 0.0))


def test_tangential_mode_in_the_bound_and_the_report():
    rep = check_scene(_resting(1e-4))
    n = rep.notes
    tw = n["tangential_wall"]
    assert tw["K"] == 3 * 10.0 * 1e5 and tw["m_eff"] == 1.0
    assert math.isclose(tw["omega"], math.sqrt(3e6), rel_tol=1e-12)
    # the tangential mode is the stiffest: it sets velocity Verlet's bound, 2 / omega
    assert math.isclose(n["stable_dt"]["velocity-verlet"], 2 / math.sqrt(3e6), rel_tol=1e-6)
    text = rep.format()
    assert "tangential wall" in text
    assert "rolls without slipping below atan(3 MU) = 56.3 deg" in text
    assert "v_t / v_n > 3 MU (1 + e) = 3" in text         # undamped: e = 1, 3 * 0.5 * 2


def test_default_kt_is_softer_than_the_normal_spring():
    s = _resting(1e-4).replace(friction=pc.Friction(0.5))
    n = check_scene(s).notes
    # 3 KT / m with KT = 2 K / 7: omega_t^2 = 6/7 omega_n^2
    assert math.isclose(n["tangential_wall"]["omega"] ** 2, 6 / 7 * n["wall"]["omega"] ** 2,
                        rel_tol=1e-12)


@pytest.mark.parametrize("side,stable", [(0.9, True), (0.99, True), (1.01, False), (1.1, False)])
def test_the_bound_is_where_the_run_goes_unstable(side, stable):
    # MU = 100: the Coulomb cap never engages, so the sticking spring's linear
    # instability is not hidden by sliding
    sticky = _resting(1e-4).replace(friction=pc.Friction(100.0, 1e6, 0.0))
    bound = check_scene(sticky).notes["stable_dt"]["velocity-verlet"]
    scene = sticky.replace(dt=side * bound)
    rep = check_scene(scene)
    flagged = [p for p in rep.problems if p.code == "stiffness"]
    assert bool(flagged) != stable, rep.format()
    if flagged:
        assert "tangential" in flagged[0].message
    sim = pc.Simulation(scene, threads=1)
    e0 = sim.energy().total
    try:
        sim.step(4000)
        e = sim.energy().total
        grew = not np.isfinite(e) or e > e0 * (1 + 1e-3)
    except pc.InstabilityError:
        grew = True
    assert grew != stable, (side, e0)
