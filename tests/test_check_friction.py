"""check with friction (docs/check.md): the sticking contacts' tangential-rotational
mode is in the stability bound, and the report gives the sticking and sliding regimes.

The bound is shown, not claimed: a disc resting on a floor with a stiff tangential
spring runs just below the bound check prints and blows up just above it.
"""
import math

import numpy as np
import pytest

import pycollide as pc
from pycollide.analysis.check import check_scene
from pycollide.analysis.stability import governing_map, stable_dt


def _resting(dt, kt_factor=10.0, integrator="velocity-verlet", steps=4000):
    K, m, r = 1e5, 1.0, 0.5
    y = r - m * 9.81 / K                    # resting overlap
    return pc.Scene(positions=[[0.0, y]], velocities=[[1e-3, 0.0]], masses=[m], radii=[r],
                    dt=dt, steps=steps, integrator=integrator, contact=pc.Contact(K, 0.0),
                    walls=pc.Walls(-50.0, 0.0, 50.0, 10.0, K), gravity=(0.0, -9.81),
                    friction=pc.Friction(0.5, kt_factor * K, 0.0))


def test_tangential_mode_in_the_bound_and_the_report():
    rep = check_scene(_resting(1e-4))
    n = rep.notes
    tw = n["tangential_wall"]
    assert tw["K"] == 3 * 10.0 * 1e5 and tw["m_eff"] == 1.0
    assert math.isclose(tw["omega"], math.sqrt(3e6), rel_tol=1e-12)
    # the tangential mode is the stiffest: it sets velocity Verlet's bound, 2 / omega
    assert math.isclose(n["stable_dt"]["velocity-verlet"], 2 / math.sqrt(3e6), rel_tol=1e-6)
    text = rep.format()
    assert "tangential wall" in text
    assert "rolls without slipping below atan(3 MU) = 56.3 deg" in text
    assert "v_t / v_n > 3 MU (1 + e) = 3" in text         # undamped: e = 1, 3 * 0.5 * 2


def test_default_kt_is_softer_than_the_normal_spring():
    s = _resting(1e-4).replace(friction=pc.Friction(0.5))
    n = check_scene(s).notes
    # 3 KT / m with KT = 2 K / 7: omega_t^2 = 6/7 omega_n^2
    assert math.isclose(n["tangential_wall"]["omega"] ** 2, 6 / 7 * n["wall"]["omega"] ** 2,
                        rel_tol=1e-12)


@pytest.mark.parametrize("side,stable", [(0.9, True), (0.99, True), (1.01, False), (1.1, False)])
def test_the_bound_is_where_the_run_goes_unstable(side, stable):
    # MU = 100: the Coulomb cap never engages, so the sticking spring's linear
    # instability is not hidden by sliding
    sticky = _resting(1e-4).replace(friction=pc.Friction(100.0, 1e6, 0.0))
    bound = check_scene(sticky).notes["stable_dt"]["velocity-verlet"]
    scene = sticky.replace(dt=side * bound)
    rep = check_scene(scene)
    flagged = [p for p in rep.problems if p.code == "stiffness"]
    assert bool(flagged) != stable, rep.format()
    if flagged:
        assert "tangential" in flagged[0].message
    sim = pc.Simulation(scene, threads=1)
    e0 = sim.energy().total
    try:
        sim.step(4000)
        e = sim.energy().total
        grew = not np.isfinite(e) or e > e0 * (1 + 1e-3)
    except pc.InstabilityError:
        grew = True
    assert grew != stable, (side, e0)


def _damped(dt, integrator, C, friction, kick=(1e-3, 0.0)):
    return _resting(dt, integrator=integrator).replace(
        contact=pc.Contact(1e5, C), walls=pc.Walls(-50.0, 0.0, 50.0, 10.0, 1e5),
        friction=friction, velocities=[kick])


@pytest.mark.parametrize("integrator,C,friction,binds", [
    # velocity Verlet opens each frictional step with F(x', v*): symplectic Euler's
    # bound, for the damped normal spring (a soft KT without CT leaves it the binding
    # one; the kick along y excites it) as for the tangential one
    ("velocity-verlet", 400.0, pc.Friction(100.0, 1e3, 0.0), "wall"),
    ("velocity-verlet", 400.0, pc.Friction(100.0), "tangential wall"),
    ("velocity-verlet", 0.0, pc.Friction(100.0, 1e5, 231.0), "tangential wall"),
    # explicit Euler's tangential history advances before its force: symplectic
    # Euler's bound for the tangential mode (explicit Euler's own for the normal one)
    ("explicit-euler", 400.0, pc.Friction(100.0), "tangential wall"),
    ("symplectic-euler", 400.0, pc.Friction(100.0), "tangential wall"),
])
@pytest.mark.parametrize("side", [0.95, 1.05])
def test_the_damped_bound_is_where_the_run_goes_unstable(integrator, C, friction, binds, side):
    """Damped springs with friction: check's bound is the measured one within 5 %,
    whichever map governs (stability.governing_map) and whichever spring binds."""
    base = _damped(1e-4, integrator, C, friction, kick=(1e-3, 1e-2))
    rep = check_scene(base)
    bound = rep.notes["stable_dt"][integrator]
    key = binds.replace(" ", "_")
    mapped = governing_map(integrator, binds, True)
    assert bound == stable_dt(mapped, rep.notes[key]["omega"], rep.notes[key]["zeta"])
    scene = base.replace(dt=side * bound)
    rep = check_scene(scene)
    assert bool([p for p in rep.problems if p.code == "stiffness"]) == (side > 1), rep.format()
    sim = pc.Simulation(scene, threads=1)
    e0, v0 = sim.energy().total, np.abs(scene.velocities).max()
    v = 0.0
    try:
        for _ in range(8):
            sim.step(500)
            v = max(v, np.abs(sim.velocities).max())
        e = sim.energy().total
        # (the kick's energy is 1e-5 of the 4.9 J, and a grown normal mode makes the
        # disc hop off the floor, which bounds it: the speeds show it first)
        grew = not np.isfinite(e) or e > e0 * (1 + 1e-3) or not v < 3.0 * v0
    except pc.InstabilityError:
        grew = True
    assert grew == (side > 1), (bound, e0, v0, v)


def test_mu_zero_has_no_tangential_mode():
    """MU = 0 carries no tangential force: the bound and the springs are the
    frictionless scene's."""
    plain = _damped(1e-4, "velocity-verlet", 400.0, None)
    zero = plain.replace(friction=pc.Friction(0.0, 3e5, 50.0))
    a, b = check_scene(plain).notes, check_scene(zero).notes
    assert a["stable_dt"] == b["stable_dt"]
    assert "tangential_wall" not in b


def test_the_report_applies_the_slope_rule_to_the_scenes_own_slopes():
    """Segments at 10 and 70 degrees with MU = 0.5 (atan 1.5 = 56.3 deg): a disc rolls
    on one and slides on the other; a rounded point has no slope.  Under gravity down
    only the floor carries weight.  Under gravity slanted by 60 degrees towards +x the
    floor is a slope of 60 degrees (slides), the right wall one of 30 (rolls), the left
    wall and the ceiling carry nothing, and the segments are at 50 and 10 degrees to
    gravity's horizontal (both roll).  MU = 0 has no regimes."""
    segs = [[0.0, 0.0, 10 * math.cos(math.radians(a)), 10 * math.sin(math.radians(a)), 1e5]
            for a in (10.0, 70.0)] + [[3.0, 3.0, 3.0, 3.0, 1e5]]
    scene = _resting(1e-4).replace(friction=pc.Friction(0.5), segments=np.array(segs))
    rep = check_scene(scene)
    sl = rep.notes["friction"]["slopes"]
    roll, slide, lo, hi = sl["segments"]
    assert (roll, slide) == (1, 1)
    assert lo == pytest.approx(10.0) and hi == pytest.approx(70.0)
    assert "under gravity: segments at 10 to 70 deg: 1 where a disc rolls, 1 where it " \
           "slides; floor at 0 deg: rolls\n" in rep.format()
    g = 9.81
    tilted = scene.replace(gravity=(g * math.sin(math.radians(60.0)),
                                    -g * math.cos(math.radians(60.0))))
    sl = check_scene(tilted).notes["friction"]["slopes"]
    roll, slide, lo, hi = sl["segments"]
    assert (roll, slide) == (2, 0)
    assert lo == pytest.approx(10.0) and hi == pytest.approx(50.0)
    walls = {side: (t, regime) for side, t, regime in sl["walls"]}
    assert set(walls) == {"floor", "right wall"}
    assert walls["floor"][1] == "slides" and walls["floor"][0] == pytest.approx(60.0)
    assert walls["right wall"][1] == "rolls" and walls["right wall"][0] == pytest.approx(30.0)
    assert check_scene(scene.replace(gravity=None)).notes["friction"]["slopes"] is None
    tiny = scene.replace(gravity=(0.0, -1e-300))
    assert check_scene(tiny).notes["friction"]["slopes"]["segments"][:2] == (1, 1)
    assert check_scene(scene.replace(friction=pc.Friction(0.0))).notes["friction"][
        "slopes"] is None


def test_the_guard_sees_energy_pumped_into_the_tangential_springs():
    """A sticking disc on a floor with CT = 231 at 1.08 of symplectic Euler's bound: the
    tangential mode oscillates with period 2 and the Coulomb cap (MU = 1000) holds it,
    so the kinetic + gravity energy stays within the guard's tolerance while the
    tangential springs gain several times the run's energy.  The guard counts them and
    stops the run; the same disc at 0.8 of the bound runs to its end."""
    from pycollide.analysis.guard import RunGuard
    from pycollide.simulation import InstabilityError
    K, m, r, g = 1e4, 1.0, 0.5, 9.81
    base = pc.Scene(positions=[[0.0, r - m * g / K]], velocities=[[0.05, 0.0]], masses=[m],
                    radii=[r], dt=1e-3, steps=3000, integrator="velocity-verlet",
                    contact=pc.Contact(K, 0.0), walls=pc.Walls(-10.0, 0.0, 10.0, 10.0, K),
                    gravity=(0.0, -g), friction=pc.Friction(1000.0, K, 231.0),
                    angular_velocities=[-0.03])
    bound = check_scene(base).notes["stable_dt"]["velocity-verlet"]
    for side, stops in ((1.08, True), (0.8, False)):
        scene = base.replace(dt=side * bound)
        sim, guard = pc.Simulation(scene, threads=1), RunGuard(scene)
        stopped, kinetic_gain = None, 0.0
        try:
            for _ in range(100):
                frame = sim.frame()
                if guard.e0 is not None:
                    kinetic_gain = max(kinetic_gain, frame.kinetic
                                       + guard._gravity_pe(frame.positions) - guard.e0)
                guard.check_frame(frame)
                sim.step(30)
        except InstabilityError as e:
            stopped = e
        assert (stopped is not None) == stops, (side, sim.energy())
        # kinetic + gravity alone never left the tolerance: the springs are what it sees
        assert kinetic_gain < guard.tol * guard.scale
        if stops:
            assert "tangential spring" in str(stopped)


def test_spins_out_of_range_are_an_overflow():
    """With friction the spins are stepped and in the energy: omega = 1e155 gives
    I omega^2 / 2 past float64, an overflow problem (the run would stop at step 0 on a
    non-finite energy); without friction the spin column is never used."""
    base = _resting(1e-4).replace(friction=pc.Friction(0.5), angular_velocities=[1e155])
    rep = check_scene(base)
    over = [p for p in rep.problems if p.code == "overflow"]
    assert over and "omega = 1e+155" in over[0].message and not rep.safe
    assert not [p for p in check_scene(base.replace(friction=None)).problems
                if p.code == "overflow"]
    ok = check_scene(base.replace(angular_velocities=[3.0]))
    assert not [p for p in ok.problems if p.code == "overflow"]
    assert ok.notes["largest_rotational_energy"] == pytest.approx(0.25 * 0.5 ** 2 * 9.0)


def _hexagonal_packing(dt, CT, side=8, r=0.5, K=1e5):
    # a periodic hexagonal packing of equal discs, each pressed 1e-3 of a diameter into
    # its six neighbours, every disc turning the same way at 1e-3 rad/s
    d = 2 * r * (1 - 1e-3)
    pts = np.array([[(a + 0.5 * (b % 2)) * d, b * d * math.sqrt(3) / 2]
                    for b in range(side) for a in range(side)]) + 0.25
    n = len(pts)
    return pc.Scene(positions=pts, velocities=np.zeros((n, 2)), masses=np.ones(n),
                    radii=np.full(n, r), dt=dt, steps=0, integrator="velocity-verlet",
                    contact=pc.Contact(K, 20.0),
                    periodic=pc.Box(0.0, 0.0, side * d, side * d * math.sqrt(3) / 2),
                    friction=pc.Friction(100.0, K, CT), angular_velocities=np.full(n, 1e-3))


@pytest.mark.parametrize("side", [0.95, 1.05])
def test_the_packed_turning_bound_is_where_a_packing_goes_unstable(side):
    """A hexagonal packing with CT = 100 (the pair mode's damping ratio 0.39): when every
    disc turns the same way the mode has 2x the omega and the damping ratio, and its
    symplectic-Euler bound (6.3e-4 s) lies below the isolated contact's (1.8e-3) and
    below 5 steps per half period (8.8e-4).  check is SAFE below it and raises a
    stiffness problem above; the spins die out below and grow more than 1000-fold
    within 500 steps above (to 1.9 rad/s at step 250, where the growth saturates)."""
    probe = _hexagonal_packing(1e-4, 100.0)
    pair = check_scene(probe).notes["tangential_pair"]
    packed = stable_dt("symplectic-euler", 2 * pair["omega"], 2 * pair["zeta"])
    assert packed < stable_dt("symplectic-euler", pair["omega"], pair["zeta"]) / 2
    assert packed < pair["contact_time"] / 5
    scene = _hexagonal_packing(side * packed, 100.0)
    rep = check_scene(scene)
    flagged = [p for p in rep.problems if p.code == "stiffness"]
    assert rep.safe == (side < 1) and bool(flagged) == (side > 1), rep.format()
    if flagged:
        assert "packed together" in flagged[0].message
    sim = pc.Simulation(scene, threads=1)
    spin = 0.0
    for _ in range(10):
        sim.step(50)
        spin = max(spin, float(np.abs(sim.angular_velocities).max()))
    assert (spin > 1.0) if side > 1 else (spin < 1e-6), spin


def _damped_packing():
    """(scene, pair notes, packed bound): the hexagonal packing without friction under
    symplectic Euler, damping ratio 0.5 (C = 223.6), small random velocities; its
    fastest normal mode's bound (sqrt(3)x the omega and the damping ratio)."""
    rng = np.random.default_rng(0)
    probe = _hexagonal_packing(1e-4, 100.0)
    plain = probe.replace(friction=None, angular_velocities=None, integrator="symplectic-euler",
                          contact=pc.Contact(1e5, 223.6),
                          velocities=rng.normal(0.0, 1e-3, size=(probe.n, 2)))
    pair = check_scene(plain).notes["pair"]
    return plain, pair, stable_dt("symplectic-euler", math.sqrt(3) * pair["omega"],
                                  math.sqrt(3) * pair["zeta"])


@pytest.mark.parametrize("side", [0.95, 1.05])
def test_the_packed_normal_bound_binds_a_damped_packing(side):
    """The same packing without friction under symplectic Euler, damping ratio 0.5 (C
    = 223.6): its fastest normal mode has sqrt(3)x the omega and the damping ratio, a
    bound (1.18e-3 s) below 5 steps per contact (1.62e-3).  check is SAFE below it and
    raises a stiffness problem above; small random velocities stay small below and
    grow to 0.5 m/s above."""
    plain, pair, packed = _damped_packing()
    assert packed < pair["contact_time"] / 5
    scene = plain.replace(dt=side * packed)
    rep = check_scene(scene)
    flagged = [p for p in rep.problems if p.code == "stiffness"]
    assert rep.safe == (side < 1) and bool(flagged) == (side > 1), rep.format()
    sim = pc.Simulation(scene, threads=1)
    sim.step(500)
    speed = np.abs(sim.velocities).max()
    assert (speed > 0.1) if side > 1 else (speed < 1e-3), speed


def test_every_fix_of_a_damped_packing_suggests_a_dt_inside_its_packed_bound():
    """Where heavy damping puts the packed bound below 5 steps per contact, the
    stiffness and steps-per-contact fixes suggest a dt inside it too (they suggested
    5 steps per contact, a dt that check calls UNSAFE and that blows up)."""
    import re
    plain, pair, packed = _damped_packing()
    for dt in (4.5e-3, 1.9e-3):
        rep = check_scene(plain.replace(dt=dt))
        fixes = [p for p in rep.problems if p.code in ("stiffness", "steps-per-contact")]
        assert fixes
        for p in fixes:
            suggested = float(re.match(r"use dt <= ([0-9.e+-]+)", p.fix).group(1))
            assert suggested < packed, (dt, p.code, p.fix)
            assert check_scene(plain.replace(dt=suggested)).safe
