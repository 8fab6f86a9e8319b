"""SPEC section 6: bitwise identical results for every thread count and run."""
import hashlib

import numpy as np
import pytest

import pycollide as pc
from _reference import gas_scene, mixed_scene

THREADS = [1, 2, 3, 4, 8]


def trajectory_digest(scene, threads, skin=None, blocks=4, per_block=50):
    sim = pc.Simulation(scene, threads=threads, skin=skin)
    h = hashlib.sha256()
    for _ in range(blocks):
        sim.step(per_block)
        e = sim.energy()
        h.update(sim.positions.tobytes())
        h.update(sim.velocities.tobytes())
        h.update(np.array([e.kinetic, e.potential, e.contacts, e.max_overlap]).tobytes())
        h.update(sim.contacts().tobytes())
    return h.hexdigest(), sim


@pytest.mark.parametrize("integrator", ["explicit-euler", "symplectic-euler", "velocity-verlet"])
def test_threads_and_reruns_bitwise(integrator):
    scene = mixed_scene(3000, integrator=integrator)
    digests = {t: trajectory_digest(scene, t)[0] for t in THREADS}
    again = trajectory_digest(scene, 2)[0]
    assert len(set(digests.values())) == 1, digests
    assert again == digests[1]


def test_scene_has_contacts_walls_gravity_damping():
    # guard against a determinism test that exercises nothing
    scene = mixed_scene(3000)
    _, sim = trajectory_digest(scene, 2)
    e = sim.energy()
    assert e.contacts > 100
    assert scene.contact.damping > 0 and scene.walls is not None and scene.gravity is not None
    assert scene.fixed.any()


@pytest.mark.parametrize("scene_fn", [lambda: mixed_scene(2000), lambda: gas_scene(2000, seed=4)])
def test_rebuild_every_step_is_bitwise_identical(scene_fn):
    """skin = 0 rebuilds the list from the hash before every force evaluation."""
    scene = scene_fn()
    d_default, sim_default = trajectory_digest(scene, 2)
    d_every, sim_every = trajectory_digest(scene, 3, skin=0.0)
    d_big, sim_big = trajectory_digest(scene, 1, skin=0.8 * scene.max_reach)
    assert sim_every.neighbour_builds >= 200
    assert sim_default.neighbour_builds < sim_every.neighbour_builds
    assert d_default == d_every == d_big


def test_find_pairs_threads():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 50, (5000, 2))
    r = rng.uniform(0.1, 0.6, 5000)
    ref = pc.find_pairs(x, r, threads=1)
    for t in THREADS[1:]:
        np.testing.assert_array_equal(pc.find_pairs(x, r, threads=t), ref)
