"""implicit-euler (Newton on the incremental potential) and implicit-linear
(one linearised backward-Euler step), both with a matrix-free PCG solve."""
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
    scene = gas_scene(100, seed=1, overlaps=False, stiffness=K, dt=dt, integrator="implicit-euler")
    sim = engine_variant.simulation(scene)
    ke = [sim.energy().kinetic]
    for _ in range(20):
        sim.step(10)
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
    scene = stiff_stack(columns=2, integrator="implicit-linear")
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


def test_newton_settings_and_report(engine_variant):
    """The Newton report of implicit-euler: iterations, and a looser tolerance
    takes fewer of them."""
    scene = stiff_stack(columns=2)
    tight = engine_variant.simulation(scene, newton_tol=1e-12)
    tight.step(50)
    loose = engine_variant.simulation(scene, newton_tol=1e-3)
    loose.step(50)
    t, lo = tight.cg_stats(), loose.cg_stats()
    assert t["steps"] == lo["steps"] == 50
    assert t["newton_total"] >= 50 and t["newton_max"] >= 1 and t["newton_unconverged"] == 0
    assert lo["newton_total"] < t["newton_total"]
    assert t["step_norm"] <= t["newton_tol"] == pytest.approx(1e-12 * 0.5)
    with pytest.raises(ValueError):
        pc.Simulation(scene, newton_tol=0.0)


# -- issue 19: energy never rises above its start, on three undamped scenes ----

def column_scene(integrator="implicit-euler", n=30, K=1e9, dt=1e-3):
    """n discs (r = 0.5, m = 1) stacked at spacing 0.99 on the floor of the box
    [0, 10] x [0, 40], K = 1e9 for discs and walls, gravity: each overlap 0.01."""
    x = np.array([[5.0, 0.5 + 0.99 * k] for k in range(n)])
    return pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n),
                    radii=np.full(n, 0.5), dt=dt, steps=10000, integrator=integrator,
                    contact=pc.Contact(K), walls=pc.Walls(0, 0, 10, 40, K), gravity=(0.0, -9.81))


def deep_gas_scene(integrator="implicit-euler", n=2000, K=1e9, dt=1e-4, seed=3):
    """n unit discs placed uniformly at random (deep overlaps, some nearly
    coincident) in a walled box at area fraction 0.5, K = 1e9, no gravity;
    dt = 1e-4 is 2.2 x the explicit bound 2 / sqrt(2K)."""
    rng = np.random.default_rng(seed)
    L = float(np.sqrt(n * np.pi * 0.25 / 0.5))
    x = rng.uniform(0.5, L - 0.5, (n, 2))
    v = rng.normal(size=(n, 2))
    return pc.Scene(positions=x, velocities=v, masses=np.ones(n), radii=np.full(n, 0.5),
                    dt=dt, steps=10000, integrator=integrator, contact=pc.Contact(K),
                    walls=pc.Walls(0, 0, L, L, K))


def drop_scene(integrator="implicit-euler", columns=10, rows=10, K=1e9, factor=100.0):
    """A lattice of unit discs 1.5 apart dropped onto the floor at dt = factor x
    the explicit bound 2 / sqrt(K / m) of a disc on the floor."""
    dt = factor * 2.0 / np.sqrt(K / 1.0)
    x = np.array([[1.0 + 1.5 * c, 2.0 + 1.5 * r] for r in range(rows) for c in range(columns)])
    n = len(x)
    return pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n),
                    radii=np.full(n, 0.5), dt=dt, steps=10000, integrator=integrator,
                    contact=pc.Contact(K), walls=pc.Walls(0, 0, 1.5 * columns + 0.5, 1000, K),
                    gravity=(0.0, -9.81))


def energy_run(scene, steps, threads):
    """Step one at a time: (total energy at every step, float64 (steps + 1,);
    sha256 of the final positions and velocities; the Newton report)."""
    sim = pc.Simulation(scene, threads=threads)
    e = np.empty(steps + 1)
    e[0] = sim.energy().total
    for k in range(steps):
        sim.step(1)
        e[k + 1] = sim.energy().total
    x, v = sim.positions, sim.velocities
    assert np.isfinite(x).all() and np.isfinite(v).all()
    h = hashlib.sha256(x.tobytes() + v.tobytes()).hexdigest()
    return e, h, sim.cg_stats(), x


def check_never_gains(name, scene, steps, box):
    """Energy at every step <= its start (relative 1e-9), motion inside the box
    (xmin, ymin, xmax, ymax), the same bits on 1, 2 and 3 threads."""
    runs = [energy_run(scene, steps, t) for t in (1, 2, 3)]
    e, _, cg, x = runs[0]
    rise = np.diff(e).max()
    print(f"{name}: {steps} steps, E0 = {e[0]:.6e}, max E / E0 - 1 = {e.max() / e[0] - 1:.3e}, "
          f"largest step-to-step rise {rise:.3e} ({rise / e[0]:.3e} of E0), E_end = {e[-1]:.6e}; "
          f"Newton per step {cg['newton_total'] / steps:.2f} (max {cg['newton_max']}, "
          f"{cg['newton_unconverged']} unconverged), CG per step {cg['total'] / steps:.1f}")
    assert (e <= e[0] + 1e-9 * abs(e[0])).all()
    xmin, ymin, xmax, ymax = box
    assert (x[:, 0] > xmin).all() and (x[:, 0] < xmax).all()
    assert (x[:, 1] > ymin).all() and (x[:, 1] < ymax).all()
    assert len({r[1] for r in runs}) == 1
    for r in runs[1:]:
        assert r[0].tobytes() == e.tobytes()
    return cg


def test_column_never_gains_energy():
    """The issue's column: the linearised step throws discs at the ceiling
    (1.454e6 -> 1.476e6 by step 200); the Newton step only loses energy."""
    cg = check_never_gains("column", column_scene(), 1000, (0, 0, 10, 40))
    assert cg["newton_unconverged"] == 0
    # the linearised method gains energy on it (the reason for the Newton solve)
    e, *_ = energy_run(column_scene("implicit-linear"), 200, 1)
    assert e.max() > 2 * e[0]


def test_deep_gas_never_gains_energy():
    scene = deep_gas_scene(n=300)
    L = scene.walls.xmax
    check_never_gains("deep gas (300 discs)", scene, 200, (0, 0, L, L))


def test_drop_at_100x_the_explicit_bound_never_gains_energy():
    cg = check_never_gains("drop at 100x", drop_scene(), 1000, (0, 0, 15.5, 1000))
    assert cg["newton_unconverged"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("which", ["column", "deep-gas", "drop"])
def test_three_scenes_10000_steps_never_gain_energy(which):
    """The issue's acceptance runs: 10,000 steps each, 1, 2 and 3 threads."""
    if which == "column":
        check_never_gains("column", column_scene(), 10000, (0, 0, 10, 40))
    elif which == "deep-gas":
        scene = deep_gas_scene()
        L = scene.walls.xmax
        check_never_gains("deep gas (2000 discs)", scene, 10000, (0, 0, L, L))
    else:
        check_never_gains("drop at 100x", drop_scene(), 10000, (0, 0, 15.5, 1000))


def test_check_says_when_the_linearised_step_is_unsafe():
    from pycollide.analysis.check import check_scene

    rep = check_scene(column_scene("implicit-linear"))
    stiff = [p for p in rep.problems if p.code == "stiffness"]
    assert stiff and "implicit-linear is unsafe" in stiff[0].message
    assert "use implicit-euler" in stiff[0].fix
    assert not [p for p in check_scene(column_scene()).problems if p.code == "stiffness"]
    # omega dt below 1: no such problem
    soft = column_scene("implicit-linear", K=1e5)
    assert not [p for p in check_scene(soft).problems if p.code == "stiffness"]
