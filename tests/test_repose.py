"""The angle of repose (issue 20): tools/repose.py's pour, with and without friction.

The slow test is the issue's pour: 5,000 discs with MU = 0.5 against the same pour
without friction (the issue asks for 15 to 35 degrees and under 5; measured: 16.3 / 16.7
and -0.1 / -0.3, see test_angle_of_repose_5000; LAMMPS pours heaps of the same angles,
see test_lammps_pours_the_same_scene and tools/repose.py).  The
default suite runs the same pour with 400 discs (a heap about 12 discs high, some 20 s on
two threads), too small for the issue's band (its flanks are short), but enough to show
that friction is what makes a heap: see test_friction_makes_a_steeper_heap for its
thresholds.  No time is asserted.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import repose  # noqa: E402


def run_pour(n, mu):
    scene, geom = repose.pour_scene(n, mu=mu, seed=0)
    p = repose.pour(scene, geom, n, threads=2)
    left, right = repose.repose_angles(p.positions, p.radii, geom.box_width)
    print(f"n={n} mu={mu}: {p.steps} steps, settled {p.settled}, kinetic {p.kinetic:.3g} J "
          f"(threshold {p.threshold:.3g} J), flanks {left.angle:.2f} {right.angle:.2f} degrees")
    return p, left, right


def test_profile_and_angles_of_a_drawn_triangle():
    """The measurement itself: discs laid in columns under a heap of known flanks (apex 40 m
    high on the axis, 20 degrees on the left, 30 on the right) give those angles back
    within a degree."""
    rng = np.random.default_rng(1)
    xs, ys, rs = [], [], []
    for x in np.arange(-149.5, 150.0, 0.5):
        h = 40.0 - abs(x) * math.tan(math.radians(20.0 if x < 0 else 30.0))
        for y in np.arange(0.5, h, 1.0):
            xs.append(x)
            ys.append(y)
            rs.append(rng.uniform(0.4, 0.6))
    pos = np.stack([xs, ys], axis=1)
    r = np.array(rs)
    left, right = repose.repose_angles(pos, r, 300.0)
    assert left.angle == pytest.approx(20.0, abs=1.0)
    assert right.angle == pytest.approx(30.0, abs=1.0)
    assert left.x_to < 0 < right.x_from


@pytest.mark.parametrize("floor", ["flat", "rough"])
def test_pour_scene_is_safe_and_settles_nothing_at_first(floor):
    from pycollide.analysis.check import check_scene

    scene, geom = repose.pour_scene(400, mu=0.5, floor=floor)
    rep = check_scene(scene)
    # safe; the one note is the lightest pair's 17 steps per contact (0.3 m discs)
    assert rep.safe and [p.code for p in rep.problems] == ["steps-per-contact"]
    assert rep.problems[0].severity == "warning"
    narrow, _ = repose.pour_scene(400, mu=0.5, floor=floor, radii=(0.4, 0.6))
    assert check_scene(narrow).problems == []
    assert scene.friction.mu == 0.5 and scene.fixed[400:].all() and not scene.fixed[:400].any()
    # the glued discs of the rough floor lie on y = 0; the flat floor is the wall alone
    assert (scene.fixed & (scene.positions[:, 1] < 1.0)).any() == (floor == "rough")
    assert np.all(scene.positions[:400, 1] > geom.y_opening)
    assert np.all(np.abs(scene.positions[:, 0]) + scene.radii <= 0.5 * geom.box_width)


def test_friction_makes_a_steeper_heap():
    """400 discs, both pours (seed 0), on the box's floor wall.  Measured (tools/repose.py
    --n 400): with friction flanks of 18.5 and 17.3 degrees, without -0.7 and -1.0 degrees;
    seeds 1 to 6 gave 14.3 / 11.3, 11.3 / 8.4, 6.8 / 11.4, 8.5 / 8.5, 7.8 / 15.0 and
    8.0 / 10.3 with friction against at most 3.1 in size without, so one flank of a heap
    12 discs high varies by several degrees.  The thresholds hold for every value
    seen: with friction each flank above 3 degrees and their mean above 4, without
    friction each under 4 in size, and the mean with friction at least 4 degrees above
    the mean without (seed 0: 18.7; the other seeds 8.5 to 11.4).  The issue's band (15 to
    35 degrees) is for 5,000 discs."""
    rough, rl, rr = run_pour(400, 0.5)
    smooth, sl, sr = run_pour(400, None)
    assert rough.settled and smooth.settled
    assert rough.in_funnel == 0 and smooth.in_funnel == 0
    assert rl.angle > 3.0 and rr.angle > 3.0 and 0.5 * (rl.angle + rr.angle) > 4.0
    assert abs(sl.angle) < 4.0 and abs(sr.angle) < 4.0
    assert 0.5 * (rl.angle + rr.angle) > 0.5 * (sl.angle + sr.angle) + 4.0


@pytest.mark.slow
def test_angle_of_repose_5000():
    """The issue's pour: 5,000 discs (radii 0.3 to 0.7 m), MU = 0.5 against none (260 s
    and 300 s on one core each).  Measured (seed 0, tools/repose.py): with friction flanks
    of 16.3 and 16.7 degrees, the toe clear of the side walls; without friction the heap's
    base slides along the floor wall and the pour spreads from wall to wall, a layer
    sloping -0.1 and -0.3 degrees.  The pour is chaotic: seeds 0 to 7 give flanks of 14.3
    to 19.0 degrees, mean 17.2, every heap (the mean of its flanks) 15.7 to 18.8
    (tools/repose.py's docstring has the table; radii 0.4 to 0.6 pour heaps 2.5 degrees
    lower).  The test asserts seed 0 on this build: each flank with friction within 15
    to 35 degrees, under 5 in size without, and friction at least 12 degrees steeper on
    average (measured 16.7)."""
    rough, rl, rr = run_pour(5000, 0.5)
    smooth, sl, sr = run_pour(5000, None)
    assert rough.settled and smooth.settled
    assert rough.in_funnel == 0 and smooth.in_funnel == 0
    assert 15.0 <= rl.angle <= 35.0 and 15.0 <= rr.angle <= 35.0
    assert abs(sl.angle) < 5.0 and abs(sr.angle) < 5.0
    assert 0.5 * (rl.angle + rr.angle) > 0.5 * (sl.angle + sr.angle) + 12.0


def test_lammps_pours_the_same_scene():
    """tools/repose.py --engine lammps: the 400-disc pour scene in LAMMPS pair_style
    granular (tools/peers/lammps_granular.Simulation) follows pycollide's (with LAMMPS's
    lever arms, use_lammps_lever_arms) trajectory over
    the first 3000 steps, the first discs falling out of the funnel along its fixed discs,
    stepped in chunks as the pour steps them, with a lift (translate) of the funnel and the
    discs in it after 2000.  The same law, discs, walls, gravity and time step: the codes
    differ in the order of their sums only, and the pour amplifies that by about 100 every
    1000 steps once discs collide (measured: 8.5e-14 m after these 3000 steps; without
    the lift 0 after 2000 steps, 4e-13 m after 3000, 9e-11 after 4000, 1.5e-8 after 5000,
    6e-4 after 6000), so the test stops at 3000, where 1e-8 leaves room for another
    build's rounding.  Skipped without the peers extra's lammps module."""
    pytest.importorskip("lammps")
    scene, geom = repose.pour_scene(400, mu=0.5, seed=0)
    runs = {}
    for engine in ("pycollide", "lammps"):
        # (pycollide with LAMMPS's lever arms in the contact velocity: the law's own
        # differ by order delta / r, docs/format.md section 7)
        sim, kinetic_of = repose.open_simulation(scene, threads=1, engine=engine,
                                                 lammps_arms=engine == "pycollide")
        sim.step(1000)
        sim.step(1000)
        lifted = repose.raise_funnel(sim, geom, 1.5)
        sim.step(1000)
        runs[engine] = (sim.positions.copy(), sim.velocities.copy(), kinetic_of(sim), lifted)
        if engine == "lammps":
            sim.close()
    (xp, vp, kp, gp), (xl, vl, kl, gl) = runs["pycollide"], runs["lammps"]
    moving = ~scene.fixed
    assert np.count_nonzero(xp[moving, 1] < geom.y_opening + 1.5) > 0   # some left the funnel
    assert gp == gl
    np.testing.assert_allclose(xl, xp, rtol=0, atol=1e-8)
    np.testing.assert_allclose(vl, vp, rtol=0, atol=1e-6)
    assert kl == pytest.approx(kp, rel=1e-9)


def test_discs_that_never_turn_are_lammps_only():
    """--no-rotation (a diagnostic outside the law): pycollide refuses it; in LAMMPS
    (fix nve) the discs fall and touch the funnel's discs with spins that stay 0, where
    the law's discs turn (and the first discs have left the funnel).  The LAMMPS half is
    skipped without lammps."""
    scene, geom = repose.pour_scene(400, mu=0.5, seed=0)
    with pytest.raises(ValueError, match="LAMMPS only"):
        repose.open_simulation(scene, engine="pycollide", rotation=False)
    pytest.importorskip("lammps")
    spins = {}
    for rotation in (True, False):
        sim, _ = repose.open_simulation(scene, engine="lammps", rotation=rotation)
        sim.step(3000)
        assert np.count_nonzero(sim.positions[:400, 1] < geom.y_opening) > 0
        spins[rotation] = sim.spins.copy()
        sim.close()
    assert np.all(spins[False] == 0.0)
    assert np.count_nonzero(spins[True]) > 0


def test_rolling_resistance_is_lammps_only():
    """--rolling (a diagnostic outside the law): pycollide refuses it, and a rolling
    coefficient that is not positive, or a scene without friction, is refused in either
    code.  A disc rolling without
    slipping along the floor (v = 1 m/s, omega = -v / r) rolls on at 1 m/s under the law
    of section 7, in pycollide and in LAMMPS; with LAMMPS's ``rolling sds KT CT 0.1`` the
    rolling torque MU_ROLL |F_n| r brakes it at (2/3) MU_ROLL g = 0.654 m/s^2, to 0.346 m/s
    after 1 s (measured: 0.34600).  The LAMMPS half is skipped without lammps."""
    import pycollide as pc
    r, m, K, g, mu_roll = 0.5, 1.0, 1e5, 9.81, 0.1
    scene = pc.Scene(positions=[[0.0, r - m * g / K]], velocities=[[1.0, 0.0]],
                     masses=[m], radii=[r], dt=1e-4, steps=10_000, contact=pc.Contact(K, 5.0),
                     walls=pc.Walls(-50.0, 0.0, 50.0, math.inf, K), gravity=(0.0, -g),
                     friction=pc.Friction(0.5), angular_velocities=[-1.0 / r],
                     integrator="velocity-verlet")
    with pytest.raises(ValueError, match="LAMMPS only"):
        repose.open_simulation(scene, engine="pycollide", rolling=mu_roll)
    for bad in (0.0, -0.1, math.nan):
        with pytest.raises(ValueError, match="positive"):
            repose.open_simulation(scene, engine="lammps", rolling=bad)
    with pytest.raises(ValueError, match="frictional scene"):
        repose.open_simulation(scene.replace(friction=None), engine="lammps", rolling=mu_roll)
    sim, _ = repose.open_simulation(scene, engine="pycollide")
    sim.step(10_000)
    assert sim.velocities[0, 0] == pytest.approx(1.0, abs=1e-3)
    pytest.importorskip("lammps")
    speeds = {}
    for rolling in (None, mu_roll):
        sim, _ = repose.open_simulation(scene, engine="lammps", rolling=rolling)
        sim.step(10_000)
        speeds[rolling] = float(sim.velocities[0, 0])
        sim.close()
    assert speeds[None] == pytest.approx(1.0, abs=1e-3)
    assert speeds[mu_roll] == pytest.approx(1.0 - 2.0 / 3.0 * mu_roll * g * 1.0, abs=0.01)


@pytest.mark.parametrize("argv, says", [
    (["--rolling", "0.1"], "--case friction"),
    (["--rolling", "0.1", "--case", "friction"], "LAMMPS only"),
    (["--rolling", "0.1", "--case", "friction", "--engine", "lammps", "--mu", "0"],
     "frictional scene"),
    (["--rolling", "-1", "--case", "friction", "--engine", "lammps"], "positive"),
    (["--rolling", "0.1", "--case", "friction", "--engine", "lammps", "--no-rotation"],
     "discs that turn"),
    (["--no-rotation"], "LAMMPS only"),
])
def test_diagnostics_are_refused_before_a_pour(argv, says, capsys):
    """The command line refuses a diagnostic it cannot pour with the sentence of
    repose.diagnostic_problem, which open_simulation raises too (exit 2, before any
    scene is built or lammps imported)."""
    with pytest.raises(SystemExit) as e:
        repose.main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
