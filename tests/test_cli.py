"""The command line as a user runs it (docs/format.md sections 3 and 4)."""
import os
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import pycollide as pc
from pycollide.io.trajectory import read_trajectory

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(*args, timeout=120, **kw):
    return subprocess.run([sys.executable, "-m", "pycollide", *args], capture_output=True,
                          text=True, timeout=timeout, **kw)


@pytest.fixture
def gas_file(tmp_path):
    from _reference import gas_scene

    path = tmp_path / "gas.txt"
    pc.write_scene(gas_scene(300, seed=1, overlaps=False, steps=120), str(path))
    return str(path)


def test_version_and_info():
    for args in (["--version"], ["info"]):
        r = run(*args)
        assert r.returncode == 0
        assert pc.__version__ in r.stdout and "OpenMP" in r.stdout and "threads" in r.stdout


def test_simulate_writes_h5md(gas_file, tmp_path):
    out = str(tmp_path / "t.h5")
    r = run("simulate", gas_file, "--out", out, "--every", "25", "--threads", "2", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "120 steps, 300 particles" in r.stdout and "particle-steps/s" in r.stdout
    assert "energy drift" in r.stdout
    with h5py.File(out, "r") as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        pos = f["particles/all/position"]
        assert pos["value"].shape == (6, 300, 2) and pos["value"].dtype == np.float64
        assert list(pos["step"][()]) == [0, 25, 50, 75, 100, 120]
        np.testing.assert_allclose(pos["time"][()], np.array([0, 25, 50, 75, 100, 120]) * 1e-3)
        assert f["particles/all/velocity/value"].shape == (6, 300, 2)
        for name in ("kinetic_energy", "potential_energy", "total_energy", "contacts"):
            assert f[f"observables/{name}/value"].shape == (6,)
        assert f["particles/all/box"].attrs["boundary"].tolist() == [b"periodic", b"periodic"]
    # frame 0 is the initial state; the trajectory equals the Python API's
    t = read_trajectory(out)
    scene = pc.load_scene(gas_file)
    np.testing.assert_array_equal(t["position"][0], scene.positions)
    sim = pc.Simulation(scene, threads=1)
    sim.step(120)
    np.testing.assert_array_equal(t["position"][-1], sim.positions)


def test_overrides(gas_file, tmp_path):
    out = str(tmp_path / "t.h5")
    r = run("simulate", gas_file, "--out", out, "--steps", "10", "--dt", "5e-4",
            "--integrator", "symplectic-euler", "--quiet")
    assert r.returncode == 0, r.stderr
    t = read_trajectory(out)
    assert t["step"][-1] == 10 and abs(t["time"][-1] - 5e-3) < 1e-15
    with h5py.File(out, "r") as f:
        assert f["parameters/pycollide"].attrs["integrator"] == "symplectic-euler"
    r = run("simulate", gas_file, "--dt", "-1")
    assert r.returncode == 2 and "--dt" in r.stderr


def test_never_overwrites(gas_file, tmp_path):
    out = tmp_path / "t.h5"
    out.write_bytes(b"precious")
    r = run("simulate", gas_file, "--out", str(out), "--quiet")
    assert r.returncode == 2 and "--overwrite" in r.stderr
    assert out.read_bytes() == b"precious"
    r = run("simulate", gas_file, "--out", str(out), "--quiet", "--overwrite")
    assert r.returncode == 0
    assert read_trajectory(str(out))["step"][-1] == 120


def test_unwritable_output_reported_before_run(gas_file, tmp_path):
    r = run("simulate", gas_file, "--out", str(tmp_path / "no" / "such" / "dir" / "t.h5"))
    assert r.returncode == 2 and "does not exist" in r.stderr
    if os.geteuid() != 0:  # root can write anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        r = run("simulate", gas_file, "--out", str(ro / "t.h5"))
        assert r.returncode == 2 and "not writable" in r.stderr
    r = run("simulate", gas_file, "--out", str(tmp_path))
    assert r.returncode == 2 and "directory" in r.stderr


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_keeps_completed_frames(tmp_path, sig, code):
    from _reference import gas_scene, temporary_of

    scene_path = str(tmp_path / "long.txt")
    pc.write_scene(gas_scene(3000, seed=2, overlaps=False, steps=10_000_000), scene_path)
    out = str(tmp_path / "t.h5")
    p = subprocess.Popen([sys.executable, "-m", "pycollide", "simulate", scene_path, "--out", out,
                          "--every", "20", "--quiet"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        # wait until the run is under way and has flushed some frames
        while time.time() < deadline:
            time.sleep(0.5)
            tmp = temporary_of(out)     # the run writes there until it ends
            if tmp is not None:
                try:
                    if len(read_trajectory(tmp)["step"]) >= 3:
                        break
                except (OSError, KeyError):
                    pass
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == code, err
    t = read_trajectory(out)
    n = len(t["step"])
    assert n >= 3
    np.testing.assert_array_equal(t["step"], np.arange(n) * 20)
    assert np.isfinite(t["position"]).all()
    assert "kept the frames" in err


def test_generate_then_simulate(tmp_path):
    scene = str(tmp_path / "two.txt")
    r = run("generate", "two-body", "--out", scene)
    assert r.returncode == 0, r.stderr
    r = run("simulate", scene, "--out", str(tmp_path / "t.h5"), "--quiet")
    assert r.returncode == 0, r.stderr


def test_example_scenes_run(tmp_path):
    for name in ("gas.txt", "pile.txt", "hopper.txt", "incline.txt"):
        r = run("simulate", os.path.join(ROOT, "examples", name), "--steps", "50", "--quiet",
                "--out", str(tmp_path / f"{name}.h5"))
        assert r.returncode == 0, r.stderr


def test_implicit_reports_cg_iterations(gas_file, tmp_path):
    r = run("simulate", gas_file, "--integrator", "implicit-euler", "--steps", "20", "--quiet",
            "--cg-tol", "1e-8", "--cg-maxiter", "50")
    assert r.returncode == 0, r.stderr
    assert "CG iterations per step" in r.stdout and "tolerance 1e-08" in r.stdout
    assert "Newton iterations per step mean" in r.stdout
    r = run("simulate", gas_file, "--integrator", "implicit-linear", "--steps", "20", "--quiet",
            "--force")
    assert r.returncode == 0, r.stderr
    assert "implicit-linear: CG iterations per step" in r.stdout and "Newton" not in r.stdout


def test_empty_scene_writes_a_trajectory(tmp_path):
    """Regression: 0 particles made h5py refuse the chunk shape (traceback, file left behind)."""
    scene = tmp_path / "empty.txt"
    scene.write_text("pycollide 1\ndt 1e-3\nsteps 10\nparticles 0\n")
    out = tmp_path / "t.h5"
    r = run("simulate", str(scene), "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    t = read_trajectory(str(out))
    assert t["position"].shape == (11, 0, 2)


def test_connect_to_nowhere_fails_before_writing(gas_file, tmp_path):
    """Regression: --connect with no viewer gave a traceback and left an empty .h5."""
    out = tmp_path / "t.h5"
    r = run("simulate", gas_file, "--out", str(out), "--connect", "rerun+http://127.0.0.1:9/proxy",
            "--quiet")
    assert r.returncode == 2
    assert "no Rerun viewer is listening" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_trajectory_flush_interrupted_keeps_frames(tmp_path, monkeypatch):
    """Regression: flush() emptied its queue before writing, so a signal during the
    writes lost the queued frames; now close() writes them again."""
    from _reference import gas_scene, interrupt_on_call
    from pycollide.io.trajectory import TrajectoryWriter

    scene = gas_scene(50, overlaps=False)
    sim = pc.Simulation(scene, threads=1)
    w = TrajectoryWriter(str(tmp_path / "t.h5"), scene)
    frames = []
    for _ in range(3):
        sim.step(1)
        frames.append(sim.frame())
        w._buf.append(frames[-1])
    real_stack = np.stack
    monkeypatch.setattr(np, "stack", interrupt_on_call(real_stack, 2))
    with pytest.raises(KeyboardInterrupt):
        w.flush()
    monkeypatch.setattr(np, "stack", real_stack)
    w.close()
    t = read_trajectory(str(tmp_path / "t.h5"))
    assert list(t["step"]) == [1, 2, 3]
    np.testing.assert_array_equal(t["velocity"][2], frames[2].velocities)


def test_periodic_trajectory_has_images(tmp_path):
    from _reference import gas_scene

    scene = gas_scene(200, seed=5, overlaps=False, steps=400)
    path = tmp_path / "g.txt"
    pc.write_scene(scene, str(path))
    out = tmp_path / "t.h5"
    r = run("simulate", str(path), "--out", str(out), "--every", "100", "--quiet")
    assert r.returncode == 0, r.stderr
    t = read_trajectory(str(out))
    assert t["image"].shape == (5, 200, 2) and t["image"].dtype == np.int64
    L = np.array(scene.periodic.lengths)
    unwrapped = t["position"] + t["image"] * L
    # unwrapped motion is continuous: no jump of a box length between frames 100 steps apart
    assert np.abs(np.diff(unwrapped, axis=0)).max() < 0.5 * L.min()
    assert (t["image"][-1] != 0).any()  # some discs did cross the seam
    # and without the images those discs would jump by a box length
    assert np.abs(np.diff(t["position"], axis=0)).max() > 0.5 * L.min()


@pytest.mark.parametrize("signal_name, code", [("Terminated", 143), ("KeyboardInterrupt", 130)])
def test_signal_while_opening_outputs_writes_nothing(gas_file, tmp_path, monkeypatch, capsys,
                                                     signal_name, code):
    """Regression: a SIGTERM that came while the recording was being opened
    (its static data already on disk, no step run) escaped as a traceback and
    left a partial .rrd behind."""
    from pycollide import cli
    from pycollide.io import recording

    exc = cli.Terminated if signal_name == "Terminated" else KeyboardInterrupt
    real_init = recording.Recorder.__init__

    def init_then_signal(self, *a, **kw):
        real_init(self, *a, **kw)       # the file exists now, with the static data
        raise exc()

    monkeypatch.setattr(recording.Recorder, "__init__", init_then_signal)
    rrd, h5 = tmp_path / "cut.rrd", tmp_path / "cut.h5"
    status = cli.main(["simulate", gas_file, "--rrd", str(rrd), "--out", str(h5), "--quiet"])
    err = capsys.readouterr().err
    assert status == code
    assert "before the first step" in err and "Traceback" not in err
    assert not rrd.exists() and not h5.exists()
    # the handlers are the caller's again
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_one_table_of_exit_codes():
    """Every exit status a command returns is in cli.errors.EXIT_CODES, the viewer's too."""
    from pycollide.cli import errors
    from pycollide.io import viewer

    assert viewer.EXIT_NO_FILE == errors.EXIT_USAGE
    assert viewer.EXIT_NO_DISPLAY == errors.EXIT_NO_DISPLAY
    assert set(errors.EXIT_CODES) == {0, 1, 2, 3, 130, 143}


def test_readme_commands_run_in_order(tmp_path):
    """The README's first command, then docs/recording.md's: the second must not
    fail because the first wrote gas.rrd / gas.h5."""
    import re
    import shlex

    def command(doc, start):
        for line in open(os.path.join(ROOT, doc)):
            m = re.search(r"(pycollide simulate .*?)(?:\s+#.*)?$", line.strip())
            if m and m.group(1).startswith(start):
                return shlex.split(m.group(1))[2:]
        raise AssertionError(f"no '{start}' command in {doc}")

    first = command("README.md", "pycollide simulate examples/gas.txt")
    second = command("docs/recording.md", "pycollide simulate examples/gas.txt")
    os.symlink(os.path.join(ROOT, "examples"), tmp_path / "examples")
    for argv in (first, second):
        r = subprocess.run([sys.executable, "-m", "pycollide", "simulate", *argv, "--quiet"],
                           capture_output=True, text=True, cwd=tmp_path, timeout=300,
                           env=dict(os.environ))
        assert r.returncode == 0, (argv, r.stderr)


def test_python_example_from_a_source_tree_says_what_to_do(tmp_path):
    """From a repository root whose kernels are not built (after `pip install .`
    Python imports the source tree), the error says exactly what to do."""
    src = tmp_path / "src"
    shutil.copytree(os.path.join(ROOT, "pycollide"), src / "pycollide",
                    ignore=shutil.ignore_patterns("*.so", "*.pyd", "__pycache__"))
    shutil.copytree(os.path.join(ROOT, "examples"), src / "examples")
    # (as `python` without -P / PYTHONSAFEPATH: the current directory first)
    code = ("import sys\nsys.path.insert(0, '')\nimport pycollide as pc\nscene = pc.load_scene('examples/gas.txt')\n"
            "sim = pc.Simulation(scene, threads=2)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=src,
                       env={k: v for k, v in os.environ.items()
                            if k not in ("PYTHONPATH", "PYTHONSAFEPATH")})
    assert r.returncode == 1
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: pycollide's compiled kernels are missing")
    assert "python setup.py build_ext --inplace" in last and "another directory" in last


def test_output_exists_is_exit_2_everywhere(tmp_path, gas_file):
    f = tmp_path / "exists.txt"
    f.write_text("mine")
    for argv in (["generate", "two-body", "--out", str(f)],
                 ["simulate", gas_file, "--out", str(f), "--quiet"],
                 ["simulate", gas_file, "--rrd", str(f), "--quiet"]):
        r = run(*argv)
        assert r.returncode == 2 and "already exists" in r.stderr, (argv, r.stderr)
        assert r.stderr.count("\n") == 1
    assert f.read_text() == "mine"


@pytest.mark.parametrize("argv", [["check", "examples/hopper.txt"], ["info"]])
def test_stdout_reader_gone_is_quiet(argv):
    # `pycollide check s.txt | head`: the reader closes the pipe before the
    # report is written; no traceback, exit 1 (an output that could not be written)
    p = subprocess.Popen([sys.executable, "-m", "pycollide", *argv], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    rc = p.wait(timeout=120)
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert rc == 1
