"""Segment walls (docs/format.md sections 1, 2 and 7): the statement, the
contact geometry, the force against box walls and fixed discs, energy,
determinism, the grid, check and the generators.

Run: PYTHONPATH=. python -m pytest tests/test_segments.py -q
"""
import hashlib
import math

import numpy as np
import pytest

import pycollide as pc
from pycollide import generate
from pycollide.analysis.check import check_scene
from pycollide.core import segments as segmod
from pycollide.io import scenefile
from pycollide.scene import SceneError

H = "pycollide 1\ndt 1e-3\nsteps 10\n"          # lines 1-3
P1 = "particles 1\n0 0.5 0 0 1 0.5\n"

# --------------------------------------------------------------------------- the statement

BAD = [
    ("k-zero", H + "segment 0 0 1 0 0\n" + P1, 4, ["segment 0", "K", "> 0", "0.0"]),
    ("k-negative", H + "segment 0 0 1 0 1\nsegment 0 0 1 0 -5\n" + P1, 5,
     ["segment 1", "K", "-5.0"]),
    ("nan", H + "segment 0 nan 1 0 1\n" + P1, 4, ["segment 0", "finite"]),
    ("inf", H + "segment 0 0 inf 0 1\n" + P1, 4, ["segment 0", "finite"]),
    ("k-inf", H + "segment 0 0 1 0 inf\n" + P1, 4, ["segment 0", "finite"]),
    ("arity-4", H + "segment 0 0 1 0\n" + P1, 4, ["'segment' takes 5", "X1 Y1 X2 Y2 K", "got 4"]),
    ("arity-6", H + "segment 0 0 1 0 1 1\n" + P1, 4, ["'segment' takes 5", "got 6"]),
    ("not-a-number", H + "segment 0 0 one 0 1\n" + P1, 4, ["'segment'", "X2", "'one'"]),
    ("after-particles", H + P1 + "segment 0 0 1 0 1\n", 6, ["'segment'", "last statement"]),
    ("with-periodic", H + "periodic -5 -5 5 5\nsegment 0 0 1 0 1\n" + P1, 5,
     ["'segment' and 'periodic'", "line 4"]),
    ("periodic-after", H + "segment 0 0 1 0 1\nperiodic -5 -5 5 5\n" + P1, 5,
     ["'segment' and 'periodic'", "line 4"]),
    ("implicit-euler", H + "integrator implicit-euler\nsegment 0 0 1 0 1\n" + P1, 5,
     ["implicit-euler", "symplectic-euler"]),
    ("huge-length", H + "segment 0 0 1 0 1\nsegment -1e200 0 1e200 0 1\n" + P1, 5,
     ["segment 1", "squared length", "float64", "1.3e154"]),
    ("huge-span", H + "segment -1e308 0 -1e308 0 1\nsegment 1e308 0 1e308 0 1\n" + P1, 4,
     ["span", "float64", "8e307"]),
]


@pytest.mark.parametrize("text,line,words", [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_segment_lines_name_the_line(tmp_path, text, line, words):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(SceneError) as e:
        scenefile.load_scene(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}:{line}: "), msg
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_segments_parse_in_file_order_and_round_trip(tmp_path):
    text = (H + "contact 1e4 0.5 0.01\nsegment -1 0 1 0 1e4\n"
            "segment 0.1 0.2 0.1 0.2 2e4   # a rounded point\nsegment 3 3 -2 1.5 7\n" + P1)
    path = tmp_path / "s.txt"
    path.write_text(text)
    s = scenefile.load_scene(path)
    assert s.segments.dtype == np.float64 and s.segments.shape == (3, 5)
    assert s.segments.tolist() == [[-1, 0, 1, 0, 1e4], [0.1, 0.2, 0.1, 0.2, 2e4],
                                   [3, 3, -2, 1.5, 7]]
    out = tmp_path / "copy.txt"
    pc.write_scene(s, out)
    back = scenefile.load_scene(out)
    assert back.segments.tobytes() == s.segments.tobytes()
    assert out.read_text().count("\nsegment ") == 3


def test_scene_without_segments_writes_none():
    s = pc.Scene(positions=[[0, 0]], velocities=[[0, 0]], masses=[1], radii=[1], dt=1, steps=1,
                 segments=np.zeros((0, 5)))
    assert s.segments is None
    assert "segment" not in scenefile.format_scene(s)


@pytest.mark.parametrize("value,words", [
    ([[0, 0, 1, 0]], ["segments", "(N, 5)"]),
    ([[0, 0, 1, 0, -1]], ["segment 0", "K"]),
    ([["a", 0, 1, 0, 1]], ["segments", "real numbers"]),
])
def test_bad_segments_in_python(value, words):
    with pytest.raises(SceneError) as e:
        pc.Scene(positions=[[0, 0]], velocities=[[0, 0]], masses=[1], radii=[1], dt=1, steps=1,
                 segments=value)
    for w in words:
        assert w in str(e.value)


def test_implicit_override_is_refused():
    s = pc.Scene(positions=[[0, 1]], velocities=[[0, 0]], masses=[1], radii=[0.5], dt=1e-3,
                 steps=1, segments=[[-1, 0, 1, 0, 1e3]])
    with pytest.raises(SceneError, match="implicit-euler"):
        s.replace(integrator="implicit-euler")


# --------------------------------------------------------------------------- physics

def _one_disc(pos, vel, radius=0.5, **kw):
    base = dict(positions=[pos], velocities=[vel], masses=[1.0], radii=[radius], dt=1e-4,
                steps=0, integrator="velocity-verlet")
    base.update(kw)
    return pc.Scene(**base)


@pytest.mark.kernels
@pytest.mark.parametrize("damping", [0.0, 20.0])
def test_bounce_on_a_horizontal_segment_is_the_floor_wall_bounce(damping):
    """y bitwise the box floor's (the distance to a horizontal segment is |dy|
    exactly: sqrt of a square); x moves by rounding only (the closest point
    x1 + t ex is x to an ulp, so n_x ~ 1e-16)."""
    kw = dict(gravity=(0.0, -9.81), contact=pc.Contact(1e4, damping, 0.01))
    wall = _one_disc([0.3, 1.0], [0.0, 0.0], walls=pc.Walls(-math.inf, 0.0, math.inf, math.inf,
                                                            1e5), **kw)
    seg = _one_disc([0.3, 1.0], [0.0, 0.0], segments=[[-3.0, 0.0, 3.0, 0.0, 1e5]], **kw)
    a, b = pc.Simulation(wall, threads=1), pc.Simulation(seg, threads=1)
    bounced = 0
    for _ in range(40):
        a.step(500)
        b.step(500)
        assert a.positions[0, 1] == b.positions[0, 1]
        assert a.velocities[0, 1] == b.velocities[0, 1]
        assert abs(b.positions[0, 0] - 0.3) < 1e-12
        ea, eb = a.energy(), b.energy()
        assert ea.potential == pytest.approx(eb.potential, rel=1e-12, abs=1e-12)
        bounced += b.velocities[0, 1] > 0
    assert bounced > 3      # it did bounce


@pytest.mark.kernels
@pytest.mark.parametrize("offset", [0.0, 0.3, -0.2])
def test_rounded_end_is_a_fixed_point_obstacle(offset):
    """Hitting a segment's end equals hitting a fixed disc centred on the end
    (the same reach r_i + r_j + H, the normal along the centre-to-end
    direction): bitwise, head-on and oblique."""
    end = np.array([1.0, 0.0])
    start = [2.5, offset]
    kw = dict(contact=pc.Contact(1e4, 0.0, 0.0), dt=1e-4, steps=0, integrator="velocity-verlet")
    seg = pc.Scene(positions=[start], velocities=[[-1.0, 0.0]], masses=[1.0], radii=[0.5],
                   segments=[[-1.0, 0.0, 1.0, 0.0, 1e4]], **kw)
    obst = pc.Scene(positions=[start, end], velocities=[[-1.0, 0.0], [0, 0]], masses=[1.0, 1.0],
                    radii=[0.25, 0.25], fixed=[False, True], **kw)
    a, b = pc.Simulation(seg, threads=1), pc.Simulation(obst, threads=1)
    touched = False
    for _ in range(40):
        a.step(500)
        b.step(500)
        assert a.positions[0].tobytes() == b.positions[0].tobytes()
        assert a.velocities[0].tobytes() == b.velocities[0].tobytes()
        disc, which, delta, normal = segmod.segment_contacts(a.positions, [0.5], 0.0,
                                                             seg.segments)
        if len(disc):
            touched = True
            d = a.positions[0] - end
            assert np.allclose(normal[0], d / np.hypot(*d), rtol=0, atol=1e-15)
    assert touched
    v = a.velocities[0]
    # elastic: the speed is kept (to velocity Verlet's O((omega dt)^2) = 1e-4
    # collision error); head-on it comes straight back
    assert np.hypot(*v) == pytest.approx(1.0, rel=1e-4)
    if offset == 0.0:
        assert v[0] == pytest.approx(1.0, rel=1e-4) and abs(v[1]) < 1e-12
    else:
        assert math.copysign(1.0, v[1]) == math.copysign(1.0, offset)   # deflected away


@pytest.mark.kernels
def test_centre_on_the_segment_gets_the_left_normal():
    seg = np.array([[0.0, 0.0, 2.0, 2.0, 1e3]])
    disc, which, delta, n = segmod.segment_contacts([[1.0, 1.0]], [0.5], 0.0, seg)
    assert n[0].tolist() == pytest.approx([-math.sqrt(0.5), math.sqrt(0.5)])
    s = _one_disc([1.0, 1.0], [0.0, 0.0], segments=seg)
    sim = pc.Simulation(s, threads=1)
    sim.step(1)
    v = sim.velocities[0]
    assert v[0] < 0 < v[1] and v[0] == pytest.approx(-v[1])
    # a rounded point pushes +y
    disc, which, delta, n = segmod.segment_contacts([[3.0, 3.0]], [0.5], 0.0,
                                                    [[3.0, 3.0, 3.0, 3.0, 1.0]])
    assert n[0].tolist() == [0.0, 1.0] and delta[0] == 0.5


def _valley_scene(damping=0.0, dt=1e-4):
    # a V of two segments, a zero-length one as a peg, one disc thrown in, gravity
    return pc.Scene(positions=[[-1.2, 2.0]], velocities=[[1.5, 0.0]], masses=[1.0],
                    radii=[0.3], dt=dt, steps=0, integrator="velocity-verlet",
                    gravity=(0.0, -9.81), contact=pc.Contact(1e4, damping, 0.0),
                    segments=[[-3.0, 3.0, 0.0, 0.0, 2e4], [0.0, 0.0, 3.0, 3.0, 5e4],
                              [0.9, 1.6, 0.9, 1.6, 3e4]])


@pytest.mark.kernels
def test_energy_is_conserved_without_damping():
    sim = pc.Simulation(_valley_scene(), threads=1)
    e0 = sim.energy().total
    worst, touches = 0.0, 0
    for _ in range(1000):
        sim.step(40)
        e = sim.energy()
        worst = max(worst, abs(e.total - e0) / abs(e0))
        touches += e.max_overlap > 0
    print(f"valley, 4 s, dt = 1e-4: max relative energy error {worst:.2e}, "
          f"{touches} of 1000 samples in contact")
    assert touches > 20
    assert worst < 1e-4


@pytest.mark.kernels
def test_damping_dissipates_energy():
    sim = pc.Simulation(_valley_scene(damping=50.0), threads=1)
    e0 = sim.energy().total
    sim.step(40000)
    assert sim.energy().total < 0.5 * e0


@pytest.mark.kernels
def test_energy_is_the_reference_spring_energy():
    """The kernel's segment energy is sum K delta^2 / 2 over the contacts that
    segment_contacts finds."""
    scene = _obstacle_scene(400, seed=3)
    sim = pc.Simulation(scene.replace(contact=None, gravity=None, walls=None), threads=1)
    sim.step(200)
    disc, which, delta, _ = segmod.segment_contacts(sim.positions, scene.radii, 0.0,
                                                    scene.segments)
    assert len(disc) > 5
    want = float(np.sum(0.5 * scene.segments[which, 4] * delta ** 2))
    assert sim.energy().potential == pytest.approx(want, rel=1e-12)


# --------------------------------------------------------------------------- determinism

def _obstacle_scene(n, seed=0, fixed_every=0):
    """n discs in a walled box among 150 random short segments (and rounded
    points), none touching at the start, random velocities, gravity, damping."""
    rng = np.random.default_rng(seed)
    side = 1.3 * math.sqrt(n) + 4.0
    a = rng.uniform(1.0, side - 1.0, size=(150, 2))
    ang = rng.uniform(0, 2 * math.pi, size=150)
    ln = rng.uniform(0.0, 3.0, size=150)
    ln[::10] = 0.0
    b = a + ln[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    segs = np.column_stack([a, b, rng.uniform(5e3, 2e4, size=150)])
    g = np.arange(0.6, side - 0.6, 1.15)
    sites = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    disc, _, _, _ = segmod.segment_contacts(sites, np.full(len(sites), 0.5), 0.0, segs)
    free = np.setdiff1d(np.arange(len(sites)), disc)
    pos = sites[rng.permutation(free)[:n]]
    assert len(pos) == n
    fixed = np.zeros(n, dtype=bool)
    if fixed_every:
        fixed[::fixed_every] = True
    return pc.Scene(positions=pos, velocities=rng.normal(0, 2.0, size=(n, 2)),
                    masses=rng.uniform(0.8, 1.2, size=n), radii=np.full(n, 0.5), fixed=fixed,
                    dt=1e-3, steps=0, integrator="symplectic-euler", gravity=(0.0, -3.0),
                    contact=pc.Contact(1e4, 2.0, 0.0), walls=pc.Walls(0, 0, side, side, 1e4),
                    segments=segs)


def _digest(scene, threads, reorder_every=8, general=False, integrator=None):
    if integrator is not None:
        scene = scene.replace(integrator=integrator)
    sim = pc.Simulation(scene, threads=threads, reorder_every=reorder_every)
    if general:
        sim._engine.use_general_paths()
    h = hashlib.sha256()
    seg_contacts = 0
    for _ in range(3):
        sim.step(100)
        e = sim.energy()
        h.update(sim.positions.tobytes())
        h.update(sim.velocities.tobytes())
        h.update(np.array([e.kinetic, e.potential, e.contacts, e.max_overlap]).tobytes())
        seg_contacts += len(segmod.segment_contacts(sim.positions, scene.radii, 0.0,
                                                    scene.segments)[0])
    return h.hexdigest(), seg_contacts


@pytest.mark.kernels
@pytest.mark.parametrize("integrator", ["symplectic-euler", "velocity-verlet"])
def test_threads_reorder_and_paths_bitwise(integrator):
    scene = _obstacle_scene(1500, fixed_every=0)
    base, seg_contacts = _digest(scene, 1, integrator=integrator)
    assert seg_contacts > 30           # the segments are hit during the run
    for t in (2, 3, 4, 8):
        assert _digest(scene, t, integrator=integrator)[0] == base, t
    assert _digest(scene, 3, reorder_every=0, integrator=integrator)[0] == base
    assert _digest(scene, 2, general=True, integrator=integrator)[0] == base


@pytest.mark.kernels
def test_threads_bitwise_with_fixed_discs():
    scene = _obstacle_scene(1200, seed=5, fixed_every=7)
    base, _ = _digest(scene, 1)
    for t in (2, 3, 8):
        assert _digest(scene, t, reorder_every=0 if t == 3 else 8)[0] == base, t


# --------------------------------------------------------------------------- the grid

def _brute_contacts(x, r, H, seg):
    """Every (disc, segment) pair nearer than r + H, N x M (a hair inside, so
    that rounding does not decide)."""
    out = []
    for k in range(len(seg)):
        p, q = seg[k, :2], seg[k, 2:4]
        e = q - p
        l2 = float(e @ e)
        t = np.zeros(len(x)) if l2 == 0 else np.clip((x - p) @ e / l2, 0.0, 1.0)
        d = np.hypot(*(x - (p + t[:, None] * e)).T)
        out += [(int(i), k) for i in np.flatnonzero(d < (r + H) * (1 - 1e-9))]
    return out


@pytest.mark.parametrize("cap", [None, 64])
def test_grid_finds_every_contact(monkeypatch, cap):
    """Long diagonal segments, rounded points and a coarsened grid (a tiny
    cell cap doubles the side): the grid's candidates hold every contact."""
    if cap is not None:
        monkeypatch.setattr(segmod, "MAX_CELLS", cap)
    rng = np.random.default_rng(7)
    a = rng.uniform(-20, 20, size=(60, 2))
    b = a + rng.normal(0, 6, size=(60, 2))
    b[::7] = a[::7]
    b[1] = a[1] + [40.0, 33.0]                      # a long one
    seg = np.column_stack([a, b, np.ones(60)])
    x = rng.uniform(-25, 25, size=(3000, 2))
    r = rng.uniform(0.1, 0.6, size=3000)
    grid = segmod.segment_grid(seg, float(r.max()) + 0.05)
    if cap is not None:
        assert grid.ncx * grid.ncy <= cap and grid.side > 2 * (r.max() + 0.05)
    disc, which, delta, _ = segmod.segment_contacts(x, r, 0.05, seg, grid)
    found = set(zip(disc.tolist(), which.tolist()))
    want = set(_brute_contacts(x, r, 0.05, seg))
    assert len(want) > 50
    assert want <= found
    assert np.all(delta > 0)


def test_grid_memory_is_bounded_for_a_huge_segment():
    seg = np.array([[-1e9, -1e9, 1e9, 1e9, 1.0], [0, 0, 1, 0, 1.0]])
    grid = segmod.segment_grid(seg, 0.5)
    assert grid.ncx * grid.ncy <= segmod.MAX_CELLS
    assert len(grid.idx) <= max(segmod.MAX_ENTRIES, segmod.ENTRIES_PER_SEGMENT * 2)
    disc, which, _, _ = segmod.segment_contacts([[0.5, 0.2], [1e8, 1e8 + 0.3]], [0.5, 0.5],
                                                0.0, seg, grid)
    assert sorted(zip(disc.tolist(), which.tolist())) == [(0, 0), (0, 1), (1, 0)]


# --------------------------------------------------------------------------- check

def test_check_covers_segments():
    s = pc.Scene(positions=[[0.0, 0.3], [3.0, 3.0]], velocities=[[0, 0], [0, -1]],
                 masses=[1.0, 1.0], radii=[0.5, 0.5], dt=1e-3, steps=100,
                 integrator="velocity-verlet", contact=pc.Contact(1e3),
                 walls=pc.Walls(-10, -10, 10, 10, 1e3),
                 segments=[[-2, 0, 2, 0, 1e7], [30, 30, 40, 40, 1e3]])
    rep = check_scene(s)
    codes = rep.codes
    assert {"stiffness", "overlap", "segment-outside"} <= set(codes), rep.format()
    stiff = next(p for p in rep.problems if p.code == "stiffness")
    assert "segment K" in stiff.message and "implicit-euler" not in stiff.fix
    assert "segment" in next(p for p in rep.problems if p.code == "overlap").message
    assert rep.notes["segment_overlaps"] == 1
    assert rep.notes["segment"]["K"] == 1e7
    assert not rep.safe
    soft = s.replace(segments=[[-2, -0.2, 2, -0.2, 1e3]], positions=[[0.0, 0.45], [3, 3]])
    rep = check_scene(soft)
    assert rep.safe, rep.format()
    assert "segment, lightest" in rep.format()
    assert "implicit-euler refuses segment walls" in rep.format()


# --------------------------------------------------------------------------- generators

def test_incline_slides_with_g_sin_angle():
    angle = 25.0
    s = generate.incline(n=3, angle=angle, steps=0)
    assert s.segments.shape == (2, 5) and check_scene(s).safe
    sim = pc.Simulation(s, threads=1)
    x0 = sim.positions.copy()
    t = 1.0
    sim.step(int(round(t / s.dt)))
    a = math.radians(angle)
    along = (sim.positions - x0) @ np.array([math.cos(a), -math.sin(a)])
    across = (sim.positions - x0) @ np.array([math.sin(a), math.cos(a)])
    want = 0.5 * 9.81 * math.sin(a) * t * t
    print(f"incline {angle} deg, 1 s: slid {along.tolist()} (analytic {want:.6f}), "
          f"normal drift {np.abs(across).max():.2e}")
    assert along == pytest.approx(np.full(3, want), rel=1e-4)
    assert np.abs(across).max() < 1e-4


def test_hopper_is_valid_and_drains_through_the_opening():
    s = generate.hopper(n=80, seed=2)
    assert s.segments.shape == (5, 5)
    rep = check_scene(s)
    assert rep.safe and rep.notes["segment_overlaps"] == 0, rep.format()
    y0 = s.segments[0, 3]
    assert s.positions[:, 1].min() > s.segments[0, 1]      # the bed starts above the funnel
    text = scenefile.format_scene(s)
    assert text.count("\nsegment ") == 5
    sim = pc.Simulation(s, threads=1)
    sim.step(12000)
    y = sim.positions[:, 1]
    assert np.count_nonzero(y < y0) > 10          # discs passed the opening
    assert y.min() > 0.0                           # and the floor holds them
    assert np.isfinite(sim.energy().total)


def test_generate_cli_incline_and_hopper(tmp_path):
    from pycollide.cli import main
    for kind, extra in (("incline", ["--n", "2", "--angle", "30"]),
                        ("hopper", ["--n", "40", "--opening", "4"])):
        out = tmp_path / f"{kind}.txt"
        assert main(["generate", kind, *extra, "--out", str(out)]) == 0
        s = scenefile.load_scene(out)
        assert s.segments is not None and s.n == int(extra[1])
    assert main(["generate", "incline", "--opening", "3"]) == 2


# --------------------------------------------------------------------------- outputs

def test_simulate_records_segments_once_as_static_strips(tmp_path):
    from test_recording import read_rrd, rrd_verify
    from pycollide.cli import main
    scene_path = tmp_path / "hopper.txt"
    pc.write_scene(generate.hopper(n=30, steps=20), scene_path)
    rrd, h5 = tmp_path / "run.rrd", tmp_path / "run.h5"
    assert main(["simulate", str(scene_path), "--rrd", str(rrd), "--out", str(h5), "--quiet",
                 "--every", "5"]) == 0
    assert rrd_verify(rrd).returncode == 0
    temporal, static = read_rrd(rrd)
    assert "/world/segments" in static and "/world/segments" not in temporal
    strips = np.array(static["/world/segments"]["LineStrips2D:strips"].as_py(), dtype=np.float32)
    seg = scenefile.load_scene(scene_path).segments
    np.testing.assert_array_equal(strips.reshape(-1, 4), seg[:, :4].astype(np.float32))
    import h5py
    with h5py.File(h5, "r") as f:
        np.testing.assert_array_equal(f["parameters/pycollide/segments"][()], seg)
    # the view reaches the floor segment, far below the discs
    from pycollide.io.box import scene_extent
    (x0, y0), (x1, y1) = scene_extent(scenefile.load_scene(scene_path))
    assert y0 <= 0.0 and x0 <= seg[2, 0] and x1 >= seg[2, 2]


def test_the_grid_of_a_reach_tiny_against_the_span_is_coarsened():
    """A reach of 1e-300 m against segments 2e10 m long: width / cell is inf in
    float64; the grid coarsens until it fits (it raised OverflowError, found by the
    slow random-scene check), and check reports on such a scene."""
    seg = np.array([[-1e10, 0.0, 1e10, 0.0, 1.0], [0.0, -1e10, 0.0, 1e10, 1.0]])
    grid = segmod.segment_grid(seg, 1e-300)
    assert grid.ncx * grid.ncy <= segmod.MAX_CELLS and math.isfinite(grid.side)
    scene = pc.Scene(positions=[[5.0, 5.0]], velocities=[[0.0, 0.0]], masses=[1.0],
                     radii=[1e-300], dt=1e-3, steps=1, contact=pc.Contact(1.0), segments=seg)
    from pycollide.analysis.check import check_scene
    assert check_scene(scene).notes["segments"] == 2
