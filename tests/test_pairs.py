"""find_pairs (the window into the spatial hash) against the O(N^2) reference."""
import numpy as np
import pytest

import pycollide as pc
from _reference import brute_force_pairs

# the tests that run a Simulation run it on each engine variant (the
# engine_variant fixture, conftest.py), find_pairs and the hash on the
# variant's thread count (1 or 3)
pytestmark = pytest.mark.kernels

THREADS = [1, 2, 3]


def check(x, r, thickness=0.0, box=None):
    ref = brute_force_pairs(x, r, thickness, box)
    for t in THREADS:
        got = pc.find_pairs(x, r, thickness=thickness, box=box, threads=t)
        assert got.dtype == np.int64 and got.shape[1] == 2
        np.testing.assert_array_equal(got, ref)
    return ref


def test_uniform():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 40, (4000, 2))
    ref = check(x, np.full(4000, 0.5))
    assert len(ref) > 1000


def test_uniform_thickness():
    rng = np.random.default_rng(2)
    x = rng.uniform(-20, 20, (3000, 2))
    check(x, rng.uniform(0.2, 0.4, 3000), thickness=0.15)


@pytest.mark.parametrize("side,linear", [(40.0, True), (400.0, False)])
@pytest.mark.parametrize("periodic", [False, True])
def test_both_bucket_maps(side, linear, periodic):
    """Cells that fit the table get the row-major (perfect) bucket map; a sparse
    scene gets Teschner's hash with its aliases.  Both give the exact pairs."""
    from pycollide.core import _hash

    rng = np.random.default_rng(12)
    n = 4000
    x = rng.uniform(0, side, (n, 2))
    r = rng.uniform(0.3, 0.5, n)
    if side > 100:
        # a sparse scene still needs contacts to be a test: a few dense patches
        x[: n // 2] = rng.uniform(0, 20, (n // 2, 2))
    box = (0.0, 0.0, side, side) if periodic else None
    (snap,) = _hash.hash_cells(np.ascontiguousarray(x), r, 0.0, box, 1)
    assert snap["linear"] == linear
    ref = check(x, r, box=box)
    assert len(ref) > 500


def test_clustered():
    rng = np.random.default_rng(3)
    centres = rng.uniform(-1e4, 1e4, (20, 2))  # far-apart clusters: empty space costs nothing
    x = (centres[:, None, :] + rng.normal(scale=3.0, size=(20, 150, 2))).reshape(-1, 2)
    ref = check(x, np.full(len(x), 0.3))
    assert len(ref) > 100


def test_polydisperse_1_to_20():
    rng = np.random.default_rng(4)
    r = np.where(rng.random(3000) < 0.02, 2.0, 0.1)
    r[0], r[1] = 2.0, 0.1
    x = rng.uniform(0, 60, (3000, 2))
    ref = check(x, r)
    big = r[ref[:, 0]] + r[ref[:, 1]] > 3
    assert big.any() and (~big).any()


def test_thousands_in_one_cell():
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 0.5, (2500, 2))
    ref = check(x, np.full(2500, 0.5))
    assert len(ref) == 2500 * 2499 // 2


def test_coincident_discs():
    x = np.zeros((300, 2))
    assert len(check(x, np.full(300, 0.1))) == 300 * 299 // 2


def test_offset_1e9():
    rng = np.random.default_rng(6)
    x = 1e9 + rng.uniform(0, 30, (2000, 2))
    ref = check(x, np.full(2000, 0.5))
    assert len(ref) > 500


def test_offset_1e12_no_overflow():
    rng = np.random.default_rng(7)
    x = np.concatenate([1e12 + rng.uniform(0, 20, (500, 2)), -1e12 + rng.uniform(0, 20, (500, 2))])
    check(x, np.full(1000, 0.5))


def test_periodic_seam():
    rng = np.random.default_rng(8)
    L = 30.0
    x = rng.uniform(0, L, (1500, 2))
    # force pairs across both seams and the corner
    x[:4] = [[0.1, 15], [L - 0.2, 15], [0.05, 0.05], [L - 0.05, L - 0.05]]
    ref = check(x, np.full(1500, 0.5), box=(0, 0, L, L))
    assert [0, 1] in ref.tolist() and [2, 3] in ref.tolist()


@pytest.mark.parametrize("L", [2.0, 2.5, 3.1, 4.0])
def test_periodic_few_cells(L):
    # 1, 2 or 3 cells per side: the 3x3 block wraps onto itself
    rng = np.random.default_rng(9)
    x = rng.uniform(0, L, (60, 2))
    check(x, np.full(60, 0.5), box=(0, 0, L, L))


def test_periodic_offset_box():
    rng = np.random.default_rng(10)
    box = (-1e6, 5.0, -1e6 + 25, 30.0)
    x = np.stack([rng.uniform(box[0], box[2], 800), rng.uniform(box[1], box[3], 800)], 1)
    check(x, np.full(800, 0.5), box=box)


@pytest.mark.parametrize("n", [0, 1, 2])
def test_tiny(n):
    x = np.array([[0.0, 0.0], [0.5, 0.0]])[:n]
    ref = check(x, np.full(n, 0.5))
    assert len(ref) == (1 if n == 2 else 0)


def test_exactly_touching_is_not_a_pair():
    # d == r_i + r_j: delta = 0, no force, not a contact
    assert pc.find_pairs([[0, 0], [1.0, 0]], [0.5, 0.5]).shape == (0, 2)
    assert pc.find_pairs([[0, 0], [np.nextafter(1.0, 0), 0]], [0.5, 0.5]).tolist() == [[0, 1]]


def test_bad_input():
    with pytest.raises(ValueError):
        pc.find_pairs([[0, np.nan]], [1.0])
    with pytest.raises(ValueError):
        pc.find_pairs([[0, 0]], [-1.0])
    with pytest.raises(ValueError):
        pc.find_pairs([[0, 0], [1, 1]], [1.0])
    with pytest.raises(ValueError):
        pc.find_pairs([[0, 0]], [1.0], box=(0, 0, 3, 3))  # box narrower than 2 * reach


def test_simulation_contacts_equal_find_pairs(engine_variant):
    from _reference import mixed_scene

    scene = mixed_scene(1500)
    sim = engine_variant.simulation(scene)
    for _ in range(3):
        sim.step(40)
        x = sim.positions
        ref = brute_force_pairs(x, scene.radii, scene.contact.thickness)
        np.testing.assert_array_equal(
            pc.find_pairs(x, scene.radii, scene.contact.thickness, threads=engine_variant.threads),
            ref)
        # pairs of two fixed discs never interact, so the simulator does not report them
        both_fixed = scene.fixed[ref[:, 0]] & scene.fixed[ref[:, 1]]
        np.testing.assert_array_equal(sim.contacts(), ref[~both_fixed])


def test_cells_overlay_matches_hash(engine_variant):
    from pycollide.core import _hash

    rng = np.random.default_rng(11)
    n = 2000
    x = rng.uniform(0, 50, (n, 2))
    scene = pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n),
                     radii=np.full(n, 0.5), dt=1e-3, steps=1, contact=pc.Contact(1e3))
    sim = engine_variant.simulation(scene, skin=0.0)
    info = sim.cells()
    (snap,) = _hash.hash_cells(np.ascontiguousarray(x), 0.5, 0.0, None, engine_variant.threads)
    cells = np.unique(np.stack([snap["cx"], snap["cy"]], 1), axis=0)
    np.testing.assert_array_equal(info.cells, cells)
    assert info.size == snap["size"] and info.origin == snap["origin"]
    # every particle lies in the cell it was hashed to
    lo = np.array(info.origin) + np.stack([snap["cx"], snap["cy"]], 1) * np.array(info.size)
    xm = x[snap["members"]]
    assert np.all(xm >= lo) and np.all(xm < lo + np.array(info.size))
    # aliased cells share a bucket with another cell, and only those
    b = info.buckets
    shared = np.array([np.count_nonzero(b == bb) > 1 for bb in b])
    np.testing.assert_array_equal(info.aliased, shared)
    assert info.aliased.any()  # with ~n buckets some cells always collide


def test_radius_classes_hash_separately(engine_variant):
    """1:100 radii: the big discs get their own cells; small ones keep small cells."""
    from pycollide.core import _hash

    rng = np.random.default_rng(12)
    n = 3000
    r = np.full(n, 0.05)
    r[:5] = 5.0
    x = rng.uniform(0, 60, (n, 2))
    levels = _hash.hash_cells(np.ascontiguousarray(x), r, 0.0, None, engine_variant.threads)
    assert len(levels) == 2
    small, big = levels
    assert len(small["members"]) == n - 5 and sorted(big["members"]) == [0, 1, 2, 3, 4]
    assert small["size"][0] < 0.11 and big["size"][0] >= 10.0
    check(x, r)
    # the cells overlay shows both classes with their own sizes
    scene = pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n), radii=r,
                     dt=1e-3, steps=1, contact=pc.Contact(1e3))
    info = engine_variant.simulation(scene, skin=0.0).cells()
    assert set(info.level.tolist()) == {0, 1}
    np.testing.assert_allclose(info.level_sizes[:, 0], [small["size"][0], big["size"][0]])
    corners = info.corners()
    assert corners.shape == (len(info.cells), 2)


def test_rectangular_periodic_box_with_radius_classes(engine_variant):
    """Regression: a large disc's search half-width was computed from the
    larger cell side only, missing contacts along the shorter axis of a
    non-square periodic box (pairs lost, F_i != -F_j)."""
    rng = np.random.default_rng(13)
    n = 2000
    box = (0.0, 0.0, 100.0, 2.2)
    x = np.stack([rng.uniform(0, 100, n), rng.uniform(0, 2.2, n)], 1)
    r = np.where(rng.random(n) < 0.5, 0.1, 0.55)
    check(x, r, box=box)
    scene = pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n), radii=r,
                     dt=1e-4, steps=1, integrator="symplectic-euler", contact=pc.Contact(1e3),
                     periodic=pc.Box(*box))
    sim = engine_variant.simulation(scene)
    np.testing.assert_array_equal(sim.contacts(), brute_force_pairs(x, r, box=box))
    sim.step(1)
    p = sim.velocities.sum(axis=0)  # unit masses: total momentum stays 0
    assert np.abs(p).max() < 1e-9


def test_nan_positions_are_reported_by_the_hash():
    """Regression: the bounding box let a finite value overwrite a NaN bound."""
    from pycollide.core import _hash

    with pytest.raises(FloatingPointError, match="NaN"):
        _hash.hash_cells(np.array([[0.0, 0.0], [np.nan, 0.0], [1.0, 1.0]]), 0.5, 0.0, None, 1)


def test_more_than_int32_particles_is_refused():
    """Indices, bucket offsets and list partners are int32: 2**31 discs must be
    refused with a message, never wrapped round (the check runs before any
    array of that size would be needed)."""
    from pycollide.core import _hash

    _hash.check_particle_count(2 ** 31 - 1)
    with pytest.raises(ValueError, match="at most 2147483647"):
        _hash.check_particle_count(2 ** 31)


@pytest.mark.parametrize("sizes", [
    [100, 5000, 200_000, 3_000_000, 40],                         # malloc blocks (realloc)
    [5 << 20, 9 << 20, (13 << 20) + 17, 6 << 20],                # mappings (mremap)
    [1000, (4 << 20) + 1, 3 << 20, 64, 12 << 20, 100],           # across the kinds
])
def test_buffer_growth_keeps_contents(sizes):
    """The buffers' realloc (_mem.h) moves blocks without copying when they
    stay one kind (malloc: realloc; mapped: mremap) and copies across kinds;
    every way must keep what the block held."""
    from pycollide.core import _hash
    assert _hash._realloc_keeps_contents(sizes) == -1


def test_hash_renumbered_by_a_reorder_is_the_fresh_hash(engine_variant):
    """A reorder sorts the discs by the contact hash's own buckets and then
    renumbers that hash instead of hashing again (Engine._reorder,
    grid_renumbered).  The first list build always reorders: the hash it
    leaves (every disc's cell and bucket, as the recording's overlay reads
    it) must be the one hashing the positions afresh gives."""
    from pycollide.core import _hash
    from pycollide import generate

    if not engine_variant.reorder:
        pytest.skip("a test of the reorder")
    threads = engine_variant.threads
    scene = generate.gas(3000, seed=5, overlaps=True)
    sim = engine_variant.simulation(scene, skin=0.3)
    levels = sim._engine.cells()
    assert sim.timers()["reorders"] == 1
    box = (scene.periodic.xmin, scene.periodic.ymin, scene.periodic.xmax, scene.periodic.ymax)
    (fresh,) = _hash.hash_cells(np.ascontiguousarray(scene.positions), 0.5, 0.3, box, threads)
    (got,) = levels
    assert got["linear"] and fresh["linear"]
    assert got["nbuckets"] == fresh["nbuckets"] and got["size"] == fresh["size"]
    for key in ("cx", "cy", "bucket"):
        a = np.empty(3000, np.int64)
        b = np.empty(3000, np.int64)
        a[got["members"]] = got[key]
        b[fresh["members"]] = fresh[key]
        np.testing.assert_array_equal(a, b, err_msg=key)
    # the discs by bucket, in the user's numbering
    np.testing.assert_array_equal(got["order"], fresh["order"])
    # and the members come in bucket order, as a fresh hash of the sorted discs has them
    assert np.all(np.diff(got["bucket"]) >= 0)


@pytest.mark.parametrize("sort", [False, True])
def test_hash_counting_sort_windows_any_thread_count(sort):
    """The counting sort's owners scan windows of the points (the first to
    the last one in their buckets, noted while hashing) up to 32 threads and
    every point beyond; stored by cell (sort) or at random, the hash and the
    pairs are those of one thread for 2, 3, 7, 32 and 40 threads."""
    from pycollide.core import _hash

    rng = np.random.default_rng(21)
    n = 5000
    x = rng.uniform(0, 60, (n, 2))
    if sort:
        x = x[np.lexsort((x[:, 0] // 1.05, x[:, 1] // 1.05))]
    x = np.ascontiguousarray(x)
    box = (0.0, 0.0, 60.0, 60.0)
    (ref,) = _hash.hash_cells(x, 0.5, 0.05, box, 1)
    pairs = pc.find_pairs(x, np.full(n, 0.5), 0.05, box=box, threads=1)
    assert len(pairs) > 1000
    for t in (2, 3, 7, 32, 40):
        (got,) = _hash.hash_cells(x, 0.5, 0.05, box, t)
        for key in ("members", "bucket", "cx", "cy", "order"):
            np.testing.assert_array_equal(got[key], ref[key], err_msg=f"{key}, {t} threads")
        np.testing.assert_array_equal(pc.find_pairs(x, np.full(n, 0.5), 0.05, box=box,
                                                    threads=t), pairs)


def _reference_order(members, buckets):
    """A stable sort of the hashed points by bucket (global indices): what the
    parallel counting sort must give for any thread count."""
    return members[np.argsort(buckets, kind="stable")]


@pytest.mark.parametrize("storage", ["random", "by-cell", "by-cell-wrapped", "two-classes"])
def test_hash_layout_is_a_stable_sort_for_any_thread_count(storage):
    """The hash's bucket order is the stable counting sort of one thread on 1,
    2, 3, 4 and 8 threads, whatever the storage order.  Regression for the
    counting sort's per-thread lists of points outside the thread's own band
    of buckets (which replaced first/last windows that a single disc wrapped
    across the box stretched over the whole array): points stored at random
    (every other point foreign), stored by cell (a few foreign near band
    edges), stored by cell with some wrapped to the far side of the box (the
    case the lists were made for), and two radius classes (hashed through a
    member list)."""
    from pycollide.core import _hash

    rng = np.random.default_rng(21)
    n, side = 20000, 180.0
    x = rng.uniform(0, side, (n, 2))
    r = np.full(n, 0.5)
    if storage != "random":
        # row-major cell order, as a reorder leaves the particles
        cell = 1.2
        key = np.floor(x[:, 1] / cell) * 1e6 + np.floor(x[:, 0] / cell)
        x = x[np.argsort(key, kind="stable")]
    if storage == "by-cell-wrapped":
        # discs at the bottom edge moved across the seam to the top, and back
        low = np.flatnonzero(x[:, 1] < 0.3)[:40]
        high = np.flatnonzero(x[:, 1] > side - 0.3)[:40]
        x[low, 1] += side - 0.31
        x[high, 1] -= side - 0.31
    if storage == "two-classes":
        r[rng.random(n) < 0.02] = 4.0
    x = np.ascontiguousarray(x)
    box = (0.0, 0.0, side, side)
    layouts = {}
    for t in (1, 2, 3, 4, 8):
        levels = _hash.hash_cells(x, r, 0.0, box, t)
        for lev in levels:
            np.testing.assert_array_equal(lev["order"],
                                          _reference_order(lev["members"], lev["bucket"]))
        layouts[t] = levels
    for t in (2, 3, 4, 8):
        for a, b in zip(layouts[1], layouts[t]):
            for key in ("members", "bucket", "order"):
                np.testing.assert_array_equal(a[key], b[key])
    assert len(layouts[1]) == (2 if storage == "two-classes" else 1)
