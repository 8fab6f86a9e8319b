"""Huge radius ratios in bounded time, exact contacts at every float64
magnitude, and Ctrl-C inside the kernels (issue 19)."""
import os
import signal
import subprocess
import sys
import threading
import time
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pycollide as pc
from pycollide.core import _hash

pytestmark = pytest.mark.kernels



def exact_pairs(x, r, thickness=0.0):
    """O(N^2) reference with the kernel's contact criterion (_hash._closer_than):
    d < r_i + r_j + H, d = sqrt(dx^2 + dy^2) rounded as float64 with an
    unbounded exponent -- every pair scaled by the power of two that brings
    max(|dx|, |dy|) into [0.5, 1) (exact), so no square over- or underflows."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, 2)
    r = np.asarray(r, dtype=np.float64)
    out = []
    for i in range(len(x) - 1):
        d = x[i] - x[i + 1:]
        reach = (r[i] + r[i + 1:]) + thickness
        m = np.abs(d).max(axis=1)
        e = np.frexp(m)[1]
        ds = np.ldexp(d, -e[:, None])
        with np.errstate(over="ignore", under="ignore"):
            dist = np.sqrt(ds[:, 0] * ds[:, 0] + ds[:, 1] * ds[:, 1])
            touch = np.where(m == 0.0, 0.0 < reach, dist < np.ldexp(reach, -e))
        j = np.flatnonzero(touch) + i + 1
        out.append(np.stack([np.full(len(j), i), j], axis=1))
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    return np.concatenate(out).astype(np.int64)


def rational_touch(xi, xj, reach):
    """d < reach in exact rational arithmetic (for cases far from a tie)."""
    dx = Fraction(xi[0]) - Fraction(xj[0])
    dy = Fraction(xi[1]) - Fraction(xj[1])
    return dx * dx + dy * dy < Fraction(reach) ** 2


def test_closer_than_is_the_plain_test_where_nothing_overflows():
    rng = np.random.default_rng(4)
    for _ in range(2000):
        dx, dy = rng.normal(size=2) * 10.0 ** rng.integers(-100, 100)
        d = float(np.sqrt(dx * dx + dy * dy))
        for reach in (d, np.nextafter(d, 0), np.nextafter(d, np.inf)):
            assert _hash.closer_than(dx, dy, reach) == (d < reach)


@pytest.mark.parametrize("scale", [1e-300, 1e-200, 1e200, 1e300])
def test_closer_than_at_extreme_magnitudes(scale):
    # 3-4-5 triangles: exact, and d^2 over- or underflows at these scales
    assert _hash.closer_than(3 * scale, 4 * scale, 5.000001 * scale)
    assert not _hash.closer_than(3 * scale, 4 * scale, 4.999999 * scale)
    assert rational_touch((3 * scale, 4 * scale), (0.0, 0.0), 5.000001 * scale)


def test_issue_case_huge_radius_misses_no_pair():
    """R >= 1e19 overflowed the search's cell span (int64), clamped to 1."""
    for R in (1e19, 1e20, 1e100, 1e300):
        x = [[0.0, 0.0], [1.1, 0.0], [0.0, 3.0]]
        r = [R, 0.5, 0.3]
        got = pc.find_pairs(x, r, threads=1)
        assert got.tolist() == [[0, 1], [0, 2]]
        np.testing.assert_array_equal(got, exact_pairs(x, r))
        np.testing.assert_array_equal(pc.find_pairs(x, r, threads=3), got)


def test_simulation_contacts_with_a_huge_disc():
    scene = pc.Scene(positions=[[0.0, 0.0], [1.1, 0.0], [0.0, 3.0]], velocities=np.zeros((3, 2)),
                     masses=[1.0] * 3, radii=[1e20, 0.5, 0.3], dt=1e-3, steps=1,
                     contact=pc.Contact(1.0))
    sim = pc.Simulation(scene, threads=1)
    assert sim.contacts().tolist() == [[0, 1], [0, 2]]


def test_coordinates_near_1e300_with_large_separations():
    """Separations of 1e200..1e300: d^2 overflows float64, the test does not."""
    x = np.array([[1e300, 0.0], [1e300, 1e299], [-5e299, 0.0], [0.0, 0.0], [1e200, 0.0],
                  [0.0, 3e-300], [0.0, -3e-300]])
    r = np.array([6e298, 6e298, 1.0, 0.6e200, 0.6e200, 2e-300, 2e-300])
    got = pc.find_pairs(x, r)
    np.testing.assert_array_equal(got, exact_pairs(x, r))
    assert got.tolist() == [[0, 1], [3, 4], [3, 5], [3, 6]]   # 5-6: 6e-300 apart, reach 4e-300
    for i, j in got.tolist():
        assert rational_touch(x[i], x[j], r[i] + r[j])


def test_mixed_huge_and_tiny_radii_exact():
    rng = np.random.default_rng(9)
    n = 600
    x = rng.uniform(-1e3, 1e3, (n, 2))
    r = rng.uniform(0.5, 2.0, n)
    big = rng.choice(n, 6, replace=False)
    r[big] = [1e3, 3e4, 1e8, 1e19, 1e20, 1e30][: len(big)]
    r[rng.choice(n, 20, replace=False)] = 1e-200
    got = pc.find_pairs(x, r, threads=2)
    np.testing.assert_array_equal(got, exact_pairs(x, r))


def test_sums_that_overflow_are_refused():
    with pytest.raises(ValueError, match="overflow"):
        pc.find_pairs([[0.0, 0.0], [1.0, 0.0]], [1e308, 1.0])
    with pytest.raises(FloatingPointError, match="too far apart"):
        pc.find_pairs([[-1.5e308, 0.0], [1.5e308, 0.0]], [1.0, 1.0])


finite = st.floats(allow_nan=False, allow_infinity=False)
magnitude = st.integers(-300, 300)


@st.composite
def extreme_scene(draw):
    n = draw(st.integers(2, 14))
    centre = draw(st.sampled_from([0.0, 1e12, -1e150, 1e300]))
    spread = 10.0 ** draw(st.integers(-300, 299))
    coords = draw(st.lists(st.floats(-1.0, 1.0), min_size=2 * n, max_size=2 * n))
    x = centre + spread * np.array(coords).reshape(n, 2)
    expo = draw(st.lists(magnitude, min_size=n, max_size=n))
    mant = draw(st.lists(st.floats(0.1, 1.0), min_size=n, max_size=n))
    r = np.array(mant) * 10.0 ** np.array(expo, dtype=float)
    # some discs sized to the spread, so that contacts are common
    k = draw(st.integers(0, n))
    r[:k] = spread * np.array(mant[:k])
    return np.ascontiguousarray(x), r


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(extreme_scene())
def test_find_pairs_equals_brute_force_on_extreme_scenes(scene):
    x, r = scene
    if not (np.isfinite(x).all() and np.isfinite(2 * r.max())):
        return
    ref = exact_pairs(x, r)
    np.testing.assert_array_equal(pc.find_pairs(x, r, threads=1), ref)
    np.testing.assert_array_equal(pc.find_pairs(x, r, threads=3), ref)


HANG_CASES = r"""
import time, numpy as np, pycollide as pc
t0 = time.perf_counter()
for R in (1e3, 1e4, 3e4, 1e5, 1e20):
    # touching: the small disc's centre just inside the big one's rim
    x = [[0.0, 0.0], [R + 0.2, 0.0]] if R < 1e15 else [[0.0, 0.0], [R * (1 - 1e-12), 0.0]]
    assert pc.find_pairs(x, [R, 0.3], threads=1).tolist() == [[0, 1]], R
    scene = pc.Scene(positions=x, velocities=[[0.0, 0.0], [-1.0, 0.0]], masses=[1.0, 1.0],
                     radii=[R, 0.3], dt=1e-3, steps=50, contact=pc.Contact(1e3))
    sim = pc.Simulation(scene, threads=1)
    sim.step(50)
    sim.contacts()
print("elapsed", time.perf_counter() - t0)
"""


def test_issue_hang_cases_finish(tmp_path):
    """Two touching discs of radius ratio up to 3e20: find_pairs, step and
    contacts.  Before, 3e4 took a minute and 1e20 hung in step(); the guard is
    generous (a hang, not a timing).  The child imports the pycollide under
    test (conftest.py sets PYTHONPATH) and runs outside the source tree, which
    `-c` would otherwise put first on sys.path."""
    p = subprocess.run([sys.executable, "-c", HANG_CASES], env=dict(os.environ), cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    print(p.stdout.strip())


def test_few_large_discs_cost_bounded_search_work():
    """1 % of the discs 1000x larger: the search's work (entries and cells
    examined, counted by the kernel) stays within a small factor of a
    monodisperse scene of the same N; before, each large disc looked up
    ~(2 R / cell)^2 = 1e6 cells."""
    def scene(n, seed):
        rng = np.random.default_rng(seed)
        r = np.where(rng.random(n) < 0.01, 1000.0, 1.0)
        L = float(np.sqrt((np.pi * r ** 2).sum() / 0.3))
        return rng.uniform(0, L, (n, 2)), r

    x, r = scene(20_000, 3)
    assert _hash.union_classes(x, r, 0.0, None, 1) == [1]
    mono = np.full(len(r), float(np.sqrt((r ** 2).mean())))     # same N, same area fraction
    w_mono = _hash.search_work(x, mono, 0.0, None, 1).sum()
    w_big = _hash.search_work(x, r, 0.0, None, 1).sum()
    print(f"search work: mono {w_mono}, 1% x1000 {w_big} ({w_big / w_mono:.2f}x)")
    assert w_big < 4 * w_mono
    x, r = scene(3000, 4)
    np.testing.assert_array_equal(pc.find_pairs(x, r, threads=2), exact_pairs(x, r))


def _gas(n=3000, seed=1, big=False):
    """A periodic gas; big: 1 % of the discs 400x larger (heavier by area),
    the small ones placed outside them (sparse: the large discs search the
    union hash)."""
    rng = np.random.default_rng(seed)
    r = np.full(n, 0.5)
    if big:
        r[rng.choice(n, n // 100, replace=False)] = 200.0
    L = float(np.sqrt((np.pi * r ** 2).sum() / 0.35))
    x = rng.uniform(0, L, (n, 2))
    small = r < r.max()
    for _ in range(100 if big else 0):
        p = pc.find_pairs(x, r, box=(0, 0, L, L))
        mixed = small[p[:, 0]] != small[p[:, 1]]
        bad = np.unique(np.where(small[p[mixed, 0]], p[mixed, 0], p[mixed, 1]))
        if len(bad) == 0:
            break
        x[bad] = rng.uniform(0, L, (len(bad), 2))
    return pc.Scene(positions=x, velocities=rng.normal(size=(n, 2)) * 10, masses=r ** 2 * 4,
                    radii=r, dt=1e-3, steps=10, integrator="velocity-verlet",
                    contact=pc.Contact(1e3), periodic=pc.Box(0, 0, L, L))


def test_big_discs_simulation_bitwise_across_threads():
    """A periodic gas with 1 % of the discs 400x larger (they search the
    union hash): the same bits on 1, 2 and 3 threads, and contacts() exact."""
    from _reference import brute_force_pairs

    scene = _gas(big=True)
    b = scene.periodic
    assert _hash.union_classes(np.ascontiguousarray(scene.positions), scene.radii, 0.0,
                               (b.xmin, b.ymin, b.xmax, b.ymax), 1) == [1]
    ref = None
    for t in (1, 2, 3):
        sim = pc.Simulation(_gas(big=True), threads=t)
        sim.step(200)
        if ref is None:
            ref = sim.positions.copy()
            b = sim.scene.periodic
            np.testing.assert_array_equal(
                sim.contacts(),
                brute_force_pairs(sim.positions, sim.scene.radii, box=(b.xmin, b.ymin, b.xmax, b.ymax)))
        else:
            assert np.array_equal(sim.positions, ref)


@pytest.mark.parametrize("big", [False, True])
def test_interrupted_runs_continue_bit_for_bit(big):
    """A stop at the k-th poll (as Ctrl-C would stop it: between steps, in a
    list build, in the middle of a velocity-Verlet step) raises
    KeyboardInterrupt with Simulation.timestep the steps completed; stepping
    on to the same total gives the bits of an uninterrupted run."""
    total = 60
    ref = pc.Simulation(_gas(big=big), threads=1)
    ref.step(total)
    for k in (0, 1, 2, 3, 5, 8, 13, 40, 120):
        sim = pc.Simulation(_gas(big=big), threads=1)
        _hash._interrupt_at_poll(k)
        stopped = False
        try:
            sim.step(total)
        except KeyboardInterrupt:
            stopped = True
        finally:
            _hash._interrupt_at_poll(-1)
        # (every step polls at least once)
        assert stopped or k >= total, k
        assert 0 <= sim.timestep <= total
        sim.step(total - sim.timestep)
        assert sim.timestep == total
        assert np.array_equal(sim.positions, ref.positions), k
        assert np.array_equal(sim.velocities, ref.velocities), k


def test_interrupted_find_pairs_raises_and_leaves_no_state():
    rng = np.random.default_rng(2)
    x = rng.uniform(0, 60, (5000, 2))
    r = np.full(5000, 0.5)
    _hash._interrupt_at_poll(3)
    try:
        with pytest.raises(KeyboardInterrupt):
            pc.find_pairs(x, r, threads=1)
    finally:
        _hash._interrupt_at_poll(-1)
    np.testing.assert_array_equal(pc.find_pairs(x, r, threads=2), exact_pairs(x, r))


def test_real_sigint_stops_a_long_step():
    """A real SIGINT, sent by a timer while the kernel runs with the GIL
    released, raises KeyboardInterrupt from step() within a fraction of a
    second (the kernels run the handler at most every 0.05 s)."""
    if threading.current_thread() is not threading.main_thread():
        pytest.fail("signals need the main thread")
    sim = pc.Simulation(_gas(n=2000), threads=2)
    sim.step(5)                          # warm
    sent = []

    def fire():
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(0.3, fire)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.step(10 ** 9)            # hours of work without the interrupt
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, old)
    latency = time.perf_counter() - sent[0]
    print(f"stopped {latency * 1e3:.1f} ms after SIGINT, {sim.timestep} steps done")
    assert latency < 10.0                 # a hang guard on a loaded host, not a timing
    assert 0 < sim.timestep < 10 ** 9
    assert sim._engine.steps_last_call == sim.timestep - 5
    sim.step(3)                          # and it steps on


def test_a_recording_handler_still_stops_the_kernel():
    """The CLI's handler only records the signal (it never raises); through
    set_stop_check the running step() still stops at its next poll."""
    sim = pc.Simulation(_gas(n=2000), threads=1)
    seen = []
    old = signal.signal(signal.SIGINT, lambda s, f: seen.append(s))
    _hash.set_stop_check(lambda: bool(seen))
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.step(10 ** 9)
    finally:
        timer.cancel()
        _hash.set_stop_check(None)
        signal.signal(signal.SIGINT, old)
    assert seen == [signal.SIGINT]
    assert 0 < sim.timestep < 10 ** 9
    # contacts() and energy() do not ask the check (the CLI's writers may
    # still query the engine after the signal)
    _hash.set_stop_check(lambda: True)
    try:
        sim.energy()
        sim.contacts()
    finally:
        _hash.set_stop_check(None)


def test_dense_polydisperse_scenes_keep_the_fine_search():
    """At 1:100 with 0.5 % large discs (test_extreme's scene) the small
    discs are dense: one run of buckets per row of the wide block beats 9
    large cells' worth of them, and the cost model keeps the fine search."""
    from test_extreme import bidisperse

    x, r, _, L = bidisperse()
    assert _hash.union_classes(x, r, 0.0, None, 1) == []
    assert _hash.union_classes(x, r, 0.0, (0, 0, L, L), 1) == []
