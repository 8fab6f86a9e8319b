"""implicit-euler: linearised backward Euler with a matrix-free PCG solve."""
import hashlib

import numpy as np
import pytest

import pycollide as pc
from _reference import mixed_scene, two_body_scene

# every test runs on each engine variant (the engine_variant fixture, conftest.py)
pytestmark = pytest.mark.kernels


def stiff_stack(n=10, K=1e9, dt=1e-3, integrator="implicit-euler", columns=1):
    """Columns of unit discs (r = 0.5) resting on a floor under gravity, barely overlapping."""
    xs = np.arange(columns) * 1.0
    x = np.array([[c, 0.5 + k * (1.0 - 1e-9)] for c in xs for k in range(n)])
    m = len(x)
    return pc.Scene(positions=x, velocities=np.zeros((m, 2)), masses=np.ones(m),
                    radii=np.full(m, 0.5), dt=dt, steps=10000, integrator=integrator,
                    contact=pc.Contact(K), walls=pc.Walls(-0.5, 0, columns - 0.5, 100, K),
                    gravity=(0.0, -9.81))


def energies(sim, blocks=100, per_block=100):
    e = [sim.energy().total]
    for _ in range(blocks):
        sim.step(per_block)
        e.append(sim.energy().total)
    return np.array(e)


@pytest.mark.variant_subset  # seconds per variant
def test_stiff_stack_stable_and_dissipative(engine_variant):
    # K = 1e9, unit masses: omega = sqrt(K / m_eff) ~ 4.5e4, explicit limit 2/omega ~ 4.5e-5
    sim = engine_variant.simulation(stiff_stack(columns=3))
    e = energies(sim)
    assert sim.timestep == 10000
    assert np.isfinite(e).all()
    # energy never grows (to rounding of the total)
    assert np.diff(e).max() <= 1e-12 * abs(e[0])
    assert np.isfinite(sim.positions).all() and (sim.positions[:, 1] > 0).all()
    cg = sim.cg_stats()
    assert cg["unconverged"] == 0 and cg["max"] >= 2


@pytest.mark.parametrize("integrator", ["symplectic-euler", "velocity-verlet"])
def test_explicit_methods_blow_up_at_the_same_dt(integrator, engine_variant):
    sim = engine_variant.simulation(stiff_stack(integrator=integrator))
    with pytest.raises(pc.InstabilityError) as err:
        for _ in range(100):
            sim.step(100)
            if not np.isfinite(sim.energy().total):
                raise pc.InstabilityError(sim.timestep, -1, "energy")
    assert err.value.step < 10000


@pytest.mark.variant_subset  # seconds per variant
def test_stable_1000x_above_explicit_limit(engine_variant):
    """K = 1e9, dt = 1000 x the explicit bound 2 / omega."""
    from _reference import gas_scene

    K = 1e9
    dt = 1000 * 2 / np.sqrt(K / 0.5)
    # persistent contacts (a resting stack): the total energy never grows
    sim = engine_variant.simulation(stiff_stack(columns=3, dt=dt))
    e = energies(sim, blocks=50, per_block=100)
    assert np.diff(e).max() <= 1e-12 * abs(e[0])
    # a gas: every contact starts inside a step, so a snapshot can catch a deep
    # penetration (potential spikes), but the motion stays bounded and the
    # kinetic energy is damped, never amplified
    scene = gas_scene(400, seed=1, overlaps=False, stiffness=K, dt=dt, integrator="implicit-euler")
    sim = engine_variant.simulation(scene)
    ke = [sim.energy().kinetic]
    for _ in range(20):
        sim.step(50)
        ke.append(sim.energy().kinetic)
    assert np.isfinite(ke).all()
    assert max(ke[1:]) < ke[0]
    assert ke[-1] < ke[0] / 10


def test_two_body_first_order_and_numerical_damping(engine_variant):
    """Exit speed loss 1 - |v_out| / |v_in| is O(dt): measured and reported."""
    K, m = 1e4, 1.0
    tc = np.pi * np.sqrt((m / 2) / K)
    losses, dts = [], []
    for per_contact in (50, 100, 200, 400):
        dt = tc / per_contact
        sim = engine_variant.simulation(two_body_scene(v=1.0, stiffness=K,
                                                       integrator="implicit-euler", dt=dt))
        sim.step(int(0.3 / dt))
        assert sim.energy().contacts == 0
        losses.append(1 - abs(sim.velocities[0, 0]))
        dts.append(dt)
    order = np.polyfit(np.log(dts), np.log(losses), 1)[0]
    print("implicit-euler exit-speed loss per dt:", dict(zip([50, 100, 200, 400], losses)))
    assert abs(order - 1) < 0.1
    assert 0.08 < losses[0] < 0.11  # ~ pi * (steps per contact)^-1 * 1.5 at 50 steps per contact


@pytest.mark.variant_subset
def test_implicit_threads_bitwise(engine_variant):
    """On the variant's kernels and reordering, 1, 2, 3, 4 and 8 threads give
    the same bits (the loop sets the thread count: the variant's is one of them)."""
    scene = mixed_scene(2000, integrator="implicit-euler", dt=1e-3)
    digests = set()
    for t in (1, 2, 3, 4, 8):
        sim = engine_variant.simulation(scene, threads=t)
        h = hashlib.sha256()
        for _ in range(3):
            sim.step(8)
            h.update(sim.positions.tobytes())
            h.update(sim.velocities.tobytes())
        digests.add(h.hexdigest())
    assert len(digests) == 1


def test_cg_settings_and_report(engine_variant):
    scene = stiff_stack(columns=2)
    sim = engine_variant.simulation(scene, cg_tol=1e-4, cg_maxiter=3)
    sim.step(50)
    loose = sim.cg_stats()
    assert loose["max"] <= 3
    sim2 = engine_variant.simulation(scene, cg_tol=1e-12, cg_maxiter=500)
    sim2.step(50)
    tight = sim2.cg_stats()
    assert tight["total"] > loose["total"] and tight["unconverged"] == 0
    with pytest.raises(ValueError):
        pc.Simulation(scene, cg_tol=0.0)


def test_fixed_particles_stay_put_under_implicit(engine_variant):
    scene = pc.Scene(positions=[[0.0, 0.0], [0.95, 0.0]], velocities=[[0.0, 0.0], [-1.0, 0.0]],
                     masses=[1.0, 1.0], radii=[0.5, 0.5], fixed=[True, False], dt=1e-3, steps=100,
                     integrator="implicit-euler", contact=pc.Contact(1e8))
    sim = engine_variant.simulation(scene)
    sim.step(100)
    assert sim.positions[0].tolist() == [0.0, 0.0]
    assert sim.velocities[1, 0] > 0
