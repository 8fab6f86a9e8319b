"""tools/bench.py smoke test (a tool, not a timed test: no speed is asserted)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pycollide as pc
from pycollide import generate

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

pytest.importorskip("scipy")


def test_bench_runs_and_prints_its_table():
    cmd = [sys.executable, str(ROOT / "tools" / "bench.py"), "--n", "2000", "--steps", "5",
           "--threads", "1", "--peers", "none"]
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert "Agreement after 100 steps, N = 2000" in out
    assert "Timings" in out and "Summary" in out
    rows = [ln.split() for ln in out.splitlines()]
    timing = [r for r in rows if len(r) >= 10 and r[1] == "2000" and r[3] == "5"]
    assert {r[0] for r in timing} == {"pycollide", "cKDTree"}, out
    checks = [r for r in rows if r and r[0] in ("pycollide", "cKDTree") and r[-1] == "ok"]
    assert len(checks) == 2, out
    assert all(r[10] == "1" for r in timing), out       # runs: the default --repeat 1


def test_bench_friction_scenes_run_and_print_their_table():
    """--scenes friction: the frictional gas and pile at every T, the frictionless
    gas with the same steps, the friction/plain column; LAMMPS granular where the
    lammps module is importable (not in the project's venv: listed as missing)."""
    cmd = [sys.executable, str(ROOT / "tools" / "bench.py"), "--scenes", "friction", "--n",
           "1500", "--steps", "4", "--threads", "1,2", "--check-n", "1200", "--check-steps", "5"]
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert "Friction agreement after 5 steps, N = 1200" in out and "Friction timings" in out
    rows = [ln.split() for ln in out.splitlines()]
    timing = [r for r in rows if len(r) == 9 and r[1] == "pycollide" and r[2] == "1500"]
    assert {(r[0], r[3]) for r in timing} == {(sc, t) for sc in ("friction-gas", "friction-pile")
                                              for t in ("1", "2")}, out
    assert all(float(r[8]) > 0 for r in timing if r[0] == "friction-gas"), out
    checks = [r for r in rows if len(r) == 6 and r[1] == "pycollide" and r[-1] == "ok"]
    # every T gives pycollide's T = 1 state bitwise
    assert len(checks) == 4 and all(r[3] == r[4] == "0.0e+00" for r in checks), out
    assert "Summary" not in out                 # the gas tables are not printed


@pytest.mark.parametrize("under,runs", [("1e9", "3"), ("0", "1")])
def test_bench_repeat_under(under, runs):
    """--repeat R makes R runs of each measurement, unless --repeat-under S
    stops it after a run of S seconds or more; the runs column says which."""
    cmd = [sys.executable, str(ROOT / "tools" / "bench.py"), "--n", "1000", "--steps", "3",
           "--threads", "1", "--peers", "none", "--no-ckdtree", "--check-n", "0",
           "--repeat", "3", "--repeat-under", under]
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    timing = [ln.split() for ln in proc.stdout.splitlines() if ln.startswith("pycollide ")]
    assert len(timing) == 1 and timing[0][10] == runs, proc.stdout


def test_ckdtree_reference_agrees_with_pycollide():
    from peers import ckdtree

    scene = generate.gas(2000, seed=2024, overlaps=True)
    L = scene.periodic.xmax
    sim = pc.Simulation(scene, threads=1, skin=0.3)
    sim.step(100)
    e_pc = sim.energy().total
    x, v, e, seconds = ckdtree.run(scene.positions, scene.velocities, L, 100, 1)
    assert seconds > 0
    assert abs(e - e_pc) <= 1e-9 * abs(e_pc)
    assert np.all((x >= 0) & (x < L))


@pytest.mark.slow
@pytest.mark.parametrize("peer", ["lammps_gas", "numba_cells", "taichi_cells", "warp_cells",
                                  "jaxmd_gas"])
def test_installed_peer_agrees(peer):
    """Each peer that is installed (pip install .[peers]) agrees with pycollide after 100 steps."""
    import importlib

    try:
        mod = importlib.import_module(f"peers.{peer}")
    except ImportError as e:
        pytest.skip(str(e))
    scene = generate.gas(2000, seed=2024, overlaps=True)
    L = scene.periodic.xmax
    sim = pc.Simulation(scene, threads=1, skin=0.3)
    sim.step(100)
    e_pc = sim.energy().total
    if hasattr(mod, "init"):
        mod.init(1)
    x, v, e, _ = mod.run(scene.positions, scene.velocities, L, 100, 1)
    assert abs(e - e_pc) <= 1e-6 * abs(e_pc)


def test_calibration_uses_the_marginal_cost_of_a_step(monkeypatch, tmp_path):
    """Regression: the steps per N came from one 3-step run, whose time is
    mostly the first step's one-off work (0.5 s at N = 1e6 against 0.05 s for
    a later step), so N = 1e6 ran 29 steps (1.6 s) instead of ~--target
    seconds.  Two runs, k and 4k steps: their difference is what a step costs."""
    import bench

    calls = []

    def fake_worker(impl, threads, tmp, state=None, steps=0, **kw):
        calls.append(steps)
        return {"status": "ok", "seconds": 0.5 + 0.01 * steps,
                "rate": 1e6 * steps / (0.5 + 0.01 * steps)}

    monkeypatch.setattr(bench, "call_worker", fake_worker)
    steps = bench.calibrate_steps(10**6, tmp_path / "s.npz", 1, 6.0, tmp_path, 60.0)
    assert calls == [3, 12]
    assert steps == 600                       # 6 s / 0.01 s per step
    # noise that makes the longer run no slower: the longer run's average
    monkeypatch.setattr(bench, "call_worker",
                        lambda *a, steps=0, **kw: {"status": "ok", "seconds": 1.0})
    assert bench.calibrate_steps(10**6, tmp_path / "s.npz", 1, 6.0, tmp_path, 60.0) == 72   # 6 s / (1 s / 12)
