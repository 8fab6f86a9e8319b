"""Trajectory formats that open in the field's tools: GSD (gsd.hoomd, OVITO) and H5MD 1.1 (pyh5md).

The GSD file of a run is read back with gsd.hoomd and compared with the H5MD
file of the same run; the ``slow`` test opens it with OVITO's Python module.
The H5MD file is checked against the H5MD 1.1 specification with h5py and
read with pyh5md.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import pycollide as pc
from pycollide.io.trajectory import TrajectoryWriter, read_trajectory

gsd_hoomd = pytest.importorskip("gsd.hoomd")
from pycollide.io.gsd import GSDWriter, gsd_box, read_gsd  # noqa: E402


def _run_both(tmp_path, scene, steps, every):
    h5, gs = tmp_path / "t.h5", tmp_path / "t.gsd"
    sim = pc.Simulation(scene, threads=1)
    with TrajectoryWriter(str(h5), scene) as a, GSDWriter(str(gs), scene) as b:
        sim.run(steps, every=every, writers=[a, b])
    return read_trajectory(str(h5)), str(gs)


def _mixed(n=300, seed=3):
    from _reference import mixed_scene

    return mixed_scene(n=n, seed=seed, steps=60)


def test_gsd_matches_h5md_periodic(tmp_path):
    from _reference import gas_scene

    scene = gas_scene(200, seed=5, overlaps=False, steps=400)
    h, path = _run_both(tmp_path, scene, 400, 50)
    with gsd_hoomd.open(path) as t:
        assert len(t) == len(h["step"]) == 9
        f0 = t[0]
        assert f0.configuration.dimensions == 2
        L = scene.periodic.lengths
        np.testing.assert_allclose(f0.configuration.box, [L[0], L[1], 1, 0, 0, 0])
        assert f0.particles.types == ["mobile", "fixed"]
        np.testing.assert_array_equal(f0.particles.typeid, scene.fixed.astype(int))
        np.testing.assert_allclose(f0.particles.diameter, 2 * scene.radii, rtol=1e-7)
        np.testing.assert_allclose(f0.particles.mass, scene.masses, rtol=1e-7)
        origin = np.asarray(f0.log["pycollide/origin"])
        np.testing.assert_allclose(origin, [0.5 * (scene.periodic.xmin + scene.periodic.xmax),
                                            0.5 * (scene.periodic.ymin + scene.periodic.ymax)])
        for k, f in enumerate(t):
            assert f.configuration.step == h["step"][k]
            x = f.particles.position
            assert x.shape == (scene.n, 3) and not x[:, 2].any()
            # inside the centred box (positions are relative to its centre)
            assert np.all(np.abs(x[:, :2]) <= 0.5 * np.array(L) * (1 + 1e-6))
            np.testing.assert_allclose(x[:, :2] + origin, h["position"][k], rtol=0, atol=1e-5 * max(L))
            np.testing.assert_allclose(f.particles.velocity[:, :2], h["velocity"][k], rtol=1e-6,
                                       atol=1e-6)
            np.testing.assert_array_equal(f.particles.image[:, :2], h["image"][k])
            for name in ("kinetic_energy", "potential_energy", "total_energy"):
                assert f.log[f"pycollide/{name}"][0] == h[name][k]
            assert f.log["pycollide/contacts"][0] == h["contacts"][k]
            assert f.log["pycollide/time"][0] == h["time"][k]
    assert (h["image"][-1] != 0).any()       # the images were exercised
    g = read_gsd(path)
    np.testing.assert_allclose(g["position"], h["position"], atol=1e-5 * max(L))
    np.testing.assert_array_equal(g["image"], h["image"])
    np.testing.assert_array_equal(g["step"], h["step"])


def test_gsd_time_independent_only_in_frame_0(tmp_path):
    import gsd.fl

    scene = _mixed()
    _, path = _run_both(tmp_path, scene, 60, 20)
    with gsd.fl.open(path, "r") as f:
        assert f.nframes == 4
        for name in ("configuration/box", "particles/N", "particles/types", "particles/typeid",
                     "particles/mass", "particles/diameter", "log/pycollide/origin"):
            assert f.chunk_exists(0, name), name
            assert not any(f.chunk_exists(k, name) for k in range(1, f.nframes)), name
        for name in ("particles/position", "particles/velocity", "log/pycollide/total_energy"):
            assert all(f.chunk_exists(k, name) for k in range(f.nframes)), name


def test_gsd_box_walls_and_open(tmp_path):
    scene = _mixed()
    assert scene.walls is not None
    origin, lengths = gsd_box(scene)
    w = scene.walls
    lo, hi = origin - lengths / 2, origin + lengths / 2
    for k, (a, b) in enumerate(((w.xmin, w.xmax), (w.ymin, w.ymax))):
        if np.isfinite(a):
            assert lo[k] == pytest.approx(a)
        if np.isfinite(b):
            assert hi[k] == pytest.approx(b)
    h, path = _run_both(tmp_path, scene, 60, 20)
    g = read_gsd(path)
    assert "image" not in g
    np.testing.assert_allclose(g["position"], h["position"], atol=1e-5 * lengths.max())
    np.testing.assert_array_equal(g["fixed"], scene.fixed)
    # open space: the initial discs' bounding box grown by half its larger side
    free = scene.replace(walls=None, gravity=None)
    origin, lengths = gsd_box(free)
    r = free.radii[:, None]
    lo0, hi0 = (free.positions - r).min(0), (free.positions + r).max(0)
    m = 0.5 * (hi0 - lo0).max()
    np.testing.assert_allclose(origin - lengths / 2, lo0 - m)
    np.testing.assert_allclose(origin + lengths / 2, hi0 + m)


def test_cli_chooses_writer_by_extension(tmp_path):
    from _reference import gas_scene

    scene = gas_scene(50, seed=1, overlaps=False, steps=20)
    src = tmp_path / "g.txt"
    pc.write_scene(scene, str(src))
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(pc.__file__)))

    def simulate(out):
        return subprocess.run([sys.executable, "-m", "pycollide", "simulate", str(src), "--out",
                               str(out), "--every", "10", "--quiet"], capture_output=True,
                              text=True, env=env, timeout=120)

    r = simulate(tmp_path / "t.gsd")
    assert r.returncode == 0, r.stderr
    with gsd_hoomd.open(str(tmp_path / "t.gsd")) as t:
        assert [f.configuration.step for f in t] == [0, 10, 20]
    for ext in ("h5", "hdf5", "h5md"):
        r = simulate(tmp_path / f"t.{ext}")
        assert r.returncode == 0, r.stderr
        assert len(read_trajectory(str(tmp_path / f"t.{ext}"))["step"]) == 3
    r = simulate(tmp_path / "t.xyz")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and ".xyz" in r.stderr
    assert not (tmp_path / "t.xyz").exists()


@pytest.mark.slow
def test_ovito_reads_gsd(tmp_path):
    ovito_io = pytest.importorskip("ovito.io", reason="ovito is not installed (pip install ovito)")
    from _reference import gas_scene

    scene = gas_scene(200, seed=5, overlaps=False, steps=200)
    h, path = _run_both(tmp_path, scene, 200, 50)
    t0 = time.perf_counter()
    pipeline = ovito_io.import_file(path)
    assert pipeline.source.num_frames == len(h["step"])
    origin = np.asarray(read_gsd(path)["origin"])
    for k in range(pipeline.source.num_frames):
        data = pipeline.compute(k)
        x = np.asarray(data.particles.positions)
        assert x.shape == (scene.n, 3)
        np.testing.assert_allclose(x[:, :2] + origin, h["position"][k], atol=1e-4)
        cell = np.asarray(data.cell)
        assert cell[0, 0] == pytest.approx(scene.periodic.lengths[0])
    print(f"ovito read {len(h['step'])} frames in {time.perf_counter() - t0:.2f} s")


@pytest.mark.slow
def test_mdanalysis_reads_gsd(tmp_path):
    """MDAnalysis, whose H5MD reader takes only 3-D boxes, reads the GSD file."""
    mda = pytest.importorskip("MDAnalysis", reason="MDAnalysis is not installed "
                                                   "(pip install MDAnalysis)")
    from _reference import gas_scene

    scene = gas_scene(200, seed=5, overlaps=False, steps=200)
    h, path = _run_both(tmp_path, scene, 200, 50)
    u = mda.Universe(path)
    assert len(u.atoms) == scene.n and len(u.trajectory) == len(h["step"])
    origin = np.asarray(read_gsd(path)["origin"])
    for ts in u.trajectory:
        np.testing.assert_allclose(ts.positions[:, :2] + origin, h["position"][ts.frame],
                                   atol=1e-4)
        assert ts.dimensions[:2] == pytest.approx(scene.periodic.lengths, rel=1e-6)


# ---------------------------------------------------------------- H5MD 1.1
def _h5md_file(tmp_path, periodic=True, author=None):
    from _reference import gas_scene

    scene = gas_scene(60, seed=2, overlaps=False, steps=40) if periodic else _mixed(n=120)
    path = tmp_path / "t.h5"
    with TrajectoryWriter(str(path), scene, author=author) as w:
        pc.Simulation(scene, threads=1).run(40, every=10, writers=[w])
    return scene, str(path)


def _fixed_ascii_or_utf8(attr_id):
    t = attr_id.get_type()
    assert isinstance(t, h5py.h5t.TypeStringID), "not a string"
    assert not t.is_variable_str(), "variable-length string"
    assert t.get_cset() in (h5py.h5t.CSET_ASCII, h5py.h5t.CSET_UTF8)


def test_h5md_conforms_to_1_1(tmp_path, monkeypatch):
    """Checked against the H5MD 1.1 text with h5py: fixed-length strings, the required
    groups, species, time series with step/time, no unit attributes (scene units)."""
    monkeypatch.setenv("PYCOLLIDE_AUTHOR", "Ada Lovelace")
    scene, path = _h5md_file(tmp_path)
    with h5py.File(path, "r") as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        for grp, names in (("h5md/author", ("name",)), ("h5md/creator", ("name", "version"))):
            for name in names:
                _fixed_ascii_or_utf8(h5py.h5a.open(f[grp].id, name.encode()))
        assert f["h5md/author"].attrs["name"] == b"Ada Lovelace"
        assert f["h5md/creator"].attrs["name"] == b"pycollide"
        assert f["h5md/creator"].attrs["version"].decode() == pc.__version__
        box = f["particles/all/box"]
        assert box.attrs["dimension"] == 2
        _fixed_ascii_or_utf8(h5py.h5a.open(box.id, b"boundary"))
        assert [b.decode() for b in box.attrs["boundary"]] == ["periodic", "periodic"]
        np.testing.assert_array_equal(box["edges"][()], scene.periodic.lengths)
        np.testing.assert_array_equal(box.attrs["pycollide_origin"], scene.periodic[:2])
        sp = f["particles/all/species"]
        assert sp.dtype.kind == "i" and sp.shape == (scene.n,)
        np.testing.assert_array_equal(sp[()], scene.fixed.astype(int))
        for name in ("position", "velocity", "image"):
            g = f[f"particles/all/{name}"]
            assert g["value"].shape[:2] == (5, scene.n) and g["step"].shape == g["time"].shape == (5,)
        for name in ("kinetic_energy", "potential_energy", "total_energy", "contacts"):
            assert f[f"observables/{name}/value"].shape == (5,)
        # units: the scene's own, said once; no element carries a unit attribute
        assert f["parameters/pycollide"].attrs["units"] == "scene"
        units = []
        f.visititems(lambda n, o: units.append(n) if "unit" in o.attrs else None)
        assert units == []
    assert read_trajectory(path)["species"].tolist() == scene.fixed.astype(int).tolist()


def test_h5md_author_default_and_override(tmp_path, monkeypatch):
    import getpass

    monkeypatch.delenv("PYCOLLIDE_AUTHOR", raising=False)
    _, path = _h5md_file(tmp_path)
    with h5py.File(path, "r") as f:
        assert f["h5md/author"].attrs["name"].decode() == getpass.getuser()
    (tmp_path / "t.h5").unlink()
    _, path = _h5md_file(tmp_path, author="Émilie du Châtelet")
    with h5py.File(path, "r") as f:
        a = h5py.h5a.open(f["h5md/author"].id, b"name")
        _fixed_ascii_or_utf8(a)
        assert a.get_type().get_cset() == h5py.h5t.CSET_UTF8
        assert f["h5md/author"].attrs["name"].decode("utf-8") == "Émilie du Châtelet"


def test_pyh5md_reads_the_trajectory(tmp_path):
    pyh5md = pytest.importorskip("pyh5md", reason="pyh5md is not installed (pip install pyh5md)")
    for periodic in (True, False):
        scene, path = _h5md_file(tmp_path / ("p" if periodic else "w"), periodic) if (
            (tmp_path / ("p" if periodic else "w")).mkdir() is None) else None
        h = read_trajectory(path)
        with pyh5md.File(path, "r") as f:
            part = f.particles_group("all")
            pos = pyh5md.element(part, "position")
            assert pos.element_type == "TimeElement"
            np.testing.assert_array_equal(pos.value[()], h["position"])
            np.testing.assert_array_equal(pos.step[()], h["step"])
            np.testing.assert_array_equal(pos.time[()], h["time"])
            vel = pyh5md.element(part, "velocity")
            np.testing.assert_array_equal(vel.value[()], h["velocity"])
            species = pyh5md.element(part, "species")
            assert species.element_type == "FixedElement"
            np.testing.assert_array_equal(species.value[()], scene.fixed.astype(int))
            e = pyh5md.element(f.require_group("observables"), "total_energy")
            np.testing.assert_array_equal(e.value[()], h["total_energy"])
            if periodic:
                edges = pyh5md.element(part["box"], "edges")
                np.testing.assert_array_equal(edges.value[()], scene.periodic.lengths)


def test_read_gsd_without_frames_is_one_clear_error(tmp_path):
    import gsd.hoomd

    path = str(tmp_path / "empty.gsd")
    with gsd.hoomd.open(path, "w"):
        pass
    with pytest.raises(ValueError, match="no frames"):
        read_gsd(path)
