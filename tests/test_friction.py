"""Friction and spin (docs/format.md section 7): the tangential law against
closed forms, conservation, determinism, MU = 0 against the frictionless
engine, the Python record against the kernel, the scene statement.

Run: PYTHONPATH=. python -m pytest tests/test_friction.py -q  (-m slow: the full matrix)
"""
import hashlib
import math
import os

import numpy as np
import pytest

import pycollide as pc
from pycollide.core import laws
from pycollide.scene import SceneError
from _reference import gas_scene, mixed_scene

EXPLICIT = ["velocity-verlet", "symplectic-euler", "explicit-euler"]
G = 9.81


def floor_scene(theta, mu, integrator="velocity-verlet", r=0.1, m=1.0, K=1e5, zeta=0.5,
                dt=1e-5, v0=(0.0, 0.0), omega0=0.0):
    """One disc resting on the floor wall y = 0 under gravity tilted by theta
    (the floor is then an incline of angle theta, downhill along +x), with
    normal damping ratio zeta (CT = C/2 damps the tangential spring too)."""
    C = zeta * 2.0 * math.sqrt(K * m)
    y0 = r - m * G * math.cos(theta) / K       # the static overlap
    return pc.Scene(positions=[[0.0, y0]], velocities=[list(v0)], masses=[m], radii=[r],
                    dt=dt, steps=0, integrator=integrator, contact=pc.Contact(K, C),
                    walls=pc.Walls(-np.inf, 0.0, np.inf, np.inf, K),
                    gravity=(G * math.sin(theta), -G * math.cos(theta)),
                    friction=pc.Friction(mu), angular_velocities=[omega0])


def slopes(sim, t_settle, t_end, every=1000, along=None):
    """The fitted dv_x/dt (along a unit vector (2,): d(v . along)/dt) and
    dw/dt of disc 0 over t_settle..t_end (least squares)."""
    t, v, w = [], [], []
    while sim.time < t_end - 0.5 * sim.dt:
        sim.step(every)
        if sim.time >= t_settle:
            t.append(sim.time)
            v.append(sim.velocities[0, 0] if along is None else float(sim.velocities[0] @ along))
            w.append(sim.angular_velocities[0])
    return np.polyfit(t, v, 1)[0], np.polyfit(t, w, 1)[0]


@pytest.mark.parametrize("integrator", EXPLICIT)
def test_rolling_down_a_tilted_floor(integrator):
    """tan(theta) < 3 MU: rolling without slipping, a = (2/3) g sin(theta),
    w' = -a / r (rolling towards +x spins clockwise)."""
    theta, mu, r = math.radians(20.0), 0.5, 0.1
    assert math.tan(theta) < laws.LinearHistoryTangential.rolling_limit(mu)
    sim = pc.Simulation(floor_scene(theta, mu, integrator, r=r), threads=1)
    a, alpha = slopes(sim, 0.1, 0.6)
    a_exact = 2.0 / 3.0 * G * math.sin(theta)
    print(f"{integrator}: a = {a:.6f} (exact {a_exact:.6f}, {a / a_exact - 1:+.2e}), "
          f"w' = {alpha:.5f} (-a/r {-a_exact / r:.5f}, {alpha * r / -a_exact - 1:+.2e})")
    assert abs(a / a_exact - 1) < 0.01
    assert abs(alpha * r / -a_exact - 1) < 0.01


@pytest.mark.parametrize("integrator", EXPLICIT)
def test_sliding_down_a_tilted_floor(integrator):
    """tan(theta) > 3 MU: sliding, a = g (sin - MU cos), and the friction torque
    MU m g cos(theta) r spins the disc up at w' = -2 MU g cos(theta) / r."""
    theta, mu, r = math.radians(40.0), 0.1, 0.1
    assert math.tan(theta) > laws.LinearHistoryTangential.rolling_limit(mu)
    sim = pc.Simulation(floor_scene(theta, mu, integrator, r=r), threads=1)
    a, alpha = slopes(sim, 0.05, 0.3)
    a_exact = G * (math.sin(theta) - mu * math.cos(theta))
    alpha_exact = -2.0 * mu * G * math.cos(theta) / r
    print(f"{integrator}: a = {a:.6f} (exact {a_exact:.6f}, {a / a_exact - 1:+.2e}), "
          f"w' = {alpha:.4f} (exact {alpha_exact:.4f}, {alpha / alpha_exact - 1:+.2e})")
    assert abs(a / a_exact - 1) < 0.01
    assert abs(alpha / alpha_exact - 1) < 0.01
    # still sliding at the end: the contact point moves downhill
    assert sim.velocities[0, 0] + r * sim.angular_velocities[0] > 0.1


@pytest.mark.parametrize("integrator", EXPLICIT)
@pytest.mark.parametrize("vt", [1.0, 3.0])
def test_oblique_impact_in_gross_sliding(integrator, vt):
    """No damping (e = 1), v_t / v_n >= 10 MU: the impact takes 2 MU v_n off the
    tangential speed and leaves the spin 4 MU v_n / r in the rolling sense."""
    mu, r, m, K, vn = 0.1, 0.1, 1.0, 1e6, 1.0
    assert vt / vn >= 10 * mu
    scene = pc.Scene(positions=[[0.0, r + 1e-4]], velocities=[[vt, -vn]], masses=[m], radii=[r],
                     dt=2e-7 if integrator == "explicit-euler" else 1e-6, steps=0,
                     integrator=integrator, contact=pc.Contact(K),
                     walls=pc.Walls(-np.inf, 0.0, np.inf, np.inf, K), friction=pc.Friction(mu))
    sim = pc.Simulation(scene, threads=1)
    t_contact = math.pi * math.sqrt(m / K)
    sim.step(int(round((1e-4 / vn + 1.5 * t_contact) / scene.dt)))
    assert sim.positions[0, 1] > r                      # the contact is over
    v, w = sim.velocities[0], sim.angular_velocities[0]
    vn_out, vt_out = v[1], v[0]
    print(f"{integrator} vt={vt}: v_n' = {vn_out:.6f}, v_t' = {vt_out:.6f} "
          f"(exact {vt - 2 * mu * vn:.6f}), w' = {w:.6f} (exact {-4 * mu * vn / r:.6f})")
    assert abs(vn_out / vn - 1) < 0.01
    assert abs((vt_out - vt) / (-2 * mu * vn) - 1) < 0.01
    assert abs(w / (-4 * mu * vn / r) - 1) < 0.01


def cluster_scene(integrator, n=40, seed=5, damping=5.0, thickness=0.0):
    """Discs in open space (no walls, no gravity; contact thickness H) on crossing
    courses with spin: many off-centre collisions."""
    rng = np.random.default_rng(seed)
    side = int(math.ceil(math.sqrt(n)))
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n]
    x = g * 1.2 + rng.uniform(-0.05, 0.05, (n, 2))
    r = rng.uniform(0.3, 0.55, n)
    v = rng.normal(size=(n, 2)) - 0.1 * (x - x.mean(axis=0))
    return pc.Scene(positions=x, velocities=v, masses=np.pi * r * r * rng.uniform(0.5, 2, n),
                    radii=r, dt=2e-4, steps=0, integrator=integrator,
                    contact=pc.Contact(1e4, damping, thickness), friction=pc.Friction(0.4),
                    angular_velocities=rng.normal(scale=3.0, size=n))


def momenta(sim):
    m, r = sim.scene.masses, sim.scene.radii
    x, v, w = sim.positions, sim.velocities, sim.angular_velocities
    p = (m[:, None] * v).sum(axis=0)
    L = float(np.sum(m * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])) + np.sum(0.5 * m * r * r * w))
    scale = float(np.sum(m * np.hypot(x[:, 0], x[:, 1]) * np.hypot(v[:, 0], v[:, 1]))
                  + np.sum(0.5 * m * r * r * np.abs(w)))
    return p, L, scale


@pytest.mark.parametrize("thickness", [0.0, 0.08])
@pytest.mark.parametrize("integrator", ["velocity-verlet", "symplectic-euler"])
def test_off_centre_collisions_conserve_linear_and_angular_momentum(integrator, thickness):
    """Orbital plus spin angular momentum about the origin, and linear
    momentum, to rounding: the lever arms a_i + a_j = (r_i + r_j + H) - delta
    add up to d for any thickness H (with the arms r - delta/2 that add up to
    d - H, H = 0.08 drifted by 6.7e-4 of the scale)."""
    sim = pc.Simulation(cluster_scene(integrator, thickness=thickness), threads=1)
    p0, L0, scale = momenta(sim)
    pscale = float(np.sum(sim.scene.masses * np.abs(sim.velocities).sum(axis=1)))
    worst_p = worst_L = 0.0
    spun = 0.0
    for _ in range(40):
        sim.step(50)
        p, L, _ = momenta(sim)
        worst_p = max(worst_p, float(np.abs(p - p0).max()) / pscale)
        worst_L = max(worst_L, abs(L - L0) / scale)
        spun = max(spun, sim.energy().rotational)
    print(f"{integrator}: |dp| / sum m|v| = {worst_p:.2e}, |dL| / sum |x||mv| = {worst_L:.2e}")
    assert sim.energy().contacts > 0 or sim.timers()["builds"] > 1
    assert spun > 0.0
    assert worst_p < 1e-13
    assert worst_L < 1e-12
    # and the collisions did exchange spin: torques are not all zero
    assert np.abs(sim._engine.torques()).max() > 0.0 or sim.energy().contacts == 0


def test_energy_never_rises_without_damping():
    """Undamped contacts: the total energy (rotation and tangential springs
    included) never rises above its start beyond the integrator's error,
    and sliding dissipates much more than that."""
    scene = gas_scene(400, seed=3, dt=2e-4, stiffness=1e3).replace(friction=pc.Friction(0.5))
    assert scene.contact.damping == 0.0
    sim = pc.Simulation(scene, threads=1)
    e0 = sim.energy().total
    totals = []
    for _ in range(100):
        sim.step(10)
        totals.append(sim.energy().total)
    rise = (max(totals) - e0) / e0
    drop = (e0 - totals[-1]) / e0
    print(f"max rise {rise:+.2e}, drop {drop:.3f}, last {sim.energy()}")
    assert rise < 1e-6
    assert drop > 0.1
    e = sim.energy()
    assert e.rotational > 0.0 and e.tangential > 0.0


def test_a_sticking_spinning_pair_gains_no_energy():
    """Two undamped discs spinning at 40 rad/s meet head-on at 2 m/s each and
    stick (MU = 100).  With the law's lever arms (v_c with the torque arms
    a = r - delta/2) the total never rises by more than 1e-8 J of 204 J
    (velocity Verlet's error at dt = 1e-5; asserted: 1e-6 J).  With LAMMPS's
    (use_lammps_lever_arms: v_c with the full radii) it rises by up to 1.40 J,
    and W, the integral so far of (delta/2)(omega_i + omega_j)(F_t . t) -- the
    tangential force's work at the arms a less its spring's energy rate at
    the full radii -- bounds that rise: E - E0 - W stays under 0.003 J
    (asserted: 0.5 % of the rise).  Without spin neither rises."""
    def run(w0, lammps_arms):
        dt = 1e-5
        scene = pc.Scene(positions=[[-0.6, 0.0], [0.6, 0.0]], velocities=[[2.0, 0.0], [-2.0, 0.0]],
                         masses=[1.0, 1.0], radii=[0.5, 0.5], dt=dt, steps=0,
                         contact=pc.Contact(1e5), friction=pc.Friction(100.0),
                         angular_velocities=[w0, w0], integrator="velocity-verlet")
        sim = pc.Simulation(scene, threads=1)
        if lammps_arms:
            sim._engine.use_lammps_lever_arms()
        e0 = sim.energy().total
        work, rise, beyond = 0.0, 0.0, 0.0
        for _ in range(8000):
            pairs, f, _ = sim.tangential_forces()
            if len(pairs):
                (i, j), x, w = pairs[0], sim.positions, sim.angular_velocities
                d = x[i] - x[j]
                dist = math.hypot(*d)
                t = np.array([-d[1], d[0]]) / dist
                work += 0.5 * (1.0 - dist) * (w[i] + w[j]) * float(f[0] @ t) * dt
            sim.step(1)
            e = sim.energy().total
            rise = max(rise, e - e0)
            beyond = max(beyond, e - e0 - work)
        assert sim.energy().contacts == 0
        assert np.all(sim.angular_velocities != w0) or w0 == 0.0
        return rise, work, beyond
    rise, work, _ = run(40.0, False)
    print(f"the law: rise {rise:.2e} J")
    assert 0.0 <= rise < 1e-6 and abs(work) > 1.0
    rise, work, beyond = run(40.0, True)
    print(f"LAMMPS's arms: rise {rise:.4f} J, lever-arm work {work:.4f} J, beyond it {beyond:.2e} J")
    assert rise > 1.0 and 0.9 < work / rise < 1.0
    assert beyond < 0.005 * rise
    for lammps_arms in (False, True):
        rise0, work0, _ = run(0.0, lammps_arms)
        assert work0 == 0.0 and rise0 < 1e-4


def test_single_sliding_contacts_only_lose_energy():
    """Two undamped discs, off-centre, one collision each time: after every
    collision the total energy (with the spins) is below what it was before."""
    for b, w0 in ((0.3, 0.0), (0.7, 5.0), (-0.5, -8.0)):
        scene = pc.Scene(positions=[[0.0, 0.0], [1.1, b]], velocities=[[1.0, 0.0], [-1.0, 0.0]],
                         masses=[1.0, 1.0], radii=[0.5, 0.5], dt=1e-5, steps=0,
                         contact=pc.Contact(1e5), friction=pc.Friction(0.3),
                         angular_velocities=[w0, 0.0])
        sim = pc.Simulation(scene, threads=1)
        e0 = sim.energy().total
        sim.step(40000)
        assert sim.energy().contacts == 0
        e1 = sim.energy()
        print(f"b={b} w0={w0}: E {e0:.9f} -> {e1.total:.9f}, spins {sim.angular_velocities}")
        assert e1.total <= e0 * (1 + 1e-9)
        assert np.any(sim.angular_velocities != [w0, 0.0])


def _state(sim):
    e = sim.energy()
    return (sim.positions.tobytes(), sim.velocities.tobytes(),
            np.array(e[:5]).tobytes())


@pytest.mark.parametrize("integrator", EXPLICIT)
@pytest.mark.parametrize("scene_fn", [lambda i: mixed_scene(1200, integrator=i),
                                      lambda i: gas_scene(1200, seed=2, integrator=i, dt=5e-4,
                                                          damping=3.0)])
def test_mu_zero_is_the_frictionless_engine_bitwise(integrator, scene_fn):
    """MU = 0 changes no bit of the frictionless run, damped velocity Verlet
    included: with MU > 0 it opens each step with the mid-step forces
    F(x', v*), as LAMMPS does (docs/format.md section 7), but with MU = 0, as
    without friction, with F(x, v).  A tangential damping CT that no force
    can carry changes nothing either."""
    base = scene_fn(integrator)
    assert base.contact.damping > 0.0
    for zero in (base.replace(friction=pc.Friction(0.0)),
                 base.replace(friction=pc.Friction(0.0, 300.0, 7.0))):
        _assert_frictionless_bits(base, zero)


def _assert_frictionless_bits(base, zero):
    a = pc.Simulation(base, threads=2)
    b = pc.Simulation(zero, threads=2)
    for _ in range(3):
        a.step(30)
        b.step(30)
        assert _state(a) == _state(b)
    e = b.energy()
    assert e.rotational == 0.0 and e.tangential == 0.0
    assert not np.any(b.angles) and not np.any(b.angular_velocities)


def friction_digest(scene, threads, blocks=3, per_block=20, **kw):
    sim = pc.Simulation(scene, threads=threads, **kw)
    h = hashlib.sha256()
    for _ in range(blocks):
        sim.step(per_block)
        e = sim.energy()
        for a in (sim.positions, sim.velocities, sim.angles, sim.angular_velocities,
                  np.array(e[:2] + e[3:]), sim.contacts()):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest(), sim


def frictional_mixed(n, integrator, seed=0):
    base = mixed_scene(n, integrator=integrator, seed=seed)
    rng = np.random.default_rng(seed + 1)
    return base.replace(friction=pc.Friction(0.4), angular_velocities=rng.normal(size=n))


@pytest.mark.kernels
def test_friction_bitwise_across_threads_reorders_and_rebuilds():
    """Contacts with damping, thickness, walls, gravity, fixed discs and spin:
    1, 2, 3, 4, 8 threads, reordering every build or never, the list rebuilt
    before every force evaluation: the same bits."""
    scene = frictional_mixed(1200, "velocity-verlet")
    digests = {t: friction_digest(scene, t)[0] for t in (1, 2, 3, 4, 8)}
    digests["no-reorder"] = friction_digest(scene, 2, reorder_every=0)[0]
    # (a reorder before every build, and a build before every evaluation)
    digests["reorder-1"], sim_r = friction_digest(scene, 3, reorder_every=1, skin=0.0)
    digests["rebuild-every-step"], sim_e = friction_digest(scene, 2, skin=0.0)
    assert len(set(digests.values())) == 1, digests
    assert sim_e.neighbour_builds >= 60
    assert sim_r.timers()["reorders"] >= 60
    e = sim_e.energy()
    assert e.contacts > 50 and e.tangential > 0 and e.rotational > 0


@pytest.mark.slow
@pytest.mark.kernels
@pytest.mark.parametrize("integrator", EXPLICIT)
def test_friction_bitwise_full_matrix(integrator):
    scene = frictional_mixed(2000, integrator, seed=3)
    digests = {}
    for t in (1, 2, 3, 4, 8):
        for every in (0, 1, 8):
            digests[(t, every)] = friction_digest(scene, t, reorder_every=every)[0]
        digests[(t, "skin0")] = friction_digest(scene, t, skin=0.0)[0]
    digests["general"] = _general_digest(scene)
    assert len(set(digests.values())) == 1, digests


def _general_digest(scene):
    sim = pc.Simulation(scene, threads=2)
    sim._engine.use_general_paths()
    h = hashlib.sha256()
    for _ in range(3):
        sim.step(20)
        e = sim.energy()
        for a in (sim.positions, sim.velocities, sim.angles, sim.angular_velocities,
                  np.array(e[:2] + e[3:]), sim.contacts()):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _frictional_gas(n, damping=0.0, gravity=None, masses=False, seed=5):
    # a periodic gas: every disc moves, no wall and no segment, so the flat
    # pass stores the sums by _forces._friction_store; masses: in [0.5, 2]
    # (else all 1: the uniform-mass kick)
    rng = np.random.default_rng(seed)
    scene = gas_scene(n, seed=seed, damping=damping)
    return scene.replace(friction=pc.Friction(0.5), gravity=gravity,
                         angular_velocities=rng.normal(size=n),
                         masses=rng.uniform(0.5, 2.0, n) if masses else scene.masses)


@pytest.mark.kernels
@pytest.mark.parametrize("n,damping,gravity,masses", [
    (3000, 0.0, None, False), (40000, 2.0, (1.3, -9.81), True)],
    ids=["undamped", "damped-gravity-masses-prefetching"])
def test_frictional_gas_fast_paths_are_the_general_bits(n, damping, gravity, masses):
    """A frictional periodic gas, every disc movable and no wall (the flat
    pass's own store and kick check, _friction_store): the bits of the
    general row-by-row kernels on 1 and 3 threads.  Once with unit masses
    and no gravity, once with masses in [0.5, 2] under a gravity with both
    components (m_i g and the per-disc 1/m_i of the kick) and 40000 discs
    (above PREFETCH_MIN, where the hot loops prefetch)."""
    scene = _frictional_gas(n, damping, gravity, masses)
    general = _general_digest(scene)
    for t in (1, 3):
        d, sim = friction_digest(scene, t)
        assert d == general, t
    e = sim.energy()
    assert e.contacts > 50 and e.tangential > 0 and e.rotational > 0


@pytest.mark.kernels
def test_friction_general_paths_and_single_steps_are_the_same_bits():
    scene = frictional_mixed(300, "velocity-verlet", seed=7)
    d, _ = friction_digest(scene, 1)
    assert _general_digest(scene) == d
    # one call of 20 steps against 20 calls of one
    one = pc.Simulation(scene, threads=1)
    many = pc.Simulation(scene, threads=1)
    one.step(20)
    for _ in range(20):
        many.step(1)
    assert one.angular_velocities.tobytes() == many.angular_velocities.tobytes()
    assert one.positions.tobytes() == many.positions.tobytes()


@pytest.mark.kernels
def test_pair_history_copies_are_exact_opposites():
    """Each contact's two rows keep bitwise opposite xi; rows out of contact hold
    zeros.  (Velocity Verlet: its histories were advanced at the step's final
    positions, where contacts() looks.)"""
    scene = frictional_mixed(400, "velocity-verlet", seed=2)
    sim = pc.Simulation(scene, threads=2)
    sim.step(60)
    start, pid, xi = sim._engine.pair_history()
    user = np.repeat(np.arange(scene.n), np.diff(start))
    key = {(int(u), int(p)): k for k, (u, p) in enumerate(zip(user, pid))}
    nonzero = 0
    for (u, p), k in key.items():
        other = key[(p, u)]
        assert xi[k].tobytes() == (-xi[other]).tobytes() or (
            not xi[k].any() and not xi[other].any()), (u, p, xi[k], xi[other])
        nonzero += bool(xi[k].any())
    touching = {tuple(c) for c in sim.contacts().tolist()}
    for (u, p), k in key.items():
        if xi[k].any():
            assert (min(u, p), max(u, p)) in touching
    assert nonzero > 20


@pytest.mark.kernels
def test_wall_kernel_is_the_python_record_bitwise():
    """Explicit Euler, one step at a time: the wall history and the torque the
    kernel leaves are laws.LinearHistoryTangential.step on the state before."""
    K, C, mu, r, m = 1e4, 20.0, 0.3, 0.2, 2.0
    scene = pc.Scene(positions=[[0.0, r - 0.001]], velocities=[[0.7, -0.2]], masses=[m],
                     radii=[r], dt=1e-4, steps=0, integrator="explicit-euler",
                     contact=pc.Contact(K, C), walls=pc.Walls(-np.inf, 0.0, np.inf, np.inf, K),
                     gravity=(0.0, -G), friction=pc.Friction(mu, None, 3.0),
                     angular_velocities=[-3.0])
    mu_, kt, ct, wkt = scene.friction.resolved(scene.contact, K)
    assert (kt, ct, wkt) == (2 * K / 7, 3.0, 2 * K / 7)
    law = laws.LinearHistoryTangential(mu, wkt, ct)
    sim = pc.Simulation(scene, threads=1)
    xi = np.zeros(2)
    slid = stuck = 0
    for _ in range(600):
        x, v, w = sim.positions[0], sim.velocities[0], sim.angular_velocities[0]
        delta = r - x[1]
        sim.step(1)
        if not delta > 0:
            xi = np.zeros(2)
            continue
        fn = K * delta - C * v[1]                   # the normal n = +y
        a = r                                       # a wall's lever arm: the full radius
        vc = np.array([v[0] + (a * w) * 1.0, v[1] - (a * w) * 0.0])
        xi, ft = law.step(xi, np.array([0.0, 1.0]), vc, fn, scene.dt)
        torque = -a * (0.0 * ft[1] - 1.0 * ft[0])
        assert sim._engine.wall_history()[0, 2].tobytes() == xi.tobytes()
        assert sim._engine.torques()[0] == torque
        full = math.hypot(*ft) >= mu * abs(fn) * (1 - 1e-12)
        slid += full
        stuck += not full
    assert slid > 10 and stuck > 10        # both branches of the law were compared


def test_without_friction_nothing_is_allocated():
    scene = mixed_scene(200)
    sim = pc.Simulation(scene, threads=1)
    sim.step(5)
    eng = sim._engine
    assert eng.pair_history() is None and eng.wall_history() is None and eng.angles() is None
    assert not sim.angles.any() and not sim.angular_velocities.any()
    f = sim.frame()
    assert f.angles is None and f.angular_velocities is None
    e = sim.energy()
    assert e.rotational == 0.0 and e.tangential == 0.0


def test_spin_without_friction_stays():
    scene = mixed_scene(50).replace(angular_velocities=np.arange(50.0))
    sim = pc.Simulation(scene, threads=1)
    sim.step(10)
    assert sim.angular_velocities.tolist() == list(np.arange(50.0))
    assert not sim.angles.any()


def test_frames_carry_spin_with_friction():
    scene = frictional_mixed(100, "velocity-verlet")
    sim = pc.Simulation(scene, threads=1)
    sim.step(20)
    f = sim.frame()
    assert f.angles.shape == (100,) and f.angular_velocities.shape == (100,)
    assert f.angular_velocities.tobytes() == sim.angular_velocities.tobytes()
    assert f.angles.any()
    e = sim.energy()
    assert e.kinetic >= e.rotational > 0 and e.total == e.kinetic + e.potential


def test_a_damping_with_the_default_kt_is_written_as_the_same_scene(tmp_path):
    """Friction(MU, None, CT) has no line of its own (KT comes before CT): with one K
    for every body it is written with KT = 2K/7, and it reloads as the same law; where a
    wall's or segment's K differs an explicit KT would change their tangential
    stiffness, so write_scene refuses it and writes nothing."""
    base = frictional_mixed(20, "velocity-verlet").replace(walls=None, gravity=None,
                                                           friction=pc.Friction(0.5, None, 3.0))
    out = tmp_path / "f.txt"
    pc.write_scene(base, out)
    back = pc.load_scene(out)
    assert back.friction.resolved(back.contact)[:3] == base.friction.resolved(base.contact)[:3]
    a, b = pc.Simulation(base, threads=1), pc.Simulation(back, threads=1)
    a.step(50)
    b.step(50)
    assert a.positions.tobytes() == b.positions.tobytes()
    walled = base.replace(walls=pc.Walls(-1e3, -1e3, 1e3, 1e3, 2 * base.contact.stiffness))
    other = tmp_path / "g.txt"
    with pytest.raises(ValueError, match="tangential_stiffness"):
        pc.write_scene(walled, other)
    assert sorted(os.listdir(tmp_path)) == ["f.txt"]      # (no temporary left either)


def test_friction_refuses_implicit_euler():
    scene = frictional_mixed(20, "velocity-verlet")
    with pytest.raises(SceneError, match="implicit-euler"):
        scene.replace(integrator="implicit-euler")


def test_friction_statement_round_trip(tmp_path):
    text = ("pycollide 1\ndt 1e-4\nsteps 10\ncontact 1e4 2\nwalls 0 0 10 10 5e3\n"
            "friction 0.25 700\nparticles 2\n1 1 0 0 1 0.5 0 2.5\n3 1 0 0 1 0.5\n")
    path = tmp_path / "f.txt"
    path.write_text(text)
    s = pc.load_scene(path)
    assert s.friction == pc.Friction(0.25, 700.0, None)
    assert s.angular_velocities.tolist() == [2.5, 0.0]
    assert s.friction.resolved(s.contact, s.walls.stiffness) == (0.25, 700.0, 1.0, 700.0)
    assert pc.Friction(0.25).resolved(s.contact, s.walls.stiffness) == (
        0.25, 2 * 1e4 / 7, 1.0, 2 * 5e3 / 7)
    out = tmp_path / "g.txt"
    pc.write_scene(s, out)
    back = pc.load_scene(out)
    assert back.friction == s.friction
    assert back.angular_velocities.tobytes() == s.angular_velocities.tobytes()
    assert "friction 0.25 700.0" in out.read_text()
    # no omega column and no friction: nothing new written
    plain = s.replace(friction=None, angular_velocities=None)
    pc.write_scene(plain, out)
    assert "friction" not in out.read_text() and "omega" not in out.read_text()
    assert pc.load_scene(out).angular_velocities is None
