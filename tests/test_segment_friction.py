"""Friction on segment walls (docs/format.md section 7): the incline against
closed forms, an oblique impact on a segment against the same impact on a
box wall, two and more simultaneous segment contacts (a V; overlapping
floor segments, whose slots must grow) against the Python record, energy,
determinism, MU = 0
against the frictionless segments, the scene statement, generate and check.

Run: PYTHONPATH=. python -m pytest tests/test_segment_friction.py -q
"""
import hashlib
import math

import numpy as np
import pytest

import pycollide as pc
from pycollide import generate
from pycollide.analysis.check import check_scene
from pycollide.core import laws
from pycollide.core import segments as segmod
from pycollide.io import scenefile
from test_friction import slopes
from test_segments import _obstacle_scene

EXPLICIT = ["velocity-verlet", "symplectic-euler", "explicit-euler"]
G = 9.81


# --------------------------------------------------------------------------- the incline

def slope_scene(theta, mu, integrator, r=0.1, m=1.0, K=1e5, zeta=0.5, dt=1e-5):
    """One disc at rest on a segment slope of angle theta (downhill along
    e = (cos, -sin)) under ordinary gravity, at its static overlap, with the
    normal damping ratio zeta (CT = C/2 damps the tangential spring too).
    Returns (scene, e)."""
    C = zeta * 2.0 * math.sqrt(K * m)
    e = np.array([math.cos(theta), -math.sin(theta)])
    normal = np.array([math.sin(theta), math.cos(theta)])
    top = np.array([0.0, 3.0])
    foot = top + 20.0 * e
    x0 = top + 1.0 * e + (r - m * G * math.cos(theta) / K) * normal
    scene = pc.Scene(positions=[x0], velocities=[[0.0, 0.0]], masses=[m], radii=[r], dt=dt,
                     steps=0, integrator=integrator, contact=pc.Contact(K, C),
                     gravity=(0.0, -G), segments=[[*top, *foot, K]], friction=pc.Friction(mu),
                     angular_velocities=[0.0])
    return scene, e


@pytest.mark.parametrize("integrator", EXPLICIT)
def test_rolling_down_a_segment_slope(integrator):
    """tan(theta) < 3 MU: rolling without slipping, a = (2/3) g sin(theta),
    w' = -a / r (downhill towards +x spins clockwise)."""
    theta, mu, r = math.radians(20.0), 0.5, 0.1
    assert math.tan(theta) < laws.LinearHistoryTangential.rolling_limit(mu)
    scene, e = slope_scene(theta, mu, integrator, r=r)
    sim = pc.Simulation(scene, threads=1)
    a, alpha = slopes(sim, 0.1, 0.5, along=e)
    a_exact = 2.0 / 3.0 * G * math.sin(theta)
    print(f"{integrator}: a = {a:.6f} (exact {a_exact:.6f}, {a / a_exact - 1:+.2e}), "
          f"w' = {alpha:.5f} (-a/r {-a_exact / r:.5f}, {alpha * r / -a_exact - 1:+.2e})")
    assert abs(a / a_exact - 1) < 0.01
    assert abs(alpha * r / -a_exact - 1) < 0.01
    # rolling: the contact point is at rest (v . e + r w = 0 to the creep of the spring)
    assert abs(sim.velocities[0] @ e + r * sim.angular_velocities[0]) < 1e-3
    start, seg, xi = sim._engine.segment_history()
    assert seg.tolist() == [0] and np.any(xi != 0.0)


@pytest.mark.parametrize("integrator", EXPLICIT)
def test_sliding_down_a_segment_slope(integrator):
    """tan(theta) > 3 MU: sliding, a = g (sin - MU cos), and the friction torque
    spins the disc up at w' = -2 MU g cos(theta) / r."""
    theta, mu, r = math.radians(40.0), 0.1, 0.1
    assert math.tan(theta) > laws.LinearHistoryTangential.rolling_limit(mu)
    scene, e = slope_scene(theta, mu, integrator, r=r)
    sim = pc.Simulation(scene, threads=1)
    a, alpha = slopes(sim, 0.05, 0.3, along=e)
    a_exact = G * (math.sin(theta) - mu * math.cos(theta))
    alpha_exact = -2.0 * mu * G * math.cos(theta) / r
    print(f"{integrator}: a = {a:.6f} (exact {a_exact:.6f}, {a / a_exact - 1:+.2e}), "
          f"w' = {alpha:.4f} (exact {alpha_exact:.4f}, {alpha / alpha_exact - 1:+.2e})")
    assert abs(a / a_exact - 1) < 0.01
    assert abs(alpha / alpha_exact - 1) < 0.01
    assert sim.velocities[0] @ e + r * sim.angular_velocities[0] > 0.1     # still sliding


# --------------------------------------------------------------------------- segment = box wall

def _impact_pair(integrator, mu, damping, vt, omega0, kt=None):
    """The same disc hitting the box floor y = 0 and a segment on it, from
    (0, 0) to (2**4, 0): with x1 = 0 and a power-of-two length the closest
    point x1 + t e is x itself (t = x / 16 and t * 16 are exact), so the
    segment's distance is y exactly, its n_x 0, and its n_y = y * (1 / y):
    1 or 1 - 2**-53 (the wall's is exactly 1)."""
    r, m, K = 0.1, 1.0, 1e6
    kw = dict(positions=[[3.0, r + 1e-4]], velocities=[[vt, -1.0]], masses=[m], radii=[r],
              dt=2e-7 if integrator == "explicit-euler" else 1e-6, steps=0,
              integrator=integrator, contact=pc.Contact(K, damping), gravity=(0.0, -G),
              friction=pc.Friction(mu, kt), angular_velocities=[omega0])
    wall = pc.Scene(walls=pc.Walls(-np.inf, 0.0, np.inf, np.inf, K), **kw)
    seg = pc.Scene(segments=[[0.0, 0.0, 16.0, 0.0, K]], **kw)
    return wall, seg


@pytest.mark.kernels
@pytest.mark.parametrize("integrator", EXPLICIT)
@pytest.mark.parametrize("mu,damping,vt,omega0,kt", [(0.1, 0.0, 1.0, 0.0, None),
                                                      (0.1, 0.0, 3.0, 0.0, None),
                                                      (0.5, 300.0, 0.3, 20.0, None),
                                                      (0.5, 300.0, 0.3, 20.0, 5e4)])
def test_oblique_impact_on_a_segment_is_the_box_wall_impact(integrator, mu, damping, vt,
                                                            omega0, kt):
    """Positions, velocities, spin, energies and the contact's xi, through the
    impact and after, with the default KT (2/7 of the wall's and of the
    segment's K) and an explicit one (every contact's): the same to
    rounding.  Not bitwise: the segment's n_y = y * (1 / y) is 1 - 2**-53 at
    some heights (docs/format.md section 7), which leaves xi_y ~ 1e-22 where
    the wall's is 0 and moves the last bits."""
    wall, seg = _impact_pair(integrator, mu, damping, vt, omega0, kt)
    a, b = pc.Simulation(wall, threads=1), pc.Simulation(seg, threads=1)
    touched = 0
    worst = 0.0
    per_block = int(round(5e-3 / wall.dt / 50))        # 50 blocks: the impact and after
    for _ in range(50):
        a.step(per_block)
        b.step(per_block)
        for p, q in ((a.positions, b.positions), (a.velocities, b.velocities),
                     (a.angular_velocities, b.angular_velocities),
                     (np.array(a.energy()[:2]), np.array(b.energy()[:2]))):
            worst = max(worst, float(np.abs(p - q).max() / max(np.abs(p).max(), 1e-300)))
        start, which, xi = b._engine.segment_history()
        if len(which):
            touched += 1
            w = a._engine.wall_history()[0, 2]
            assert np.abs(w - xi[0]).max() <= 1e-12 * np.abs(w).max()
        else:
            assert not a._engine.wall_history()[0, 2].any()
    print(f"{integrator} MU={mu} C={damping} vt={vt} w0={omega0} KT={kt}: largest relative "
          f"difference {worst:.1e}")
    assert worst < 1e-12
    assert touched > 3
    # the impact did change the spin, and the contact ended
    assert a.angular_velocities[0] != omega0 and a.positions[0, 1] > 0.1
    assert b.energy().tangential == 0.0


# --------------------------------------------------------------------------- several segments

def v_scene(integrator="velocity-verlet", mu=0.3, K=1e5, omega0=2.0, dt=2e-5):
    """A disc wedged at rest in a V of two undamped segments meeting at the
    origin (walls at 45 degrees), at the height where the two springs carry
    its weight, spinning at omega0: both contacts slide and brake the spin."""
    r, m = 0.1, 1.0
    delta = m * G / (math.sqrt(2.0) * K)
    return pc.Scene(positions=[[0.0, math.sqrt(2.0) * (r - delta)]], velocities=[[0.0, 0.0]],
                    masses=[m], radii=[r], dt=dt, steps=0, integrator=integrator,
                    contact=pc.Contact(K), gravity=(0.0, -G),
                    segments=[[-1.0, 1.0, 0.0, 0.0, K], [0.0, 0.0, 1.0, 1.0, K]],
                    friction=pc.Friction(mu), angular_velocities=[omega0])


@pytest.mark.parametrize("integrator", ["velocity-verlet", "symplectic-euler"])
def test_disc_in_a_v_of_two_segments(integrator):
    """Two simultaneous contacts, each with its own history, all the way;
    without damping the total energy (spin and tangential springs included)
    never rises beyond the integrator's error while the sliding at both walls
    brakes the spin, and the disc stays wedged in the V."""
    scene = v_scene(integrator)
    sim = pc.Simulation(scene, threads=1)
    e0 = sim.energy()
    scale = e0.rotational
    worst = 0.0
    both = 0
    tangential = 0.0
    for _ in range(200):
        sim.step(100)
        e = sim.energy()
        worst = max(worst, (e.total - e0.total) / scale)
        tangential = max(tangential, e.tangential)
        start, which, xi = sim._engine.segment_history()
        both += which.tolist() == [0, 1] and bool(np.all(np.any(xi != 0.0, axis=1)))
    e = sim.energy()
    print(f"{integrator}: max rise {worst:+.2e} of the initial spin energy, lost "
          f"{(e0.total - e.total) / scale:.3f} of it, both walls at {both} of 200 checks, "
          f"x = {sim.positions[0]}, v = {sim.velocities[0]}, w = {sim.angular_velocities[0]:.3e}, "
          f"slots {sim._engine.segment_slots}")
    assert worst < 1e-6
    assert (e0.total - e.total) / scale > 0.9
    assert abs(sim.angular_velocities[0]) < 0.05 * scene.angular_velocities[0]
    assert both == 200 and tangential > 0.0
    which = segmod.segment_contacts(sim.positions, scene.radii, 0.0, scene.segments)[1]
    assert which.tolist() == [0, 1]


def layered_floor_scene(integrator="symplectic-euler", kt=None, dt=5e-5):
    """Five overlapping segments along y = 0 with different extents (not in
    file order along x) and stiffnesses: a disc sliding and spinning along
    them touches one, then up to all five at once (more than the
    SEG_SLOTS_START slots the histories begin with), then fewer, meeting
    the rounded ends on the way."""
    r, m, K = 0.3, 1.0, 1e4
    spans = [(-0.25, 0.3), (-0.45, 0.05), (-0.1, 0.2), (-0.35, 0.15), (-0.2, 0.25)]
    segs = [[a, 0.0, b, 0.0, K * (1.0 + 0.1 * k)] for k, (a, b) in enumerate(spans)]
    y0 = r - m * G / segs[1][4]
    return pc.Scene(positions=[[-0.42, y0]], velocities=[[3.0, 0.0]], masses=[m], radii=[r],
                    dt=dt, steps=0, integrator=integrator, contact=pc.Contact(K, 5.0),
                    gravity=(0.0, -G), segments=segs, friction=pc.Friction(0.3, kt, 2.0),
                    angular_velocities=[4.0])


@pytest.mark.kernels
@pytest.mark.parametrize("kt", [None, pytest.param(1500.0, marks=pytest.mark.slow)])
def test_many_segment_contacts_are_the_python_record_bitwise(kt):
    """Explicit Euler, one step at a time: every segment contact's xi and the
    torque are laws.LinearHistoryTangential.step on the state before, with
    each segment's own KT (2/7 of its K, or the explicit KT for all), the
    contacts in file order; the slots grow when the disc touches more
    segments than they hold, and no history is lost."""
    scene = layered_floor_scene(kt=kt)
    seg = scene.segments
    kts = scene.friction.segment_stiffnesses(seg)
    assert kts.tolist() == ([kt] * 5 if kt is not None else (2.0 * seg[:, 4] / 7.0).tolist())
    mu, _, ct, _ = scene.friction.resolved(scene.contact)
    sim = pc.Simulation(scene, threads=1)
    assert sim._engine.segment_slots <= 2
    C, r = scene.contact.damping, scene.radii[0]
    grid = segmod.segment_grid(seg, r)
    law = [laws.LinearHistoryTangential(mu, kts[k], ct) for k in range(len(seg))]
    hist = {}
    most = 0
    fewer_after_most = 0
    compared = 0
    for _ in range(4000):
        x, v, w = sim.positions.copy(), sim.velocities[0].copy(), sim.angular_velocities[0]
        disc, which, delta, normal = segmod.segment_contacts(x, scene.radii, 0.0, seg, grid)
        sim.step(1)
        new = {}
        torque = 0.0
        for k, d, n in zip(which.tolist(), delta, normal):
            fn = seg[k, 4] * d - C * (v @ n)
            vc = np.array([v[0] + (r * w) * n[1], v[1] - (r * w) * n[0]])
            xi, ft = law[k].step(hist.get(k, np.zeros(2)), n, vc, fn, scene.dt)
            new[k] = xi
            torque = torque + -r * (n[0] * ft[1] - n[1] * ft[0])
        hist = new
        start, got, gxi = sim._engine.segment_history()
        assert got.tolist() == sorted(new)
        for k, xi in zip(got.tolist(), gxi):
            assert xi.tobytes() == new[k].tobytes(), (k, xi, new[k])
        if len(new):
            assert sim._engine.torques()[0] == torque
            compared += 1
        most = max(most, len(new))
        fewer_after_most += most == 5 and len(new) < 5
    print(f"KT {kt}: up to {most} contacts at once, slots {sim._engine.segment_slots}, "
          f"{compared} steps compared, {fewer_after_most} with fewer after, "
          f"x = {sim.positions[0, 0]:.3f}")
    assert most == 5 and sim._engine.segment_slots >= 5
    assert compared > 3000
    assert fewer_after_most > 100               # and contacts ended again


# --------------------------------------------------------------------------- determinism

def frictional_obstacles(n=1200, integrator="velocity-verlet", mu=0.4, seed=1):
    """test_segments' gas among 150 short segments and rounded points in a
    walled box (damping, gravity, every 7th disc fixed), with friction and
    spin, and four overlapping segments of staggered extents on the floor's
    line: a disc that lands there touches up to four segments and the
    floor at once (more than the slots the segment histories start with)."""
    base = _obstacle_scene(n, seed=seed, fixed_every=7).replace(integrator=integrator)
    side = base.walls.xmax
    floor = [[f * side, 0.0, (0.6 + f) * side, 0.0, 1e4 * (1 + f)] for f in (0.3, 0.0, 0.1, 0.2)]
    rng = np.random.default_rng(seed)
    return base.replace(friction=pc.Friction(mu), angular_velocities=rng.normal(size=n),
                        segments=np.concatenate([base.segments, floor]))


def _digest(scene, threads, steps=(200, 200, 200), general=False, **kw):
    sim = pc.Simulation(scene, threads=threads, **kw)
    if general:
        sim._engine.use_general_paths()
    h = hashlib.sha256()
    contacts = 0
    for k in steps:
        sim.step(k)
        e = sim.energy()
        for a in (sim.positions, sim.velocities, sim.angles, sim.angular_velocities,
                  np.array(e[:2] + e[3:])):
            h.update(np.ascontiguousarray(a).tobytes())
        if sim._engine.segment_history() is not None:
            start, which, xi = sim._engine.segment_history()
            h.update(start.tobytes() + which.tobytes() + xi.tobytes())
            contacts += len(which)
    return h.hexdigest(), contacts, sim


@pytest.mark.kernels
def test_segment_friction_bitwise_across_threads_reorders_and_rebuilds():
    """Discs with friction and spin among segments, box walls and fixed
    discs: 1, 2, 3, 4, 8 threads, reordering every build or never, the list
    rebuilt before every evaluation, the general paths: the same bits."""
    scene = frictional_obstacles()
    base, contacts, sim = _digest(scene, 1)
    assert contacts > 30 and sim.energy().tangential > 0.0
    start, which, xi = sim._engine.segment_history()
    assert np.diff(start).max() >= 3 and sim._engine.segment_slots >= 3     # grown
    digests = {t: _digest(scene, t)[0] for t in (2, 3, 4, 8)}
    digests["no-reorder"] = _digest(scene, 2, reorder_every=0)[0]
    digests["reorder-1-skin0"], _, sim_r = _digest(scene, 3, reorder_every=1, skin=0.0)
    digests["general"] = _digest(scene, 2, general=True)[0]
    assert set(digests.values()) == {base}, digests
    assert sim_r.timers()["reorders"] >= 500
    print(f"{contacts} segment contacts in the 3 samples, at most "
          f"{np.diff(start).max()} per disc, slots {sim._engine.segment_slots}; {sim.energy()}")


@pytest.mark.parametrize("integrator", EXPLICIT)
def test_mu_zero_with_segments_is_the_frictionless_engine_bitwise(integrator):
    plain = _obstacle_scene(1200, seed=4, fixed_every=9).replace(integrator=integrator)
    zero = plain.replace(friction=pc.Friction(0.0))
    assert plain.contact.damping > 0.0     # (damped velocity Verlet: F(x, v) opens a step)
    a, b = pc.Simulation(plain, threads=2), pc.Simulation(zero, threads=2)
    touched = 0
    for _ in range(3):
        a.step(400)
        b.step(400)
        assert a.positions.tobytes() == b.positions.tobytes()
        assert a.velocities.tobytes() == b.velocities.tobytes()
        ea, eb = a.energy(), b.energy()
        assert tuple(ea) == tuple(eb)
        assert eb.rotational == 0.0 and eb.tangential == 0.0
        touched += len(b._engine.segment_history()[1])
    assert touched > 10
    assert not np.any(b.angular_velocities)


# --------------------------------------------------------------------------- scene, generate, check

def test_friction_with_segments_loads_and_runs(tmp_path):
    text = ("pycollide 1\ndt 1e-4\nsteps 10\ngravity 0 -9.81\ncontact 1e4 2\n"
            "friction 0.5 800\nsegment -5 0 5 0 2e4\nsegment 5 0 5 5 2e4\n"
            "particles 1\n0 0.099 1 0 1 0.1 0 3\n")
    path = tmp_path / "f.txt"
    path.write_text(text)
    s = scenefile.load_scene(path)
    assert s.friction == pc.Friction(0.5, 800.0, None) and s.segments.shape == (2, 5)
    assert s.friction.segment_stiffnesses(s.segments).tolist() == [800.0, 800.0]
    assert pc.Friction(0.5).segment_stiffnesses(s.segments).tolist() == [2 * 2e4 / 7] * 2
    sim = pc.Simulation(s, threads=1)
    sim.step(10)
    assert sim.angular_velocities[0] != 3.0
    rep = check_scene(s)
    assert rep.format()


def test_generate_incline_with_friction_rolls():
    angle, mu = 20.0, 0.5
    s = generate.incline(n=2, angle=angle, friction=mu, steps=0)
    assert s.friction == pc.Friction(mu)
    rep = check_scene(s)
    assert rep.safe, rep.format()
    sim = pc.Simulation(s, threads=1)
    a = math.radians(angle)
    down = np.array([math.cos(a), -math.sin(a)])
    sim.step(int(round(0.5 / s.dt)))
    v0 = sim.velocities @ down
    sim.step(int(round(0.5 / s.dt)))
    acc = (sim.velocities @ down - v0) / 0.5
    want = 2.0 / 3.0 * 9.81 * math.sin(a)
    print(f"generated incline, MU {mu}: a = {acc.tolist()} (rolling {want:.5f})")
    assert acc == pytest.approx(np.full(2, want), rel=0.01)
    with pytest.raises(ValueError, match="friction"):
        generate.incline(friction=-1.0)


def test_generate_cli_incline_friction(tmp_path, capsys):
    from pycollide.cli import main
    out = tmp_path / "i.txt"
    assert main(["generate", "incline", "--n", "2", "--friction", "0.4", "--out", str(out)]) == 0
    text = out.read_text()
    assert "\nfriction 0.4\n" in text and "--friction 0.4" in text
    s = scenefile.load_scene(out)
    assert s.friction == pc.Friction(0.4) and s.segments is not None
    assert main(["generate", "two-body", "--friction", "0.4"]) == 2
    assert "--friction does not apply to 'two-body'" in capsys.readouterr().err


def test_check_takes_friction_with_segments():
    s = frictional_obstacles(n=300)
    rep = check_scene(s)
    assert rep.format()
    rep = check_scene(generate.hopper(n=50).replace(friction=pc.Friction(0.5, 100.0)))
    assert rep.format()
    assert check_scene(generate.incline(n=3, friction=0.5)).safe
