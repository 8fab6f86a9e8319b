"""Every contact law and every integrator in the registries against its own record.

Contact laws (pycollide.core.laws.LAWS): the Python formulas are consistent
(F = dU/d delta, stiffness = dF/d delta by central differences), the kernels
compute the law's force and energy for a pair and a wall (laws/laws.h against
the Python record), and the record's facts (contact duration, restitution)
match a simulated head-on collision.

Integrators (pycollide.core.integrators.INTEGRATORS): the registry and the
engine's codes agree, each record's nominal order is the one measured on the
resting-disc scene (analytic), and each explicit record's stability bound is
where its one-step map's spectral radius crosses 1.
"""
import math

import numpy as np
import pytest

import pycollide as pc
from _reference import collision
from pycollide.analysis import analytic
from pycollide.analysis.check import _radius, stable_step
from pycollide.core import _integrate, integrators, laws

pytestmark = pytest.mark.kernels

LAW_CASES = [(name, K, C) for name in laws.LAWS for K, C in ((1e4, 0.0), (1e4, 30.0), (3e2, 1.5))]


@pytest.mark.parametrize("name,K,C", LAW_CASES)
def test_law_force_is_the_derivative_of_its_energy(name, K, C):
    law = laws.LAWS[name](K, C)
    for delta in (1e-4, 3e-3, 0.02, 0.2):
        h = delta * 1e-5
        dU = (law.energy(delta + h) - law.energy(delta - h)) / (2 * h)
        assert float(law.force(delta, 0.0)) == pytest.approx(float(dU), rel=1e-7)
        dF = (law.force(delta + h, 0.0) - law.force(delta - h, 0.0)) / (2 * h)
        assert float(law.stiffness(delta)) == pytest.approx(float(dF), rel=1e-7)
    # out of contact: nothing
    assert float(law.force(-1e-3, 1.0)) == 0.0 and float(law.energy(-1e-3)) == 0.0
    assert float(law.stiffness(-1e-3)) == 0.0


def _impulse(scene):
    """The force on each disc [N] from one symplectic-Euler step from rest: v' = h F / m."""
    sim = pc.Simulation(scene.replace(integrator="symplectic-euler"), threads=1)
    e = sim.energy()
    sim.step(1)
    return sim.velocities * scene.masses[:, None] / scene.dt, e


@pytest.mark.parametrize("name,K,C", LAW_CASES)
def test_kernels_compute_the_laws_force_and_energy(name, K, C):
    law = laws.LAWS[name](K, C)
    delta = 0.013
    # a pair (x: disc 0 left of disc 1, overlapping by delta) and, apart, a disc on the floor
    scene = pc.Scene(positions=[[3.0, 5.0], [4.0 - delta, 5.0], [8.0, 0.5 - delta]],
                     velocities=np.zeros((3, 2)), masses=[1.0, 2.0, 1.5], radii=[0.5] * 3,
                     dt=1e-9, steps=1, contact=pc.Contact(K, C),
                     walls=pc.Walls(0.0, 0.0, 20.0, 20.0, 2 * K))
    f, e = _impulse(scene)
    fn = float(law.force(delta, 0.0))
    np.testing.assert_allclose(f[0], [-fn, 0.0], rtol=1e-6, atol=1e-9 * fn)
    np.testing.assert_allclose(f[1], [fn, 0.0], rtol=1e-6, atol=1e-9 * fn)
    wall = laws.LAWS[name](2 * K, C)
    np.testing.assert_allclose(f[2], [0.0, float(wall.force(delta, 0.0))], rtol=1e-6)
    expected_u = float(law.energy(delta)) + float(wall.energy(delta))
    assert e.potential == pytest.approx(expected_u, rel=1e-12)


@pytest.mark.parametrize("name", list(laws.LAWS))
@pytest.mark.parametrize("z", [0.0, 0.3])
def test_law_facts_match_a_simulated_collision(name, z):
    m, K, v = 1.0, 1e4, 1.0
    m_eff = laws.effective_mass(m, m)
    C = z * 2 * math.sqrt(K * m_eff)
    law = laws.LAWS[name](K, C)
    assert law.damping_ratio(m_eff) == pytest.approx(z, abs=1e-15)
    tc = law.contact_duration(m_eff)
    scene = pc.Scene(positions=[[-0.51, 0], [0.51, 0]], velocities=[[v, 0], [-v, 0]],
                     masses=[m, m], radii=[0.5, 0.5], dt=tc / 2000, steps=0,
                     integrator="velocity-verlet", contact=pc.Contact(K, C))
    duration, vel = collision(pc.Simulation(scene, threads=1))
    assert duration == pytest.approx(tc, rel=5e-3)
    e = (vel[1, 0] - vel[0, 0]) / (2 * v)
    assert e == pytest.approx(law.restitution(m_eff), rel=5e-3)


def test_law_of_a_scene():
    assert laws.law_of(None) is None
    law = laws.law_of(pc.Contact(5e3, 2.0, 0.1))
    assert (law.stiffness_k, law.damping_c) == (5e3, 2.0)
    wall = laws.law_of(pc.Contact(5e3, 2.0), stiffness=7e3)
    assert (wall.stiffness_k, wall.damping_c) == (7e3, 2.0)
    assert laws.law_of(None, stiffness=7e3).damping_c == 0.0


def test_integrator_registry_matches_the_engine():
    assert pc.INTEGRATORS == integrators.NAMES
    for name, rec in integrators.INTEGRATORS.items():
        assert _integrate.INTEGRATOR_CODES[name] == rec.code
        assert rec.explicit == (rec.step_map is not None)
    with pytest.raises(ValueError, match="unknown integrator"):
        integrators.get("leapfrog")


def _rest_error(integrator, steps_per_period, periods=1.0):
    from pycollide import generate

    s = generate.rest(integrator=integrator)
    T = analytic.rest_period(float(s.masses[0]), s.walls.stiffness)
    dt = T / steps_per_period
    n = int(round(periods * steps_per_period))
    s = s.replace(dt=dt, steps=n)
    sim = pc.Simulation(s, threads=1)
    err = 0.0
    for k in range(1, n + 1):
        sim.step(1)
        x, _ = analytic.rest(s, k * dt)
        err = max(err, float(np.max(np.abs(sim.positions - x))))
    return err


@pytest.mark.parametrize("name", integrators.NAMES)
def test_integrator_record_order_is_measured(name):
    rec = integrators.INTEGRATORS[name]
    coarse, fine = _rest_error(name, 200), _rest_error(name, 400)
    measured = math.log2(coarse / fine)
    assert abs(measured - rec.order) < 0.3, f"{name}: measured order {measured:.2f}"


@pytest.mark.parametrize("name", [n for n, r in integrators.INTEGRATORS.items() if r.explicit])
@pytest.mark.parametrize("zeta", [0.0, 0.1, 0.5])
def test_integrator_stability_bound_is_its_maps(name, zeta):
    s = stable_step(name, zeta)
    if s == 0.0:
        assert _radius(name, 1e-3, zeta) > 1.0
        return
    assert _radius(name, s * 0.999, zeta) <= 1.0 + 1e-9
    assert _radius(name, s * 1.001, zeta) > 1.0


def test_integrator_guard_tolerances_are_sane():
    for rec in integrators.INTEGRATORS.values():
        for s in (0.0, 0.5, 1.5, 1.99, 5.0):
            tol = rec.guard_tol(s)
            assert 0.25 <= tol <= 1e3 and math.isfinite(tol)
