"""The spin of ``friction`` in the outputs (docs/format.md sections 4 and 7): H5MD's
``angle`` / ``angular_velocity`` elements and spin energies, GSD's orientation,
angular momentum and moments of inertia, the recording's radius lines, the
command line's energy line; a frictionless scene's files are without any of it.

Run: PYTHONPATH=. python -m pytest tests/test_spin_outputs.py -q   (-m slow: OVITO)
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import pycollide as pc
from pycollide.io.trajectory import TrajectoryWriter, read_trajectory

gsd_hoomd = pytest.importorskip("gsd.hoomd")
from pycollide.io.gsd import GSDWriter, read_gsd  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PKG_PARENT = str(Path(pc.__file__).resolve().parent.parent)

SPIN_ELEMENTS = ("particles/all/angle", "particles/all/angular_velocity")
SPIN_OBSERVABLES = ("observables/rotational_energy", "observables/tangential_energy")
SPIN_GSD_CHUNKS = ("particles/orientation", "particles/angmom", "particles/moment_inertia",
                   "log/pycollide/angle", "log/pycollide/rotational_energy",
                   "log/pycollide/tangential_energy")


class Keep:
    """A writer that keeps the frames it is given (what the files must hold)."""

    def __init__(self):
        self.frames = []

    def log_frame(self, frame):
        self.frames.append(frame)

    def close(self):
        pass


def frictional(n=240, seed=1, periodic=False):
    """Discs that collide, spin and touch walls (with fixed discs), or a periodic gas."""
    from _reference import gas_scene, mixed_scene

    rng = np.random.default_rng(seed + 1)
    if periodic:
        base = gas_scene(n, seed=seed, overlaps=False, steps=120, dt=5e-4)
    else:
        base = mixed_scene(n, integrator="velocity-verlet", seed=seed)
    return base.replace(friction=pc.Friction(0.4), angular_velocities=5.0 * rng.normal(size=n))


def write_all(tmp_path, scene, steps=120, every=17, **writers):
    """Run ``scene`` into an H5MD file, a GSD file and the kept frames."""
    h5, gsd = str(tmp_path / "t.h5"), str(tmp_path / "t.gsd")
    keep = Keep()
    sim = pc.Simulation(scene, threads=2)
    with TrajectoryWriter(h5, scene, author="test") as w, GSDWriter(gsd, scene) as g:
        sim.run(steps, every=every, writers=[w, g, keep])
    return sim, keep.frames, h5, gsd


@pytest.mark.parametrize("periodic", [False, True])
def test_h5md_holds_the_spin_bitwise(tmp_path, periodic):
    scene = frictional(periodic=periodic)
    sim, frames, h5, _ = write_all(tmp_path, scene)
    t = read_trajectory(h5)
    assert [f.step for f in frames] == t["step"].tolist() == [0, 17, 34, 51, 68, 85, 102, 119, 120]
    for key, attr in (("angle", "angles"), ("angular_velocity", "angular_velocities")):
        want = np.stack([getattr(f, attr) for f in frames])
        assert t[key].dtype == np.float64 and t[key].shape == (len(frames), scene.n)
        np.testing.assert_array_equal(t[key], want)          # bitwise
    # the last frame is the Simulation's state, bitwise
    np.testing.assert_array_equal(t["angle"][-1], sim.angles)
    np.testing.assert_array_equal(t["angular_velocity"][-1], sim.angular_velocities)
    e = sim.energy()
    assert t["rotational_energy"][-1] == e.rotational and t["tangential_energy"][-1] == e.tangential
    np.testing.assert_array_equal(t["rotational_energy"], [f.rotational for f in frames])
    np.testing.assert_array_equal(t["tangential_energy"], [f.tangential for f in frames])
    assert t["tangential_energy"][0] == 0 and t["tangential_energy"].max() > 0  # springs stretch
    # the spin's energy is the part of the kinetic energy sum I w^2 / 2 gives
    inertia = 0.5 * scene.masses * scene.radii ** 2
    np.testing.assert_allclose(t["rotational_energy"],
                               0.5 * (inertia * t["angular_velocity"] ** 2).sum(axis=1), rtol=1e-12)
    assert (t["rotational_energy"] < t["kinetic_energy"]).all()
    # H5MD time series: value [frames, N], step and time hard links to position's
    with h5py.File(h5, "r") as f:
        for name in SPIN_ELEMENTS + SPIN_OBSERVABLES:
            g = f[name]
            assert set(g) == {"value", "step", "time"}
            assert g["step"].id == f["particles/all/position/step"].id
            assert g["time"].id == f["particles/all/position/time"].id
            assert not any("unit" in o.attrs for o in (g, g["value"]))
        assert f["particles/all/angle/value"].maxshape == (None, scene.n)
    # fixed discs neither move nor spin
    assert (t["angle"][:, scene.fixed] == 0).all() and (t["angular_velocity"][:, scene.fixed] == 0).all()


def test_h5md_angle_is_unwrapped(tmp_path):
    """A free disc spinning at omega: theta = omega t, continuous well past 2 pi."""
    omega, dt, steps = 25.0, 1e-3, 1000
    scene = pc.Scene(positions=[[0.0, 0.0], [10.0, 0.0]], velocities=[[0, 0], [0, 0]],
                     masses=[1.0, 2.0], radii=[0.5, 0.5], dt=dt, steps=steps,
                     integrator="velocity-verlet", contact=pc.Contact(1e3),
                     friction=pc.Friction(0.5), angular_velocities=[omega, -omega])
    path = str(tmp_path / "spin.h5")
    with TrajectoryWriter(path, scene) as w:
        pc.Simulation(scene, threads=1).run(steps, every=100, writers=[w])
    t = read_trajectory(path)
    err = np.abs(t["angle"] - np.outer(t["time"], [omega, -omega])).max()
    print(f"|theta - omega t| <= {err:.2e} rad at theta = {t['angle'][-1, 0]:.6f}")
    assert t["angle"][-1, 0] > 3 * np.pi and err < 1e-11
    assert (np.diff(t["angle"][:, 0]) > 0).all()
    np.testing.assert_array_equal(t["angular_velocity"], np.full((11, 2), [omega, -omega]))
    rot = 0.5 * (0.5 * 1.0 * 0.25 + 0.5 * 2.0 * 0.25) * omega ** 2
    np.testing.assert_allclose(t["rotational_energy"], rot, rtol=1e-15)
    np.testing.assert_array_equal(t["rotational_energy"], t["kinetic_energy"])


def _qmul(a, b):
    """Hamilton product of quaternions (w, x, y, z), rows of (N, 4)."""
    w1, v1 = a[:, 0], a[:, 1:]
    w2, v2 = b[:, 0], b[:, 1:]
    return np.column_stack([w1 * w2 - (v1 * v2).sum(1), w1[:, None] * v2 + w2[:, None] * v1
                            + np.cross(v1, v2)])


def test_gsd_holds_orientation_and_angular_momentum(tmp_path):
    scene = frictional()
    sim, frames, _, path = write_all(tmp_path, scene)
    inertia = 0.5 * scene.masses * scene.radii ** 2
    with gsd_hoomd.open(path) as traj:
        assert len(traj) == len(frames)
        for g, fr in zip(traj, frames):
            q = np.asarray(g.particles.orientation, np.float64)
            P = np.asarray(g.particles.angmom, np.float64)
            assert g.particles.orientation.dtype == np.float32 and q.shape == (scene.n, 4)
            half = 0.5 * fr.angles
            want = np.column_stack([np.cos(half), 0 * half, 0 * half, np.sin(half)])
            np.testing.assert_array_equal(g.particles.orientation, want.astype(np.float32))
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
            # HOOMD: P = 2 q x (0, S), S the body-frame angular momentum: S = im(q* x P) / 2
            qc = q * [1, -1, -1, -1]
            S = 0.5 * _qmul(qc, P)
            L = inertia * fr.angular_velocities
            scale = max(1e-30, float(np.abs(L).max()))
            np.testing.assert_allclose(S[:, 0], 0.0, atol=1e-6 * scale)
            np.testing.assert_allclose(S[:, 1:3], 0.0, atol=1e-6 * scale)
            np.testing.assert_allclose(S[:, 3], L, rtol=1e-6, atol=1e-6 * scale)
            np.testing.assert_array_equal(g.particles.moment_inertia,
                                          np.column_stack([0 * inertia, 0 * inertia, inertia])
                                          .astype(np.float32))
    r = read_gsd(path)
    np.testing.assert_array_equal(r["angle"], np.stack([f.angles for f in frames]))
    w = np.stack([f.angular_velocities for f in frames])
    err = np.abs(r["angular_velocity"] - w).max()
    print(f"GSD omega: largest error {err:.2e} of |omega| <= {np.abs(w).max():.3g} (float32)")
    np.testing.assert_allclose(r["angular_velocity"], w, rtol=1e-6, atol=1e-6 * np.abs(w).max())
    np.testing.assert_array_equal(r["rotational_energy"], [f.rotational for f in frames])
    np.testing.assert_array_equal(r["tangential_energy"], [f.tangential for f in frames])
    np.testing.assert_array_equal(r["angular_velocity"][-1] == 0, sim.angular_velocities == 0)


def _h5_names(path):
    """Every path in the file, each hard link counted (h5py's visit names an object once)."""
    names = set()

    def walk(group, prefix):
        for key in group:
            names.add(prefix + key)
            if isinstance(group[key], h5py.Group):
                walk(group[key], prefix + key + "/")

    with h5py.File(path, "r") as f:
        walk(f, "")
    return names


def _gsd_chunks(path):
    import gsd.fl

    with gsd.fl.open(path, "r", application="x", schema="hoomd", schema_version=[1, 4]) as f:
        return {name for name in f.find_matching_chunk_names("")}


def test_frictionless_files_have_no_spin(tmp_path):
    """Without friction the files are what they were (no spin element, chunk or log);
    with friction they have exactly the spin's additions."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    fr = frictional(n=120)
    plain = fr.replace(friction=None, angular_velocities=None)
    *_, h5_plain, gsd_plain = write_all(tmp_path / "a", plain, steps=30, every=10)
    *_, h5_spin, gsd_spin = write_all(tmp_path / "b", fr, steps=30, every=10)
    spin_h5 = {p + s for p in SPIN_ELEMENTS + SPIN_OBSERVABLES for s in ("", "/value", "/step",
                                                                        "/time")}
    assert _h5_names(h5_spin) - _h5_names(h5_plain) == spin_h5
    assert _h5_names(h5_plain) <= _h5_names(h5_spin)
    assert not any(k in read_trajectory(h5_plain) for k in
                   ("angle", "angular_velocity", "rotational_energy", "tangential_energy"))
    assert _gsd_chunks(gsd_spin) - _gsd_chunks(gsd_plain) == set(SPIN_GSD_CHUNKS)
    assert _gsd_chunks(gsd_plain) <= _gsd_chunks(gsd_spin)
    assert "angle" not in read_gsd(gsd_plain)


def test_a_frame_without_its_spin_is_refused(tmp_path):
    scene = frictional(n=30)
    frame = pc.Simulation(scene, threads=1).frame()
    bare = frame.__class__(**{**frame.__dict__, "angles": None})
    for writer in (TrajectoryWriter(str(tmp_path / "t.h5"), scene),
                   GSDWriter(str(tmp_path / "t.gsd"), scene)):
        with writer as w:
            with pytest.raises(ValueError, match="friction"):
                w.log_frame(bare)


@pytest.mark.parametrize("mode", ["columns", "log"])
def test_recording_draws_each_angle(tmp_path, mode):
    pytest.importorskip("rerun")
    from test_recording import _np, read_rrd, rrd_verify

    from pycollide.io.recording import Recorder

    scene = frictional(n=150)
    keep = Keep()
    path = tmp_path / "spin.rrd"
    with Recorder(scene, path, mode=mode) as rec:
        pc.Simulation(scene, threads=1).run(60, every=20, writers=[rec, keep])
    assert rrd_verify(path).returncode == 0
    temporal, static = read_rrd(path)
    mov = ~scene.fixed
    assert sorted(temporal["/world/angles"]) == [0, 20, 40, 60]
    assert "/world/angles" in static                        # its colour, width, draw order
    for fr in keep.frames:
        strips = temporal["/world/angles"][fr.step]["LineStrips2D:strips"]
        pts = np.stack([_np(s) for s in strips.values])
        assert pts.shape == (int(mov.sum()), 2, 2)           # one strip per moving disc
        x, th, r = fr.positions[mov], fr.angles[mov], scene.radii[mov]
        np.testing.assert_array_equal(pts[:, 0], x.astype(np.float32))
        end = x + r[:, None] * np.column_stack([np.cos(th), np.sin(th)])
        np.testing.assert_array_equal(pts[:, 1], end.astype(np.float32))
        for name, attr in (("rotational", "rotational"), ("tangential", "tangential")):
            v = _np(temporal[f"/plots/energy/{name}"][fr.step]["Scalars:scalars"])[0]
            assert v == getattr(fr, attr)
    # without friction there are no radius lines and no spin series
    plain = scene.replace(friction=None, angular_velocities=None)
    path2 = tmp_path / "plain.rrd"
    with Recorder(plain, path2) as rec:
        pc.Simulation(plain, threads=1).run(20, every=20, writers=[rec])
    temporal2, static2 = read_rrd(path2)
    assert not any("angles" in e or "rotational" in e or "tangential" in e
                   for e in list(temporal2) + list(static2))


def test_cli_prints_the_spin_energy(tmp_path):
    scene = frictional(n=80, periodic=True).replace(steps=40)
    src = tmp_path / "spin.txt"
    pc.write_scene(scene, str(src))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([PKG_PARENT, os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run([sys.executable, "-m", "pycollide", "simulate", str(src), "--out",
                        str(tmp_path / "t.h5"), "--every", "20", "--quiet", "--threads", "1"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    line = [s for s in r.stdout.splitlines() if s.startswith("friction:")]
    assert len(line) == 1, r.stdout
    t = read_trajectory(str(tmp_path / "t.h5"))
    assert f"rotational {t['rotational_energy'][-1]:.6g}" in line[0]
    assert f"tangential springs {t['tangential_energy'][-1]:.6g}" in line[0]
    # a frictionless run prints no such line
    pc.write_scene(scene.replace(friction=None, angular_velocities=None), str(src))
    r = subprocess.run([sys.executable, "-m", "pycollide", "simulate", str(src), "--quiet",
                        "--threads", "1"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0 and "friction:" not in r.stdout and "energy drift" in r.stdout


@pytest.mark.slow
def test_ovito_sees_the_orientation(tmp_path):
    ovito_io = pytest.importorskip("ovito.io", reason="ovito is not installed (pip install ovito)")
    scene = frictional()
    _, frames, _, path = write_all(tmp_path, scene)
    pipeline = ovito_io.import_file(path)
    assert pipeline.source.num_frames == len(frames)
    for k in (0, 3, len(frames) - 1):
        data = pipeline.compute(k)
        # OVITO's Orientation is (x, y, z, w)
        q = np.asarray(data.particles["Orientation"])
        half = 0.5 * frames[k].angles
        np.testing.assert_allclose(q[:, 3], np.cos(half), atol=1e-6)
        np.testing.assert_allclose(q[:, 2], np.sin(half), atol=1e-6)
        np.testing.assert_array_equal(q[:, :2], 0.0)
