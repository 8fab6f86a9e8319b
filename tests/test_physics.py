"""Physics against analytic solutions (docs/format.md section 2)."""
import numpy as np
import pytest

import pycollide as pc
from _reference import collision, gas_scene, two_body_scene

# every test runs on each engine variant (the engine_variant fixture, conftest.py)
pytestmark = pytest.mark.kernels

EXPLICIT = ["explicit-euler", "symplectic-euler", "velocity-verlet"]


def collide(scene, variant, max_steps=200000):
    """Step until the two discs have touched and separated; return (contact time, exit v0)."""
    return collision(variant.simulation(scene), max_steps)


@pytest.mark.parametrize("integrator", EXPLICIT)
def test_two_body_undamped(integrator, engine_variant):
    m, K, v = 1.0, 1e4, 1.0
    tc, vel = collide(two_body_scene(v=v, m=m, stiffness=K, integrator=integrator,
                                     dt=np.pi * np.sqrt(m / 2 / K) / 2000), engine_variant)
    expected = np.pi * np.sqrt((m / 2) / K)
    assert abs(tc - expected) / expected < 5e-3
    tol = 5e-3 if integrator != "explicit-euler" else 1e-2
    # exit speed equals entry speed (explicit Euler gains energy: looser, still < 1 %)
    assert abs(abs(vel[0, 0]) - v) / v < tol
    assert vel[0, 0] < 0 and vel[1, 0] > 0
    assert vel[0, 0] == -vel[1, 0]  # momentum exchanged exactly


@pytest.mark.parametrize("z", [0.05, 0.2, 0.5])
def test_two_body_restitution(z, engine_variant):
    m, K, v = 1.0, 1e4, 2.0
    meff = m / 2
    C = z * 2 * np.sqrt(K * meff)
    tc, vel = collide(two_body_scene(v=v, m=m, stiffness=K, damping=C, integrator="velocity-verlet"),
                      engine_variant)
    e_expected = np.exp(-np.pi * z / np.sqrt(1 - z * z))
    e = (vel[1, 0] - vel[0, 0]) / (2 * v)
    assert abs(e - e_expected) / e_expected < 5e-3
    wd = np.sqrt(K / meff) * np.sqrt(1 - z * z)
    assert abs(tc - np.pi / wd) / (np.pi / wd) < 5e-3


def test_two_body_unequal_masses_contact_time(engine_variant):
    m1, m2, K = 1.0, 3.0, 1e4
    meff = m1 * m2 / (m1 + m2)
    tc_expected = np.pi * np.sqrt(meff / K)
    scene = pc.Scene(positions=[[-0.6, 0], [0.6, 0]], velocities=[[1, 0], [-1, 0]],
                     masses=[m1, m2], radii=[0.5, 0.5], dt=tc_expected / 2000, steps=0,
                     integrator="velocity-verlet", contact=pc.Contact(K))
    tc, vel = collide(scene, engine_variant)
    assert abs(tc - tc_expected) / tc_expected < 5e-3
    p0 = m1 * 1 + m2 * -1
    assert abs(m1 * vel[0, 0] + m2 * vel[1, 0] - p0) < 1e-12


def ballistic(integrator, dt, variant, T=1.0):
    g = (0.3, -9.81)
    x0, v0 = np.array([[0.0, 10.0], [1.0, 2.0]]), np.array([[1.0, 5.0], [-2.0, 0.5]])
    scene = pc.Scene(positions=x0, velocities=v0, masses=[1.0, 2.0], radii=[0.1, 0.1], dt=dt,
                     steps=int(round(T / dt)), integrator=integrator, gravity=g)
    sim = variant.simulation(scene)
    sim.step(scene.steps)
    t = sim.time
    exact = x0 + v0 * t + 0.5 * np.array(g) * t * t
    return np.abs(sim.positions - exact).max(), exact


def test_ballistic_velocity_verlet_exact(engine_variant):
    err, exact = ballistic("velocity-verlet", 1e-3, engine_variant)
    # exact up to rounding accumulated over 1000 steps
    assert err < 1e3 * np.finfo(float).eps * np.abs(exact).max()


@pytest.mark.parametrize("integrator", ["explicit-euler", "symplectic-euler"])
def test_ballistic_euler_first_order(integrator, engine_variant):
    e1, _ = ballistic(integrator, 1e-2, engine_variant)
    e2, _ = ballistic(integrator, 5e-3, engine_variant)
    e3, _ = ballistic(integrator, 2.5e-3, engine_variant)
    assert abs(e1 / e2 - 2) < 0.2 and abs(e2 / e3 - 2) < 0.2


def test_energy_conservation_gas_10000_steps(engine_variant):
    scene = gas_scene(400, seed=3, overlaps=False, dt=1e-3, stiffness=1e3)
    sim = engine_variant.simulation(scene)
    e0 = sim.energy().total
    worst = 0.0
    for _ in range(20):
        sim.step(500)
        worst = max(worst, abs(sim.energy().total - e0) / abs(e0))
    assert sim.timestep == 10000
    assert worst < 1e-4
    assert sim.neighbour_builds > 10  # the list was rebuilt many times along the way


def test_lammps_reference(engine_variant):
    """2000 overlapping discs, 200 velocity-verlet steps, against LAMMPS (shared/reference)."""
    import os

    # a copy of ../shared/reference/lammps_gas_2000x200.npz (see data/lammps_reference_README.md),
    # kept in the repo so that no clone skips this test
    path = os.path.join(os.path.dirname(__file__), "data", "lammps_gas_2000x200.npz")
    ref = np.load(path)
    L = float(ref["L"])
    n = len(ref["x0"])
    scene = pc.Scene(positions=ref["x0"], velocities=ref["v0"], masses=np.ones(n),
                     radii=np.full(n, 0.5), dt=1e-3, steps=int(ref["steps"]),
                     integrator="velocity-verlet", contact=pc.Contact(1e3),
                     periodic=pc.Box(0, 0, L, L))
    sim = engine_variant.simulation(scene)
    assert abs(sim.energy().total - float(ref["e0"])) < 1e-9 * abs(float(ref["e0"]))
    sim.step(scene.steps)
    d = sim.positions - ref["x"]
    d -= L * np.rint(d / L)
    assert np.abs(d).max() < 1e-9
    assert np.abs(sim.velocities - ref["v"]).max() < 1e-8
    assert abs(sim.energy().total - float(ref["e1"])) < 1e-8 * abs(float(ref["e1"]))


def _potential(x, r, K, H, walls=None, C=0.0):
    n = len(x)
    e = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            d = np.hypot(*(x[i] - x[j]))
            delta = r[i] + r[j] + H - d
            if delta > 0:
                e += 0.5 * K * delta ** 2
    if walls is not None:
        xmin, ymin, xmax, ymax, Kw = walls
        for i in range(n):
            for dist in (x[i, 0] - xmin, xmax - x[i, 0], x[i, 1] - ymin, ymax - x[i, 1]):
                delta = r[i] + H - dist
                if delta > 0:
                    e += 0.5 * Kw * delta ** 2
    return e


def test_force_is_minus_gradient_of_potential(engine_variant):
    """F = -dU/dx by central finite differences: contacts (with thickness) and walls."""
    rng = np.random.default_rng(12)
    n = 12
    x = rng.uniform(0.3, 2.7, (n, 2))
    r = rng.uniform(0.2, 0.5, n)
    K, H, walls = 1e3, 0.05, (0.0, 0.0, 3.0, 3.0, 2e3)
    scene = pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n), radii=r,
                     dt=1e-12, steps=1, integrator="symplectic-euler",
                     contact=pc.Contact(K, 0.0, H), walls=pc.Walls(*walls))
    sim = engine_variant.simulation(scene)
    # one symplectic step from v = 0: v' = h F / m exactly F * dt
    sim.step(1)
    force = sim.velocities / scene.dt
    eps = 1e-6
    for i in range(n):
        for a in range(2):
            xp, xm = x.copy(), x.copy()
            xp[i, a] += eps
            xm[i, a] -= eps
            g = (_potential(xp, r, K, H, walls) - _potential(xm, r, K, H, walls)) / (2 * eps)
            assert abs(force[i, a] + g) < 1e-4 * max(1.0, abs(g))
    u = _potential(x, r, K, H, walls)
    assert abs(engine_variant.simulation(scene).energy().potential - u) < 1e-9 * max(u, 1)


def test_fixed_particles_never_move_and_block(engine_variant):
    scene = pc.Scene(positions=[[0.0, 0.0], [1.2, 0.0]], velocities=[[0.0, 0.0], [-1.0, 0.0]],
                     masses=[1.0, 1.0], radii=[0.5, 0.5], fixed=[True, False], dt=1e-4, steps=3000,
                     integrator="velocity-verlet", contact=pc.Contact(1e4), gravity=(0, -1.0))
    sim = engine_variant.simulation(scene)
    sim.step(3000)
    assert sim.positions[0].tolist() == [0.0, 0.0] and sim.velocities[0].tolist() == [0.0, 0.0]
    assert sim.velocities[1, 0] > 0.9  # bounced off the obstacle (gravity tilts the normal a little)


def test_wall_bounce(engine_variant):
    K = 1e4
    scene = pc.Scene(positions=[[1.0, 1.0]], velocities=[[-1.0, 0.0]], masses=[1.0], radii=[0.5],
                     dt=1e-4, steps=20000, integrator="velocity-verlet",
                     walls=pc.Walls(0, 0, 10, 10, K))
    sim = engine_variant.simulation(scene)
    sim.step(20000)
    assert abs(sim.velocities[0, 0] - 1.0) < 1e-3
    assert sim.positions[0, 1] == 1.0


def test_periodic_wrap_reported_in_box(engine_variant):
    scene = pc.Scene(positions=[[9.95, 9.95]], velocities=[[1.0, 2.0]], masses=[1.0], radii=[0.5],
                     dt=0.01, steps=10, periodic=pc.Box(0, 0, 10, 10))
    sim = engine_variant.simulation(scene)
    sim.step(10)
    x = sim.positions[0]
    assert 0 <= x[0] < 10 and 0 <= x[1] < 10
    np.testing.assert_allclose(x, [0.05, 0.15], atol=1e-12)


def test_nothing_named_nothing_runs(engine_variant):
    scene = pc.Scene(positions=[[0.0, 0.0], [0.1, 0.0]], velocities=[[1.0, 0.0], [0.0, 0.0]],
                     masses=[1.0, 1.0], radii=[0.5, 0.5], dt=0.1, steps=10)
    sim = engine_variant.simulation(scene)
    sim.step(10)
    # no contact statement: overlapping discs pass through each other, no hash is built
    np.testing.assert_allclose(sim.positions, [[1.0, 0.0], [0.1, 0.0]])
    assert sim.neighbour_builds == 0
    assert sim.cells() is None and sim.contacts().shape == (0, 2)


def test_periodic_gravity_energy_continuous_across_wraps(engine_variant):
    """Regression: the gravity potential used the wrapped height and jumped by
    m g L at every wrap; it now uses the unwrapped height (images counted)."""
    scene = pc.Scene(positions=[[5.0, 5.0], [2.0, 1.0]], velocities=[[0.3, 0.0], [0.0, 4.0]],
                     masses=[1.0, 2.0], radii=[0.5, 0.5], dt=1e-3, steps=3000,
                     integrator="velocity-verlet", periodic=pc.Box(0, 0, 10, 10), gravity=(0, -9.81))
    sim = engine_variant.simulation(scene)
    e0 = sim.energy().total
    for _ in range(6):
        sim.step(500)
        assert abs(sim.energy().total - e0) < 1e-9 * abs(e0)
    assert (sim._engine.images()[:, 1] < 0).all()  # both fell through the floor several times
