"""docs/format.md section 6: bitwise identical results for every thread count and run."""
import dataclasses
import hashlib
import os
import platform

import numpy as np
import pytest

import pycollide as pc
from _reference import gas_scene, mixed_scene
from _variants import ENGINE_VARIANTS, EngineVariant

pytestmark = pytest.mark.kernels

THREADS = [1, 2, 3, 4, 8]


def trajectory_digest(scene, threads, skin=None, blocks=4, per_block=50, **kw):
    sim = pc.Simulation(scene, threads=threads, skin=skin, **kw)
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


@pytest.mark.parametrize("integrator", ["velocity-verlet", "implicit-euler"])
def test_reordering_and_rebuild_schedule_are_invisible_bitwise(integrator):
    """Regression (implicit-euler): CG dot products were summed in memory order,
    so reordering changed the trajectory; they now run over the user's numbering."""
    scene = mixed_scene(2500, integrator=integrator, dt=2e-4)
    digests = {every: trajectory_digest(scene, 2, reorder_every=every, blocks=3, per_block=20)[0]
               for every in (0, 1, 3, 8)}
    digests["skin0"] = trajectory_digest(scene, 3, skin=0.0, blocks=3, per_block=20)[0]
    assert len(set(digests.values())) == 1, digests


def test_reordering_is_invisible():
    """Particles are sorted by cell in memory; every output stays in the user's order."""
    scene = mixed_scene(2500)
    base = pc.Simulation(scene, threads=2, reorder_every=0)
    moved = pc.Simulation(scene, threads=3, reorder_every=1)
    for _ in range(4):
        base.step(50)
        moved.step(50)
        np.testing.assert_array_equal(base.positions, moved.positions)
        np.testing.assert_array_equal(base.velocities, moved.velocities)
        np.testing.assert_array_equal(base.contacts(), moved.contacts())
        assert base.energy() == moved.energy()
    assert moved.timers()["reorders"] >= 5 and base.timers()["reorders"] == 0
    # the memory order really changed
    assert not np.array_equal(moved._engine.ids_arr[:scene.n], np.arange(scene.n))
    # and contacts agree with find_pairs on the user-order positions
    np.testing.assert_array_equal(
        moved.contacts(),
        pc.find_pairs(moved.positions, scene.radii, scene.contact.thickness)[
            ~(scene.fixed[pc.find_pairs(moved.positions, scene.radii, scene.contact.thickness)].all(axis=1))])


def test_polydisperse_1_to_100_bitwise_across_threads():
    rng = np.random.default_rng(3)
    n = 3000
    r = np.where(rng.random(n) < 0.01, 3.0, 0.03)
    W = 40.0
    scene = pc.Scene(positions=rng.uniform(3, W - 3, (n, 2)), velocities=rng.normal(size=(n, 2)),
                     masses=np.pi * r ** 2, radii=r, dt=1e-4, steps=100, integrator="velocity-verlet",
                     contact=pc.Contact(1e3, 0.1), walls=pc.Walls(0, 0, W, W, 1e3), gravity=(0, -1))
    digests = {t: trajectory_digest(scene, t, per_block=25)[0] for t in (1, 2, 4)}
    assert len(set(digests.values())) == 1


@pytest.mark.parametrize("damping", [0.0, 2.0])
def test_one_call_equals_single_step_calls(damping):
    """Regression for the fused pass (the closing kick of one velocity-Verlet
    step, the opening kick and drift of the next, and the rebuild check, in one
    pass over memory: only inside a multi-step call, only without damping).
    200 steps in one call and 200 calls of one step give the same bits, the
    same list rebuilds (a fixed skin, which the automatic one also is between
    its windows) and
    the same energy."""
    scene = gas_scene(2000, seed=5, damping=damping)
    one = pc.Simulation(scene, threads=2, skin=0.3)
    one.step(200)
    many = pc.Simulation(scene, threads=2, skin=0.3)
    for _ in range(200):
        many.step(1)
    np.testing.assert_array_equal(one.positions, many.positions)
    np.testing.assert_array_equal(one.velocities, many.velocities)
    assert one.energy() == many.energy()
    assert one.neighbour_builds == many.neighbour_builds > 5


def _walled_blowup():
    rng = np.random.default_rng(0)
    n, W, K = 300, 20.0, 1e9
    return pc.Scene(positions=rng.uniform(1, W - 1, (n, 2)), velocities=rng.normal(size=(n, 2)),
                    masses=np.ones(n), radii=np.full(n, 0.5), dt=3e-3, steps=10,
                    integrator="velocity-verlet", contact=pc.Contact(K),
                    walls=pc.Walls(0, 0, W, W, K))


@pytest.mark.parametrize("scene_fn,reason", [
    (_walled_blowup, "non-finite"),
    (lambda: gas_scene(500, seed=6, stiffness=1e9, dt=3e-3, overlaps=False), "box length")])
def test_blowup_step_is_the_same_in_one_call(scene_fn, reason):
    """The step an instability is reported at does not depend on how the steps
    were split into calls (the fused pass spans two steps): velocities that
    overflow to inf in a walled box, and a disc that jumps more than a box
    length in one step."""
    scene = scene_fn()
    with pytest.raises(pc.InstabilityError) as e1:
        pc.Simulation(scene, threads=1).step(10_000)
    sim = pc.Simulation(scene, threads=1)
    with pytest.raises(pc.InstabilityError) as e2:
        for _ in range(10_000):
            sim.step(1)
    assert e1.value.step == e2.value.step > 5
    assert e1.value.particle == e2.value.particle
    assert reason in e1.value.reason and e1.value.reason == e2.value.reason


def test_failed_closing_kick_leaves_the_unfused_state():
    """Regression (review of the fused pass): when a closing half kick turns
    non-finite, the other discs must not have been drifted on into the next
    step.  Two big discs meet deep in one step, so F(x') overflows to inf at
    K = 1e308 while F(x) was zero; a third disc flies alone.  One call of 5
    steps and single-step calls fail at the same step with the same state."""
    scene = pc.Scene(positions=[[0.0, 0.0], [20.1, 0.0], [100.0, 0.0]],
                     velocities=[[5.0, 0.0], [-5.0, 0.0], [1.0, 1.0]],
                     masses=[1.0, 1.0, 1.0], radii=[10.0, 10.0, 1.0], dt=1.0, steps=5,
                     integrator="velocity-verlet", contact=pc.Contact(1e308))
    one = pc.Simulation(scene, threads=1)
    with pytest.raises(pc.InstabilityError) as e1:
        one.step(5)
    many = pc.Simulation(scene, threads=1)
    with pytest.raises(pc.InstabilityError) as e2:
        for _ in range(5):
            many.step(1)
    assert e1.value.step == e2.value.step == 1
    assert e1.value.particle == e2.value.particle
    np.testing.assert_array_equal(one.positions, many.positions)
    np.testing.assert_array_equal(one.velocities, many.velocities)
    np.testing.assert_array_equal(one.positions[2], [101.0, 1.0])   # drifted once, not twice


def test_nan_state_is_reported_after_a_blowup():
    """Regression (review): a non-finite position found by a drift pass must
    make the next list check rebuild (which reports it), not pass as 'nobody
    moved': one disc's drift overflows to inf, the other barely moves."""
    scene = pc.Scene(positions=[[0.0, 0.0], [50.0, 0.0]], velocities=[[1e308, 0.0], [1e-3, 0.0]],
                     masses=[1.0, 1.0], radii=[0.5, 0.5], dt=10.0, steps=5,
                     integrator="velocity-verlet", contact=pc.Contact(1e3))
    sim = pc.Simulation(scene, threads=1)
    with pytest.raises(pc.InstabilityError) as e:
        sim.step(5)
    assert e.value.step == 1 and e.value.particle == 0
    assert not np.isfinite(sim.positions[0]).all()
    with pytest.raises(FloatingPointError):
        sim.energy()


def test_list_outgrowing_its_regions_is_bitwise_identical():
    """The list is built in place, each chunk of rows into a region sized from
    the last build; a skin raised mid-run makes every chunk outgrow its region
    (overflow buffers, then a re-planned array) and lowering it again slides
    short chunks down.  Neither may change a bit."""
    scene = gas_scene(2000, seed=5)
    d_default, _ = trajectory_digest(scene, 2)
    sim = pc.Simulation(scene, threads=3, skin=0.02)
    h = hashlib.sha256()
    skins = [0.02, 0.9 * scene.max_reach, 0.1, 0.7 * scene.max_reach]
    caps = []
    for block, skin in enumerate(skins):
        sim._engine.set_skin(skin)
        sim._engine.invalidate()
        sim.step(50)
        t = sim.timers()
        assert 0 < t["list_entries"] <= t["list_capacity"]
        caps.append(t["list_capacity"])
        e = sim.energy()
        h.update(sim.positions.tobytes())
        h.update(sim.velocities.tobytes())
        h.update(np.array([e.kinetic, e.potential, e.contacts, e.max_overlap]).tobytes())
        h.update(sim.contacts().tobytes())
    assert h.hexdigest() == d_default
    # the large skin outgrew the regions (a new, larger array); the small one
    # after it fitted in place (the array never shrinks)
    assert caps[1] > 2 * caps[0] and caps[2] == caps[1] and caps[3] == caps[1]


def _projectile_scene(periodic, seed=3):
    """Slow discs of two radius classes (0.3 and 1.2) on a jittered lattice
    (gaps of 0.4 between the small ones), and 30 projectiles 40x faster than the rest, shot through them:
    the Verlet trigger fires on the projectiles long before most discs move."""
    rng = np.random.default_rng(seed)
    m = 40
    a = 1.0
    g = np.stack(np.meshgrid(np.arange(m), np.arange(m)), -1).reshape(-1, 2).astype(float)
    x = (g + 0.5) * a + rng.uniform(-0.05, 0.05, g.shape)
    r = np.where(rng.uniform(size=len(x)) < 0.1, 1.2, 0.3)
    keep = np.ones(len(x), dtype=bool)
    big = np.flatnonzero(r > 1.0)
    for i in big:              # clear the lattice around the big discs
        near = np.hypot(*(x - x[i]).T) < 1.6
        near[i] = False
        keep &= ~near
    x, r = x[keep], r[keep]
    v = rng.normal(size=x.shape) * 0.5
    fast = rng.choice(len(x), 30, replace=False)
    v[fast] = rng.normal(size=(30, 2)) * 20.0
    kw = dict(positions=x, velocities=v, masses=np.pi * r ** 2, radii=r, dt=2e-3, steps=200,
              integrator="velocity-verlet", contact=pc.Contact(2e3, 0.0, 0.0))
    if periodic:
        kw["periodic"] = pc.Box(0, 0, m * a, m * a)
    return pc.Scene(**kw)


@pytest.mark.parametrize("periodic", [True, False])
def test_kept_lists_are_bitwise_a_list_rebuilt_every_step(periodic):
    """When the Verlet trigger fires, the list is kept if every disc past
    skin/2 still finds every disc in its reach in its row (nlist_check_movers).
    Fast projectiles through a slow, polydisperse pack (two hash levels; in open
    space they also leave the build's bounding box): bitwise the run that
    rebuilds before every force evaluation, across threads, and the check
    really kept lists."""
    scene = _projectile_scene(periodic)
    d_every, sim_every = trajectory_digest(scene, 1, skin=0.0)
    d_one, sim_one = trajectory_digest(scene, 1, skin=0.4)
    d_many, sim_many = trajectory_digest(scene, 3, skin=0.4)
    assert d_every == d_one == d_many
    t = sim_one.timers()
    assert t["kept"] > 20 and t["builds"] > 5
    assert sim_every.timers()["kept"] == 0
    assert sim_one.energy().contacts > 50


def test_many_movers_rebuild_instead():
    """More movers than the drift pass lists (n/256 + 8) and the list is
    rebuilt, not checked: a lattice translating as one body moves every disc
    past skin/2 in the same step.  Still bitwise the every-step rebuild."""
    scene = gas_scene(3000, seed=2, overlaps=False, dt=5e-3)
    scene.velocities[:] = [3.0, 1.0]
    d_every, _ = trajectory_digest(scene, 2, skin=0.0, blocks=2)
    d, sim = trajectory_digest(scene, 2, skin=0.3, blocks=2)
    assert d == d_every
    t = sim.timers()
    assert t["builds"] > 5 and t["kept"] == 0


def _general_digest(scene, threads, general, reorder=True, per_block=40):
    sim = EngineVariant(general, threads, reorder).simulation(scene)
    h = hashlib.sha256()
    for _ in range(4):
        sim.step(per_block)
        e = sim.energy()
        for a in (sim.positions, sim.velocities, sim._engine.images(),
                  np.array([e.kinetic, e.potential, e.contacts, e.max_overlap])):
            h.update(a.tobytes())
    return h.hexdigest(), sim


def _uniform_pile():
    # one radius, one mass, no fixed disc: every shortcut, in open space with
    # walls, gravity and damping
    rng = np.random.default_rng(5)
    n = 1500
    x = np.stack([rng.uniform(1, 39, n), rng.uniform(1, 60, n)], axis=1)
    return pc.Scene(positions=x, velocities=rng.normal(size=(n, 2)), masses=np.full(n, 2.0),
                    radii=np.full(n, 0.5), dt=1e-3, steps=160, integrator="velocity-verlet",
                    contact=pc.Contact(1e3, 1.0), walls=pc.Walls(0, 0, 40, 80, 1e3),
                    gravity=(0, -9.81))


def _polydisperse_periodic():
    # radii and masses differ, no fixed disc: the flat force gather with per-disc data
    rng = np.random.default_rng(6)
    n = 1500
    r = rng.uniform(0.4, 0.6, n)
    return pc.Scene(positions=rng.uniform(0, 45, (n, 2)), velocities=rng.normal(size=(n, 2)),
                    masses=np.pi * r ** 2, radii=r, dt=1e-3, steps=160,
                    integrator="velocity-verlet", contact=pc.Contact(1e3, 0.5),
                    periodic=(0, 0, 45, 45))


def _gas_with_coincident_pairs():
    # undamped: the flat gather's SIMD terms, whose coincident centres (d = 0:
    # a division by zero there) must be redone exactly as _pair_term does them
    scene = gas_scene(2000, seed=4)
    x = scene.positions.copy()
    x[1:200:10] = x[0:200:10]
    return dataclasses.replace(scene, positions=x)


def _damped_gas_with_coincident_pairs():
    # damped: the flat gather's SIMD terms (_damped_terms.h) and their redone
    # coincident centres
    return dataclasses.replace(_gas_with_coincident_pairs(),
                               contact=pc.Contact(1e3, 2.0))


@pytest.mark.parametrize("scene_fn", [lambda: gas_scene(2000, seed=4), _uniform_pile,
                                      _polydisperse_periodic, lambda: mixed_scene(2000),
                                      _gas_with_coincident_pairs,
                                      _damped_gas_with_coincident_pairs,
                                      lambda: gas_scene(40000, seed=7),
                                      lambda: gas_scene(40000, seed=7, damping=2.0)],
                         ids=["gas", "uniform-pile", "polydisperse-periodic", "mixed",
                              "coincident-pairs", "damped-coincident-pairs", "gas-prefetching",
                              "damped-gas-prefetching"])
def test_specialised_paths_equal_the_general_ones_bitwise(scene_fn):
    """The uniform-radius and uniform-mass shortcuts, the row search of a
    row-major table and the flat force gather give the bits of the general
    row-by-row kernels (Engine.use_general_paths), on 1 and 3 threads
    (40000 discs: above PREFETCH_MIN, where the hot loops prefetch)."""
    scene = scene_fn()
    general, sim = _general_digest(scene, 1, True)
    assert sim.energy().contacts > 50
    for t in (1, 3):
        assert _general_digest(scene, t, False)[0] == general


def _polydisperse_pile():
    # radii and masses differ, no fixed disc (the block kernel), walls,
    # gravity and damping
    rng = np.random.default_rng(8)
    n = 1500
    r = rng.uniform(0.3, 0.6, n)
    x = np.stack([rng.uniform(1, 39, n), rng.uniform(1, 60, n)], axis=1)
    return pc.Scene(positions=x, velocities=rng.normal(size=(n, 2)), masses=np.pi * r ** 2,
                    radii=r, dt=1e-3, steps=160, integrator="velocity-verlet",
                    contact=pc.Contact(1e3, 1.0, 0.02), walls=pc.Walls(0, 0, 40, 80, 1e3),
                    gravity=(0, -9.81))


@pytest.mark.parametrize("scene_fn,per_block", [
    (lambda: gas_scene(2000, seed=4), 40), (_polydisperse_pile, 40),
    (lambda: mixed_scene(2000, integrator="implicit-euler", dt=1e-3), 10)],
    ids=["periodic-gas", "polydisperse-pile", "implicit-mixed"])
def test_every_engine_variant_gives_the_same_bits(scene_fn, per_block):
    """The eight engine variants the physics, pair and implicit tests run on
    (tests/_variants.py: fast or general paths x 1 or 3 threads x reordering
    or none) give the same trajectory bits -- positions, velocities, images,
    energy -- on a periodic gas, a walled polydisperse pile with damping and
    gravity, and an implicit-euler scene (the tests above check the paths
    and the reordering one at a time, not together, and implicit-euler only
    on the fast paths)."""
    scene = scene_fn()
    digests = {}
    for v in ENGINE_VARIANTS:
        digests[v.id], sim = _general_digest(scene, v.threads, v.general, v.reorder, per_block)
        assert (sim.timers()["reorders"] > 0) == v.reorder   # the first build reorders
    assert sim.energy().contacts > 50
    assert len(set(digests.values())) == 1, digests


def _frictional_kick_overflow():
    # two discs in open space, every disc movable and no wall: the frictional
    # pass's own store and kick check (_forces._friction_store).  The light
    # one's half kick overflows at step 506, which the check must refuse
    # before the fused kicks run (a check that let them run reports step 507
    # with the position at -inf)
    return pc.Scene(positions=[[0.0, 0.0], [1.5, 0.1]], velocities=[[1.0, 0.0], [0.0, 0.0]],
                    masses=[1e-300, 1.0], radii=[0.5, 0.5], dt=1e-3, steps=1000,
                    integrator="velocity-verlet", contact=pc.Contact(1e12),
                    friction=pc.Friction(0.5), angular_velocities=[3.0, -1.0])


@pytest.mark.parametrize("scene_fn", [
    _walled_blowup,
    lambda: gas_scene(1500, seed=6, stiffness=1e9, dt=3e-3, overlaps=False),
    lambda: pc.Scene(positions=[[0.0, 0.0], [50.0, 0.0]], velocities=[[1e308, 0.0], [1e-3, 0.0]],
                     masses=[1.0, 1.0], radii=[0.5, 0.5], dt=10.0, steps=5,
                     integrator="velocity-verlet", contact=pc.Contact(1e3)),
    _frictional_kick_overflow],
    ids=["kick-overflow", "tunnel", "drift-overflow", "friction-kick-overflow"])
def test_blowup_state_of_the_block_kernel_is_the_general_one(scene_fn):
    """Regression for the velocity-Verlet block kernel (_vv_block, every disc
    movable) and the frictional pass's store: where a step goes bad --
    velocities overflowing to inf, a disc jumping more than a box length
    (1500 discs: two threads really run), a drift overflowing, a frictional
    half kick overflowing -- it reports the same step and disc and leaves the
    same state, periodic images and spins included, as the general per-disc
    kernels."""
    scene = scene_fn()
    out = []
    for general in (False, True):
        sim = pc.Simulation(scene, threads=2)
        if general:
            sim._engine.use_general_paths()
        with pytest.raises(pc.InstabilityError) as e:
            sim.step(10_000)
        out.append((e.value.step, e.value.particle, e.value.reason, sim.positions,
                    sim.velocities, sim._engine.images(), sim.angular_velocities))
    (s1, p1, r1, x1, v1, i1, w1), (s2, p2, r2, x2, v2, i2, w2) = out
    assert (s1, p1, r1) == (s2, p2, r2)
    np.testing.assert_array_equal(x1, x2)       # (NaN where NaN)
    np.testing.assert_array_equal(v1, v2)
    np.testing.assert_array_equal(i1, i2)       # periodic images crossed
    np.testing.assert_array_equal(w1, w2)


def _late_meeting():
    # the middle disc is a "mover" (past skin/2) long before it meets the
    # right one: the list is kept only as long as the mover check finds
    # nobody new in its reach, which needs the drift pass to have listed it
    return [[-30.0, 0.0], [0.0, 0.0], [1.41, 0.0]], [[0.0, 0.0], [1.0, 0.0], [-0.45, 0.0]], 1000


def _head_on_past_the_skin():
    # both discs move more than the skin before they touch: the FAR flag must
    # force a rebuild (the mover check's grid search does not reach so far)
    return [[-30.0, 0.0], [0.0, 0.0], [2.1, 0.0]], [[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0]], 1500


@pytest.mark.parametrize("case", [_late_meeting, _head_on_past_the_skin],
                         ids=["mover-listed", "far-flag"])
@pytest.mark.parametrize("general", [False, True], ids=["block-kernel", "general"])
def test_kept_list_never_misses_a_contact(case, general):
    """Regression (review of the block kernel: dropping the movers' list or
    the FAR flag passed every other test): with a fixed skin, the list kept
    or rebuilt by the drift pass's findings gives bitwise the run that
    rebuilds on every step (skin 0)."""
    x, v, steps = case()
    scene = pc.Scene(positions=x, velocities=v, masses=np.ones(3), radii=np.full(3, 0.5),
                     dt=1e-3, steps=steps, integrator="velocity-verlet",
                     contact=pc.Contact(1e3))
    out = []
    for skin in (0.4, 0.0):
        sim = pc.Simulation(scene, threads=1, skin=skin, reorder_every=0)
        if general:
            sim._engine.use_general_paths()
        sim.step(steps)
        out.append((sim.positions, sim.velocities))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    # they did collide: equal masses swap their velocities (to within 2e-4)
    np.testing.assert_allclose(out[0][1][1:, 0], np.array(v)[:0:-1, 0], atol=2e-4)


def test_set_skin_is_capped_like_the_constructor():
    """Regression: Engine.set_skin took any skin, while the constructor caps it
    below half a periodic box (beyond that a pair has two images in reach)."""
    scene = gas_scene(200, seed=2)          # a periodic box some 18 long
    sim = pc.Simulation(scene, threads=1, skin=1e6)
    capped = sim._engine.skin
    assert 0 < capped < 0.5 * min(scene.periodic.lengths)
    sim._engine.set_skin(1e6)
    assert sim._engine.skin == capped
    with pytest.raises(ValueError):
        sim._engine.set_skin(-1.0)
    with pytest.raises(ValueError):
        sim._engine.set_skin(float("nan"))


def test_automatic_skin_takes_the_same_path_on_any_thread_count():
    """The automatic skin's hill climb rates each window by a model of the
    work (list entries, builds per step), not a clock: regression for the
    timed climb, which put the benchmark's two-thread runs on other skins
    than the one-thread runs (by noise).  The skin after every block of
    steps, the builds and the list are the same on 1, 2, 3 and 8 threads,
    and the climb does move the skin."""
    from pycollide import generate

    scene = generate.gas(3000, seed=4, overlaps=True)
    paths = {}
    for t in (1, 2, 3, 8):
        sim = pc.Simulation(scene, threads=t)
        path = []
        for _ in range(12):
            sim.step(100)
            tm = sim.timers()
            path.append((tm["skin"], tm["builds"], tm["kept"], tm["list_entries"]))
        paths[t] = path
        x = sim.positions
    assert paths[1] == paths[2] == paths[3] == paths[8]
    skins = {p[0] for p in paths[1]}
    assert len(skins) >= 2 or paths[1][0][0] != pc.Simulation(scene, threads=1)._engine.skin
    assert paths[1][-1][1] >= 5 * 4          # several windows of 4 builds were rated
    assert np.all(np.isfinite(x))


@pytest.mark.parametrize("n,nthreads,blk", [(10_000, 2, 1024), (100_003, 3, 100), (5, 8, 1),
                                            (0, 2, 4), (70, 4, 64), (4096, 8, 5000)])
@pytest.mark.parametrize("stall", [0, 20_000])
def test_span_claims_cover_every_disc_once(n, nthreads, blk, stall):
    """span_claim, which hands the force gather and the velocity-Verlet pass
    their blocks: every disc is claimed exactly once, and in each thread's span
    the owner's blocks come first, those other threads took come last (the
    owner claims from the front, the others from the back).  stall: thread 0
    is slow, so the others take blocks of its span."""
    from pycollide.core import _forces

    times, who = _forces.claimed_blocks(n, nthreads, blk, stall)
    assert times.shape == (n,)
    assert (times == 1).all()
    starts = [((n * t) // nthreads) // 64 * 64 for t in range(nthreads)] + [n]
    for u in range(nthreads):
        mine = who[starts[u]:starts[u + 1]] == u
        # a prefix of owner's discs, then only others'
        assert not (np.diff(mine.astype(np.int8)) > 0).any()


@pytest.mark.parametrize("periodic", [0, 1])
@pytest.mark.parametrize("uniform", [0, 1])
def test_screen_sse2_gives_the_scalar_bits(periodic, uniform):
    """The force pass's screen (_screen.h) with SSE2 keeps the pairs the
    scalar loop keeps, with the same bits, on a block that has the awkward
    cases: separations of exactly +-L/2 (kept, as min_image keeps them),
    across the seam both ways, -0.0 and +0.0 coordinates, coincident
    centres, a NaN position, pairs just inside and outside the reach."""
    from pycollide.core import _forces

    rng = np.random.default_rng(11)
    Lx, Ly = 20.0, 12.0
    n = 64
    x = rng.uniform(0, 1, (n, 2)) * [Lx, Ly]
    x[1] = [0.0, -0.0]
    x[2] = [-0.0, 0.0]
    x[3] = x[4] = [5.0, 6.0]                       # coincident
    x[5] = [0.0, 0.0]
    x[6] = [Lx / 2, Ly / 2]                        # exactly half a box from x[5]
    x[7] = [Lx - 0.3, Ly - 0.2]                    # across the corner from x[5]
    x[8] = [np.nan, 1.0]
    x[9] = [5.0 + 1.05, 6.0]                       # just inside reach 1.05 + H of x[3]
    x[10] = [5.0 + 1.05 * (1 + 1e-12), 6.0]
    r = rng.uniform(0.4, 0.6, n)
    if uniform:
        r[:] = 0.5
    ti, idx = [], []
    for i in range(n):
        js = rng.choice(n, size=6, replace=False)
        if i in (1, 2, 5, 6, 7):
            js[:4] = [1, 2, 5, 6] if i != 5 else [6, 7, 1, 2]
        if i in (3, 9, 10):
            js[:3] = [4, 9, 10]
        if i == 8:
            js[0] = 3
        for k, j in enumerate(js):
            ti.append(i if k == 0 else -1)
            idx.append(j)
    ti = np.array(ti, dtype=np.int32)
    idx = np.array(idx, dtype=np.int32)
    same, c, sse2 = _forces.screen_paths_agree(ti, idx, x.ravel().copy(), r, periodic, Lx, Ly,
                                               uniform, 1.0 + 0.05, 0.05)
    assert same
    assert 0 < c < len(idx)
    assert sse2 == _sse2_expected()     # the SSE2 loop is the one that ran, where built


def _sse2_expected() -> bool:
    """Whether the SSE2 loops should have run: what .ci/run says it built
    (PYCOLLIDE_EXPECT_SIMD, checked against the build by tests/test_build.py),
    else on x86-64 unless this build reports that it has none (a local
    PYCOLLIDE_NO_SIMD=1 build)."""
    expected = os.environ.get("PYCOLLIDE_EXPECT_SIMD")
    if expected is not None:
        return expected == "1"
    return platform.machine() in ("x86_64", "AMD64") and pc.build_info()["simd"]


def test_block_drift_at_the_box_edges_is_the_general_one():
    """The SSE2 drift of the block pass (_drift.h) hands a disc to the scalar
    code whenever _wrap would touch it.  Discs that land exactly on the
    upper edge (wrapped to the lower one), exactly on the lower edge (kept),
    just under it (wrapped up) and on the corner: the same bits and images as
    the general kernels.  No contacts, so no list: with one, every disc here
    would move past half the skin each step and take the scalar code (the
    fast path's rebuild test is covered by the scene tests above).  Eight
    discs are below PARALLEL_MIN: one thread however many are asked."""
    x = [[9.5, 5.0], [0.5, 5.0], [0.25, 3.0], [9.5, 9.5], [5.0, 9.0], [5.0, 0.75],
         [2.0, 2.0], [7.0, 7.0]]
    v = [[0.5, 0.0], [-0.5, 0.0], [-0.375, 0.0], [0.5, 0.5], [0.0, 1.0], [0.0, -0.75],
         [0.125, -0.25], [-1.5, 2.5]]
    scene = pc.Scene(positions=x, velocities=v, masses=np.ones(8), radii=np.full(8, 0.1),
                     dt=1.0, steps=160, integrator="velocity-verlet", periodic=(0, 0, 10, 10))
    sim = pc.Simulation(scene, threads=1)
    sim.step(1)
    assert sim.positions[0, 0] == 0.0 and sim.positions[1, 0] == 0.0
    assert sim.positions[4, 1] == 0.0 and sim.positions[5, 1] == 0.0
    general, gsim = _general_digest(scene, 1, True)
    assert np.abs(gsim._engine.images()).sum() > 8
    assert _general_digest(scene, 1, False)[0] == general


@pytest.mark.parametrize("periodic", [0, 1])
@pytest.mark.parametrize("uniform", [0, 1])
def test_row_search_sse2_gives_the_scalar_bits(periodic, uniform):
    """The row search's run test (_rowscan.h) with SSE2 accepts the entries
    the scalar loop (_accept's arithmetic) accepts: separations of exactly
    +-L/2, across the seam both ways, -0.0 coordinates, the disc itself, a
    NaN position and entries a hair inside and outside the cutoff."""
    from pycollide.core import _hash

    rng = np.random.default_rng(12)
    Lx, Ly = 20.0, 12.0
    m = 200
    ex = rng.uniform(0, Lx, m)
    ey = rng.uniform(0, Ly, m)
    er = np.full(m, 0.5) if uniform else rng.uniform(0.4, 0.6, m)
    ej = rng.permutation(m).astype(np.int32)
    H, extra, ri = 0.05, 0.3, 0.5
    xi, yi = 0.5, 0.0
    cut = (ri + 0.5 + H + extra) * (1.0 + 1e-12)
    # near the disc, so that about half are accepted
    ex[:120] = (xi + rng.uniform(-1.5, 1.5, 120)) % Lx
    ey[:120] = (yi + rng.uniform(-1.5, 1.5, 120)) % Ly
    ex[0], ey[0], ej[0] = xi, yi, 7                                 # the disc itself
    ex[1], ey[1] = xi + Lx / 2, yi                                  # +L/2
    ex[2], ey[2] = xi, Ly / 2                                       # -L/2 in y
    ex[3], ey[3] = -0.0, -0.0
    ex[4], ey[4] = Lx - 0.2, Ly - 0.3                               # across the corner
    ex[5], ey[5] = np.nan, 0.0
    ex[6], er[6] = xi + cut * (1 - 1e-15), 0.5                      # a hair inside
    ex[7], er[7] = xi + cut * (1 + 1e-12), 0.5                      # a hair outside
    ey[6] = ey[7] = yi
    same, count, sse2 = _hash.rowscan_paths_agree(ex, ey, er, ej, 7, xi, yi, ri, H, extra,
                                                  periodic, Lx, Ly, uniform)
    assert same
    assert 20 < count < m - 20
    assert sse2 == _sse2_expected()
    if uniform:
        # the shortcut (one squared cutoff for all) accepts what the
        # per-entry cutoff accepts when every radius is ri
        same0, count0, _ = _hash.rowscan_paths_agree(ex, ey, er, ej, 7, xi, yi, ri, H, extra,
                                                     periodic, Lx, Ly, 0)
        assert same0 and count0 == count
