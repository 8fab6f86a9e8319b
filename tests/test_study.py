"""pycollide study: work-precision report (orders, references, chaos, CSV/PNG, cache)."""
import csv
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import pycollide as pc
from pycollide.analysis import analytic, study
from pycollide import generate
from pycollide.core._integrate import INTEGRATOR_CODES

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HAS_IMPLICIT = "implicit-euler" in INTEGRATOR_CODES
needs_implicit = pytest.mark.skipif(not HAS_IMPLICIT, reason="implicit-euler not in this build yet")
FAST = dict(workers=1, repeat=1, min_time=0.0, plot=False)
ORDERS = {"explicit-euler": 1, "symplectic-euler": 1, "velocity-verlet": 2, "implicit-euler": 1}

REST_T = analytic.rest_period(1.0, 1e4)
REST_DTS = list(np.geomspace(REST_T / 100, REST_T / 1000, 10))


def write(tmp, name, scene):
    path = str(tmp / name)
    pc.write_scene(scene, path)
    return path


@pytest.fixture(scope="module")
def rest_study(tmp_path_factory):
    """One oscillation period of a disc resting on the floor, dts T/100 .. T/1000."""
    tmp = tmp_path_factory.mktemp("rest")
    path = write(tmp, "rest.txt", generate.rest(dt=REST_T / 100, steps=100))
    return study.study(pc.load_scene(path), dts=REST_DTS, horizon=REST_T, out=str(tmp / "out"),
                       **FAST)


@pytest.fixture(scope="module")
def two_body_study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("two")
    scene = generate.two_body(gap=0.05)
    dur = analytic.contact_duration(0.5, 1e4)
    dts = list(np.geomspace(dur / 100, dur / 1000, 10))
    return study.study(pc.load_scene(write(tmp, "two.txt", scene)), dts=dts, out=str(tmp / "out"),
                       **FAST)


def test_detects_analytic_cases():
    assert study.detect_analytic(generate.rest(), 1.0)[0] == "rest"
    assert study.detect_analytic(generate.rest(damping=2.0), 1.0)[0] == "rest"
    assert study.detect_analytic(generate.two_body(), 1.0)[0] == "two-body"
    # a disc above the floor falls onto it: not resting; ballistic only until it lands
    drop = pc.Scene(positions=[[0, 2.0]], velocities=[[0, 0]], masses=[1], radii=[0.5], dt=1e-3,
                    steps=10, gravity=(0, -9.81), walls=pc.Walls(-np.inf, 0, np.inf, np.inf, 1e4))
    assert study.detect_analytic(drop, 0.3)[0] == "ballistic"      # falls 0.44 < 1.5
    kind, notes = study.detect_analytic(drop, 1.0)                 # falls 4.9 > 1.5
    assert kind is None and any("wall" in n for n in notes) and any("floor" in n for n in notes)
    # two discs that would collide under gravity: not ballistic, not two-body (gravity)
    pair = pc.Scene(positions=[[0, 0], [2, 0]], velocities=[[1, 0], [-1, 0]], masses=[1, 1],
                    radii=[0.5, 0.5], dt=1e-3, steps=10, gravity=(0, -1.0), contact=pc.Contact(1e3))
    assert study.detect_analytic(pair, 0.2)[0] == "ballistic"      # still 1.6 apart
    assert study.detect_analytic(pair, 2.0)[0] is None
    assert study.detect_analytic(generate.gas(n=20), 1.0)[0] is None      # periodic


def test_friction_and_segments_leave_the_analytic_cases():
    """The closed forms model neither friction's tangential forces nor segment walls:
    a disc sliding or spinning on a frictional floor is not "rest", spinning discs with
    friction are not "two-body", a scene with segments is never analytic -- the study
    takes a numerical reference for them.  Friction that no disc can feel (at rest on
    the floor, head-on without spin) keeps the closed form."""
    K, m, r, g = 1e4, 1.0, 0.5, 9.81
    rest = pc.Scene(positions=[[0.0, r - m * g / K + 1e-4]], velocities=[[0.0, 0.0]],
                    masses=[m], radii=[r], dt=1e-4, steps=10, gravity=(0.0, -g),
                    contact=pc.Contact(K), walls=pc.Walls(-5.0, 0.0, 5.0, 5.0, K))
    fr = pc.Friction(0.5)
    assert study.detect_analytic(rest, 1.0)[0] == "rest"
    assert study.detect_analytic(rest.replace(friction=fr), 1.0)[0] == "rest"
    sliding = rest.replace(friction=fr, velocities=rest.velocities + [2.0, 0.0],
                           walls=pc.Walls(-np.inf, 0.0, np.inf, 5.0, K))
    assert study.detect_analytic(sliding.replace(friction=None), 1.0)[0] == "rest"
    kind, notes = study.detect_analytic(sliding, 1.0)
    assert kind is None and any("slides and rolls" in n for n in notes)
    spinning = rest.replace(friction=fr, angular_velocities=np.full(rest.n, 3.0))
    assert study.detect_analytic(spinning, 1.0)[0] is None
    two = generate.two_body()
    assert study.detect_analytic(two.replace(friction=fr), 1.0)[0] == "two-body"
    kind, notes = study.detect_analytic(
        two.replace(friction=fr, angular_velocities=[5.0, 0.0]), 1.0)
    assert kind is None and any("tangential" in n for n in notes)
    incline = pc.load_scene(os.path.join(os.path.dirname(__file__), "..", "examples",
                                         "incline.txt"))
    kind, notes = study.detect_analytic(incline, 0.2)
    assert kind is None and any("segment walls" in n for n in notes)
    # a disc far from the only segment: still not ballistic (segments are not searched)
    far = pc.Scene(positions=[[0.0, 0.0]], velocities=[[1.0, 0.0]], masses=[1.0], radii=[0.5],
                   dt=1e-3, steps=10, segments=np.array([[50.0, 50.0, 60.0, 50.0, 1e4]]))
    assert study.detect_analytic(far, 0.1)[0] is None


@pytest.mark.parametrize("name", ["explicit-euler", "symplectic-euler", "velocity-verlet"])
def test_rest_orders(rest_study, name):
    f = rest_study.fits[name]["pos_max"]
    assert rest_study.reference == "rest"
    assert f["points"] >= 8
    assert abs(f["order"] - ORDERS[name]) <= 0.15, f
    assert f["regime"] == "asymptotic"


@needs_implicit
def test_rest_order_implicit_euler(rest_study):
    f = rest_study.fits["implicit-euler"]["pos_max"]
    assert f["points"] >= 8
    assert abs(f["order"] - 1) <= 0.15, f
    assert f["regime"] == "asymptotic"


def test_rest_report(rest_study):
    text = rest_study.report
    assert "reference: analytic" in text and "T = 1 periods" in text
    for word in ("max|dx|", "rms(T)", "dE", "fitted order", "cheapest measured run"):
        assert word in text
    for name in study.available_integrators():
        assert name in rest_study.fits
    assert all(r["status"] == "ok" and r["same_as_timed"] for r in rest_study.runs)
    # the sup-norm error, not the final-time one: at exactly one period symplectic Euler and
    # velocity-verlet superconverge (orders 3 and 4)
    assert rest_study.fits["symplectic-euler"]["pos_max_T"]["order"] > 2.5
    assert rest_study.fits["velocity-verlet"]["pos_max_T"]["order"] > 3.5


def test_rest_long_horizon_is_flagged(tmp_path):
    path = write(tmp_path, "rest.txt", generate.rest())
    dts = list(np.geomspace(REST_T / 20, REST_T / 100, 6))
    res = study.study(pc.load_scene(path), dts=dts, horizon=20 * REST_T, out=str(tmp_path / "out"),
                      integrators=["explicit-euler", "symplectic-euler"], **FAST)
    for name in ("explicit-euler", "symplectic-euler"):
        f = res.fits[name].get("pos_max")
        assert f is None or f["regime"] != "asymptotic" or f["saturated_left_out"] > 0, f
    # explicit Euler pumps the oscillation up to many times its amplitude: saturated, not fitted
    assert all(r["saturated"] for r in res.runs if r["integrator"] == "explicit-euler")
    assert "pos_max" not in res.fits["explicit-euler"]
    assert "outside the asymptotic regime" in res.report and "saturated" in res.report


def test_velocity_verlet_exact_on_ballistic_flight(tmp_path):
    scene = pc.Scene(positions=[[0.0, 1.0], [3.0, 2.0], [-2.0, 0.5]],
                     velocities=[[1.0, 2.0], [-0.5, 3.0], [0.25, 0.0]], masses=[1, 2, 3],
                     radii=[0.1, 0.2, 0.3], dt=1e-2, steps=100, gravity=(0.3, -9.81))
    res = study.study(pc.load_scene(write(tmp_path, "fly.txt", scene)),
                      dts=[1e-2, 5e-3, 2.5e-3, 1.25e-3], out=str(tmp_path / "out"),
                      integrators=["explicit-euler", "velocity-verlet"], **FAST)
    assert res.reference == "ballistic"
    vv = [r for r in res.runs if r["integrator"] == "velocity-verlet"]
    assert all(r["rounding"] and r["pos_max"] < 1e-12 for r in vv)
    assert "pos_max" not in res.fits["velocity-verlet"]
    assert "exact to rounding" in res.report
    assert abs(res.fits["explicit-euler"]["pos_max"]["order"] - 1) < 0.02


def test_two_body(two_body_study):
    res = two_body_study
    assert res.reference == "two-body"
    for name, fits in res.fits.items():
        assert fits["pos_max"]["points"] >= 8
        assert "contact_duration" in fits and "exit_velocity" in fits
    # no force at t = 0: symplectic Euler and velocity-verlet give the same positions
    se = {r["dt"]: r for r in res.runs if r["integrator"] == "symplectic-euler"}
    vv = {r["dt"]: r for r in res.runs if r["integrator"] == "velocity-verlet"}
    for h in se:
        for key in ("pos_max", "pos_max_T", "contact_duration", "exit_velocity"):
            assert se[h][key] == pytest.approx(vv[h][key], rel=1e-6, abs=1e-14), (h, key)
    assert "produce the same positions" in res.report
    # irregular convergence (contact starts at a different phase of a step for each dt)
    f = res.fits["velocity-verlet"]["pos_max"]
    assert f["regime"] == "irregular" and "irregular convergence" in res.report
    assert abs(res.fits["explicit-euler"]["pos_max"]["order"] - 1) <= 0.15
    # contact measures are real numbers close to the exact ones at the finest dt
    dur = analytic.contact_duration(0.5, 1e4)
    fine = min(vv.values(), key=lambda r: r["dt"])
    assert fine["contact_duration_value"] == pytest.approx(dur, rel=1e-5)
    assert fine["exit_velocity_value"] == pytest.approx(2.0, rel=1e-4)
    assert "d(dur)" in res.report and "d(v_out)" in res.report


@needs_implicit
def test_two_body_implicit_euler_first_order(two_body_study):
    f = two_body_study.fits["implicit-euler"]["pos_max"]
    assert f["points"] >= 8 and abs(f["order"] - 1) <= 0.15
    # backward Euler dissipates: the discs leave slower than they came
    ie = [r for r in two_body_study.runs if r["integrator"] == "implicit-euler"]
    assert all(r["exit_velocity_value"] < 2.0 for r in ie)


def test_chaotic_gas_limits_horizon(tmp_path):
    scene = generate.gas(n=12, seed=3, area_fraction=0.4, dt=1e-3, steps=3000)
    res = study.study(pc.load_scene(write(tmp_path, "gas.txt", scene)),
                      dts=[1e-3, 7e-4, 5e-4, 3.5e-4],
                      integrators=["explicit-euler", "velocity-verlet"],
                      out=str(tmp_path / "out"), **FAST)
    assert res.reference == "numerical"
    m = res.ref_meta
    assert m["divergence"], res.report
    assert res.plan.horizon < 3.0 and res.plan.horizon < m["divergence"][-1]["t"]
    assert "DIVERGENCE" in res.report and "horizon limited from 3 s" in res.report
    # every reported error is below the divergence threshold (1 % of the radius)
    assert all(r["status"] == "ok" and r["pos_max"] < 0.005 for r in res.runs)
    assert "reference check" in res.report and ": converged" in res.report
    assert max(m["change"]) < min(r["pos_max"] for r in res.runs)


def test_cli_csv_png_and_resume(tmp_path):
    out = str(tmp_path / "out")
    scene = os.path.join(ROOT, "examples", "rest.txt")
    cmd = [sys.executable, "-m", "pycollide", "study", scene, "--out", out, "--workers", "2",
           "--threads", "2", "--integrators", "explicit-euler,velocity-verlet",
           "--dt-range", str(REST_T / 400), str(REST_T / 100), "4", "--repeat", "2",
           "--min-time", "0", "--quiet"]
    env = dict(os.environ)  # conftest points PYTHONPATH at the pycollide under test
    version = study.code_version()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "fitted order" in r.stdout and "velocity-verlet" in r.stdout
    assert "2 worker(s) x 1 thread(s)" in r.stdout and "(0 reused" in r.stdout
    with open(os.path.join(out, "study.csv")) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 8
    assert {(row["integrator"], row["dt"]) for row in rows}.__len__() == 8
    for row in rows:
        assert float(row["pos_max_error"]) > 0 and float(row["wall_s"]) > 0
        assert float(row["steps_per_s"]) == pytest.approx(int(row["steps"]) / float(row["wall_s"]))
        assert row["cached"] == "0" and int(row["repeats"]) >= 2
    png = os.path.join(out, "study.png")
    assert 10_000 < os.path.getsize(png) < 200_000
    import matplotlib.image

    img = matplotlib.image.imread(png)
    assert img.ndim == 3 and img.shape[0] >= 300 and img.shape[1] >= 600
    assert img[..., :3].std() > 0.05                       # not a blank canvas
    # the same study again: nothing is run
    r2 = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    assert r2.returncode == 0, r2.stderr
    if study.code_version() != version:
        pytest.skip("the kernels were rebuilt during the test: the cache is rightly invalid")
    assert "(8 reused from the cache)" in r2.stdout
    with open(os.path.join(out, "study.csv")) as f:
        rows2 = list(csv.DictReader(f))
    assert [row["wall_s"] for row in rows2] == [row["wall_s"] for row in rows]
    assert all(row["cached"] == "1" for row in rows2)


def test_resume_after_partial_study(tmp_path):
    path = write(tmp_path, "rest.txt", generate.rest(dt=REST_T / 50, steps=50))
    out = str(tmp_path / "out")
    dts = [REST_T / 50, REST_T / 100, REST_T / 200]
    first = study.study(pc.load_scene(path), dts=dts, out=out, integrators=["symplectic-euler"],
                        **FAST)
    os.remove(os.path.join(out, "runs", first.runs[1]["key"] + ".json"))   # as if interrupted
    again = study.study(pc.load_scene(path), dts=dts, out=out, integrators=["symplectic-euler"],
                        **FAST)
    assert again.reused == 2 and [r["cached"] for r in again.runs] == [True, False, True]
    longer = study.study(pc.load_scene(path), dts=dts, out=out, horizon=2 * REST_T,
                         integrators=["symplectic-euler"], **FAST)
    assert longer.reused == 0


def test_plot_skipped_without_matplotlib(tmp_path, monkeypatch):
    path = write(tmp_path, "rest.txt", generate.rest(dt=REST_T / 50, steps=50))
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    res = study.study(pc.load_scene(path), dts=[REST_T / 50, REST_T / 100],
                      out=str(tmp_path / "out"),
                      integrators=["velocity-verlet"], workers=1, repeat=1, min_time=0.0)
    assert res.png_path is None and "plot skipped" in res.report
    assert os.path.exists(res.csv_path)


def test_bad_arguments(tmp_path):
    path = write(tmp_path, "rest.txt", generate.rest())
    with pytest.raises(study.StudyError, match="unknown integrator"):
        study.study(pc.load_scene(path), integrators=["leapfrog"], out=str(tmp_path / "o"), **FAST)
    with pytest.raises(study.StudyError, match="two"):
        study.study(pc.load_scene(path), dts=[1e-3], out=str(tmp_path / "o"), **FAST)
    r = subprocess.run([sys.executable, "-m", "pycollide", "study", str(tmp_path / "nope.txt")],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 2 and "nope.txt" in r.stderr


def test_friction_scene_studies_the_methods_it_can_run(tmp_path):
    """implicit Euler refuses friction: left out by default, a StudyError when named."""
    scene = pc.load_scene(os.path.join(os.path.dirname(__file__), "..", "examples", "incline.txt"))
    assert scene.friction is not None
    with pytest.raises(study.StudyError, match="'friction' is not available with implicit-euler"):
        study.study(scene, integrators=["velocity-verlet", "implicit-euler"],
                    out=str(tmp_path / "a"), **FAST)
    res = study.study(scene, dts=[2e-4, 1e-4], horizon=2e-3, out=str(tmp_path / "b"), **FAST)
    studied = {r["integrator"] for r in res.runs}
    assert studied == {"explicit-euler", "symplectic-euler", "velocity-verlet"}, studied
