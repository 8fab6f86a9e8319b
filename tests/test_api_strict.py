"""The API refuses what it cannot mean, and extreme thread requests are capped, never a crash.

Issue "Extremes without crashes or hangs": every refused case raises a TypeError
or a ValueError (SceneError) whose message names the field; thread requests
beyond ``max_threads()`` are capped with one warning and give the same bits.
"""
import dataclasses
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

import pycollide as pc
from pycollide.core.threads import ThreadCapWarning, max_threads, resolve_threads
from pycollide.scene import SceneError

SCENE_TEXT = """pycollide 1
dt 1e-3
steps 20
contact 1e4
particles 2
# x y vx vy mass radius
0 0 1 0 1 0.5
2 0 -1 0 1 0.5
"""


def base(**changes):
    kw = dict(positions=[[0.0, 0.0], [1.5, 0.0], [0.0, 1.5]],
              velocities=[[1.0, 0.0], [-1.0, 0.0], [0.0, -0.5]],
              masses=[1.0, 1.0, 2.0], radii=[0.5, 0.5, 0.6], dt=1e-3, steps=50,
              contact=pc.Contact(1e4, 1.0))
    kw.update(changes)
    return kw


def refused(exc, field, **changes):
    with pytest.raises(exc) as info:
        pc.Scene(**base(**changes))
    assert field in str(info.value), str(info.value)
    return info.value


# -- fixed ---------------------------------------------------------------
@pytest.mark.parametrize("value", [[2, 0, 0], [0.5, 0, 0], ["no", "no", "no"], [1.0, 0.0, 0.0]],
                         ids=["two", "half", "text", "float"])
def test_fixed_refuses_non_flags(value):
    refused(SceneError, "fixed", fixed=value)


@pytest.mark.parametrize("value", [[True, False, False], [1, 0, 0], np.array([1, 0, 0], np.uint8)])
def test_fixed_takes_bools_and_0_1(value):
    s = pc.Scene(**base(fixed=value))
    assert s.fixed.dtype == bool and s.fixed.tolist() == [True, False, False]


# -- gravity -------------------------------------------------------------
@pytest.mark.parametrize("value", [(0.0, -9.81, 0.0), (1.0,), "ab", (1j, 0.0)],
                         ids=["three", "one", "text", "complex"])
def test_gravity_needs_exactly_two_reals(value):
    refused(SceneError, "gravity", gravity=value)


def test_gravity_two_values_taken():
    assert pc.Scene(**base(gravity=np.array([0, -9.81]))).gravity == (0.0, -9.81)


# -- complex arrays ------------------------------------------------------
@pytest.mark.parametrize("field", ["positions", "velocities", "masses", "radii"])
def test_complex_arrays_refused(field):
    value = np.asarray(base()[field], dtype=complex) + 1j
    refused(SceneError, field, **{field: value})


@pytest.mark.parametrize("field", ["positions", "masses"])
def test_complex_zero_imaginary_and_text_refused(field):
    refused(SceneError, field, **{field: np.asarray(base()[field], dtype=complex)})
    refused(SceneError, field, **{field: np.asarray(base()[field]).astype(str)})


# -- records given as text -----------------------------------------------
@pytest.mark.parametrize("field,value", [("contact", "1e4"), ("periodic", "0 0 10 10"),
                                         ("walls", "-5 -5 5 5 1e4"), ("contact", 1e4),
                                         ("contact", ("stiff",)), ("walls", (0, 0, 1))])
def test_records_refuse_text_and_wrong_shapes(field, value):
    refused(SceneError, field, **{field: value})


@pytest.mark.parametrize("field,value", [("dt", "1e-3"), ("dt", 1e-3j), ("steps", "5"),
                                         ("steps", True), ("steps", 2.5)])
def test_scalars_refuse_text(field, value):
    refused(SceneError, field, **{field: value})


# -- Simulation.step / run -----------------------------------------------
def sim():
    return pc.Simulation(pc.Scene(**base()), threads=1)


@pytest.mark.parametrize("n,exc", [(1.7, TypeError), (True, TypeError), ("3", TypeError),
                                   (-1, ValueError), (2**63, ValueError)])
def test_step_refuses(n, exc):
    s = sim()
    with pytest.raises(exc, match=r"\bn\b"):
        s.step(n)
    assert s.timestep == 0


def test_step_takes_integer_valued_float():
    s = sim()
    s.step(2.0)                 # documented: an integer-valued float is that count
    s.step(np.int64(3))
    assert s.timestep == 5


@pytest.mark.parametrize("kw,exc,field", [({"steps": 5, "every": 0}, ValueError, "every"),
                                          ({"steps": -5}, ValueError, "steps"),
                                          ({"steps": 5.5}, TypeError, "steps"),
                                          ({"steps": 5, "every": 1.5}, TypeError, "every"),
                                          ({"steps": 5, "guard_every": 0}, ValueError, "guard_every")])
def test_run_refuses(kw, exc, field):
    s = sim()
    with pytest.raises(exc, match=field):
        s.run(**kw)
    assert s.timestep == 0


# -- a scene changed after construction ----------------------------------
def test_changed_scene_validated_again():
    s = pc.Scene(**base())
    s.radii[0] = -1
    with pytest.raises(SceneError, match="radius"):
        pc.Simulation(s, threads=1)


@pytest.mark.parametrize("field,value,word", [("dt", -1.0, "dt"), ("dt", "1e-3", "dt"),
                                              ("radii", [0.5, 0.5, 0.6], "radii"),
                                              ("masses", np.ones(2), "masses"),
                                              ("fixed", np.array([2, 0, 0]), "fixed"),
                                              ("contact", "1e4", "contact"),
                                              ("gravity", (0.0, -9.8, 1.0), "gravity"),
                                              ("steps", 2.5, "steps")])
def test_assigned_fields_validated_again(field, value, word):
    s = pc.Scene(**base())
    setattr(s, field, value)    # dataclass attribute assignment: no __post_init__
    with pytest.raises(SceneError, match=word):
        pc.Simulation(s, threads=1)


def test_replace_still_coerces_lists():
    s = pc.Scene(**base()).replace(radii=[0.4, 0.4, 0.4])
    assert s.radii.dtype == np.float64
    pc.Simulation(s, threads=1).step(1)
    assert dataclasses.replace(s, steps=3).steps == 3


# -- threads -------------------------------------------------------------
def test_max_threads_documented_formula():
    cores = len(os.sched_getaffinity(0))
    assert max_threads() == min(max(4 * cores, 64), 1024)


@pytest.mark.parametrize("bad,exc", [(0, ValueError), (-3, ValueError), (True, TypeError),
                                     (2.5, TypeError), ("4", TypeError)])
def test_threads_refused(bad, exc):
    with pytest.raises(exc, match="threads"):
        resolve_threads(bad)


@pytest.mark.parametrize("request_", [10**5, 10**11])
def test_huge_thread_requests_capped_same_bits(request_):
    scene = pc.Scene(**base())
    ref = pc.Simulation(scene, threads=1)
    ref.step(scene.steps)
    with pytest.warns(ThreadCapWarning, match=str(request_)) as rec:
        s = pc.Simulation(scene, threads=request_)
    assert len(rec) == 1
    assert s.threads == max_threads()
    s.step(scene.steps)
    assert np.array_equal(s.positions, ref.positions)
    assert np.array_equal(s.velocities, ref.velocities)
    with pytest.warns(ThreadCapWarning):
        s.threads = request_
    assert s.threads == max_threads()


def test_omp_num_threads_capped(monkeypatch):
    from pycollide.core._buildinfo import openmp_enabled

    monkeypatch.setenv("OMP_NUM_THREADS", "100000")
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        n = resolve_threads(None)
    assert n == (max_threads() if openmp_enabled() else 1)
    if openmp_enabled():
        assert [w.category for w in rec] == [ThreadCapWarning]
        assert "OMP_NUM_THREADS" in str(rec[0].message)


# -- the command line ----------------------------------------------------
def cli(tmp_path, *argv, env=None):
    e = dict(os.environ)
    e.update(env or {})
    (tmp_path / "s.txt").write_text(SCENE_TEXT)
    return subprocess.run([sys.executable, "-m", "pycollide", *argv], cwd=tmp_path, env=e,
                          capture_output=True, text=True, timeout=120)


def assert_one_warning_or_error(proc):
    lines = proc.stderr.strip().splitlines()
    assert "Traceback" not in proc.stderr and proc.returncode >= 0, proc.stderr
    if proc.returncode == 0:
        assert len(lines) == 1 and lines[0].startswith("pycollide: warning: "), proc.stderr
    else:
        assert proc.returncode == 2, proc.stderr
        assert len(lines) == 1 and lines[0].startswith("pycollide: error: "), proc.stderr


def test_cli_threads_huge(tmp_path):
    proc = cli(tmp_path, "simulate", "s.txt", "--threads", "99999999999", "--quiet")
    assert_one_warning_or_error(proc)
    assert proc.returncode == 0 and "99999999999" in proc.stderr


@pytest.mark.parametrize("argv", [["info"], ["simulate", "s.txt", "--quiet"], ["--version"]])
def test_cli_omp_num_threads_huge(tmp_path, argv):
    proc = cli(tmp_path, *argv, env={"OMP_NUM_THREADS": "100000"})
    assert_one_warning_or_error(proc)
    assert proc.returncode == 0


@pytest.mark.parametrize("argv,word", [(["--steps", "1e30"], "1e30"),
                                       (["--steps", str(10**30)], str(10**30)),
                                       (["--every", "0"], "--every"),
                                       (["--threads", "0"], "--threads"),
                                       (["--threads", str(10**30)], "--threads"),
                                       (["--cg-maxiter", str(2**63)], "--cg-maxiter")])
def test_cli_out_of_range_integers(tmp_path, argv, word):
    proc = cli(tmp_path, "simulate", "s.txt", "--quiet", *argv)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("pycollide: error: ") and word in lines[0], proc.stderr
