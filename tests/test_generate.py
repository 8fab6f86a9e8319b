"""Scene generators (pycollide.generate) and analytic solutions (pycollide.analysis.analytic).

The analytic solutions are checked against the docs/format.md section 2 force law itself:
finite differences of x(t) give v(t), of v(t) give F/m, energy is conserved
without damping, and an independent ODE integration (scipy) agrees.
"""
import argparse
import math
import os
import shlex

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial import cKDTree

import pycollide as pc
from pycollide.analysis import analytic
from pycollide import generate
from pycollide.cli import generate as generate_command
from pycollide.io.scenefile import format_scene

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def min_gap(scene):
    """Smallest surface gap d - r_i - r_j - H over all pairs (minimum image if periodic)."""
    box = None
    if scene.periodic is not None:
        assert scene.periodic.xmin == scene.periodic.ymin == 0.0
        box = scene.periodic.lengths
    tree = cKDTree(scene.positions, boxsize=box)
    pairs = tree.query_pairs(scene.max_reach + 1.0, output_type="ndarray")
    if len(pairs) == 0:
        return math.inf
    d = scene.positions[pairs[:, 0]] - scene.positions[pairs[:, 1]]
    if box is not None:
        d -= np.round(d / box) * box
    h = scene.contact.thickness if scene.contact is not None else 0.0
    return float((np.hypot(d[:, 0], d[:, 1]) - scene.radii[pairs].sum(axis=1) - h).min())


def same(a, b):
    return format_scene(a) == format_scene(b)


# --------------------------------------------------------------------------- gas

@pytest.mark.parametrize("n,phi", [(1000, 0.5), (400, 0.3), (37, 0.7), (2, 0.05), (5, 0.2),
                                   (999, 0.76), (1000, 0.86), (400, 0.85), (20000, 0.7)])
def test_gas_no_overlaps_and_area_fraction(n, phi):
    s = generate.gas(n=n, area_fraction=phi, seed=3)
    assert s.n == n
    L = s.periodic.lengths
    assert L[0] == L[1]
    assert n * math.pi * 0.25 / (L[0] * L[1]) == pytest.approx(phi, rel=1e-12)
    assert min_gap(s) > 0.0
    assert np.all((s.positions >= 0) & (s.positions < L[0]))
    assert s.integrator == "velocity-verlet" and s.contact == pc.Contact(1e3, 0.0, 0.0)


def test_gas_velocities():
    s = generate.gas(n=5000, seed=1)
    np.testing.assert_allclose(s.velocities.sum(axis=0), 0.0, atol=1e-9)
    assert np.mean(s.velocities ** 2) == pytest.approx(1.0, rel=1e-12)
    # Gaussian: kurtosis of each component near 3
    v = s.velocities[:, 0]
    assert np.mean(v ** 4) / np.mean(v ** 2) ** 2 == pytest.approx(3.0, abs=0.3)


def test_gas_deterministic():
    assert same(generate.gas(n=300, seed=5), generate.gas(n=300, seed=5))
    assert not same(generate.gas(n=300, seed=5), generate.gas(n=300, seed=6))
    assert same(generate.gas(n=300, seed=5, overlaps=True), generate.gas(n=300, seed=5, overlaps=True))


def test_gas_overlaps_uniform():
    s = generate.gas(n=2000, seed=0, overlaps=True)
    assert min_gap(s) < 0.0                      # the benchmark scene has overlaps
    L = s.periodic.xmax
    assert np.all((s.positions >= 0) & (s.positions < L))
    # roughly uniform: each quadrant holds about a quarter
    q = np.histogram2d(*s.positions.T, bins=2, range=[[0, L], [0, L]])[0]
    assert np.all(np.abs(q / s.n - 0.25) < 0.05)


def test_gas_fraction_too_high():
    with pytest.raises(ValueError, match="too high") as info:
        generate.gas(n=400, area_fraction=0.88)
    limit = float(str(info.value).split("must be below ")[1].split()[0])
    assert 0.85 < limit < 0.88
    assert min_gap(generate.gas(n=400, area_fraction=limit * 0.999)) > 0   # the limit is right
    generate.gas(n=400, area_fraction=0.88, overlaps=True)   # fine with overlaps


def test_gas_scales_to_a_million():
    s = generate.gas(n=10**6, seed=0)
    assert s.n == 10**6 and min_gap(s) > 0.0


# --------------------------------------------------------------------------- pile

@pytest.mark.parametrize("kw", [dict(), dict(n=200, seed=1), dict(n=37, closed_top=True),
                                dict(n=100, width=30.0, polydispersity=0.3)])
def test_pile(kw):
    s = generate.pile(**kw)
    n = kw.get("n", 500)
    p = kw.get("polydispersity", 0.1)
    assert s.n == n
    assert min_gap(s) > 0.0
    assert np.all((s.radii >= 0.5 * (1 - p)) & (s.radii <= 0.5 * (1 + p)))
    assert s.radii.std() > 0                                    # polydisperse
    np.testing.assert_allclose(s.masses, (s.radii / 0.5) ** 2)
    w = s.walls
    x, y, r = s.positions[:, 0], s.positions[:, 1], s.radii
    assert w.xmin == 0 and w.ymin == 0
    assert np.all((x - r > w.xmin) & (x + r < w.xmax) & (y - r > w.ymin) & (y + r < w.ymax))
    assert np.all(y - r > 2 * r.max())                          # they fall first
    assert math.isfinite(w.ymax) == bool(kw.get("closed_top"))
    assert s.gravity == (0.0, -9.81)
    assert not s.velocities.any()
    assert analytic.restitution(0.5, s.contact.stiffness, s.contact.damping) == pytest.approx(0.5)


def test_pile_deterministic():
    assert same(generate.pile(n=50, seed=2), generate.pile(n=50, seed=2))
    assert not same(generate.pile(n=50, seed=2), generate.pile(n=50, seed=3))


def test_pile_friction_adds_the_statement_only(tmp_path):
    """--friction MU is the friction statement and nothing else: the discs, walls and
    contact are bitwise those of the frictionless pile; KT and CT stay unwritten
    (the section 7 defaults) unless given, and survive a round trip through a file."""
    plain = generate.pile(n=60, seed=4)
    assert plain.friction is None
    rough = generate.pile(n=60, seed=4, friction=0.5)
    assert rough.friction == pc.Friction(0.5, None, None)
    assert format_scene(rough) == format_scene(plain.replace(friction=pc.Friction(0.5)))
    assert "\nfriction 0.5\n" in format_scene(rough)
    mu, kt, ct, wkt = rough.friction.resolved(rough.contact, rough.walls.stiffness)
    assert (kt, ct, wkt) == (2 * 1e5 / 7, rough.contact.damping / 2, 2 * 1e5 / 7)
    full = generate.pile(n=60, seed=4, friction=0.3, tangential_stiffness=2e4,
                         tangential_damping=1.5)
    assert full.friction == pc.Friction(0.3, 2e4, 1.5)
    assert "\nfriction 0.3 20000.0 1.5\n" in format_scene(full)
    (tmp_path / "full.txt").write_text(format_scene(full))
    assert pc.load_scene(tmp_path / "full.txt").friction == full.friction


@pytest.mark.parametrize("kw,match", [
    (dict(tangential_stiffness=1e4), "need friction"),
    (dict(tangential_damping=1.0), "need friction"),
    (dict(friction=0.5, tangential_damping=1.0), "needs tangential_stiffness"),
    (dict(friction=-0.1), "friction"),
    (dict(friction=0.5, integrator="implicit-euler"), "implicit-euler"),
])
@pytest.mark.parametrize("kind", ["pile", "hopper"])
def test_pile_friction_refusals(kw, match, kind):
    with pytest.raises((ValueError, pc.SceneError), match=match):
        generate.KINDS[kind](n=10, **kw)


def test_hopper_friction_adds_the_statement_only(tmp_path, capsys):
    """hopper --friction MU (KT, CT as pile's): the bed, funnel and floor are bitwise
    the frictionless hopper's; the frictional scene passes check and pours."""
    plain = generate.hopper(n=80, seed=2)
    rough = generate.hopper(n=80, seed=2, friction=0.5)
    assert format_scene(rough) == format_scene(plain.replace(friction=pc.Friction(0.5)))
    full = generate.hopper(n=80, seed=2, friction=0.4, tangential_stiffness=2e4,
                           tangential_damping=1.5)
    assert full.friction == pc.Friction(0.4, 2e4, 1.5)
    out = tmp_path / "h.txt"
    assert cli(["hopper", "--n", "80", "--seed", "2", "--friction", "0.5", "--out", str(out)]) == 0
    back = pc.load_scene(out)
    assert format_scene(back) == format_scene(rough)
    from pycollide.analysis.check import check_scene
    assert check_scene(back).safe
    sim = pc.Simulation(back, threads=1)
    sim.step(10000)
    assert sim.energy().rotational > 0.0 and np.isfinite(sim.positions).all()


def test_cli_pile_friction(tmp_path, capsys):
    out = tmp_path / "rough.txt"
    assert cli(["pile", "--n", "30", "--friction", "0.5", "--tangential-stiffness", "3e4",
                "--out", str(out)]) == 0
    text = out.read_text()
    assert text.splitlines()[0] == ("# made by: pycollide generate pile --n 30 --friction 0.5 "
                                    "--tangential-stiffness 30000.0")
    assert pc.load_scene(out).friction == pc.Friction(0.5, 3e4, None)
    assert text.endswith(format_scene(generate.pile(n=30, friction=0.5,
                                                    tangential_stiffness=3e4)))
    # the friction options are pile's only, and CT alone is refused in one line
    assert cli(["gas", "--friction", "0.5"]) == 2
    assert capsys.readouterr().err == "pycollide: error: --friction does not apply to 'gas'\n"
    assert cli(["pile", "--tangential-damping", "1", "--friction", "0.5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pycollide: error: generate pile: --tangential-damping needs "
                          "--tangential-stiffness") and err.count("\n") == 1


# --------------------------------------------------------------------------- two bodies

def two_body_energy(scene, pos, vel):
    m, k = scene.masses, scene.contact.stiffness
    d = np.hypot(*(pos[..., 1, :] - pos[..., 0, :]).T).T
    delta = np.maximum(scene.radii.sum() + scene.contact.thickness - d, 0.0)
    return 0.5 * (m * (vel ** 2).sum(axis=-1)).sum(axis=-1) + 0.5 * k * delta ** 2


TWO_BODY = [dict(), dict(v=3.0, stiffness=1e5), dict(mass2=3.0, radius2=0.2),
            dict(thickness=0.1), dict(damping=20.0), dict(damping=100.0, mass2=0.5)]


@pytest.mark.parametrize("kw", TWO_BODY)
def test_two_body_scene(kw):
    s = generate.two_body(**kw)
    reach = s.radii.sum() + s.contact.thickness
    d0 = s.positions[1, 0] - s.positions[0, 0]
    assert d0 > reach                                           # start apart
    assert s.velocities[0, 0] > 0 > s.velocities[1, 0]          # head-on along x
    assert s.gravity is s.walls is s.periodic is None
    pos, vel = analytic.two_body(s, s.dt * s.steps)
    assert pos[1, 0] - pos[0, 0] > reach                        # apart again at the end
    assert vel[1, 0] - vel[0, 0] > 0                            # and separating


@pytest.mark.parametrize("kw", TWO_BODY)
def test_two_body_analytic_obeys_force_law(kw):
    s = generate.two_body(**kw)
    k, c, h = s.contact
    m = s.masses
    t = np.linspace(0.0, s.dt * s.steps, 40001)
    pos, vel = analytic.two_body(s, t)
    assert pos.shape == (t.size, 2, 2) and vel.shape == (t.size, 2, 2)
    np.testing.assert_array_equal(pos[0], s.positions)
    np.testing.assert_array_equal(vel[0], s.velocities)
    # momentum is conserved always
    p = (m[:, None] * vel).sum(axis=1)
    np.testing.assert_allclose(p - p[0], 0.0, atol=1e-12)
    # v = dx/dt and m a = F (docs/format.md section 2), by central differences
    dt = t[1] - t[0]
    x1, v1 = pos[1:-1], vel[1:-1]
    n = x1[:, 0] - x1[:, 1]
    d = np.linalg.norm(n, axis=-1, keepdims=True)
    delta = s.radii.sum() + h - d
    u = n / d
    f0 = np.where(delta > 0, k * delta * u - c * ((v1[:, 0] - v1[:, 1]) * u).sum(-1, keepdims=True) * u, 0)
    # the acceleration jumps where damped contacts start/end: skip samples next to those
    inside = delta[:, 0] > 0
    smooth = np.ones_like(inside)
    for edge in np.flatnonzero(np.diff(inside.astype(int))) + 1:
        smooth[max(edge - 2, 0):edge + 2] = False
    np.testing.assert_allclose(((pos[2:] - pos[:-2]) / (2 * dt))[smooth], v1[smooth],
                               atol=1e-5 * kw.get("v", 1))
    acc = (vel[2:] - vel[:-2]) / (2 * dt)
    scale = np.abs(f0).max()
    np.testing.assert_allclose(m[0] * acc[smooth, 0], f0[smooth], atol=1e-3 * scale)
    np.testing.assert_allclose(m[1] * acc[smooth, 1], -f0[smooth], atol=1e-3 * scale)
    # undamped: energy conserved; damped: energy never increases
    e = two_body_energy(s, pos, vel)
    if c == 0:
        np.testing.assert_allclose(e / e[0], 1.0, rtol=1e-12)
    else:
        assert np.all(np.diff(e) <= 1e-12 * e[0])


@pytest.mark.parametrize("kw", TWO_BODY)
def test_two_body_duration_and_restitution(kw):
    s = generate.two_body(**kw)
    k, c, h = s.contact
    m_eff = analytic.effective_mass(*s.masses)
    tc = analytic.contact_duration(m_eff, k, c)
    if c == 0:
        assert tc == pytest.approx(math.pi * math.sqrt(m_eff / k), rel=1e-14)
    t = np.linspace(0, s.dt * s.steps, 200001)
    pos, vel = analytic.two_body(s, t)
    delta = s.radii.sum() + h - (pos[:, 1, 0] - pos[:, 0, 0])
    assert np.count_nonzero(delta > 0) * (t[1] - t[0]) == pytest.approx(tc, abs=2 * (t[1] - t[0]))
    u0 = s.velocities[1, 0] - s.velocities[0, 0]
    u1 = vel[-1, 1, 0] - vel[-1, 0, 0]
    z = analytic.damping_ratio(m_eff, k, c)
    assert -u1 / u0 == pytest.approx(math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-12)
    assert -u1 / u0 == pytest.approx(analytic.restitution(m_eff, k, c), rel=1e-12)


def test_two_body_matches_ode_integration():
    s = generate.two_body(damping=15.0, mass2=2.0, thickness=0.05)
    k, c, h = s.contact
    m = s.masses
    reach = s.radii.sum() + h

    def rhs(_, y):
        x0, x1, v0, v1 = y
        delta = reach - (x1 - x0)
        f = k * delta - c * (v0 - v1) * -1.0 if delta > 0 else 0.0   # force on disc 1 along +x
        return [v0, v1, -f / m[0], f / m[1]]

    t_end = s.dt * s.steps
    sol = solve_ivp(rhs, (0, t_end), [s.positions[0, 0], s.positions[1, 0], s.velocities[0, 0],
                                      s.velocities[1, 0]], rtol=1e-11, atol=1e-13, max_step=s.dt)
    pos, vel = analytic.two_body(s, t_end)
    np.testing.assert_allclose([pos[0, 0], pos[1, 0], vel[0, 0], vel[1, 0]], sol.y[:, -1],
                               rtol=1e-6, atol=1e-8)


def test_two_body_fixed_disc_is_a_wall():
    s = generate.two_body()
    s = s.replace(velocities=[[1.0, 0.0], [0.0, 0.0]], fixed=[False, True])
    t = np.linspace(0, 2.0, 20001)
    pos, vel = analytic.two_body(s, t)
    assert np.all(pos[:, 1] == s.positions[1]) and not vel[:, 1].any()
    delta = 1.0 - (pos[:, 1, 0] - pos[:, 0, 0])
    assert np.count_nonzero(delta > 0) * 1e-4 == pytest.approx(
        analytic.contact_duration(1.0, 1e4), abs=2e-4)              # m_eff = m of the free disc
    assert vel[-1, 0, 0] == pytest.approx(-1.0, rel=1e-12)


def test_two_body_starting_in_contact_and_oblique_line():
    # already overlapping at t = 0, line of centres along (3, 4)/5, moving centre of mass
    e = np.array([0.6, 0.8])
    s = pc.Scene(positions=[[0, 0], 0.9 * e], velocities=[-0.2 * e + [0.3, -0.4], 0.1 * e + [0.3, -0.4]],
                 masses=[1, 2], radii=[0.5, 0.5], dt=1e-4, steps=1, contact=pc.Contact(1e3))
    t = np.linspace(0, 1.0, 100001)
    pos, vel = analytic.two_body(s, t)
    e0 = two_body_energy(s, pos, vel)
    np.testing.assert_allclose(e0 / e0[0], 1.0, rtol=1e-12)
    d = pos[:, 1] - pos[:, 0]
    np.testing.assert_allclose(d / np.linalg.norm(d, axis=1, keepdims=True), np.broadcast_to(e, d.shape), atol=1e-12)
    assert np.linalg.norm(d[-1]) > 1.0                              # separated


def test_two_body_rejects_what_it_cannot_do():
    s = generate.two_body()
    with pytest.raises(ValueError, match="head-on"):
        analytic.two_body(s.replace(velocities=[[1, 0.1], [-1, 0]]), 1.0)
    with pytest.raises(ValueError, match="overdamped"):
        analytic.two_body(s.replace(contact=pc.Contact(1e4, 1e3)), 1.0)
    with pytest.raises(ValueError, match="gravity"):
        analytic.two_body(s.replace(gravity=(0, -1)), 1.0)
    with pytest.raises(ValueError, match="overdamped"):
        generate.two_body(damping=1e3)


def test_damping_for_restitution_inverts():
    for e in (0.05, 0.5, 0.9, 1.0):
        c = analytic.damping_for_restitution(e, 0.7, 3e4)
        assert analytic.restitution(0.7, 3e4, c) == pytest.approx(e, rel=1e-12)


# --------------------------------------------------------------------------- ballistic

def test_ballistic():
    rng = np.random.default_rng(0)
    x0, v0 = rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    fixed = np.array([0, 1, 0, 0, 0], bool)
    s = pc.Scene(positions=x0, velocities=v0, masses=np.ones(5), radii=np.ones(5) * 0.1, dt=1e-3,
                 steps=10, gravity=(0.5, -9.81), fixed=fixed)
    t = np.array([0.0, 0.3, 1.7])
    pos, vel = analytic.ballistic(s, t)
    assert pos.shape == (3, 5, 2)
    g = np.array([0.5, -9.81])
    np.testing.assert_allclose(pos[2, 0], x0[0] + v0[0] * 1.7 + 0.5 * g * 1.7 ** 2, rtol=1e-14)
    np.testing.assert_allclose(vel[2, 0], v0[0] + g * 1.7, rtol=1e-14)
    assert np.all(pos[:, 1] == x0[1]) and np.all(vel[:, 1] == v0[1])
    # explicit parameters, no gravity, scalar t
    p, v = analytic.ballistic(positions=x0, velocities=v0, t=2.0)
    assert p.shape == (5, 2)
    np.testing.assert_allclose(p, x0 + 2 * v0)


# --------------------------------------------------------------------------- resting disc

@pytest.mark.parametrize("kw", [dict(), dict(amplitude=-0.9), dict(amplitude=0.99, mass=2.0),
                                dict(damping=3.0), dict(wall_stiffness=1e6, gravity=1.0)])
def test_rest_stays_in_contact_and_oscillates(kw):
    s = generate.rest(**kw)
    assert s.n == 1 and s.walls.xmin == -math.inf and s.walls.xmax == math.inf
    assert (s.contact is None) == (kw.get("damping", 0) == 0)
    m, k, g, r = s.masses[0], s.walls.stiffness, -s.gravity[1], s.radii[0]
    y_eq = analytic.rest_equilibrium(s)[0]
    assert y_eq == pytest.approx(s.walls.ymin + r - m * g / k, rel=1e-15)
    period = analytic.rest_period(m, k)
    assert period == 2 * math.pi * math.sqrt(m / k)
    t = np.linspace(0, 50 * period, 200001)
    pos, vel = analytic.rest(s, t)
    overlap = s.walls.ymin + r - pos[:, 0, 1]
    assert overlap[0] > 0 and overlap.min() > 0                 # never leaves the floor
    assert np.all(pos[:, 0, 0] == 0.0) and not vel[:, 0, 0].any()
    c = s.contact.damping if s.contact else 0.0
    # m y'' = -m g + K delta - C v (docs/format.md section 2, floor normal +y)
    dt = t[1] - t[0]
    acc = (vel[2:, 0, 1] - vel[:-2, 0, 1]) / (2 * dt)
    force = -m * g + k * overlap[1:-1] - c * vel[1:-1, 0, 1]
    np.testing.assert_allclose(m * acc, force, atol=1e-4 * m * g)
    if c == 0:
        e = 0.5 * m * vel[:, 0, 1] ** 2 + 0.5 * k * overlap ** 2 + m * g * pos[:, 0, 1]
        np.testing.assert_allclose(e / e[0], 1.0, rtol=1e-13)
        # periodic with the stated period
        p1, v1 = analytic.rest(s, period)
        np.testing.assert_allclose(p1, s.positions, rtol=1e-12)


def test_rest_defaults_time_step_and_length():
    s = generate.rest(periods=4)
    period = analytic.rest_period(1.0, 1e4)
    assert s.dt == pytest.approx(period / 200) and s.steps == 800


def test_rest_rejects_lift_off():
    with pytest.raises(ValueError, match="amplitude"):
        generate.rest(amplitude=1.0)
    s = generate.rest()
    with pytest.raises(ValueError, match="leave the floor"):
        analytic.rest(s.replace(velocities=[[0.0, 1.0]]), 1.0)


# --------------------------------------------------------------------------- command line

def cli(argv):
    parser = argparse.ArgumentParser(prog="pycollide generate")
    generate_command.add_arguments(parser)
    return generate_command.run(parser.parse_args(argv))


def test_cli_writes_file_and_refuses_overwrite(tmp_path, capsys):
    out = tmp_path / "gas.txt"
    assert cli(["gas", "--n", "50", "--seed", "4", "--area-fraction", "0.3", "--out", str(out)]) == 0
    s = pc.load_scene(out)
    assert same(s, generate.gas(n=50, seed=4, area_fraction=0.3))
    assert out.read_text().startswith(
        "# made by: pycollide generate gas --n 50 --seed 4 --area-fraction 0.3\n")
    before = out.read_text()
    assert cli(["gas", "--n", "60", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (f"pycollide: error: scene file {str(out)!r} already exists "
                   "(use --overwrite to replace it)\n")
    assert out.read_text() == before
    assert cli(["gas", "--n", "60", "--out", str(out), "--overwrite"]) == 0
    assert pc.load_scene(out).n == 60
    assert sorted(os.listdir(tmp_path)) == ["gas.txt"]


def test_cli_stdout(capsys):
    assert cli(["two-body", "--v", "2", "--stiffness", "1e5", "--integrator", "symplectic-euler"]) == 0
    text = capsys.readouterr().out
    # options in a canonical order, whatever order they were given in
    assert text.splitlines()[0] == ("# made by: pycollide generate two-body --stiffness 100000.0 "
                                    "--v 2.0 --integrator symplectic-euler")
    assert text.endswith(format_scene(generate.two_body(v=2, stiffness=1e5,
                                                        integrator="symplectic-euler")))


@pytest.mark.parametrize("kind", list(generate.KINDS))
def test_cli_every_kind(tmp_path, kind):
    out = tmp_path / "s.txt"
    extra = ["--n", "20"] if kind in ("gas", "pile", "hopper") else []
    assert cli([kind, "--out", str(out), "--dt", "1e-4", "--steps", "7"] + extra) == 0
    s = pc.load_scene(out)
    assert (s.dt, s.steps) == (1e-4, 7)


def test_cli_bad_parameters(capsys):
    assert cli(["two-body", "--n", "5"]) == 2
    assert capsys.readouterr().err == "pycollide: error: --n does not apply to 'two-body'\n"
    assert cli(["gas", "--area-fraction", "0.95"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pycollide: error: generate gas: --area-fraction 0.95 is too high")
    assert err.count("\n") == 1


@pytest.mark.parametrize("argv, says", [
    (["incline", "--wall-stiffness", "0"], "--wall-stiffness must be a finite number > 0"),
    (["rest", "--wall-stiffness", "0"], "--wall-stiffness must be a finite number > 0"),
    (["hopper", "--opening", "1e20"], "lattice spacings"),
    (["hopper", "--opening", "inf"], "--opening must be a finite number > 0"),
    (["hopper", "--radius", "inf"], "--radius must be a finite number > 0"),
    (["incline", "--length", "inf"], "--length must be a finite number > 0"),
    (["incline", "--mass", "-1"], "--mass must be a finite number > 0"),
    (["gas", "--radius", "inf"], "--radius must be a finite number > 0"),
    (["pile", "--stiffness", "nan"], "--stiffness must be a finite number > 0"),
    (["two-body", "--mass", "0"], "--mass must be a finite number > 0"),
])
def test_cli_sizes_masses_and_stiffnesses_must_be_positive(argv, says, capsys, tmp_path):
    """One line and exit 2 for a size, mass or stiffness that is not a finite positive
    number (no ZeroDivisionError or OverflowError from deep in a generator), naming
    the option as the command line spells it, and no file written."""
    out = tmp_path / "s.txt"
    assert cli(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1 and "Traceback" not in err
    assert "_" not in err.split(": ", 2)[2]
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["gas.txt", "pile.txt", "hopper.txt"])
def test_examples_are_reproducible(name):
    path = os.path.join(REPO, "examples", name)
    text = open(path).read()
    first = text.splitlines()[0]
    prefix = "# made by: pycollide generate "
    assert first.startswith(prefix)
    parser = argparse.ArgumentParser()
    generate_command.add_arguments(parser)
    args = parser.parse_args(shlex.split(first[len(prefix):]))
    kwargs = {k: v for k, v in vars(args).items()
              if v is not None and k not in ("kind", "out", "overwrite")}
    scene = generate.KINDS[args.kind](**kwargs)
    assert text == format_scene(scene, comment=first[2:])
    loaded = pc.load_scene(path)
    assert min_gap(loaded) > 0.0
    assert 150 <= loaded.n <= 500 and loaded.integrator == "velocity-verlet"


def test_cli_option_table_names_each_option_once():
    # a repeated key in the _OPTIONS literal silently drops the first entry's help
    import ast
    import pathlib

    import pycollide.cli.generate as cg

    tree = ast.parse(pathlib.Path(cg.__file__).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_OPTIONS"
                                                for t in node.targets):
            keys = [k.value for k in node.value.keys]
            assert len(keys) == len(set(keys)), sorted(k for k in keys if keys.count(k) > 1)
            assert "pile" in cg._OPTIONS["friction"][2] and "incline" in cg._OPTIONS["friction"][2]
            return
    raise AssertionError("no _OPTIONS table in cli/generate.py")


@pytest.mark.parametrize("kw", [dict(), dict(polydispersity=0.4), dict(polydispersity=0.75),
                                dict(polydispersity=0.6, friction=0.5), dict(radius=0.01),
                                dict(radius=100.0, friction=0.5), dict(mass=1e-3),
                                dict(mass=1e3, polydispersity=0.5)])
def test_hopper_defaults_give_a_scene_check_calls_safe(kw):
    """hopper's stiffness, dt and steps (when not given) follow its fall, its spread of
    radii, its masses and size: check calls each SAFE with no problem; the default
    bed keeps 1e5 N/m, 2e-4 s and 20,000 steps."""
    from pycollide.analysis.check import check_scene

    scene = generate.hopper(n=400, seed=1, **kw)
    rep = check_scene(scene)
    assert rep.safe and not rep.problems, rep.format()
    if not kw:
        assert (scene.contact.stiffness, scene.dt, scene.steps) == (1e5, 2e-4, 20000)
    # what is given is kept
    given = generate.hopper(n=400, seed=1, stiffness=3e5, dt=1e-4, steps=7, **kw)
    assert (given.contact.stiffness, given.dt, given.steps) == (3e5, 1e-4, 7)


def test_a_wide_spread_hopper_runs_to_its_end(tmp_path):
    """generate hopper --polydispersity 0.6 --friction 0.5 (dt 4.1e-5 s, 97,455 steps
    for its 4 s): the run stays finite and the discs drain through the opening."""
    out = tmp_path / "h.txt"
    assert cli(["hopper", "--n", "150", "--polydispersity", "0.6", "--friction", "0.5",
                "--out", str(out)]) == 0
    scene = pc.load_scene(out)
    assert scene.steps < 200_000
    sim = pc.Simulation(scene, threads=2)
    sim.step(scene.steps)
    assert np.isfinite(sim.positions).all()
    y0 = float(scene.segments[0, 3])
    assert np.count_nonzero(sim.positions[:, 1] < y0) > 10
