"""Simulation.translate: discs moved rigidly between steps keep their
velocities, spins and contact histories (what a kinematic obstacle, or the
funnel of tools/repose.py, needs)."""
import numpy as np
import pytest

import pycollide as pc
from pycollide import generate


def _sheared_cluster(n_side: int = 6, offset=(0.0, 0.0)):
    # an open box, no gravity: a compressed square of frictional discs with a
    # shear flow, so that its contacts build tangential history
    g = np.arange(n_side, dtype=float) * 0.95
    xy = np.array([(a, b) for a in g for b in g]) + np.asarray(offset)
    rng = np.random.default_rng(3)
    v = np.column_stack([0.5 * (xy[:, 1] - xy[:, 1].mean()), rng.normal(0, 0.05, len(xy))])
    return pc.Scene(positions=xy, velocities=v, masses=np.ones(len(xy)),
                    radii=np.full(len(xy), 0.5), dt=1e-3, steps=1,
                    contact=pc.Contact(1e4, 2.0, 0.0), friction=pc.Friction(0.5))


def test_translate_moves_exactly_the_named_discs():
    scene = _sheared_cluster()
    sim = pc.Simulation(scene, threads=2)
    sim.step(30)
    x0, v0, w0 = sim.positions.copy(), sim.velocities.copy(), sim.angular_velocities.copy()
    moved = np.zeros(scene.n, dtype=bool)
    moved[[1, 4, 9]] = True
    sim.translate(np.flatnonzero(moved), (0.25, -3.0))
    x1 = sim.positions
    assert np.array_equal(x1[~moved], x0[~moved])
    assert np.array_equal(x1[moved], x0[moved] + [0.25, -3.0])
    assert np.array_equal(sim.velocities, v0) and np.array_equal(sim.angular_velocities, w0)


def _min_image(d, L):
    return d - L * np.round(d / L)


def test_translate_keeps_every_contact_history():
    """A dense frictional gas moved as a whole in its periodic box: the
    tangential springs hold exactly what they held (the energy sums the
    same xi in the same order), where a restart from the moved state starts
    them at zero; and the run goes on as the unmoved one does, to rounding."""
    scene = generate.gas(300, seed=4, overlaps=True).replace(friction=pc.Friction(0.5))
    box = scene.periodic
    L = np.array([box.xmax - box.xmin, box.ymax - box.ymin])
    a = pc.Simulation(scene, threads=1)
    b = pc.Simulation(scene, threads=3)
    a.step(100)
    b.step(100)
    held = a.energy().tangential
    assert held > 0.0 and len(a.contacts()) > 100
    shift = np.array([0.3 * L[0], -0.45 * L[1]])
    b.translate(np.arange(scene.n), shift)
    assert b.energy().tangential == held
    restart = pc.Simulation(scene.replace(positions=b.positions, velocities=b.velocities,
                                          angular_velocities=b.angular_velocities), threads=1)
    assert restart.energy().tangential == 0.0
    a.step(100)
    b.step(100)
    assert np.abs(_min_image(b.positions - shift - a.positions, L)).max() < 1e-9
    assert np.allclose(b.angular_velocities, a.angular_velocities, rtol=0, atol=1e-8)
    assert abs(b.energy().tangential - a.energy().tangential) <= 1e-8 * a.energy().tangential


def test_translate_is_the_same_for_any_thread_count():
    scene = _sheared_cluster()
    runs = []
    for t in (1, 2, 4):
        sim = pc.Simulation(scene, threads=t)
        sim.step(100)
        sim.translate(np.arange(0, scene.n, 2), (0.0, 0.3))   # breaks and makes contacts
        sim.step(100)
        runs.append((sim.positions.tobytes(), sim.angular_velocities.tobytes()))
    assert runs[0] == runs[1] == runs[2]


def test_translate_moves_fixed_discs_and_a_heap_feels_them():
    # a pile and a fixed post high above it, lowered onto the heap: the post
    # moves, stays where it was put, and the discs under it feel it
    scene = generate.pile(60, seed=2, friction=0.5)
    top = float(scene.positions[:, 1].max())
    x_mid = float(np.median(scene.positions[:, 0]))
    scene = scene.replace(positions=np.vstack([scene.positions, [[x_mid, top + 30.0]]]),
                          velocities=np.vstack([scene.velocities, [[0.0, 0.0]]]),
                          masses=np.append(scene.masses, 1.0), radii=np.append(scene.radii, 2.0),
                          fixed=np.append(scene.fixed, True), angular_velocities=None)
    post = scene.n - 1
    sim = pc.Simulation(scene, threads=1)
    sim.step(3000)
    heap = sim.positions[:post].copy()
    ref = pc.Simulation(scene, threads=1)
    ref.step(3000)
    sim.translate([post], (0.0, -28.5))          # its bottom 1 m into the heap's top
    moved = sim.positions[post].copy()
    sim.step(200)
    ref.step(200)
    assert np.array_equal(sim.positions[post], moved)          # fixed: moved, then still
    assert not np.array_equal(sim.positions[:post], ref.positions[:post])   # it pushed
    assert np.isfinite(sim.positions).all() and heap.shape == (post, 2)


def test_translate_refuses_to_leave_a_walled_box():
    scene = generate.pile(40, seed=1)
    sim = pc.Simulation(scene, threads=1)
    x0 = sim.positions.copy()
    with pytest.raises(ValueError, match="outside the walled box"):
        sim.translate([0, 3], (-1e4, 0.0))
    assert np.array_equal(sim.positions, x0)


def test_translate_wraps_into_a_periodic_box():
    scene = generate.gas(200, seed=1)
    box = scene.periodic
    L = np.array([box.xmax - box.xmin, box.ymax - box.ymin])
    sim = pc.Simulation(scene, threads=2)
    sim.step(5)
    x0 = sim.positions.copy()
    img0 = sim._engine.images().copy()
    shift = np.array([3.5 * L[0], -2.25 * L[1]])
    sim.translate([0, 7], shift)
    x1, img1 = sim.positions, sim._engine.images()
    assert np.all((x1[:, 0] >= box.xmin) & (x1[:, 0] < box.xmax))
    assert np.all((x1[:, 1] >= box.ymin) & (x1[:, 1] < box.ymax))
    unwrapped0 = x0[[0, 7]] + img0[[0, 7]] * L
    unwrapped1 = x1[[0, 7]] + img1[[0, 7]] * L
    assert np.allclose(unwrapped1 - unwrapped0, shift, rtol=0, atol=1e-9)
    sim.step(5)                                   # and the run goes on
    assert np.isfinite(sim.positions).all()


@pytest.mark.parametrize("indices,shift,exc", [
    ([0, 99], (1.0, 0.0), IndexError),
    ([-1], (1.0, 0.0), IndexError),
    ([0, 0], (1.0, 0.0), ValueError),
    ([0.5], (1.0, 0.0), TypeError),
    ([[0, 1]], (1.0, 0.0), TypeError),
    ([0], (np.nan, 0.0), ValueError),
    ([0], (1.0, 0.0, 2.0), ValueError),
    ([0], "up", ValueError),
    (np.ones(3, dtype=bool), (1.0, 0.0), ValueError),
])
def test_translate_refuses_bad_arguments_and_moves_nothing(indices, shift, exc):
    scene = _sheared_cluster()
    sim = pc.Simulation(scene, threads=1)
    sim.step(3)
    x0 = sim.positions.copy()
    with pytest.raises(exc):
        sim.translate(indices, shift)
    assert np.array_equal(sim.positions, x0)


def test_translate_of_nothing_changes_no_bit():
    scene = _sheared_cluster()
    a, b = pc.Simulation(scene, threads=1), pc.Simulation(scene, threads=1)
    a.step(50)
    b.step(50)
    b.translate([], (5.0, 5.0))
    b.translate(np.zeros(scene.n, dtype=bool), (5.0, 5.0))
    a.step(50)
    b.step(50)
    assert a.positions.tobytes() == b.positions.tobytes()
