"""Extreme scenes: huge radius ratios, coincident discs, N = 1, all fixed, far coordinates."""
import numpy as np
import pytest

import pycollide as pc
from pycollide.core import _hash
from _reference import brute_force_pairs


def bidisperse(n=100_000, ratio=100.0, big_fraction=0.005, area_fraction=0.3, seed=0):
    rng = np.random.default_rng(seed)
    r = np.where(rng.random(n) < big_fraction, 0.05 * ratio, 0.05)
    area = float((np.pi * r ** 2).sum())
    L = np.sqrt(area / area_fraction)
    x = rng.uniform(0, L, (n, 2))
    mono = np.full(n, np.sqrt(area / (n * np.pi)))  # same N, same area fraction
    return x, r, mono, L


def test_polydisperse_1_to_100_search_work():
    """The search's work (bucket entries and cells examined, counted by the kernel,
    not timed) on a 1:100 scene of 1e5 discs stays within 8x of a monodisperse
    scene with the same N and area fraction; hashing everybody in one class of
    cells would cost over 30x.  (Measured time: about 2x, see tools/bench_polydisperse.py.)"""
    x, r, mono, L = bidisperse()
    w_mono = _hash.search_work(x, mono, 0.0, None, 1).mean()
    w_poly = _hash.search_work(x, r, 0.0, None, 1).mean()
    w_one = _hash.search_work(x, r, 0.0, None, 1, False).mean()
    print(f"search work per disc: mono {w_mono:.1f}, 1:100 {w_poly:.1f}, 1:100 in one class {w_one:.1f}")
    assert w_poly < 8 * w_mono
    assert w_one > 4 * w_poly


def test_polydisperse_1_to_100_pairs_exact():
    x, r, _, L = bidisperse(n=4000, big_fraction=0.01, seed=1)
    np.testing.assert_array_equal(pc.find_pairs(x, r), brute_force_pairs(x, r))
    np.testing.assert_array_equal(pc.find_pairs(x, r, box=(0, 0, L, L)),
                                  brute_force_pairs(x, r, box=(0, 0, L, L)))


def test_polydisperse_simulation_contacts_exact_across_rebuilds():
    x, r, _, L = bidisperse(n=3000, big_fraction=0.01, seed=2, area_fraction=0.4)
    n = len(x)
    rng = np.random.default_rng(3)
    scene = pc.Scene(positions=x, velocities=rng.normal(size=(n, 2)), masses=np.pi * r ** 2, radii=r,
                     dt=2e-4, steps=100, integrator="velocity-verlet", contact=pc.Contact(1e3),
                     periodic=pc.Box(0, 0, L, L))
    sim = pc.Simulation(scene, threads=2)
    for _ in range(3):
        sim.step(40)
        np.testing.assert_array_equal(sim.contacts(),
                                      brute_force_pairs(sim.positions, r, box=(0, 0, L, L)))
    assert sim.neighbour_builds > 1


def test_thousands_of_coincident_discs():
    n = 2000
    scene = pc.Scene(positions=np.zeros((n, 2)), velocities=np.zeros((n, 2)), masses=np.ones(n),
                     radii=np.full(n, 0.5), dt=1e-4, steps=200, integrator="velocity-verlet",
                     contact=pc.Contact(1e2))
    sim = pc.Simulation(scene, threads=2)
    e = sim.energy()
    assert e.contacts == n * (n - 1) // 2 and e.max_overlap == 1.0
    sim.step(200)
    x = sim.positions
    assert np.isfinite(x).all()
    # coincident discs are pushed apart along +-x by their numbering, symmetrically
    assert x[0, 0] < 0 < x[-1, 0] and np.all(np.diff(x[:, 0]) > 0)
    assert abs(sim.velocities.sum(axis=0)).max() < 1e-9 * np.abs(sim.velocities).max() * n


def test_single_particle():
    scene = pc.Scene(positions=[[1.0, 1.0]], velocities=[[1.0, 0.0]], masses=[1.0], radii=[0.5],
                     dt=1e-3, steps=1000, integrator="velocity-verlet", contact=pc.Contact(1e3),
                     walls=pc.Walls(0, 0, 3, 3, 1e4), gravity=(0, -9.81))
    sim = pc.Simulation(scene, threads=2)
    sim.step(1000)
    assert np.isfinite(sim.positions).all() and sim.contacts().shape == (0, 2)
    assert sim.positions[0, 1] > 0.4  # resting on the floor wall


def test_all_particles_fixed():
    rng = np.random.default_rng(4)
    x = rng.uniform(0, 5, (50, 2))
    scene = pc.Scene(positions=x, velocities=rng.normal(size=(50, 2)), masses=np.ones(50),
                     radii=np.full(50, 0.5), fixed=np.ones(50, bool), dt=1e-3, steps=10,
                     integrator="implicit-euler", contact=pc.Contact(1e3), gravity=(0, -1))
    for integrator in pc.INTEGRATORS:
        sim = pc.Simulation(scene.replace(integrator=integrator), threads=1)
        sim.step(10)
        np.testing.assert_array_equal(sim.positions, x)
        assert not sim.velocities.any()
        e = sim.energy()
        assert e.kinetic == 0 and e.contacts == 0  # fixed discs never interact


@pytest.mark.parametrize("offset", [1e9, 1e12])
def test_far_offset_coordinates(offset):
    rng = np.random.default_rng(5)
    n = 1500
    x = offset + rng.uniform(0, 40, (n, 2))
    scene = pc.Scene(positions=x, velocities=rng.normal(size=(n, 2)), masses=np.ones(n),
                     radii=np.full(n, 0.5), dt=1e-3, steps=50, integrator="velocity-verlet",
                     contact=pc.Contact(1e3))
    sim = pc.Simulation(scene, threads=2)
    sim.step(50)
    assert np.isfinite(sim.positions).all()
    np.testing.assert_array_equal(sim.contacts(), brute_force_pairs(sim.positions, scene.radii))
    # and check tells the user what float64 can and cannot resolve there
    from pycollide.analysis.check import check_scene

    codes = {p.code for p in check_scene(scene).problems}
    assert ("precision" in codes) == (offset == 1e12)


def test_astronomical_spans_never_overflow_cells():
    """Cells grow with the extent (rounding margin), so cell coordinates stay
    inside int64 even for +-1e300; a span that overflows float64 fails loudly."""
    scene = pc.Scene(positions=[[-1e300, 0.0], [1e300, 0.0], [1e300, 0.5]],
                     velocities=np.zeros((3, 2)), masses=[1.0] * 3, radii=[0.3] * 3, dt=1e-3,
                     steps=1, contact=pc.Contact(1.0))
    sim = pc.Simulation(scene, threads=1)
    sim.step(1)
    assert sim.contacts().tolist() == [[1, 2]]
    too_far = scene.replace(positions=[[-1.5e308, 0.0], [1.5e308, 0.0], [1.5e308, 0.5]])
    with pytest.raises(FloatingPointError, match="too far apart"):
        pc.Simulation(too_far, threads=1).step(1)
