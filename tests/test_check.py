"""pycollide check (the report before a run) and the run-time guard of simulate."""
import glob
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import pycollide as pc
from pycollide.analysis.check import RunGuard, check_scene, stable_dt, stable_step
from pycollide.frames import Frame
from pycollide.simulation import InstabilityError
from pycollide.io.trajectory import read_trajectory

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "pycollide", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


# ----------------------------------------------------------------------------- scenes

def gas(n=100, K=1e3, dt=1e-3, integrator="velocity-verlet", offset=0.0, seed=0, steps=1000,
        damping=0.0, gravity=None):
    """Unit discs (r = 0.5) on a jittered lattice of spacing 1.5 in a periodic box."""
    rng = np.random.default_rng(seed)
    m = int(np.ceil(np.sqrt(n)))
    g = np.stack(np.meshgrid(np.arange(m), np.arange(m)), -1).reshape(-1, 2)[:n]
    x = (g + 0.5) * 1.5 + rng.uniform(-0.2, 0.2, (n, 2))
    v = rng.normal(size=(n, 2))
    v -= v.mean(0)
    L = m * 1.5
    return pc.Scene(positions=x + offset, velocities=v, masses=np.ones(n), radii=np.full(n, 0.5),
                    dt=dt, steps=steps, integrator=integrator, contact=pc.Contact(K, damping),
                    periodic=pc.Box(offset, offset, offset + L, offset + L), gravity=gravity)


def stiff_stack(n=5, K=1e9, dt=1e-3, integrator="symplectic-euler", steps=1000):
    """A column of unit discs resting on a floor under gravity (walls of the same K)."""
    x = np.array([[0.0, 0.5 + k * (1.0 - 1e-9)] for k in range(n)])
    return pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n),
                    radii=np.full(n, 0.5), dt=dt, steps=steps, integrator=integrator,
                    contact=pc.Contact(K), walls=pc.Walls(-0.5, 0, 0.5, 100, K),
                    gravity=(0.0, -9.81))


def bullet(v=1e4, K=1e5, dt=1e-4):
    """One disc at v m/s at a wall of 11 touching discs."""
    ys = np.arange(-5, 6) * 1.0
    x = np.vstack([[[0.0, 0.25]], np.stack([np.full(len(ys), 5.0), ys], 1)])
    vel = np.zeros_like(x)
    vel[0, 0] = v
    n = len(x)
    return pc.Scene(positions=x, velocities=vel, masses=np.ones(n), radii=np.full(n, 0.5),
                    dt=dt, steps=100, integrator="velocity-verlet", contact=pc.Contact(K))


def deep_overlaps():
    """One pair 30 % of a radius deep, one shallow pair (5 %), one free disc."""
    x = np.array([[0.0, 0.0], [0.85, 0.0], [5.0, 0.0], [5.975, 0.0], [10.0, 0.0]])
    n = len(x)
    return pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n),
                    radii=np.full(n, 0.5), dt=2e-4, steps=1000, integrator="velocity-verlet",
                    contact=pc.Contact(1e4))


def polydisperse(ratio=100.0):
    """Two discs of radius 5 and a 20 x 20 patch of radius 5/ratio."""
    R = 5.0
    r = R / ratio
    patch = np.stack(np.meshgrid(np.arange(20), np.arange(20)), -1).reshape(-1, 2) * (2.4 * r)
    x = np.vstack([[[0.0, 0.0], [20.0, 0.0]], patch + [7.0, -1.0]])
    n = len(x)
    v = np.random.default_rng(0).normal(size=(n, 2)) * 0.1
    return pc.Scene(positions=x, velocities=v, masses=np.ones(n),
                    radii=np.r_[[R, R], np.full(len(patch), r)], dt=1e-4, steps=1000,
                    integrator="velocity-verlet", contact=pc.Contact(1e4))


def _single_hash():
    """True when this build hashes every disc with one cell size (sized by the largest)."""
    from pycollide.core import _hash

    try:
        snaps = _hash.hash_cells(np.zeros((1, 2)), np.ones(1), 0.0, None, 1)
    except TypeError:
        return True
    return isinstance(snaps, dict)


def clump(n=300):
    """n discs of radius 0.5 dropped at random into a 1 x 1 square."""
    x = np.random.default_rng(1).uniform(0, 1, (n, 2))
    return pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n),
                    radii=np.full(n, 0.5), dt=1e-4, steps=10, integrator="velocity-verlet",
                    contact=pc.Contact(1e3, 10.0))


SCENES = {
    "safe gas": (lambda: gas(), []),
    "stiff stack": (lambda: stiff_stack(), ["stiffness"]),
    "bullet": (lambda: bullet(), ["tunnelling"]),
    "deep overlaps": (lambda: deep_overlaps(), ["overlap"]),
    # one hash sized by the largest disc crowds the small ones into a few cells; a hash per
    # radius class (the polydisperse hashing) does not, and then only the ratio is reported
    "polydisperse 1:100": (lambda: polydisperse(),
                           ["crowding", "radius-ratio"] if _single_hash() else ["radius-ratio"]),
    "far offset": (lambda: gas(offset=1e12), ["precision"]),
    "clump": (lambda: clump(), ["overlap", "crowding"]),
}


@pytest.mark.parametrize("name", list(SCENES))
def test_each_scene_reports_exactly_its_problems(name):
    make, codes = SCENES[name]
    rep = check_scene(make())
    assert sorted(rep.codes) == sorted(codes), rep.format()
    # crowding and radius ratio slow a run down but do not make it unsafe
    assert rep.safe == all(c in ("crowding", "radius-ratio") for c in codes)
    slow = {p.severity for p in rep.problems if p.code in ("crowding", "radius-ratio")}
    assert slow <= {"warning"}
    text = rep.format()
    for p in rep.problems:
        assert p.fix and f"[{p.code}]" in text and p.fix in text
    assert ("UNSAFE" in text) == (not rep.safe)


def test_numbers_in_the_stiff_stack_report():
    rep = check_scene(stiff_stack())
    n = rep.notes
    assert n["pair"]["m_eff"] == 0.5 and n["wall"]["m_eff"] == 1.0
    assert n["pair"]["omega"] == pytest.approx(math.sqrt(2e9))
    assert n["stable_dt"]["symplectic-euler"] == pytest.approx(2 / math.sqrt(2e9))
    assert n["stable_dt"]["velocity-verlet"] == pytest.approx(2 / math.sqrt(2e9), rel=1e-6)
    assert n["stable_dt"]["explicit-euler"] == 0.0
    assert math.isinf(n["stable_dt"]["implicit-euler"])
    stiff = [p for p in rep.problems if p.code == "stiffness"]
    # 2 / omega = 4.47e-5 is the linear limit; 5 steps per contact (pi / omega / 5) is advised
    assert "use dt <= 1.4e-05 or implicit-euler" in stiff[0].fix and "4.4e-05" in stiff[0].fix
    text = rep.format()
    for piece in ("4.47e+04", "4.47e-05", "0.0702 steps", "unconditionally unstable"):
        assert piece in text


def test_implicit_euler_is_safe_wrt_stiffness_but_still_told_about_resolution():
    rep = check_scene(stiff_stack(integrator="implicit-euler"))
    assert rep.safe and rep.codes == ["steps-per-contact"]
    p = rep.problems[0]
    assert p.severity == "warning" and "3.5e-06" in p.fix   # 20 steps per contact
    # ...and is not excused from tunnelling
    rep = check_scene(bullet().replace(integrator="implicit-euler"))
    assert "tunnelling" in rep.codes and not rep.safe


def test_steps_per_contact_tiers():
    """Under 20 steps per contact a warning; under 5 an error for the explicit methods."""
    tc = math.pi / math.sqrt(1e3 / 0.5)
    for steps, integ, codes, safe in ((30, "velocity-verlet", [], True),
                                      (10, "velocity-verlet", ["steps-per-contact"], True),
                                      (3, "symplectic-euler", ["steps-per-contact"], False),
                                      (3, "implicit-euler", ["steps-per-contact"], True)):
        rep = check_scene(gas(dt=tc / steps, integrator=integ, steps=10))
        assert rep.codes == codes and rep.safe == safe, (steps, integ, rep.format())


def test_explicit_euler():
    rep = check_scene(gas(integrator="explicit-euler"))
    assert rep.codes == ["stiffness"] and not rep.safe
    p = rep.problems[0]
    assert "unconditionally unstable" in p.message
    assert p.fix.startswith("use symplectic-euler or velocity-verlet")
    # with damping it is stable below dt = 2 zeta / omega = C / K
    K, C = 1e3, 2.0
    assert check_scene(gas(integrator="explicit-euler", damping=C, dt=0.9 * C / K)).codes == []
    rep = check_scene(gas(integrator="explicit-euler", damping=C, dt=1.1 * C / K))
    assert rep.codes == ["stiffness"]


def test_stable_steps_match_the_one_step_maps():
    from pycollide.analysis.check import _radius

    assert stable_step("symplectic-euler") == 2.0
    assert stable_step("velocity-verlet") == pytest.approx(2.0, abs=1e-9)
    assert stable_step("explicit-euler") == 0.0
    assert math.isinf(stable_step("implicit-euler"))
    for integ in ("explicit-euler", "symplectic-euler", "velocity-verlet"):
        for zeta in (0.05, 0.3, 0.9, 2.0):
            s = stable_step(integ, zeta)
            assert 0 < s < 8
            for t in np.linspace(0.01, 0.999, 30) * s:        # stable all the way up...
                assert _radius(integ, t, zeta) <= 1 + 1e-9
            assert _radius(integ, s * 1.001, zeta) > 1           # ...and not beyond
    assert stable_step("explicit-euler", 0.3) == pytest.approx(0.6)
    assert stable_step("symplectic-euler", 0.3) == pytest.approx(2 / (math.sqrt(1.09) + 0.3))
    assert stable_dt("velocity-verlet", 100.0) == pytest.approx(0.02, rel=1e-6)


def test_examples_are_safe():
    files = sorted(glob.glob(os.path.join(ROOT, "examples", "*.txt")))
    assert files
    for path in files:
        rep = check_scene(pc.load_scene(path))
        assert rep.safe, rep.format()


def test_overlap_report_counts_and_deepest():
    rep = check_scene(deep_overlaps())
    n = rep.notes
    assert n["overlapping_pairs"] == 2 and n["deep_overlaps"] == 1
    assert n["deepest_overlap"] == pytest.approx(0.15)
    assert n["deepest_between"] == "discs 0 and 1"
    # shallow overlaps (the 5 % pair alone) are only a note
    x = deep_overlaps().positions.copy()
    x[1, 0] = -5.0
    rep = check_scene(deep_overlaps().replace(positions=x))
    assert rep.codes == [] and rep.notes["overlapping_pairs"] == 1
    # walls count too; fixed-fixed pairs never interact and do not count
    s = pc.Scene(positions=[[0.3, 5.0], [5.0, 5.0], [5.5, 5.0]], velocities=np.zeros((3, 2)),
                 masses=[1, 1, 1], radii=[0.5, 0.5, 0.5], fixed=[False, True, True], dt=1e-4,
                 steps=10, contact=pc.Contact(1e4), walls=pc.Walls(0, 0, 10, 10, 1e4))
    rep = check_scene(s)
    assert rep.codes == ["overlap"] and rep.notes["overlapping_pairs"] == 0
    assert rep.notes["wall_overlaps"] == 1 and "left wall" in rep.notes["deepest_between"]


def test_gravity_speed_up_counts_for_tunnelling():
    # a disc 1000 m above a floor of soft discs falls at sqrt(2 g h) ~ 140 m/s
    x = np.vstack([[[0.0, 1000.0]], np.stack([np.arange(-3, 4) * 1.0, np.full(7, 0.5)], 1)])
    n = len(x)
    s = pc.Scene(positions=x, velocities=np.zeros((n, 2)), masses=np.ones(n),
                 radii=np.full(n, 0.5), dt=1e-4, steps=200000, gravity=(0, -9.81),
                 integrator="velocity-verlet", contact=pc.Contact(1e5),
                 walls=pc.Walls(-4, 0, 4, np.inf, 1e6))
    rep = check_scene(s)
    assert rep.notes["gravity_speedup"] == pytest.approx(math.sqrt(2 * 9.81 * 1000), rel=1e-3)
    assert rep.codes == ["tunnelling"]
    stiff = check_scene(s.replace(contact=pc.Contact(1e8), dt=1e-5, steps=2000000))
    assert stiff.codes == [] and stiff.notes["gravity_speedup"] > 140


# ----------------------------------------------------------------------------- command line

@pytest.fixture
def stack_file(tmp_path):
    path = str(tmp_path / "stack.txt")
    pc.write_scene(stiff_stack(), path)
    return path


def test_cli_check_exit_codes(stack_file, tmp_path):
    safe = os.path.join(ROOT, "examples", "two-body.txt")
    r = cli("check", safe)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "SAFE" in r.stdout and "UNSAFE" not in r.stdout
    r = cli("check", stack_file)
    assert r.returncode == 1
    assert "[stiffness]" in r.stdout and "use dt <= 1.4e-05" in r.stdout
    # overrides: a small enough dt, or implicit-euler, make it safe; a large dt breaks a safe scene
    assert cli("check", stack_file, "--dt", "1e-5").returncode == 0
    assert cli("check", stack_file, "--integrator", "implicit-euler").returncode == 0
    assert cli("check", safe, "--dt", "0.1").returncode == 1
    r = cli("check", stack_file, "--json")
    assert r.returncode == 1
    data = json.loads(r.stdout)
    assert data["safe"] is False
    assert [p["code"] for p in data["problems"]] == ["stiffness", "stiffness"]
    # a bad scene: exit 2, one error line naming the file and line
    bad = tmp_path / "bad.txt"
    bad.write_text("pycollide 1\ndt -1\nsteps 3\nparticles 0\n")
    r = cli("check", str(bad))
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("pycollide: error: ") and f"{bad}:2" in r.stderr
    r = cli("check", str(tmp_path / "missing.txt"))
    assert r.returncode == 2 and r.stderr.startswith("pycollide: error: ")


def test_simulate_refuses_then_guard_stops_the_forced_run(stack_file, tmp_path):
    """K = 1e9, unit masses, r = 0.5, dt = 1e-3, symplectic Euler: caught before the run, and
    by the run-time guard with --force; the frames written before stay readable."""
    out = str(tmp_path / "t.h5")
    r = cli("simulate", stack_file, "--out", out, "--quiet")
    assert r.returncode == 1
    assert "[stiffness]" in r.stderr and "--force" in r.stderr
    assert not os.path.exists(out)

    r = cli("simulate", stack_file, "--out", out, "--quiet", "--force")
    assert r.returncode == 1, r.stderr
    import re

    m = re.search(r"unstable at step (\d+), first bad particle (\d+)", r.stderr)
    assert m, r.stderr
    step, particle = int(m.group(1)), int(m.group(2))
    assert 0 < step < 1000 and 0 <= particle < 5
    traj = read_trajectory(out)
    assert traj["step"].tolist() == list(range(step + 1))    # every frame up to the bad one
    assert np.isfinite(traj["position"][:-1]).all()
    e0 = 9.81 * sum(0.5 + k * (1 - 1e-9) for k in range(5))     # m g y, nothing moves yet
    assert traj["total_energy"][0] == pytest.approx(e0)


# ----------------------------------------------------------------------------- guard

def _frame(scene, step=0, x=None, v=None, kinetic=None, potential=0.0):
    x = scene.positions.copy() if x is None else x
    v = scene.velocities.copy() if v is None else v
    if kinetic is None:
        kinetic = 0.5 * float(np.sum(scene.masses * np.sum(v * v, axis=1)))
    return Frame(step=step, time=step * scene.dt, positions=x, velocities=v, kinetic=kinetic,
                 potential=potential, total=kinetic + potential, contacts=0, max_overlap=0.0)


def test_guard_names_the_first_non_finite_particle():
    s = gas()
    g = RunGuard(s)
    g.check_frame(_frame(s))
    x = s.positions.copy()
    x[7, 1] = np.nan
    x[9, 0] = np.inf
    with pytest.raises(InstabilityError) as e:
        g.check_frame(_frame(s, step=12, x=x))
    assert e.value.step == 12 and e.value.particle == 7 and "position" in e.value.reason
    with pytest.raises(InstabilityError) as e:
        g.check_frame(_frame(s, step=13, kinetic=np.inf))
    assert e.value.step == 13 and e.value.particle >= 0


def test_guard_energy_bounds():
    s = gas()
    e0 = 0.5 * float(np.sum(s.velocities ** 2))
    for integ, tol in (("velocity-verlet", 0.25), ("explicit-euler", 1.0)):
        g = RunGuard(s.replace(integrator=integ))
        assert g.tol == tol
        g.check_frame(_frame(s))
        v = s.velocities * math.sqrt(1 + 0.9 * tol)          # within the bound
        g.check_frame(_frame(s, step=5, v=v))
        v = s.velocities * math.sqrt(1 + 1.1 * tol)          # beyond it
        v[42] = (20.0, 0.0)                                   # the fastest disc
        with pytest.raises(InstabilityError) as e:
            g.check_frame(_frame(s, step=6, v=v))
        assert e.value.step == 6 and e.value.particle == 42 and "energy" in e.value.reason
    assert e0 > 0
    # an overlap spike in a snapshot (under-resolved contact) is not an energy gain
    g = RunGuard(s.replace(integrator="implicit-euler"))
    g.check_frame(_frame(s))
    g.check_frame(_frame(s, step=1, potential=100 * e0))


def test_guard_stays_quiet_on_stable_runs():
    scenes = [gas(steps=600), gas(steps=600, gravity=(0.0, -9.81)),   # periodic + gravity wraps
              stiff_stack(K=1e5, dt=1e-4, integrator="velocity-verlet", steps=600),
              stiff_stack(integrator="implicit-euler", steps=100),
              pc.load_scene(os.path.join(ROOT, "examples", "pile.txt")).replace(steps=600)]
    for s in scenes:
        if s.integrator not in __import__("pycollide.core._integrate").\
                core._integrate.INTEGRATOR_CODES:
            continue
        assert check_scene(s).safe, check_scene(s).format()
        g = RunGuard(s)
        pc.Simulation(s, threads=1).run(s.steps, every=10, guard=g.check_frame)


def test_guard_stops_the_stiff_stack_in_process():
    s = stiff_stack()
    g = RunGuard(s)
    with pytest.raises(InstabilityError) as e:
        pc.Simulation(s, threads=1).run(s.steps, every=1, guard=g.check_frame)
    assert 0 < e.value.step < 20 and e.value.particle >= 0
